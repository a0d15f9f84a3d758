"""Scale-out end to end: a sweep through hydra-ray-launcher, tracked on ``mlflow server`` over PostgreSQL.

One module-scoped stack (:mod:`support.cluster`, test machinery in ``tests/support``): a private PostgreSQL cluster, ``mlflow
server`` with proxied artifacts, and a Ray head, all inside a loopback-only network namespace
(Ray swaps 127.0.0.1 for the machine's routable address anywhere else).  The sweeps' drivers
run in that namespace too, and so do the checks against the server
(``python -m support.cluster runs``, with ``tests/`` on ``PYTHONPATH``).  Everything is stopped by PID at the end.

Needs root (``ip netns``), Debian's ``postgresql`` and the ``ray`` extra; ``.ci/setup.d/50-scaling.sh``
installs them in CI, where ``SDTG_REQUIRE_ALL=1`` turns their absence (a skip) into a failure
(tests/conftest.py).
"""
from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from support.cluster import netns as netns_mod
from support.cluster import stack as stack_mod
from support.cluster.postgres import find_bindir

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
# Tiny walker data and few EM iterations: each job takes a few seconds.
TINY = ["hmm.n_iter=5", "data.n_frames=120"]
SWEEP_NAMES = {f"{c}-keypose-walker" for c in ("diag-N2-M2-s0", "diag-N3-M2-s0", "dtg-N2-M2-s0", "dtg-N3-M2-s0")}


def _missing() -> str | None:
    """Why the stack cannot run here (None if it can)."""
    absent = [dist for module, dist in (("ray", "ray"), ("hydra_plugins.hydra_ray_launcher", "hydra-ray-launcher"),
                                        ("psycopg", "psycopg")) if importlib.util.find_spec(module) is None]
    if absent:
        return f"{', '.join(absent)} not installed (pip install -e '.[ray]')"
    if find_bindir() is None:
        return "PostgreSQL server not installed (Debian: apt-get install postgresql)"
    return None


@pytest.fixture(scope="module")
def cluster():
    """The started stack (torn down by PID after the module), with its namespace and root folder."""
    reason = _missing()
    if reason:      # under .ci/run (SDTG_REQUIRE_ALL=1) this skip fails: 50-scaling.sh installs them
        pytest.skip(reason)
    ns_reason = netns_mod.netns_available()
    if ns_reason:
        pytest.skip(f"needs a loopback-only network namespace for the Ray head: {ns_reason}")
    root = Path(tempfile.mkdtemp(prefix="sdtg-scale-", dir="/tmp"))   # short: Ray's sockets live below
    ns = f"sdtg-scale-{os.getpid()}"
    st = stack_mod.up(root, netns=ns, create_netns=True, num_cpus=2, durable=False, project_root=ROOT)
    try:
        yield st
    finally:
        stack_mod.down(st)
        shutil.rmtree(root, ignore_errors=True)


def _in_ns(st, args, timeout=240, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([*netns_mod.exec_prefix(st.netns), *args], cwd=ROOT, env=stack_mod.driver_env(st),
                          capture_output=True, text=True, timeout=timeout, **kwargs)


def _sweep_cmd(st, experiment: str, sweep_dir: str, *overrides: str) -> list[str]:
    return [PY, "-m", "experiments.run", "-m", "hydra/launcher=ray", "tracking=server",
            f"tracking.experiment={experiment}", f"hydra.sweep.dir={Path(st.root) / sweep_dir}", *overrides]


def _runs(st, experiment: str) -> dict:
    done = _in_ns(st, [PY, "-m", "support.cluster", "runs", st.tracking_uri, experiment], timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


def _role(runs: list[dict], role: str) -> list[dict]:
    return [r for r in runs if r["tags"].get("sdtg.role") == role]


def _local_reference(tmp_path: Path, overrides: list[str]) -> dict:
    """Final metrics of the same configuration run locally (no Ray, embedded SQLite)."""
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'ref.db'}"
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "SDTG_TRACKING_URI")}
    done = subprocess.run([PY, "-m", "experiments.run", *overrides, f"tracking.uri={uri}",
                           "tracking.experiment=ref", f"tracking.artifact_location={tmp_path / 'art'}",
                           f"hydra.run.dir={tmp_path / 'run'}", "artifacts.bvh=false", "artifacts.plots=false"],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    client = MlflowClient(tracking_uri=uri)
    (run,) = client.search_runs([client.get_experiment_by_name("ref").experiment_id])
    return dict(run.data.metrics)


def _descends_from(pid: int, ancestor: int) -> bool:
    """True if ``ancestor`` is ``pid``'s parent, grandparent, ... (Ray workers lead their own group)."""
    while pid > 1:
        raw = Path(f"/proc/{pid}/stat").read_text()
        pid = int(raw[raw.rindex(")") + 2:].split()[1])
        if pid == ancestor:
            return True
    return False


def test_ray_sweep_logs_to_server(cluster, tmp_path):
    """4 jobs through the Ray launcher: a FINISHED parent, its 4 children with their metrics,
    EM histories and artifacts, all on the PostgreSQL-backed server, and the same numbers as
    a local run of the same configuration."""
    st = cluster
    done = _in_ns(st, _sweep_cmd(st, "scale-sweep", "sweep-a", "structure=diag,dtg", "hmm.n_states=2,3", *TINY))
    assert done.returncode == 0, (done.stdout[-2000:], done.stderr[-4000:])
    assert "Ray Launcher is launching 4 jobs" in done.stdout + done.stderr

    data = _runs(st, "scale-sweep")
    (parent,) = _role(data["runs"], "sweep")
    children = _role(data["runs"], "job")
    assert parent["status"] == "FINISHED"
    assert parent["tags"]["sdtg.n_jobs"] == "4"
    assert {c["run_name"] for c in children} == SWEEP_NAMES and len(children) == 4
    for child in children:
        name, m = child["run_name"], child["metrics"]
        assert child["status"] == "FINISHED", name
        assert child["tags"]["mlflow.parentRunId"] == parent["run_id"], name
        # params came from the job's own config, on the worker
        structure, n_states = name.split("-")[:2]
        assert child["params"]["structure.name"] == structure and f"N{child['params']['hmm.n_states']}" == n_states
        for key in ("train_loglik_per_frame", "heldout_loglik_per_frame", "fit_seconds"):
            assert math.isfinite(m[key]), (name, key)
        # the whole per-iteration history went through the server (iteration 0 is the initial model),
        # and EM never lowered the likelihood
        history = child["history"]["em.log_likelihood"]
        assert len(history) == int(m["n_iter"]) + 1, (name, len(history), m["n_iter"])
        assert all(b >= a - 1e-6 * abs(a) for a, b in zip(history, history[1:])), (name, history)
        # artifacts were uploaded over HTTP into the server's artifact destination
        assert child["artifact_uri"].startswith("mlflow-artifacts:/"), child["artifact_uri"]
        stored = (Path(st.get("mlflow").info["artifacts_destination"]) / data["experiment_id"]
                  / child["run_id"] / "artifacts" / "model" / "model.npz")
        assert stored.stat().st_size > 0, stored

    # The server's backend store really is the PostgreSQL cluster: ask it directly (Unix socket).
    pg = st.get("postgres").info
    sql = ("SELECT r.status, count(*) FROM runs r JOIN experiments e USING (experiment_id) "
           "WHERE e.name = 'scale-sweep' GROUP BY r.status")
    rows = subprocess.run([str(find_bindir() / "psql"), "-h", pg["socket_dir"], "-p", str(pg["port"]), "-U", pg["user"],
                           "-d", pg["database"], "-tAc", sql], env=dict(os.environ, PGPASSFILE=pg["pgpass"]),
                          capture_output=True, text=True, timeout=60)
    assert rows.returncode == 0, rows.stderr
    assert rows.stdout.split() == ["FINISHED|5"]

    # Same configuration and seed run locally, without Ray or the server: identical results.
    dtg3 = next(c for c in children if c["run_name"] == "dtg-N3-M2-s0-keypose-walker")
    ref = _local_reference(tmp_path, ["structure=dtg", "hmm.n_states=3", *TINY])
    for key in ("train_loglik_per_frame", "heldout_loglik_per_frame", "n_iter"):
        assert dtg3["metrics"][key] == pytest.approx(ref[key], rel=1e-12, abs=1e-12), key


def test_killed_worker_then_resume(cluster, tmp_path):
    """A Ray worker killed mid-job: the sweep fails naming the crash, the run stays unfinished;
    the same sweep again runs only that configuration and reuses the two that finished."""
    st = cluster
    exp = "scale-resume"
    # The victim pauses once its run is open (fault injected from the test side: the
    # support.faults.PauseJob callback, run by Hydra in the worker), so it is killed mid-job
    # however fast the machine is.  The rerun below has no such callback.
    cmd = _sweep_cmd(st, exp, "sweep-b", "structure=dtg", "hmm.n_states=2,3,4", *TINY)
    victim_name = "dtg-N4-M2-s0-keypose-walker"
    pause = ["+hydra.callbacks.pause_job._target_=support.faults.PauseJob",
             f"+hydra.callbacks.pause_job.run_name={victim_name}", "+hydra.callbacks.pause_job.seconds=600"]
    env = stack_mod.driver_env(st)
    driver_log = tmp_path / "driver.log"         # a file, not a pipe nobody reads while we wait
    with open(driver_log, "w") as sink:
        driver = subprocess.Popen([*netns_mod.exec_prefix(st.netns), *cmd, *pause], cwd=ROOT, env=env,
                                  stdout=sink, stderr=subprocess.STDOUT, text=True)
    poller = subprocess.Popen([*netns_mod.exec_prefix(st.netns), PY, "-m", "support.cluster", "wait-run",
                               st.tracking_uri, exp, victim_name, "--status", "RUNNING", "--timeout", "180"],
                              cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = poller.stdout.readline()            # printed the moment the run is seen RUNNING
        assert line, poller.communicate(timeout=60)[1][-2000:]
        victim = json.loads(line)
        pid = int(victim["tags"]["sdtg.pid"])
        # Only ever kill our own Ray worker: a job process descending from this test's Ray head.
        assert _descends_from(pid, st.get("ray").pid), f"pid {pid} is not a process of this test's Ray head"
        assert Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::"), "not a Ray worker"
        os.kill(pid, signal.SIGKILL)
        driver.wait(timeout=180)
    finally:
        for proc in (driver, poller):
            if proc.poll() is None:
                proc.kill()
            proc.wait()
    out = driver_log.read_text()
    assert driver.returncode != 0, out[-3000:]
    assert "WorkerCrashedError" in out, out[-3000:]

    runs = _role(_runs(st, exp)["runs"], "job")
    by_name = {r["run_name"]: r for r in runs}
    assert set(by_name) == {"dtg-N2-M2-s0-keypose-walker", "dtg-N3-M2-s0-keypose-walker", victim_name}
    assert len(runs) == 3
    killed = by_name[victim_name]
    assert killed["run_id"] == victim["run_id"]
    # Clearly unfinished: still RUNNING, or KILLED if the driver closed its sweep on the way out;
    # either way without the final metrics of a job that reached its end.
    assert killed["status"] in ("RUNNING", "KILLED"), f"{killed['status']}: the job ended before the kill"
    assert "train_loglik_per_frame" not in killed["metrics"]
    for name in ("dtg-N2-M2-s0-keypose-walker", "dtg-N3-M2-s0-keypose-walker"):
        assert by_name[name]["status"] == "FINISHED", name

    again = _in_ns(st, cmd)
    assert again.returncode == 0, (again.stdout[-2000:], again.stderr[-4000:])
    data = _runs(st, exp)
    jobs, parents = _role(data["runs"], "job"), _role(data["runs"], "sweep")
    assert len(parents) == 2 and len(jobs) == 4                            # one new job run, no more
    (new,) = [r for r in jobs if r["run_id"] not in {r0["run_id"] for r0 in runs}]
    assert new["run_name"] == victim_name and new["status"] == "FINISHED"
    assert math.isfinite(new["metrics"]["train_loglik_per_frame"])
    first, second = sorted(parents, key=lambda r: r["start_time"])
    assert second["status"] == "FINISHED" and new["tags"]["mlflow.parentRunId"] == second["run_id"]
    reused = {k for k in second["tags"] if k.startswith("sdtg.reused.")}
    assert reused == {f"sdtg.reused.{by_name[n]['tags']['sdtg.config_hash']}"
                      for n in ("dtg-N2-M2-s0-keypose-walker", "dtg-N3-M2-s0-keypose-walker")}
    # the dead sweep and its dead job are closed by now (at the failed driver's exit, or when the
    # rerun started): the parent FAILED or KILLED, the job KILLED
    assert first["status"] in ("FAILED", "KILLED"), first["status"]
    assert next(r for r in jobs if r["run_id"] == victim["run_id"])["status"] == "KILLED"
    finished = {}
    for r in jobs:
        if r["status"] == "FINISHED":
            finished.setdefault(r["tags"]["sdtg.config_hash"], []).append(r["run_id"])
    assert sorted(map(len, finished.values())) == [1, 1, 1]                # each configuration done exactly once


@pytest.mark.skipif(importlib.util.find_spec("submitit") is None, reason="pip install -e '.[slurm]'")
def test_slurm_launcher_config(tmp_path, monkeypatch):
    """``hydra/launcher=submitit_slurm`` composes, and submitit turns it into the expected sbatch
    header (no Slurm here: nothing is submitted)."""
    import yaml

    done = subprocess.run([PY, "-m", "experiments.run", "hydra/launcher=submitit_slurm",
                           "hydra.launcher.partition=cpu", "hydra.launcher.timeout_min=90",
                           "hydra.sweep.dir=/shared/sweep", "--cfg", "hydra", "--resolve", "-p", "hydra.launcher"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    params = yaml.safe_load(done.stdout)
    # the project's launcher (waits for the whole array), a subclass of the plugin's (by name: Hydra's
    # plugin scan executes plugin modules again, so the class objects of one process may differ)
    assert params["_target_"] == "hydra_plugins.sdtg_slurm.launcher.SlurmLauncher"
    from hydra_plugins.sdtg_slurm.launcher import SlurmLauncher

    assert "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher" in {
        f"{c.__module__}.{c.__qualname__}" for c in SlurmLauncher.__mro__}
    assert params["submitit_folder"] == "/shared/sweep/.submitit/%j"

    # The plugin's own mapping (SlurmLauncher.launch): base keys as is, the rest slurm_-prefixed.
    import submitit
    from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf
    from omegaconf import OmegaConf

    # submitit only checks that an `srun` exists; this one refuses to run anything.
    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "srun").write_text("#!/bin/sh\necho 'not a Slurm cluster' >&2\nexit 1\n")
    (bindir / "srun").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
    params.pop("_target_")
    executor = submitit.AutoExecutor(folder=str(tmp_path / "submitit"), cluster="slurm",
                                     slurm_max_num_timeout=params.pop("max_num_timeout"))
    params.pop("submitit_folder")
    base = set(OmegaConf.structured(BaseQueueConf).keys())
    executor.update_parameters(**{k if k in base else f"slurm_{k}": v for k, v in params.items()})
    sbatch = executor._executor._make_submission_file_text("python -m experiments.run", "uid")
    for line in ("#SBATCH --partition=cpu", "#SBATCH --time=90", "#SBATCH --cpus-per-task=1",
                 "#SBATCH --mem=4GB", "#SBATCH --nodes=1", "#SBATCH --ntasks-per-node=1"):
        assert line in sbatch, (line, sbatch)
