"""The Hydra app: ``python -m experiments.run [overrides]`` (``-m`` for a sweep).

One job = validate the configuration -> skip it if an identical configuration already
completed (unless ``force=true``) -> open an MLflow run (nested under the sweep's parent in
a multirun) -> :func:`experiments.pipeline.run` -> log metrics, tags, artifacts -> close the
run FINISHED, or FAILED for a failed fit (with its reason) or a crash (with the traceback).

In a sweep a crashing job is recorded and the sweep goes on; the sweep then exits non-zero
(see :mod:`experiments.callbacks`).  A single run re-raises.
"""
from __future__ import annotations

# Only what every invocation needs is imported here: ``--help`` and a config error answer
# without numpy, the library, MLflow or matplotlib (they load inside run_job, when a job runs),
# and Hydra itself loads only to compose (see app).
import logging
import os
import sys
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

import experiments  # noqa: F401  (registers the ${sdtg.*} resolvers before Hydra composes)
from experiments.errors import ConfigError
from experiments.paths import CONF_DIR, PROJECT_ROOT
from experiments.redact import install_log_redaction, install_stream_redaction, redact, redact_file
from experiments.sweep_parent import stop_with_parent, sweep_dir_of
from experiments.tracking_uri import opens_database

log = logging.getLogger("experiments.run")


def redact_output() -> None:
    """From now on, a tracking URI's password reaches no log record (Hydra's included) and nothing
    written to ``sys.stdout``/``sys.stderr`` (:mod:`experiments.redact`; idempotent).

    Called by :func:`main` before Hydra starts and by :func:`task` in every job process, never at
    import: importing this module leaves the process's streams and logging as they were.
    """
    install_log_redaction()
    install_stream_redaction()


class Progress:
    """EM progress: one terminal line per iteration, and the metric history to MLflow."""

    def __init__(self, name: str, job_run):
        self.name = name
        self.job_run = job_run

    def __call__(self, record, n_frames: int) -> None:
        ll = record["log_likelihood"] / max(n_frames, 1)
        delta = record.get("delta")
        gain = "" if delta is None or delta != delta else f"  ({delta / max(n_frames, 1):+.4g}/frame)"
        log.info("[%s] EM iter %3d  log-likelihood/frame %.6g%s  %.2f s", self.name, record["iter"], ll, gain,
                 record.get("seconds", float("nan")))
        self.job_run.log_iteration(record, n_frames)


def redact_hydra_files(hc) -> None:
    """Rewrite the job's ``.hydra/*.yaml`` (and a sweep's ``multirun.yaml``) without credentials."""
    out = Path(str(hc.runtime.output_dir))
    files = list((out / str(hc.output_subdir)).glob("*.yaml")) if hc.output_subdir else []
    if str(hc.mode) == "RunMode.MULTIRUN":
        files.append(Path(str(hc.sweep.dir)) / "multirun.yaml")
    for path in files:
        if path.is_file():
            redact_file(path)


def _fmt_seconds(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def log_sweep_progress(store, parent: str | None, name: str) -> None:
    """``sweep: job k of n done, elapsed, about ... left`` (the rate so far times what remains)."""
    if not parent:
        return
    try:
        done, total, elapsed = store.sweep_progress(parent)
    except Exception as e:       # progress is a courtesy: never fail a finished job over it
        log.debug("no sweep progress: %s", e)
        return
    left = f", about {_fmt_seconds(elapsed / done * (total - done))} left" if 0 < done < total else ""
    log.info("[%s] sweep progress: %d of %d job(s) done, %s elapsed%s", name, done, total,
             _fmt_seconds(elapsed), left)


def prefetch_tracking(uri: str | None = None):
    """Import MLflow's client on a thread, while this one validates the configuration and loads the
    data (the walker's generation and numba's kernels release the GIL for much of it); returns the
    thread (None when MLflow is already imported), joined before the store opens.

    ``import mlflow`` takes about 3 s (its package imports genai, pandas, SQLAlchemy and more) and
    every run needs it; for a database ``uri`` (``sqlite:///...``, the default, or another
    SQLAlchemy URL) the thread also imports MLflow's SQLAlchemy store (about 1 s more, which the
    client otherwise imports on this thread when it opens the store). Nothing here opens the store
    or touches a file, so an error found meanwhile loses nothing but the thread, which dies with
    the process (a daemon).
    """
    import threading

    if "mlflow" in sys.modules:
        return None
    database = opens_database(uri)

    def work():
        try:
            from mlflow.tracking import MlflowClient  # noqa: F401
            if database:
                import mlflow.store.tracking.sqlalchemy_store  # noqa: F401
        except Exception:     # noqa: BLE001 -- the main thread imports it again and reports the error
            pass

    thread = threading.Thread(target=work, name="sdtg-import-mlflow", daemon=True)
    thread.start()
    return thread


def run_job(cfg: DictConfig) -> dict:
    """The task function body (see the module docstring); returns a small status dict."""
    import shutil
    import tempfile
    import traceback

    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    import numpy  # noqa: F401  (before the thread below imports MLflow: one importer of numpy)

    from experiments.validate import exit_config_error, exit_data_error, load_validated

    from experiments.tracking_process import take_sidecar

    container = OmegaConf.to_container(cfg, resolve=True)
    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    # MLflow's import runs beside validation and data loading: in a second process for a single run
    # (experiments.tracking_process; started by app() before the composition), else on a thread here
    sidecar = take_sidecar(container["tracking"], multirun)
    importing = None if sidecar is not None else prefetch_tracking(container["tracking"]["uri"])
    redact_hydra_files(hc)
    if multirun:
        stop_with_parent()
    try:
        dataset, skipped = load_validated(container)
    except ConfigError as e:
        if multirun:
            # The sweep callback validated every swept value before launching; a combination that is
            # still bad fails this job through Hydra (a worker must not exit the process).
            raise
        exit_config_error(e)
    except ValueError as e:
        from sdtg.motion.bvh import BVHError

        if multirun or not isinstance(e, BVHError):
            raise
        exit_data_error(e)
    if sidecar is not None:
        return run_single_with_sidecar(cfg, container, dataset, skipped, sidecar)
    # a valid configuration: now the pipeline (numpy, the library) and MLflow are worth loading
    from experiments import pipeline
    from experiments.forked import spare_core
    from experiments.tracking import (ERROR_OUTCOME, TAG_ERROR, TAG_JOB_NUM, TAG_OUTCOME, TAG_REUSED_PREFIX, Store,
                                      config_hash, flatten, result_config, run_name)

    if importing is not None:
        importing.join()
    store = Store.from_config(container["tracking"])
    chash = config_hash(container)
    name = run_name(container, dataset.run_params())

    parent = None
    if multirun:
        parent = store.find_parent(sweep_dir_of(hc), wait_seconds=5.0)
        if parent is None:
            log.warning("[%s] no open sweep parent found for %s; logging as a top-level run", name,
                        sweep_dir_of(hc))
        else:
            log.info("[%s] sweep job %d of %s", name, int(hc.job.num) + 1, store.sweep_size(parent) or "?")
    if not container["force"]:
        done = store.completed_run(chash)
        if done is not None:
            log.info("[%s] skipped: configuration %s already completed as run %s (%s, outcome %s); "
                     "force=true reruns it", name, chash, done.info.run_id, done.info.status,
                     done.data.tags.get(TAG_OUTCOME, "?"))
            if parent:
                store.client.set_tag(parent, TAG_REUSED_PREFIX + chash, done.info.run_id)
                log_sweep_progress(store, parent, name)
            return {"run_id": done.info.run_id, "status": "skipped", "config_hash": chash}

    tags = job_tags(hc, chash, skipped)
    earlier = None
    if parent:
        tags[TAG_JOB_NUM] = str(int(hc.job.num))
        # a requeued (or retried) job reopens the run its killed first attempt left open
        earlier = store.unfinished_attempt(parent, int(hc.job.num), chash)
    if earlier is not None:
        job = store.resume_job(earlier, tags)
        log.info("[%s] run %s reopened: this job ran before and did not finish (requeued or retried); "
                 "it starts again from the beginning", name, job.run_id)
    else:
        job = store.start_job(name, flatten(result_config(container)), tags, parent)
        job.log_text(redact(OmegaConf.to_yaml(cfg, resolve=True)), "config.yaml")
        from experiments.dataset_inputs import dataset_inputs

        job.log_inputs(dataset_inputs(dataset))     # the Dataset column and the run page: what it learned from
    log.info("[%s] run %s (config %s)%s", name, job.run_id, chash, f", sweep {parent}" if parent else "")

    workdir = Path(tempfile.mkdtemp(prefix="sdtg-run-"))
    t0 = time.perf_counter()
    try:
        result = pipeline.run(container, workdir, on_iteration=Progress(name, job), dataset=dataset,
                              figures_beside=not multirun and spare_core())   # a sweep keeps the cores busy
        job.log_result(result)
    except Exception as exc:   # a crash, not a fit outcome: record it, keep the sweep going
        job.flush()
        job.set_tags({TAG_OUTCOME: ERROR_OUTCOME, TAG_ERROR: redact(f"{type(exc).__name__}: {exc}")})
        job.log_text(redact(traceback.format_exc()), "error.txt")
        job.end("FAILED")
        log.error("[%s] crashed: %s: %s (recorded in run %s)", name, type(exc).__name__, exc, job.run_id)
        log_sweep_progress(store, parent, name)
        if not multirun:
            raise
        return {"run_id": job.run_id, "status": "error", "config_hash": chash}
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    status = _end_job(job, result, name, t0)
    log_sweep_progress(store, parent, name)
    return {"run_id": job.run_id, "status": status, "config_hash": chash}


def job_tags(hc, chash: str, skipped: list[str]) -> dict[str, str]:
    """The tags a job's run opens with: config hash, commit, overrides, skipped files, Slurm job."""
    from experiments.tracking import (TAG_CONFIG_HASH, TAG_DATA_SKIPPED, TAG_GIT_COMMIT, TAG_OVERRIDES, git_commit,
                                      slurm_tags)

    commit = git_commit(PROJECT_ROOT)
    tags = {TAG_CONFIG_HASH: chash, TAG_GIT_COMMIT: commit,
            TAG_OVERRIDES: redact(" ".join(OmegaConf.to_container(hc.overrides.task, resolve=False)))}
    if skipped:
        tags[TAG_DATA_SKIPPED] = "; ".join(skipped)
    if commit != "unknown":
        tags["mlflow.source.git.commit"] = commit.replace("+dirty", "")
    tags.update(slurm_tags())
    return tags


def run_single_with_sidecar(cfg: DictConfig, container: dict, dataset, skipped: list[str], sidecar) -> dict:
    """:func:`run_job` for a single run tracked by a second process (:mod:`experiments.tracking_process`).

    The same run as in-process tracking (same calls, applied there), but the fit does not wait
    for the store: the run opens meanwhile, and its id is logged when the store has it.  Unless
    ``force=true`` the opening asks first whether the configuration already completed; a yes
    stops the fit at its next EM iteration and the job is skipped.
    """
    import shutil
    import tempfile
    import traceback

    from hydra.core.hydra_config import HydraConfig

    from experiments import pipeline
    from experiments.dataset_inputs import dataset_input_fields
    from experiments.forked import spare_core
    from experiments.tracking import ERROR_OUTCOME, TAG_ERROR, TAG_OUTCOME, config_hash, flatten, result_config, run_name
    from experiments.tracking_process import AlreadyCompleted, SidecarJob

    sidecar.open_store(container["tracking"])
    chash = config_hash(container)
    name = run_name(container, dataset.run_params())
    sidecar.send({"op": "open", "chash": chash, "force": bool(container["force"]), "name": name,
                  "params": flatten(result_config(container)), "tags": job_tags(HydraConfig.get(), chash, skipped),
                  "config_yaml": redact(OmegaConf.to_yaml(cfg, resolve=True)), "inputs": dataset_input_fields(dataset),
                  "pid": os.getpid()})
    job = SidecarJob(sidecar, on_open=lambda run_id: log.info("[%s] run %s (config %s)", name, run_id, chash))
    log.info("[%s] run starting (config %s); its MLflow run opens meanwhile in tracking process %s", name, chash,
             sidecar.pid)

    def skip(done: AlreadyCompleted) -> dict:
        a = done.answer
        log.info("[%s] skipped: configuration %s already completed as run %s (%s, outcome %s); force=true reruns it",
                 name, chash, a["run_id"], a["status"], a["outcome"])
        job.end("FINISHED")             # closes the tracking process; the skipped run is not touched
        return {"run_id": a["run_id"], "status": "skipped", "config_hash": chash}

    workdir = Path(tempfile.mkdtemp(prefix="sdtg-run-"))
    t0 = time.perf_counter()
    try:
        result = pipeline.run(container, workdir, on_iteration=Progress(name, job), dataset=dataset,
                              figures_beside=spare_core())
        job.log_result(result)
    except AlreadyCompleted as done:
        return skip(done)
    except Exception as exc:   # a crash, not a fit outcome: record it, then re-raise (a single run)
        try:
            job.wait_open()
        except AlreadyCompleted as done:     # a completed configuration: skipped, as in-process tracking does
            return skip(done)
        job.flush()
        job.set_tags({TAG_OUTCOME: ERROR_OUTCOME, TAG_ERROR: redact(f"{type(exc).__name__}: {exc}")})
        job.log_text(redact(traceback.format_exc()), "error.txt")
        job.end("FAILED")
        log.error("[%s] crashed: %s: %s (recorded in run %s)", name, type(exc).__name__, exc, job.run_id)
        raise
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    status = _end_job(job, result, name, t0)
    return {"run_id": job.run_id, "status": status, "config_hash": chash}


def _end_job(job, result, name: str, t0: float) -> str:
    """Close a finished job's run (FINISHED, or FAILED for a failed fit) and log its summary line; its status."""
    status = "FAILED" if result.outcome.failed else "FINISHED"
    job.end(status)
    m = result.metrics
    log.info("[%s] %s  outcome %s  train ll/frame %s  held-out ll/frame %s  skate %s  %.1f s", name, status,
             result.outcome.status, _fmt(m.get("train_loglik_per_frame")), _fmt(m.get("heldout_loglik_per_frame")),
             _fmt(m.get("skate_ratio_synth")), time.perf_counter() - t0)
    if result.outcome.failed:
        log.info("[%s] reason: %s", name, result.outcome.detail)
    return status


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.5g}"


def task(cfg: DictConfig) -> dict:
    """Hydra's task function, the entry of every job process (see :func:`run_job`)."""
    redact_output()
    return run_job(cfg)


def app() -> dict:
    """The Hydra app: ``task`` wrapped by ``hydra.main``, reading ``sys.argv``.

    Hydra is imported here, not with the module, so that ``--help`` answered from the cache and
    the command-line checks before a run do not pay for it.  An absolute config path: the app
    finds conf/ whether it runs as ``python -m experiments.run`` (file-based lookup) or is
    imported (module-based lookup would look for a package "conf").

    Hydra composes the whole configuration twice before a job: once only to read ``hydra.mode``
    (``Hydra.get_mode``: does a preset make this a sweep?), once for the job.  When the command
    line's ``hydra.mode`` is already known from the stored composition of its group choices
    (:func:`stored_hydra_mode`), the first composition is skipped: ``get_mode`` answers that value;
    a single run then starts its tracking process first (:func:`experiments.tracking_process.start_early`).
    """
    mode = stored_hydra_mode(sys.argv[1:])
    if mode is not _UNKNOWN and mode != "MULTIRUN" and not {"-m", "--multirun"} & set(sys.argv[1:]):
        from experiments.tracking_process import start_early

        start_early()       # a single run: its tracking process imports MLflow while Hydra composes
    import hydra

    if mode is _UNKNOWN:
        return hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")(task)()
    from hydra._internal.hydra import Hydra
    from hydra.types import RunMode

    known = None if mode is None else RunMode[mode]
    composing = Hydra.get_mode
    Hydra.get_mode = lambda self, config_name, overrides: known
    try:
        return hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")(task)()
    finally:
        Hydra.get_mode = composing


#: :func:`stored_hydra_mode`'s answer when the command line's run mode is not known without Hydra.
_UNKNOWN = object()


def stored_hydra_mode(argv: list[str]):
    """``hydra.mode`` ("RUN", "MULTIRUN" or None) the command line composes to, from the stored
    composition of its group choices (:func:`experiments.config_cache.hydra_mode`), or ``_UNKNOWN``.

    Known only for command lines whose run mode depends on nothing but plain group choices
    (``experiment=paper``): any ``hydra*`` override, ``+``/``~`` override, comma sweep of a group
    or option other than ``-m`` (a config name or folder, ``--cfg`` ...) leaves it to Hydra, as
    does a composition that fails (Hydra then reports the error itself).
    """
    from experiments.config_cache import hydra_mode
    from experiments.validate import _PLAIN_VALUE, config_groups

    groups = set(config_groups())
    group_args = []
    for a in argv:
        if a in ("-m", "--multirun"):
            continue
        key, eq, value = a.partition("=")
        if a.startswith(("-", "+", "~")) or not eq or key.startswith("hydra") or "/" in key:
            return _UNKNOWN
        if key in groups:
            if _PLAIN_VALUE.fullmatch(value) is None:
                return _UNKNOWN
            group_args.append(a)
    try:
        return hydra_mode(group_args)
    except Exception:       # noqa: BLE001 -- Hydra composes it again and reports what is wrong
        return _UNKNOWN


def print_help(argv: list[str]) -> None:
    """The app's ``--help``, as Hydra's default template prints it, without Hydra's cost.

    Hydra's own ``--help`` enumerates every option of every config group, its plugins'
    included, composing each one (most of a second); this lists ``conf/``'s groups from the
    folder and composes the configuration once, with the command line's overrides -- and keeps
    the text (:mod:`experiments.config_cache`: keyed by the bytes of ``conf/``, the arguments and the
    installed Hydra), so that asking again costs no Hydra import at all.  ``--hydra-help`` still
    goes to Hydra.
    """
    from experiments.config_cache import cached

    print(cached(f"help-{HELP_FORMAT}", list(argv), lambda: _help_text(argv)), end="")


#: Bumped when the text of ``--help`` changes, so that a stored answer is not shown again.
HELP_FORMAT = 2

USAGE = """\
usage (docs/experiments.md: presets, config keys, metrics, the tracking store, reports):
  python -m experiments.run                              one run with the defaults (walker data)
  python -m experiments.run experiment=paper             a preset (listed below)
  python -m experiments.run experiment=paper hmm.seed=1  change any value: key=value; a group: group=option
  python -m experiments.run -m hmm.seed=0,1,2            a sweep: one job per combination of the lists
  ... -m ... hydra/launcher=joblib hydra.launcher.n_jobs=2   a sweep's jobs in parallel on this machine
  ... -m ... hydra/launcher=submitit_slurm                   a sweep's jobs on a Slurm cluster
  python -m reports.build                                the report of the newest sweep (reports.build --help)
Every run is tracked in MLflow (tracking.uri, default sqlite:///<project root>/mlflow.db); a run whose
configuration already completed is skipped unless force=true.
"""


def _help_text(argv: list[str]) -> str:
    from experiments.config_cache import compose_container
    from experiments.presets import presets_help
    from experiments.validate import _override_args, config_groups, group_options

    groups = "\n".join(f"{g}: {', '.join(group_options(g))}" for g in config_groups())
    cfg = compose_container(_override_args(argv))
    cfg.pop("hydra", None)
    return (f"python -m experiments.run: one run, or with -m a sweep, of the sdtg experiment: data -> StyleHMM "
            f"fit -> synthesis along the style axis -> metrics -> one MLflow run.\n\n{USAGE}\n"
            f"== Experiment presets (experiment=NAME; conf/experiment/) ==\n{presets_help()}\n\n"
            f"== Configuration groups ==\nCompose your configuration from those groups "
            f"(group=option)\n\n{groups}\n\n\n== Config ==\nOverride anything in the config (foo.bar=value)\n\n"
            f"{OmegaConf.to_yaml(cfg)}\n\nPowered by Hydra (https://hydra.cc)\nUse --hydra-help to view Hydra specific "
            f"help\n\n\n")


def main(argv=None) -> None:
    """Check the command line's config-group choices and keys, then hand over to Hydra."""
    from experiments.validate import (check_group_overrides, check_override_keys, check_values_before_run,
                                      exit_config_error, exit_data_error)

    redact_output()
    argv = sys.argv[1:] if argv is None else list(argv)
    if ("--help" in argv or "-h" in argv) and "--hydra-help" not in argv:
        try:
            check_group_overrides(argv)
        except ConfigError as e:
            exit_config_error(e)
        print_help([a for a in argv if a not in ("--help", "-h", "-m", "--multirun")])
        return
    try:
        check_group_overrides(argv)
        tree = check_override_keys(argv)
        if tree is not None:
            check_values_before_run(argv, tree)
    except ConfigError as e:
        exit_config_error(e)
    except ValueError as e:        # a BVH file that cannot be read (check_data_before_run)
        from sdtg.motion.bvh import BVHError

        if not isinstance(e, BVHError):
            raise
        exit_data_error(e)
    sys.argv = [sys.argv[0]] + argv
    app()


def exit_without_teardown() -> None:
    """Leave a finished single run at once: exit handlers, logging and streams first, then
    ``os._exit(0)`` (only from ``python -m experiments.run``, never from :func:`main` called
    in a process that goes on).

    With MLflow, SQLAlchemy, matplotlib, scipy and numba loaded, the interpreter's own
    teardown (destroying some 3,000 modules and their objects) took about 2 s after the run
    had ended, its store rows committed and its files closed; nothing in it is needed.  The
    ``atexit`` handlers still run, in their usual order.
    """
    import atexit

    atexit._run_exitfuncs()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(0)


if __name__ == "__main__":
    main()
    if "-m" not in sys.argv[1:] and "--multirun" not in sys.argv[1:]:
        exit_without_teardown()       # a finished single run (or an answer): no teardown to wait for
