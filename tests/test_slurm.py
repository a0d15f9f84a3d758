"""Slurm end to end: a walker sweep submitted as a job array to a real one-node Slurm cluster,
tracked in ``mlflow server`` over PostgreSQL, with a job cancelled and a job requeued mid-fit.

The cluster (munge, MariaDB + slurmdbd, slurmctld, slurmd; :mod:`support.slurm`) is the one
``.ci/setup.d/60-slurm.sh`` starts (``PYTHONPATH=tests python -m support.slurm up`` by hand); this
module starts only the tracking server (a private PostgreSQL and ``mlflow server
--serve-artifacts``) and stops it by PID at the end.  One scenario, run once for the module:

1. the sweep ``structure=diag,dtg,pca10 x hmm.seed=0,1`` through ``hydra/launcher=submitit_slurm``;
   two jobs pause in their fit (the test-side callback :class:`support.faults.PauseMidFit`): one
   is cancelled with ``scancel``, the other requeued with ``scontrol requeue`` (as preemption
   does) and runs again; the driver waits for the whole array and exits 1 naming the cancelled job;
2. the same sweep again, without faults: only the cancelled configuration runs, the five
   others are reused by config hash;
3. the checks below read the server (and ``sacct``, and PostgreSQL itself), and the ablation
   report is built from the server.

Needs root, Debian's ``slurm-wlm``/``munge``/``mariadb-server``/``slurmdbd``/``postgresql`` and the
``slurm`` extra; ``.ci/setup.d/60-slurm.sh`` installs and starts them in CI, where
``SDTG_REQUIRE_ALL=1`` turns their absence (a skip) into a failure (tests/conftest.py).
"""
from __future__ import annotations

import importlib.util
import math
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from support.cluster import runs as runs_mod
from support.cluster.postgres import find_bindir
from support.slurm import cluster as cluster_mod
from support.slurm import jobs as slurm_jobs
from support.slurm.sweep import (TINY, WALKER_SWEEP, driver_env, start_tracking_server, stop_tracking_server,
                                 submitted_arrays, sweep_command, task_ids)

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
EXPERIMENT = "slurm-sweep"
N_ITER = 5                                   # hmm.n_iter in TINY
CONFIGS = {f"{s}-N4-M2-s{seed}-keypose-walker" for s in ("diag", "dtg", "pca10") for seed in (0, 1)}
CANCELLED = "diag-N4-M2-s0-keypose-walker"   # cancelled mid-fit with scancel
REQUEUED = "diag-N4-M2-s1-keypose-walker"    # requeued mid-fit with scontrol requeue
AT_ITERATION = 1                             # both pause after this EM iteration (diag runs all 5)
SECONDS = 240                                # a bound for each phase, never a measurement


def _missing() -> str | None:
    """Why the scenario cannot run here (None if it can)."""
    absent = [dist for module, dist in (("hydra_plugins.hydra_submitit_launcher", "hydra-submitit-launcher"),
                                        ("psycopg", "psycopg")) if importlib.util.find_spec(module) is None]
    if absent:
        return f"{', '.join(absent)} not installed (pip install -e '.[slurm]')"
    if find_bindir() is None:
        return "PostgreSQL server not installed (Debian: apt-get install postgresql)"
    reason = cluster_mod.unavailable()
    if reason:
        return reason
    if cluster_mod.running() is None:
        return (f"no Slurm cluster running in {cluster_mod.default_root()} (start it with "
                "`bash .ci/setup.d/60-slurm.sh` or `PYTHONPATH=tests python -m support.slurm up`)")
    return None


@pytest.fixture(scope="module")
def slurm():
    reason = _missing()
    if reason:      # under .ci/run (SDTG_REQUIRE_ALL=1) this skip fails: 60-slurm.sh starts the cluster
        pytest.skip(reason)
    return cluster_mod.running()


@pytest.fixture(scope="module")
def server(slurm):
    ts = start_tracking_server()
    try:
        yield ts
    finally:
        stop_tracking_server(ts)


@dataclass
class Phase:
    returncode: int
    output: str
    seconds: float


@dataclass
class Scenario:
    first: Phase
    second: Phase
    cancelled: dict                 # the victim's run as seen paused, before scancel
    requeued: dict                  # the other victim's run as seen paused, before the requeue
    runs: list = field(default_factory=list)   # every run of the experiment (support.cluster.runs records)
    timings: dict = field(default_factory=dict)


def _paused(client, experiment: str, name: str) -> dict | None:
    """Run ``name`` if it is RUNNING with EM iteration AT_ITERATION in its history (paused mid-fit)."""
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return None
    for run in client.search_runs([exp.experiment_id], filter_string=f"attributes.run_name = '{name}'"):
        steps = {m.step for m in client.get_metric_history(run.info.run_id, "em.log_likelihood")}
        if run.info.status == "RUNNING" and AT_ITERATION in steps:
            return runs_mod.run_record(client, run)
    return None


def _pause(name: str, key: str) -> list[str]:
    return [f"+hydra.callbacks.{key}._target_=support.faults.PauseMidFit", f"+hydra.callbacks.{key}.run_name={name}",
            f"+hydra.callbacks.{key}.seconds=600", f"+hydra.callbacks.{key}.at_iteration={AT_ITERATION}"]


@pytest.fixture(scope="module")
def scenario(slurm, server, tmp_path_factory) -> Scenario:
    from mlflow.tracking import MlflowClient

    tmp = tmp_path_factory.mktemp("slurm")
    env = driver_env(slurm, server.uri)
    cmd = sweep_command(slurm, EXPERIMENT, tmp / "sweep", *WALKER_SWEEP, *TINY)
    client = MlflowClient(tracking_uri=server.uri)
    timings = {}

    # 1. the sweep, one job cancelled and one requeued while they pause in their fit
    log1 = tmp / "first.log"
    t0 = time.perf_counter()
    with open(log1, "w") as sink:
        driver = subprocess.Popen([*cmd, *_pause(CANCELLED, "cancel_me"), *_pause(REQUEUED, "requeue_me")],
                                  cwd=ROOT, env=env, stdout=sink, stderr=subprocess.STDOUT, text=True)
    seen = {}
    try:
        while len(seen) < 2:
            assert driver.poll() is None, f"driver exited {driver.returncode} early:\n{log1.read_text()[-4000:]}"
            assert time.perf_counter() - t0 < SECONDS, f"victims never paused mid-fit:\n{log1.read_text()[-4000:]}"
            for name in {CANCELLED, REQUEUED} - set(seen):
                run = _paused(client, EXPERIMENT, name)
                if run is None:
                    continue
                seen[name] = run
                job_id = run["tags"]["sdtg.slurm.job_id"]
                timings[f"{name} paused after"] = time.perf_counter() - t0
                if name == CANCELLED:
                    slurm_jobs.scancel(slurm, job_id)
                else:
                    timings["requeue to pending"] = slurm_jobs.requeue_now(slurm, job_id)
            time.sleep(0.5)
        driver.wait(timeout=SECONDS)
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
    first = Phase(driver.returncode, log1.read_text(), time.perf_counter() - t0)

    # 2. the same sweep again: only what is missing runs
    t1 = time.perf_counter()
    again = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=SECONDS)
    second = Phase(again.returncode, again.stdout + again.stderr, time.perf_counter() - t1)
    assert second.returncode == 0, second.output[-4000:]

    timings.update({"first sweep (faults)": first.seconds, "second sweep (resume)": second.seconds})
    print("\nSlurm scenario wall times: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()), flush=True)
    return Scenario(first, second, seen[CANCELLED], seen[REQUEUED],
                    runs_mod.experiment_runs(server.uri, EXPERIMENT)["runs"], timings)


def _jobs(sc: Scenario) -> list[dict]:
    return [r for r in sc.runs if r["tags"].get("sdtg.role") == "job"]


def _parents(sc: Scenario) -> tuple[dict, dict]:
    first, second = sorted((r for r in sc.runs if r["tags"].get("sdtg.role") == "sweep"),
                           key=lambda r: r["start_time"])
    return first, second


def _steps(server, run_id: str, key: str = "em.log_likelihood") -> list[int]:
    from mlflow.tracking import MlflowClient

    return sorted(m.step for m in MlflowClient(tracking_uri=server.uri).get_metric_history(run_id, key))


def test_every_job_ran_through_sbatch(slurm, scenario):
    """The first sweep went to Slurm as one array of 6 jobs, the rerun as the one job missing
    (submitit submits a single job as a plain job); accounting (sacct) saw every task on the
    node, and each job's run names the array task that ran it."""
    arrays = [submitted_arrays(p.output) for p in (scenario.first, scenario.second)]
    assert [[n for _, n in a] for a in arrays] == [[6], [1]], arrays
    tasks = {}
    for (job_id, _), in arrays:
        for rec in slurm_jobs.accounting(slurm, job_id):
            tasks[rec["JobID"]] = rec
    assert set(tasks) == task_ids(*arrays[0][0]) | task_ids(*arrays[1][0]), sorted(tasks)
    assert {rec["NodeList"] for rec in tasks.values()} == {slurm.node["name"]}
    cancelled_id = scenario.cancelled["tags"]["sdtg.slurm.job_id"]
    assert tasks[cancelled_id]["State"].startswith("CANCELLED"), tasks[cancelled_id]
    assert {rec["State"] for k, rec in tasks.items() if k != cancelled_id} == {"COMPLETED"}
    for run in _jobs(scenario):
        assert run["tags"]["sdtg.slurm.job_id"] in tasks, run["run_name"]
        assert run["tags"]["sdtg.slurm.cluster"] == "sdtg" and run["tags"]["sdtg.slurm.node"] == slurm.node["name"]


def test_every_configuration_finished_with_its_artifacts(server, scenario, tmp_path):
    """One FINISHED run per configuration, with its metrics, one EM history value per iteration,
    and artifacts readable from the server that reproduce what the job logged: the model scores
    the training features to the logged log-likelihood, and the synthesised BVH measures to the
    logged style measure."""
    import mlflow.artifacts

    from sdtg.model import load_model
    from sdtg.motion import read_bvh
    from sdtg.motion.styles import STYLE_MEASURES

    finished = [r for r in _jobs(scenario) if r["status"] == "FINISHED"]
    assert sorted(r["run_name"] for r in finished) == sorted(CONFIGS)
    for run in finished:
        name, m, rid = run["run_name"], run["metrics"], run["run_id"]
        for key in ("train_loglik_per_frame", "heldout_loglik_per_frame", "fit_seconds", "skate_ratio_synth"):
            assert math.isfinite(m[key]), (name, key)
        assert _steps(server, rid) == list(range(int(m["n_iter"]) + 1)), name
        assert {"model", "synth", "features", "config.yaml"} <= set(run["artifacts"]), (name, run["artifacts"])
        assert run["artifact_uri"].startswith("mlflow-artifacts:/"), run["artifact_uri"]

        got = Path(mlflow.artifacts.download_artifacts(run_id=rid, artifact_path="model", tracking_uri=server.uri,
                                                       dst_path=str(tmp_path / rid)))
        model = load_model(got / "model.npz")
        assert model.n_states == int(run["params"]["hmm.n_states"]) == 4, name
        feats = np.load(mlflow.artifacts.download_artifacts(run_id=rid, artifact_path="features/train.npz",
                                                            tracking_uri=server.uri, dst_path=str(tmp_path / rid)))
        X = np.split(feats["X"], np.cumsum(feats["lengths"])[:-1])
        assert model.score(X, feats["theta"]) / feats["X"].shape[0] == pytest.approx(
            m["train_loglik_per_frame"], rel=1e-9), name

        bvh = mlflow.artifacts.download_artifacts(run_id=rid, artifact_path="synth/theta_0.5.bvh",
                                                  tracking_uri=server.uri, dst_path=str(tmp_path / rid))
        motion = read_bvh(bvh)
        assert motion.n_frames == m["synth_frames"], name
        # BVH text keeps a few decimals of each channel: the measure agrees to well under a millimetre
        assert STYLE_MEASURES["hand_height_right"](motion) == pytest.approx(m["synth_measure/0.5"], abs=1e-3), name
        # uploaded through the server into its artifact destination
        stored = server.artifacts_destination / run["artifact_uri"].split("mlflow-artifacts:/", 1)[1] / "model"
        assert (stored / "model.npz").read_bytes() == (got / "model.npz").read_bytes(), name


def test_postgres_holds_the_runs(server, scenario):
    """The server's backend store is the PostgreSQL cluster: asked directly, it has the 6 finished
    jobs, the cancelled one KILLED, the first sweep's parent FAILED and the second's FINISHED."""
    pg = server.postgres.info
    sql = ("SELECT r.status, count(*) FROM runs r JOIN experiments e USING (experiment_id) "
           f"WHERE e.name = '{EXPERIMENT}' GROUP BY r.status ORDER BY r.status")
    rows = subprocess.run([str(find_bindir() / "psql"), "-h", pg["socket_dir"], "-p", str(pg["port"]), "-U", pg["user"],
                           "-d", pg["database"], "-tAc", sql], env=dict(os.environ, PGPASSFILE=pg["pgpass"]),
                          capture_output=True, text=True, timeout=60)
    assert rows.returncode == 0, rows.stderr
    assert rows.stdout.split() == ["FAILED|1", "FINISHED|7", "KILLED|1"]


def test_parents_link_their_jobs(scenario):
    """Each sweep's parent links the job runs it launched (MLflow's nesting tag); the second
    reuses the five configurations the first finished."""
    first, second = _parents(scenario)
    jobs = _jobs(scenario)
    of_first = [r for r in jobs if r["tags"]["mlflow.parentRunId"] == first["run_id"]]
    of_second = [r for r in jobs if r["tags"]["mlflow.parentRunId"] == second["run_id"]]
    assert len(of_first) + len(of_second) == len(jobs) == 7
    assert sorted(r["run_name"] for r in of_first) == sorted(CONFIGS)
    assert [r["run_name"] for r in of_second] == [CANCELLED]
    assert first["tags"]["sdtg.n_jobs"] == second["tags"]["sdtg.n_jobs"] == "6"
    assert first["status"] == "FAILED" and "sdtg.abandoned" in first["tags"]
    assert second["status"] == "FINISHED"
    reused = {k.removeprefix("sdtg.reused."): v for k, v in second["tags"].items() if k.startswith("sdtg.reused.")}
    assert reused == {r["tags"]["sdtg.config_hash"]: r["run_id"] for r in of_first if r["status"] == "FINISHED"}
    assert second["metrics"]["n_runs"] == 1 and second["metrics"]["n_reused"] == 5


def test_cancelled_job_is_recorded_killed(slurm, scenario):
    """``scancel`` mid-fit: the job's run is closed KILLED with its partial history and no final
    metrics (never a silent gap), and the first driver fails naming the Slurm job and its state."""
    victim = scenario.cancelled
    (run,) = [r for r in _jobs(scenario) if r["run_id"] == victim["run_id"]]
    assert run["status"] == "KILLED"
    assert "train_loglik_per_frame" not in run["metrics"]
    assert len(run["history"]["em.log_likelihood"]) == AT_ITERATION + 1     # stopped mid-fit
    out = scenario.first.output
    assert scenario.first.returncode == 1, out[-3000:]
    assert "SlurmJobsDied" in out and f"Slurm job {victim['tags']['sdtg.slurm.job_id']}, CANCELLED" in out, out[-3000:]
    assert "1 of 6 Slurm job(s) ended without a result" in out, out[-3000:]


def test_requeued_job_reopens_its_own_run(server, slurm, scenario):
    """``scontrol requeue`` mid-fit: Slurm runs the job again under the same job id, and that
    attempt reopens the run the first one left open -- one run for the configuration, FINISHED,
    attempt 2, with one EM history value per iteration."""
    victim = scenario.requeued
    runs = [r for r in _jobs(scenario) if r["run_name"] == REQUEUED]
    assert [r["run_id"] for r in runs] == [victim["run_id"]]
    (run,) = runs
    assert run["status"] == "FINISHED" and run["tags"]["sdtg.attempt"] == "2"
    assert _steps(server, run["run_id"]) == list(range(int(run["metrics"]["n_iter"]) + 1))
    job_id = victim["tags"]["sdtg.slurm.job_id"]
    assert run["tags"]["sdtg.slurm.job_id"] == job_id
    records = [r for r in slurm_jobs.accounting(slurm, job_id.split("_")[0], duplicates=True) if r["JobID"] == job_id]
    assert [r["State"] for r in records] == ["REQUEUED", "COMPLETED"], records


def test_rerun_completes_only_the_gap(scenario):
    """The second sweep submitted and ran exactly the cancelled configuration (the driver found
    the other five finished and did not submit them); every configuration now has exactly one
    FINISHED run."""
    finished = {}
    for r in _jobs(scenario):
        if r["status"] == "FINISHED":
            finished.setdefault(r["tags"]["sdtg.config_hash"], []).append(r["run_name"])
    assert sorted(map(len, finished.values())) == [1] * 6
    out = scenario.second.output
    assert "1 run(s) + 5 reused" in out, out[-3000:]
    not_submitted = set(re.findall(r"#\d+ : \[([^\]]+)\] not submitted: configuration", out))
    assert not_submitted == CONFIGS - {CANCELLED}, out[-3000:]


def test_report_builds_from_the_server(server, scenario, tmp_path):
    """``python -m reports.build`` against the server: the second sweep's report counts its six
    configurations (five reused), lists every run, and is logged under its parent."""
    _, second = _parents(scenario)
    out = tmp_path / "report"
    done = subprocess.run([PY, "-m", "reports.build", "--tracking-uri", server.uri, "--experiment", EXPERIMENT,
                           "--sweep-id", second["run_id"], "--out", str(out)], cwd=ROOT,
                          env={k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"},
                          capture_output=True, text=True, timeout=SECONDS)
    assert done.returncode == 0, done.stderr[-4000:]
    md = (out / "report.md").read_text()
    assert "Runs: 6 runs; 6 usable; 0 fit failures; 0 crashed; 5 reused from earlier sweeps" in md
    for run in _jobs(scenario):
        if run["status"] == "FINISHED":
            assert run["run_id"] in md, run["run_name"]
    logged = runs_mod.experiment_runs(server.uri, EXPERIMENT)["runs"]
    (parent,) = [r for r in logged if r["run_id"] == second["run_id"]]
    assert "report" in parent["artifacts"]


# -- without a cluster: the pieces a requeued job relies on -------------------------------------------------

def test_slurm_tags_name_the_job_as_sacct_does():
    """An array task is ``<array job>_<task>`` (as ``squeue``/``sacct`` show it, not its own job
    id), a plain job its id; outside Slurm there are no tags."""
    from experiments.tracking import slurm_tags

    array_task = {"SLURM_JOB_ID": "31", "SLURM_ARRAY_JOB_ID": "28", "SLURM_ARRAY_TASK_ID": "3",
                  "SLURM_CLUSTER_NAME": "sdtg", "SLURMD_NODENAME": "node7"}
    assert slurm_tags(array_task) == {"sdtg.slurm.job_id": "28_3", "sdtg.slurm.cluster": "sdtg",
                                      "sdtg.slurm.node": "node7"}
    assert slurm_tags({"SLURM_JOB_ID": "27"}) == {"sdtg.slurm.job_id": "27"}
    assert slurm_tags({"HOME": "/root"}) == {}


def test_second_attempt_reopens_the_first_attempts_run(tmp_path):
    """A job killed after EM iteration 2 and started again (same sweep, job number and config
    hash) finds its open run, reopens it as attempt 2 and logs iterations 3.. only, so the
    history has one value per iteration; another job number or configuration finds nothing."""
    from mlflow.tracking import MlflowClient

    from experiments.tracking import TAG_CONFIG_HASH, TAG_JOB_NUM, Store

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    store = Store(uri, "requeue", str(tmp_path / "art"))
    sweep = store.start_sweep(str(tmp_path / "sweep"), ["hmm.seed=0,1"], 2, "unknown", "sweep-test")
    tags = {TAG_CONFIG_HASH: "c0ffee0000000001", TAG_JOB_NUM: "1"}
    first = store.start_job("diag-N4-M2-s1", {"hmm.seed": "1"}, tags, sweep)
    for it in range(3):                                      # the first attempt, killed after iteration 2
        first.log_iteration({"iter": it, "log_likelihood": -100.0 + it}, 10)
    first.flush()
    assert store.unfinished_attempt(sweep, 0, "c0ffee0000000001") is None
    assert store.unfinished_attempt(sweep, 1, "c0ffee0000000002") is None
    earlier = store.unfinished_attempt(sweep, 1, "c0ffee0000000001")
    assert earlier is not None and earlier.info.run_id == first.run_id

    again = store.resume_job(earlier, tags)
    assert again.run_id == first.run_id
    for it in range(6):                                      # the second attempt fits from the start
        again.log_iteration({"iter": it, "log_likelihood": -100.0 + it}, 10)
    again.end("FINISHED")
    client = MlflowClient(tracking_uri=uri)
    history = client.get_metric_history(first.run_id, "em.log_likelihood")
    assert sorted((m.step, m.value) for m in history) == [(i, -100.0 + i) for i in range(6)]
    run = client.get_run(first.run_id)
    assert run.info.status == "FINISHED" and run.data.tags["sdtg.attempt"] == "2"
    assert len(client.search_runs([run.info.experiment_id])) == 2          # the parent and the one job run
    assert store.unfinished_attempt(sweep, 1, "c0ffee0000000001") is None  # finished: nothing to reopen
