"""A local ``mlflow server`` for tests that need a real tracking server (HTTP URIs, credentials).

SQLite behind it, one web worker, MLflow's job runners off; the server runs in its own process
group so that stopping it stops its workers too.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from contextlib import contextmanager
from pathlib import Path

import pytest

#: How long a cold ``mlflow server`` may take to answer /health on a loaded 2-core machine.
START_TIMEOUT_S = 240


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def running_mlflow_server(folder: Path, env: dict | None = None, artifacts: str = "art"):
    """Start ``mlflow server`` on a free port with its database and artifacts in ``folder``; yield the port.

    The test fails with the server's log tail when it exits or does not answer within
    :data:`START_TIMEOUT_S`.
    """
    folder = Path(folder)
    port = free_port()
    env = dict(os.environ if env is None else env, MLFLOW_SERVER_ENABLE_JOB_EXECUTION="false")
    with open(folder / "server.log", "w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "mlflow", "server",
                                 "--backend-store-uri", f"sqlite:///{folder}/server.db",
                                 "--artifacts-destination", str(folder / artifacts), "--host", "127.0.0.1",
                                 "--port", str(port), "--workers", "1"], cwd=folder, stdout=log,
                                stderr=subprocess.STDOUT, env=env, start_new_session=True)
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2)
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    os.killpg(proc.pid, signal.SIGKILL)
                    pytest.fail(f"mlflow server did not start: {(folder / 'server.log').read_text()[-2000:]}")
                time.sleep(1)
        try:
            yield port
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
