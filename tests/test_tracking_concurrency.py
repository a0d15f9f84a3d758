"""Many processes opening one fresh SQLite tracking store at once (issue 11, item 8).

MLflow's SQLite store creates its tables and runs its alembic migrations the first time a
process opens the file, without a lock: two processes doing it together left
``table _alembic_tmp_tags already exists`` and a store no run could open again.
:class:`experiments.tracking.Store` serialises that first opening with a file lock; these
tests start real ``python -m experiments.run`` processes together on a fresh store and count
what was recorded.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
# The smallest real job: short walker data, two EM iterations, nothing but params and metrics.
TINY = ["structure=diag", "hmm.n_states=2", "hmm.n_mix=1", "hmm.n_iter=2", "data.n_frames=80",
        "synthesis.n_cycles=1", "synthesis.thetas=[0.25,0.75]", "artifacts.model=false", "artifacts.bvh=false",
        "artifacts.plots=false"]


def _env():
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    env.pop("SDTG_TRACKING_URI", None)
    return env


def _store_args(tmp: Path, experiment: str = "race") -> list[str]:
    return [f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"tracking.artifact_location={tmp}/artifacts",
            f"tracking.experiment={experiment}"]


def _runs(tmp: Path, experiment: str = "race"):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{tmp}/mlflow.db")
    exp = client.get_experiment_by_name(experiment)
    assert exp is not None, "the experiment was never created"
    return client, exp, client.search_runs([exp.experiment_id], max_results=1000)


def _start(args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", "experiments.run", *args], cwd=cwd, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _finish(procs: list[subprocess.Popen], timeout: float = 600) -> list[tuple[int, str]]:
    return [(p.wait(timeout=timeout), p.stdout.read()) for p in procs]


@pytest.mark.slow
def test_eight_single_runs_on_a_fresh_store_all_recorded(tmp_path):
    procs = [_start([*TINY, *_store_args(tmp_path), f"hmm.seed={seed}",
                     f"hydra.run.dir={tmp_path}/out/{seed}"], tmp_path) for seed in range(8)]
    results = _finish(procs)
    for code, out in results:
        assert code == 0, out[-3000:]
    client, exp, runs = _runs(tmp_path)
    assert len(runs) == 8
    assert sorted(r.data.params["hmm.seed"] for r in runs) == [str(s) for s in range(8)]
    assert {r.info.status for r in runs} == {"FINISHED"}
    # Still usable: a new run opens, logs and closes, and is found again.
    run = client.create_run(exp.experiment_id, run_name="after")
    client.log_metric(run.info.run_id, "x", 1.5)
    client.set_terminated(run.info.run_id)
    assert client.get_run(run.info.run_id).data.metrics == {"x": 1.5}


@pytest.mark.slow
def test_two_sweeps_started_together_on_a_fresh_store(tmp_path):
    sweeps = {"a": "hmm.seed=10,11", "b": "hmm.seed=20,21"}
    procs = [_start(["-m", *TINY, *_store_args(tmp_path), seeds, f"hydra.sweep.dir={tmp_path}/sweep-{tag}"],
                    tmp_path) for tag, seeds in sweeps.items()]
    results = _finish(procs)
    for code, out in results:
        assert code == 0, out[-3000:]
    client, exp, runs = _runs(tmp_path)
    parents = [r for r in runs if r.data.tags.get("sdtg.role") == "sweep"]
    jobs = [r for r in runs if r.data.tags.get("sdtg.role") == "job"]
    assert len(parents) == 2 and {r.info.status for r in parents} == {"FINISHED"}
    assert sorted(r.data.params["hmm.seed"] for r in jobs) == ["10", "11", "20", "21"]
    assert {r.info.status for r in jobs} == {"FINISHED"}
    # each job is nested under the parent of its own sweep
    by_dir = {r.data.tags["sdtg.sweep_dir"]: r.info.run_id for r in parents}
    for job in jobs:
        seed = job.data.params["hmm.seed"]
        tag = "a" if seed in ("10", "11") else "b"
        assert job.data.tags["mlflow.parentRunId"] == by_dir[str(tmp_path / f"sweep-{tag}")]
