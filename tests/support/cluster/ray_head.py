"""A Ray head node (``ray start --head --block``) that hydra-ray-launcher drivers connect to.

``--block`` keeps ``ray start`` in the foreground as the parent of the GCS, the raylet and
Ray's agents, all in its process group, so the head is stopped by that one PID's group
(never with ``ray stop``, which kills every Ray process on the machine by name).  Job workers
are the raylet's children but lead process groups of their own; the raylet ends them when it
stops.

Ray 2.61 turns token authentication on by default: :func:`make_token` writes a token file,
and the head and every driver get it through ``RAY_AUTH_TOKEN_PATH``.
"""
from __future__ import annotations

import os
import secrets
import sys
from pathlib import Path

from support.cluster.procs import Service, free_port, log_contains, spawn, stop, wait_until, with_support_path

TOKEN_ENV = "RAY_AUTH_TOKEN_PATH"


def make_token(path: Path) -> Path:
    """Write a new random Ray authentication token to ``path`` (mode 0600)."""
    path = Path(path)
    path.write_text(secrets.token_hex(32))
    path.chmod(0o600)
    return path


def ray_executable(python: str = sys.executable) -> str:
    """The ``ray`` command beside ``python`` (the same environment as the drivers)."""
    return str(Path(python).with_name("ray"))


def start_ray_head(temp_dir: Path, log: Path, *, port: int | None = None, num_cpus: int = 2,
                   token_path: Path | None = None, netns: str | None = None,
                   node_ip_address: str = "127.0.0.1", cwd: Path | None = None,
                   python: str = sys.executable, timeout: float = 120.0) -> Service:
    """Start a Ray head and wait until it reports "Ray runtime started".

    Parameters
    ----------
    temp_dir : Path
        Ray's session folder (``--temp-dir``); keep it short, Ray puts Unix sockets in it.
    port : int, optional
        GCS port; drivers use ``address=127.0.0.1:<port>`` (a free port by default).
    num_cpus : int
        CPUs the head offers; each sweep job takes one (``hydra.launcher.ray.remote.num_cpus``).
    token_path : Path, optional
        Token file for Ray's token authentication (a new one in ``temp_dir`` by default).
    netns : str, optional
        Network namespace (see :mod:`support.cluster.netns`: outside one, Ray swaps
        127.0.0.1 for the machine's routable address).
    cwd : Path, optional
        Working directory of the head, inherited by its workers (the project root, so that
        relative paths in a job mean what they mean on the driver).

    Returns
    -------
    Service
        ``info`` has ``address`` (``127.0.0.1:<port>``), ``token_path`` and ``temp_dir``.
    """
    temp_dir = Path(temp_dir).resolve()
    temp_dir.mkdir(parents=True, exist_ok=True)
    if len(str(temp_dir)) > 60:
        raise ValueError(f"ray temp_dir {temp_dir}: {len(str(temp_dir))} characters; expected at most 60 "
                         "(Ray's Unix socket paths under it must stay below 108)")
    token_path = Path(token_path) if token_path else make_token(temp_dir / "auth_token")
    port = port or free_port()
    address = f"{node_ip_address}:{port}"
    # On SIGTERM Ray first drains the node for up to 30 s (for Ray Serve replicas); a sweep
    # cluster has none, and stop() signals the whole group anyway: tear down at once.
    # Workers inherit this environment: with tests/ on their path they can run a test's fault
    # injection callback (support.faults).
    env = with_support_path(dict(os.environ, **{TOKEN_ENV: str(token_path),
                                                "RAY_GRACEFUL_SHUTDOWN_DRAIN_TIMEOUT_S": "0"}))
    service, _ = spawn("ray", [ray_executable(python), "start", "--head", "--block",
                               f"--node-ip-address={node_ip_address}", f"--port={port}",
                               f"--num-cpus={num_cpus}", "--disable-usage-stats",
                               "--include-dashboard=false", f"--temp-dir={temp_dir}"],
                       log, env=env, cwd=cwd, netns=netns,
                       info={"address": address, "port": port, "token_path": str(token_path),
                             "temp_dir": str(temp_dir)})
    try:
        wait_until(lambda: log_contains(service, "Ray runtime started"), service, timeout, "started")
        if not log_contains(service, f"ray start --address='{address}'"):
            raise RuntimeError(f"Ray head did not take address {address} (log {log}); outside a network "
                               "namespace Ray replaces 127.0.0.1 by the machine's routable address")
    except BaseException:
        stop(service)
        raise
    return service
