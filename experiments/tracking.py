"""Everything that talks to MLflow: the store, sweep parents, job runs, resume, summaries.

Names other tools rely on (``reports/``, the scale-out tests) are module constants here and
are documented in ``docs/experiments.md``; change them only together with their readers.

Runs are written through :class:`mlflow.tracking.MlflowClient` with explicit run ids, never
through the fluent ``mlflow.start_run`` API: a joblib or Ray worker runs many jobs in one
process, and the fluent API's global "active run" would leak between them.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shlex
import socket
import subprocess
import time
from collections.abc import Mapping
from contextlib import contextmanager
from pathlib import Path

from experiments.redact import redact, redacting_client

# -- stable names ---------------------------------------------------------------------------------
TAG_ROLE = "sdtg.role"                  #: "sweep" (a parent), "job" (a sweep's child) or "single"
TAG_SWEEP_ID = "sdtg.sweep_id"          #: run id of the sweep's parent (on the parent and every child)
TAG_SWEEP_DIR = "sdtg.sweep_dir"        #: the Hydra sweep directory (how a job finds its parent)
TAG_CONFIG_HASH = "sdtg.config_hash"    #: :func:`config_hash` of the resolved config
TAG_GIT_COMMIT = "sdtg.git_commit"      #: commit of the project tree ("+dirty" if modified; "unknown")
TAG_OUTCOME = "sdtg.outcome"            #: FitOutcome.status (ok, empty-component, singular, ...) or "error"
TAG_OUTCOME_DETAIL = "sdtg.outcome_detail"  #: the reason, human-readable
TAG_ERROR = "sdtg.error"                #: a crashed job's exception (type: message)
TAG_HOST = "sdtg.host"                  #: host of the process that owns the run
TAG_PID = "sdtg.pid"                    #: pid of that process (stale RUNNING parents are reaped by it)
TAG_OVERRIDES = "sdtg.overrides"        #: the job's (or sweep's) command-line overrides
#: A sweep's command-line overrides alone, shell-quoted (its TAG_OVERRIDES puts the preset's sweeper
#: params first): ``python -m experiments.run <this>`` makes the sweep again (reports.studies prints it).
TAG_COMMAND_LINE = "sdtg.command_line"
TAG_REUSED_PREFIX = "sdtg.reused."      #: on a parent: sdtg.reused.<config hash> = run id reused from earlier
TAG_N_JOBS = "sdtg.n_jobs"              #: on a parent: number of jobs the sweep launched
TAG_ABANDONED = "sdtg.abandoned"        #: on a parent closed at exit because the launcher stopped early
TAG_PARENT = "mlflow.parentRunId"       #: MLflow's own nesting tag (the UI draws the tree from it)
TAG_DATA_SKIPPED = "sdtg.data_skipped"  #: files left out by data.on_error=skip ("file: reason; ...")
TAG_JOB_NUM = "sdtg.job_num"            #: a sweep job's number (hydra.job.num): with sdtg.sweep_id, the job's key
TAG_ATTEMPT = "sdtg.attempt"            #: times the job's run was opened, when more than once (requeued, retried)
TAG_SLURM_JOB = "sdtg.slurm.job_id"     #: Slurm job that ran it: <array job>_<task> for an array task
TAG_SLURM_CLUSTER = "sdtg.slurm.cluster"  #: Slurm's ClusterName
TAG_SLURM_NODE = "sdtg.slurm.node"      #: node that ran it (the last attempt's)
#: Experiment tag of MLflow 3's experiment type ("custom_model_development": model training), shown
#: by the UI's experiment-type selector.  MLflow 3.18 does not choose the landing page by it (the
#: workflow-type toggle decides; :mod:`experiments.dashboard` links open training runs).
EXPERIMENT_KIND_TAG = "mlflow.experimentKind"
EXPERIMENT_KIND = "custom_model_development"

#: Metric logged once per EM iteration (step = iteration number).
HISTORY_METRICS = ("em.log_likelihood", "em.log_likelihood_per_frame", "em.delta", "em.seconds")

#: :data:`TAG_OUTCOME` of a crashed job (an exception, not a fit outcome): a rerun runs it again
#: (:meth:`Store.completed_run` reuses FINISHED runs and FAILED ones with a recorded fit outcome).
ERROR_OUTCOME = "error"

#: Top-level config keys that change where or how a run is recorded, not its result.
NON_RESULT_KEYS = ("tracking", "force", "artifacts", "hydra")

_MAX_TAG = 5000
_MAX_PARAM = 6000


# -- configuration fingerprints ----------------------------------------------------------------------

def flatten(tree, prefix: str = "") -> dict[str, str]:
    """``{"hmm.n_states": "4", ...}``: nested mappings joined with dots, leaves as strings.

    Lists are kept whole (JSON), so ``synthesis.thetas`` is one parameter.
    """
    out = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, name + "."))
        elif isinstance(value, (list, tuple, Mapping)):
            out[name] = json.dumps(value, sort_keys=True, default=str)
        else:
            out[name] = "null" if value is None else str(value)
    return out


def result_config(cfg: Mapping) -> dict:
    """The part of a resolved config that determines a run's result."""
    return {k: v for k, v in cfg.items() if k not in NON_RESULT_KEYS}


def config_hash(cfg: Mapping) -> str:
    """16 hex digits of SHA-256 over the canonical JSON of :func:`result_config`.

    Same data, features, structure, hmm (seed included), synthesis and metrics settings give
    the same hash, wherever the run is tracked; ``force``, ``artifacts`` and ``tracking`` do
    not enter it.
    """
    blob = json.dumps(result_config(cfg), sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def git_commit(root: Path) -> str:
    """Commit of the project tree, ``+dirty`` when it has uncommitted changes; ``unknown`` outside git."""
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=10)
        if commit.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
        return commit.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run_data_label(cfg: Mapping, data_params: Mapping | None = None) -> str:
    """What a run learned from, in a few characters: ``data.pair_label`` or ``data.label`` of the
    Dataset's run params when present, else :func:`experiments.data_label.data_label` of the
    config (``walker``, the folder's name, or the registered data set's name)."""
    from experiments.data_label import data_label

    params = data_params or {}
    for key in ("data.pair_label", "data.label"):
        if params.get(key):
            return str(params[key])
    data = cfg.get("data", {}) or {}
    return data_label(data.get("kind"), data.get("dataset"), data.get("folder"))


def run_name(cfg: Mapping, data_params: Mapping | None = None) -> str:
    """``dtg-N4-M2-s0-keypose-walker``: structure, N, M, seed, synthesis method (``_planted`` with
    ``synthesis.planted_feet``) and data
    (:func:`run_data_label`); PCA carries its k (``pca20-N4-M2-s0-...``), a hold-out its style
    (``...-out-sad``).  The runs table shows the name first, so a sweep reads without columns."""
    s = cfg["structure"]
    label = s["name"] + (str(s["n_components"]) + ("z" if s.get("standardize") else "") if s["name"] == "pca" else "")
    if s.get("block", "dim") != "dim":
        label += f"[{s['block']}]"
    shrinkage = s.get("shrinkage", 0)
    if shrinkage == "auto":
        label += "+prior_auto"
    elif shrinkage not in (None, 0, 0.0):
        label += f"+prior{float(shrinkage):g}"
    h = cfg["hmm"]
    name = f"{label}-N{h['n_states']}-M{h['n_mix']}-s{h['seed']}"
    synthesis = cfg.get("synthesis") or {}
    if synthesis.get("method"):
        # as the synthesis presets name them: keypose, mlpg, mlpg_planted (conf/synthesis/)
        name += f"-{synthesis['method']}" + ("_planted" if synthesis.get("planted_feet") else "")
    name += f"-{run_data_label(cfg, data_params)}"
    holdout = cfg.get("data", {}).get("holdout")
    if holdout is not None:
        name += f"-out-{holdout}"
    return name


def slurm_tags(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """Tags naming the Slurm job of this process (:data:`TAG_SLURM_JOB`, cluster, node); ``{}``
    outside Slurm.  An array task is named as ``squeue`` and ``sacct`` show it: ``<array job>_<task>``."""
    env = os.environ if environ is None else environ
    job = env.get("SLURM_JOB_ID", "")
    if not job:
        return {}
    array, task = env.get("SLURM_ARRAY_JOB_ID", ""), env.get("SLURM_ARRAY_TASK_ID", "")
    tags = {TAG_SLURM_JOB: f"{array}_{task}" if array and task else job}
    for tag, var in ((TAG_SLURM_CLUSTER, "SLURM_CLUSTER_NAME"), (TAG_SLURM_NODE, "SLURMD_NODENAME")):
        if env.get(var):
            tags[tag] = env[var]
    return tags


def _clip(text: str, n: int = _MAX_TAG) -> str:
    text = str(text)
    return text if len(text) <= n else text[: n - 3] + "..."


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# -- opening a SQLite store safely -------------------------------------------------------------------

def sqlite_path(uri: str) -> Path | None:
    """The file of a ``sqlite:///...`` tracking URI (None for another scheme or an in-memory database)."""
    if not uri.startswith("sqlite:///"):
        return None
    path = uri[len("sqlite:///"):].split("?", 1)[0]
    return Path(path) if path and path != ":memory:" else None


@contextmanager
def store_creation_lock(uri: str):
    """Hold an exclusive lock on ``<db>.lock`` beside a SQLite store while it is opened.

    MLflow's SQLite store creates its tables and runs its alembic migrations, unlocked, in
    the first process that opens a fresh file; two processes doing it at once leave
    ``table _alembic_tmp_tags already exists`` and a store that no run can open again.  Every
    process of this project opens its store under this lock, so one creates the tables and
    the others find them complete.  A lock file beside the database (not in /tmp) works for
    every process that can write the database.  Other URIs: no lock (the server creates its
    store once, at start).
    """
    path = sqlite_path(uri)
    if path is None:
        yield
        return
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)      # released when the file is closed, also on a crash
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


# -- the store -----------------------------------------------------------------------------------------

class Store:
    """One tracking URI + experiment, through :class:`~mlflow.tracking.MlflowClient`.

    Parameters
    ----------
    uri : str
        Tracking URI (``sqlite:////abs/path/mlflow.db``, ``http://host:port``, ...).
    experiment : str
        Experiment name.
    artifact_location : str or None
        Where the experiment's artifacts go, used only when this call creates it (a local
        path becomes a ``file://`` URI); None lets the server decide.
    """

    def __init__(self, uri: str, experiment: str, artifact_location: str | None = None):
        from mlflow.tracking import MlflowClient

        self.uri = uri
        self.experiment = experiment
        self.artifact_location = artifact_location
        # The client opens its backend store when it is built; for a SQLite file that first
        # opening may create the tables and run the migrations, so it happens under a lock.
        with store_creation_lock(uri):
            # every write (tags, params, run names, text, artifacts) redacted (experiments.redact)
            self.client = redacting_client(MlflowClient(tracking_uri=uri), uri)
        self._experiment_id = None

    @classmethod
    def from_config(cls, tracking: Mapping) -> "Store":
        return cls(str(tracking["uri"]), str(tracking["experiment"]), tracking.get("artifact_location"))

    # experiment ---------------------------------------------------------------------------------------
    @property
    def experiment_id(self) -> str:
        """The experiment's id, creating the store tables and the experiment on first use."""
        if self._experiment_id is None:
            self._experiment_id = self.ensure_experiment()
        return self._experiment_id

    def ensure_experiment(self) -> str:
        """Create the experiment if missing (tolerating a concurrent creator) and return its id."""
        from mlflow.exceptions import MlflowException

        exp = self.client.get_experiment_by_name(self.experiment)
        if exp is not None:
            if exp.lifecycle_stage == "deleted":
                self.client.restore_experiment(exp.experiment_id)
            if EXPERIMENT_KIND_TAG not in exp.tags:     # experiments made before the tag existed
                self.client.set_experiment_tag(exp.experiment_id, EXPERIMENT_KIND_TAG, EXPERIMENT_KIND)
            return exp.experiment_id
        location = self.artifact_location
        if location and "://" not in str(location):
            location = Path(str(location)).expanduser().resolve().as_uri()
        try:
            return self.client.create_experiment(self.experiment, artifact_location=location or None,
                                                 tags={EXPERIMENT_KIND_TAG: EXPERIMENT_KIND})
        except MlflowException:
            exp = self.client.get_experiment_by_name(self.experiment)
            if exp is None:
                raise
            return exp.experiment_id

    # searching ------------------------------------------------------------------------------------------
    def search(self, filter_string: str, max_results: int | None = None, order_by=None) -> list:
        """Every run of the experiment matching ``filter_string`` (paginated)."""
        runs, token = [], None
        while True:
            page = self.client.search_runs([self.experiment_id], filter_string=filter_string,
                                           max_results=1000, order_by=order_by, page_token=token)
            runs.extend(page)
            token = page.token
            if not token or (max_results is not None and len(runs) >= max_results):
                return runs if max_results is None else runs[:max_results]

    def completed_run(self, chash: str):
        """The newest run with config hash ``chash`` whose result is known, or None.

        Known means FINISHED, or FAILED with a recorded fit outcome (a singular covariance
        is a result: same config and seed fail the same way).  Crashes (outcome ``error``),
        killed runs and runs still RUNNING do not count, so a rerun completes them.
        """
        runs = self.search(f"tags.`{TAG_CONFIG_HASH}` = '{chash}'",
                           order_by=["attributes.start_time DESC"])
        for run in runs:
            status = run.info.status
            outcome = run.data.tags.get(TAG_OUTCOME)
            if run.data.tags.get(TAG_ROLE) == "sweep":
                continue
            if status == "FINISHED" or (status == "FAILED" and outcome not in (None, ERROR_OUTCOME)):
                return run
        return None

    def find_parent(self, sweep_dir: str, wait_seconds: float = 0.0):
        """Run id of the RUNNING sweep parent recorded for ``sweep_dir`` (newest), or None."""
        deadline = time.monotonic() + wait_seconds
        while True:
            runs = self.search(
                f"tags.`{TAG_ROLE}` = 'sweep' AND tags.`{TAG_SWEEP_DIR}` = '{_quote(sweep_dir)}' "
                "AND attributes.status = 'RUNNING'",
                order_by=["attributes.start_time DESC"], max_results=1)
            if runs or time.monotonic() >= deadline:
                return runs[0].info.run_id if runs else None
            time.sleep(0.5)

    def sweep_size(self, sweep_id: str) -> int | None:
        """Number of jobs the sweep launched (its parent's :data:`TAG_N_JOBS`), None if unknown."""
        value = self.client.get_run(sweep_id).data.tags.get(TAG_N_JOBS, "")
        return int(value) if value.isdigit() else None

    def sweep_progress(self, sweep_id: str) -> tuple[int, int, float]:
        """``(jobs done, jobs in all, seconds since the sweep started)``.

        Done counts the sweep's job runs that have ended (whatever their status) and the
        configurations it reused from earlier runs.
        """
        parent = self.client.get_run(sweep_id)
        reused = sum(k.startswith(TAG_REUSED_PREFIX) for k in parent.data.tags)
        ended = sum(c.info.status != "RUNNING" for c in self.sweep_children(sweep_id))
        total = self.sweep_size(sweep_id) or (ended + reused)
        return min(ended + reused, total), total, time.time() - parent.info.start_time / 1000.0

    def sweep_children(self, sweep_id: str) -> list:
        return self.search(f"tags.`{TAG_SWEEP_ID}` = '{sweep_id}' AND tags.`{TAG_ROLE}` = 'job'",
                           order_by=["attributes.start_time ASC"])

    # sweep parents ------------------------------------------------------------------------------------------
    def start_sweep(self, sweep_dir: str, overrides: list[str], n_jobs: int, commit: str, name: str,
                    command_line: list[str] | None = None) -> str:
        """Create the sweep's parent run (RUNNING) and return its id, which is the sweep id.

        ``overrides`` are the sweep's expanded overrides (sweeper params, then the command line's);
        ``command_line``, when given, the command line's alone, kept shell-quoted as TAG_COMMAND_LINE.
        """
        from mlflow.entities import Param, RunTag

        tags = {TAG_ROLE: "sweep", TAG_SWEEP_DIR: sweep_dir, TAG_GIT_COMMIT: commit,
                TAG_HOST: socket.gethostname(), TAG_PID: str(os.getpid()),
                TAG_OVERRIDES: _clip(redact(" ".join(overrides))), TAG_N_JOBS: str(n_jobs)}
        if command_line is not None:
            # each word redacted before quoting: quoting splits a secret holding a quote into pieces
            # that redaction could no longer find
            tags[TAG_COMMAND_LINE] = _clip(redact(shlex.join(redact(w) for w in command_line)))
        run = self.client.create_run(self.experiment_id, run_name=name, tags=tags)
        rid = run.info.run_id
        self.client.log_batch(rid, tags=[RunTag(TAG_SWEEP_ID, rid)],
                              params=[Param("sweep.n_jobs", str(n_jobs)),
                                      Param("sweep.overrides", _clip(redact(" ".join(overrides)), _MAX_PARAM))])
        return rid

    def reap_stale_sweeps(self) -> list[str]:
        """Mark KILLED the RUNNING sweep parents of this host whose process is gone, and their
        RUNNING children: a sweep killed with its main process never closes its runs."""
        host = socket.gethostname()
        reaped = []
        for run in self.search(f"tags.`{TAG_ROLE}` = 'sweep' AND attributes.status = 'RUNNING'"):
            tags = run.data.tags
            pid = tags.get(TAG_PID, "")
            if tags.get(TAG_HOST) != host or not pid.isdigit() or _pid_alive(int(pid)):
                continue
            for child in self.sweep_children(run.info.run_id):
                if child.info.status == "RUNNING":
                    self.client.set_terminated(child.info.run_id, "KILLED")
            self.client.set_terminated(run.info.run_id, "KILLED")
            reaped.append(run.info.run_id)
        return reaped

    def kill_unfinished(self, sweep_id: str) -> list[str]:
        """Mark KILLED the sweep's children still RUNNING (their worker died); returns their ids."""
        killed = []
        for child in self.sweep_children(sweep_id):
            if child.info.status == "RUNNING":
                self.client.set_terminated(child.info.run_id, "KILLED")
                killed.append(child.info.run_id)
        return killed

    def reused_runs(self, sweep_id: str) -> dict[str, str]:
        """``{config hash: run id}`` of the earlier runs a resumed sweep reused."""
        tags = self.client.get_run(sweep_id).data.tags
        return {k[len(TAG_REUSED_PREFIX):]: v for k, v in tags.items() if k.startswith(TAG_REUSED_PREFIX)}

    # job runs -------------------------------------------------------------------------------------------------
    def start_job(self, name: str, params: Mapping[str, str], tags: Mapping[str, str],
                  parent_id: str | None, pid: int | None = None) -> "JobRun":
        """Create a job's run with its parameters and tags; returns a :class:`JobRun` logger.

        ``pid`` is the job's process (:data:`TAG_PID`), this one unless the run is opened for it
        by its tracking process (:mod:`experiments.tracking_process`).
        """
        from mlflow.entities import Param, RunTag

        tags = dict(tags)
        tags.update({TAG_ROLE: "job" if parent_id else "single", TAG_HOST: socket.gethostname(),
                     TAG_PID: str(os.getpid() if pid is None else int(pid))})
        if parent_id:
            tags[TAG_PARENT] = parent_id
            tags[TAG_SWEEP_ID] = parent_id
        run = self.client.create_run(self.experiment_id, run_name=name, tags={k: redact(v) for k, v in tags.items()})
        rid = run.info.run_id
        items = [Param(k, _clip(redact(v), _MAX_PARAM)) for k, v in sorted(params.items())]
        for i in range(0, len(items), 100):          # log_batch takes at most 100 params per call
            self.client.log_batch(rid, params=items[i: i + 100])
        return JobRun(self.client, rid)

    def unfinished_attempt(self, sweep_id: str, job_num: int, chash: str):
        """The run an earlier attempt of this very job opened and never closed, or None.

        A job Slurm requeues (``scontrol requeue``, preemption, submitit's requeue at a time-out)
        or Ray retries runs again from the start: same sweep, same job number, same config
        hash.  Its first attempt's run was left RUNNING (or closed KILLED); the new attempt
        reopens it (:meth:`resume_job`) instead of leaving a second run of the job.
        """
        runs = self.search(f"tags.`{TAG_SWEEP_ID}` = '{sweep_id}' AND tags.`{TAG_JOB_NUM}` = '{int(job_num)}' "
                           f"AND tags.`{TAG_CONFIG_HASH}` = '{chash}' AND tags.`{TAG_ROLE}` = 'job'",
                           order_by=["attributes.start_time DESC"])
        return next((r for r in runs if r.info.status in ("RUNNING", "KILLED")), None)

    def resume_job(self, run, tags: Mapping[str, str]) -> "JobRun":
        """Reopen an earlier attempt's run (RUNNING again, :data:`TAG_ATTEMPT` counted up, host,
        pid and ``tags`` updated) and return its logger.

        The new attempt fits from the start again (nothing is checkpointed); with the same
        config and seed it repeats the EM iterations already logged, so those are not logged a
        second time: the history keeps one value per iteration.
        """
        rid = run.info.run_id
        attempt = int(run.data.tags.get(TAG_ATTEMPT, "1")) + 1
        history = self.client.get_metric_history(rid, HISTORY_METRICS[0])
        logged_through = max((m.step for m in history), default=-1)
        self.client.update_run(rid, status="RUNNING")
        job = JobRun(self.client, rid, logged_through=logged_through)
        job.set_tags({**{k: redact(v) for k, v in tags.items()}, TAG_ATTEMPT: str(attempt),
                      TAG_HOST: socket.gethostname(), TAG_PID: str(os.getpid())})
        return job


def result_tag(key: str) -> str:
    """The MLflow tag of a :class:`~experiments.pipeline.RunResult` tag: ``sdtg.<key>``
    (``outcome`` -> :data:`TAG_OUTCOME`); a key already in a namespace (``mlflow.x``, ``sdtg.x``) is kept."""
    key = str(key)
    return key if "." in key else f"sdtg.{key}"


def _quote(text: str) -> str:
    return str(text).replace("'", "\\'")


class JobRun:
    """Logger of one job's run: buffered EM history, final metrics, tags, artifacts, status.

    Parameters
    ----------
    client : MlflowClient
    run_id : str
    flush_seconds : float
        EM-iteration metrics are buffered and written at most this often (and at the end),
        so a long fit shows live curves without one database write per iteration.
    logged_through : int
        EM iterations up to this one are in the run's history already (an earlier attempt of
        the job logged them, :meth:`Store.resume_job`) and are not logged again.
    """

    def __init__(self, client, run_id: str, flush_seconds: float = 2.0, logged_through: int = -1):
        self.client = client
        self.run_id = run_id
        self.flush_seconds = flush_seconds
        self.logged_through = int(logged_through)
        self._buffer = []
        self._last_flush = time.monotonic()

    def log_iteration(self, record: Mapping, n_frames: int) -> None:
        """Buffer one EM iteration's history record (``iter``, ``log_likelihood``, ``delta``, ``seconds``)."""
        from mlflow.entities import Metric

        step = int(record["iter"])
        if step <= self.logged_through:
            return
        now = int(time.time() * 1000)
        ll = float(record["log_likelihood"])
        values = {"em.log_likelihood": ll, "em.log_likelihood_per_frame": ll / max(n_frames, 1),
                  "em.delta": float(record.get("delta", math.nan)), "em.seconds": float(record.get("seconds", math.nan))}
        for key, value in values.items():
            if math.isfinite(value):
                self._buffer.append(Metric(key, value, now, step))
        if time.monotonic() - self._last_flush >= self.flush_seconds:
            self.flush()

    def flush(self) -> None:
        while self._buffer:
            chunk, self._buffer = self._buffer[:1000], self._buffer[1000:]
            self.client.log_batch(self.run_id, metrics=chunk)
        self._last_flush = time.monotonic()

    def log_metrics(self, metrics: Mapping[str, float]) -> None:
        """Log final metrics (step 0); non-finite values are skipped (a metric that does not exist)."""
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(k, float(v), now, 0) for k, v in sorted(metrics.items())
                 if v is not None and math.isfinite(float(v))]
        for i in range(0, len(items), 1000):
            self.client.log_batch(self.run_id, metrics=items[i: i + 1000])

    def log_result(self, result) -> None:
        """Log an :class:`experiments.pipeline.RunResult`: metrics, params, tags, artifacts.

        Every key of ``result.params`` (if the result has any) becomes an MLflow param as it is
        named; every key of ``result.tags`` becomes a tag prefixed ``sdtg.`` (``outcome`` ->
        ``sdtg.outcome``, ``failed_step`` -> ``sdtg.failed_step``).  A param the run already
        has with the same value is not logged twice (MLflow refuses to change a param).
        """
        from mlflow.entities import Param

        self.log_metrics(result.metrics)
        params = {str(k): "null" if v is None else str(v) for k, v in (getattr(result, "params", None) or {}).items()}
        items = [Param(k, _clip(v, _MAX_PARAM)) for k, v in sorted(params.items())]
        for i in range(0, len(items), 100):          # log_batch takes at most 100 params per call
            self.client.log_batch(self.run_id, params=items[i: i + 100])
        self.set_tags({result_tag(k): v for k, v in (result.tags or {}).items()})
        self.log_artifacts(result.artifact_dir)

    def set_tags(self, tags: Mapping[str, str]) -> None:
        from mlflow.entities import RunTag

        self.client.log_batch(self.run_id, tags=[RunTag(k, _clip(v)) for k, v in tags.items()])

    def log_artifacts(self, folder: Path) -> None:
        if any(Path(folder).iterdir()):
            self.client.log_artifacts(self.run_id, str(folder))

    def log_text(self, text: str, name: str) -> None:
        self.client.log_text(self.run_id, text, name)

    def log_inputs(self, datasets) -> None:
        """Log ``mlflow.entities.DatasetInput``s (:func:`experiments.dataset_inputs.dataset_inputs`)."""
        if datasets:
            self.client.log_inputs(self.run_id, datasets=list(datasets))

    def end(self, status: str) -> None:
        self.flush()
        self.client.set_terminated(self.run_id, status)


# -- summaries --------------------------------------------------------------------------------------------

#: Columns of the end-of-sweep summary: (header, source) with source "param:..", "metric:..", "tag:..".
SUMMARY_COLUMNS = (
    ("run", "attr:run_name"),
    ("status", "attr:status"),
    ("outcome", f"tag:{TAG_OUTCOME}"),
    ("structure", "param:structure.name"),
    ("k", "param:structure.n_components"),
    ("N", "param:hmm.n_states"),
    ("M", "param:hmm.n_mix"),
    ("seed", "param:hmm.seed"),
    ("iters", "metric:n_iter"),
    ("ll_train", "metric:train_loglik_per_frame"),
    ("ll_heldout", "metric:heldout_loglik_per_frame"),
    ("skate_synth", "metric:skate_ratio_synth"),
    ("skate_train", "metric:skate_ratio_train"),
    ("interp_mae", "metric:interp_mae"),
    ("interp_r2", "metric:interp_r2"),
    ("penetration_cm", "metric:penetration_max_cm"),
    ("fit_s", "metric:fit_seconds"),
    ("reused", "attr:reused"),
    ("run_id", "attr:run_id"),
)


def summary_frame(runs, reused_ids=()) -> "pandas.DataFrame":
    """One row per configuration of a sweep (its job runs plus the runs it reused)."""
    import pandas as pd

    rows = []
    reused_ids = set(reused_ids)
    for run in runs:
        row = {}
        for header, source in SUMMARY_COLUMNS:
            kind, key = source.split(":", 1)
            if kind == "attr":
                value = {"run_name": run.info.run_name, "status": run.info.status, "run_id": run.info.run_id,
                         "reused": run.info.run_id in reused_ids}[key]
            elif kind == "param":
                value = run.data.params.get(key)
            elif kind == "tag":
                value = run.data.tags.get(key)
            else:
                value = run.data.metrics.get(key)
            row[header] = value
        rows.append(row)
    df = pd.DataFrame(rows, columns=[h for h, _ in SUMMARY_COLUMNS])
    if not df.empty:
        numeric = ["N", "M", "seed", "k"] + [h for h, src in SUMMARY_COLUMNS if src.startswith("metric:")]
        for col in numeric:
            df[col] = pd.to_numeric(df[col], errors="coerce")
        df.loc[df["structure"] != "pca", "k"] = None
        df = df.sort_values(["structure", "k", "N", "M", "seed"], na_position="first", kind="stable")
        df = df.reset_index(drop=True)
    return df


def format_summary(df) -> str:
    """The summary as a fixed-width text table (floats to 4 significant digits)."""
    import pandas as pd

    if df.empty:
        return "(no runs)"
    shown = df.drop(columns=["run_id"]).copy()
    with pd.option_context("display.max_rows", None, "display.max_columns", None, "display.width", 250):
        return shown.to_string(index=False, float_format=lambda v: f"{v:.4g}", na_rep="-")
