"""``mlflow server`` against a database, proxying artifacts to a shared destination.

Workers talk to it over HTTP only: runs, params and metrics go to the backend store
(PostgreSQL, never a SQLite file shared over a network file system), and artifacts are
uploaded through the server (``--serve-artifacts``) into ``--artifacts-destination``, so a
worker needs neither database credentials nor the shared folder mounted.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from support.cluster.procs import Service, free_port, http_get, spawn, stop, wait_until


def start_mlflow_server(backend_store_uri: str, artifacts_destination: Path, log: Path, *,
                        host: str = "127.0.0.1", port: int | None = None, workers: int = 1,
                        netns: str | None = None, env: dict | None = None, server_jobs: bool = False,
                        python: str = sys.executable, timeout: float = 120.0) -> Service:
    """Start ``mlflow server`` and wait until its ``/health`` answers ``OK``.

    Parameters
    ----------
    backend_store_uri : str
        E.g. ``postgresql+psycopg://user@127.0.0.1:5432/mlflow`` (psycopg 3; the password from
        ``PGPASSFILE`` in ``env``); the server creates or migrates the tables at start.
    artifacts_destination : Path
        Folder (or ``s3://...`` URI as a string) where the server writes uploaded artifacts.
    host, port : str, int
        Where it listens (a free port by default).
    workers : int
        Server worker processes (1 is plenty for a test; ``mlflow``'s default is 4).
    netns : str, optional
        Network namespace to run it in.
    env : dict, optional
        Extra environment, e.g. ``{"PGPASSFILE": ...}`` for the database password.
    server_jobs : bool
        MLflow 3's server-side job runner (GenAI evaluation jobs, periodic tasks): eight more
        Python processes that tracking does not use, so off by default
        (``MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false``).
    python : str
        Interpreter that has mlflow (and psycopg for PostgreSQL).

    Returns
    -------
    Service
        ``info["uri"]`` is the tracking URI to give workers (``http://host:port``).
    """
    port = port or free_port()
    destination = str(artifacts_destination)
    if "://" not in destination:
        Path(destination).mkdir(parents=True, exist_ok=True)
        destination = str(Path(destination).resolve())
    uri = f"http://{host}:{port}"
    env = dict(os.environ, **(env or {}), MLFLOW_SERVER_ENABLE_JOB_EXECUTION=str(server_jobs).lower())
    service, _ = spawn("mlflow", [python, "-m", "mlflow", "server",
                                  "--backend-store-uri", backend_store_uri,
                                  "--serve-artifacts", "--artifacts-destination", destination,
                                  "--host", host, "--port", port, "--workers", workers],
                       log, env=env, netns=netns,
                       info={"uri": uri, "port": port, "artifacts_destination": destination})
    try:
        wait_until(lambda: http_get(f"{uri}/health", netns, python).strip() == "OK", service, timeout,
                   f"answering on {uri}/health")
    except BaseException:
        stop(service)
        raise
    return service
