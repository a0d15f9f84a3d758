"""A sweep through ``hydra/launcher=submitit_slurm`` into ``mlflow server`` over PostgreSQL.

What ``tests/test_slurm.py`` and ``benchmarks/bench_slurm_sweep.py`` share: the tracking
server (:func:`start_tracking_server`, the scale-out helpers of :mod:`support.cluster`
without Ray), the sweep's command line and the driver's environment.  The jobs reach the
server over HTTP on 127.0.0.1 and upload their artifacts through it (``--serve-artifacts``).
"""
from __future__ import annotations

import os
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from support.cluster.mlflow_server import start_mlflow_server
from support.cluster.postgres import start_postgres
from support.cluster.procs import Service, stop, with_support_path
from support.slurm.cluster import Cluster

#: The CI sweep: 3 structures x 2 seeds on the walker.
WALKER_SWEEP = ("structure=diag,dtg,pca10", "hmm.seed=0,1")
#: Small data and few EM iterations: a job is mostly the interpreter, MLflow and the uploads.
TINY = ("hmm.n_iter=5", "data.n_frames=120")
#: What the driver prints once its jobs are submitted (hydra_plugins.sdtg_slurm.launcher).
SUBMITTED = re.compile(r"submitted (\d+) Slurm job\(s\) as (?:array|job) (\d+)")


@dataclass
class TrackingServer:
    """PostgreSQL and the ``mlflow server`` in front of it, under ``root``."""

    root: Path
    postgres: Service
    mlflow: Service

    @property
    def uri(self) -> str:
        return self.mlflow.info["uri"]

    @property
    def artifacts_destination(self) -> Path:
        return Path(self.mlflow.info["artifacts_destination"])


def start_tracking_server(root: Path | None = None, python: str = sys.executable) -> TrackingServer:
    """Start a throw-away PostgreSQL (no fsync) and ``mlflow server --serve-artifacts`` on it.

    ``root`` must be new or empty; by default a new folder in ``/tmp`` (the ``postgres`` OS user
    must traverse it when this runs as root, which a pytest ``tmp_path`` does not allow).
    """
    root = Path(root or tempfile.mkdtemp(prefix="sdtg-slurm-tracking-", dir="/tmp")).resolve()
    root.mkdir(parents=True, exist_ok=True)
    root.chmod(0o711)
    pg = start_postgres(root / "postgres", durable=False)
    try:
        server = start_mlflow_server(pg.info["uri"], root / "artifacts", root / "mlflow.log",
                                     env={"PGPASSFILE": pg.info["pgpass"]}, python=python)
    except BaseException:
        stop(pg)
        raise
    return TrackingServer(root, pg, server)


def stop_tracking_server(server: TrackingServer, remove: bool = True) -> None:
    """Stop the server, then PostgreSQL, by their PIDs; remove the folder unless ``remove`` is False."""
    stop(server.mlflow)
    stop(server.postgres)
    if remove:
        shutil.rmtree(server.root, ignore_errors=True)


def sweep_command(cluster: Cluster, experiment: str, sweep_dir: Path, *overrides: str,
                  python: str = sys.executable) -> list[str]:
    """``python -m experiments.run -m hydra/launcher=submitit_slurm tracking=server ...``: one CPU
    and 1 GB per job, so the 2-CPU node runs two at a time."""
    return [python, "-m", "experiments.run", "-m", "hydra/launcher=submitit_slurm", "tracking=server",
            f"tracking.experiment={experiment}", f"hydra.sweep.dir={sweep_dir}",
            f"hydra.launcher.partition={cluster.partition}", "hydra.launcher.cpus_per_task=1",
            "hydra.launcher.mem_gb=1", "hydra.launcher.timeout_min=15", *overrides]


def driver_env(cluster: Cluster, tracking_uri: str, base: dict | None = None) -> dict:
    """The driver's environment (``sbatch`` hands it to every job): the cluster's ``SLURM_CONF``,
    the server's address, ``tests/`` on ``PYTHONPATH`` (fault-injection callbacks)."""
    env = cluster.env(with_support_path(os.environ if base is None else base))
    env.pop("RAY_ADDRESS", None)
    env["SDTG_TRACKING_URI"] = tracking_uri
    return env


def submitted_arrays(driver_output: str) -> list[tuple[str, int]]:
    """``[(job id, number of jobs), ...]`` a driver printed: an array's id, or a single job's."""
    return [(m.group(2), int(m.group(1))) for m in SUBMITTED.finditer(driver_output)]


def task_ids(job_id: str, n_jobs: int) -> set[str]:
    """How Slurm names the jobs of a submission: ``<array>_<task>`` each, or a single job's own id."""
    return {f"{job_id}_{i}" for i in range(n_jobs)} if n_jobs > 1 else {str(job_id)}
