"""The Hydra callback that owns a sweep: validation, the tracking store, the parent run, the summary.

``on_multirun_start`` runs once in the launching process, before the sweeper or any job:

1. it expands the sweep (sweeper params of a preset + command-line overrides) exactly as
   Hydra's basic sweeper will, and validates the configuration of every distinct value of
   every swept key, so a bad value stops the sweep with one line before any work;
2. it creates the tracking store (database tables) and the experiment, so parallel jobs
   never race on their creation;
3. it reaps parents of earlier sweeps on this host whose process is gone (KILLED), then
   opens this sweep's parent run, tagged with the sweep directory.  Jobs, in whatever
   process or machine, find their parent by that tag (:meth:`Store.find_parent`).

``on_multirun_end`` closes the parent: children still RUNNING (their worker died) become
KILLED, the summary table (one row per configuration, reused runs included) is printed and
logged as ``summary.csv`` / ``summary.txt``, and the process exits with status 1 if any job
crashed or died (fit failures are results, not crashes, and do not count).  It also stops the
joblib launcher's idle worker processes (:func:`stop_idle_job_workers`): left alone, the
interpreter's exit joins a worker that only leaves after joblib's 300 s idle timeout, so a
finished sweep could sit for minutes after printing its summary.

When the launcher itself raises (joblib stops a sweep whose worker process died), Hydra never
calls ``on_multirun_end``; an ``atexit`` hook then closes the parent FAILED (tag
``sdtg.abandoned``) and its unfinished children KILLED.  A sweep whose main process is killed
outright is closed by the next sweep on the same host (:meth:`Store.reap_stale_sweeps`).
"""
from __future__ import annotations

import atexit
import logging
import sys
import time
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from experiments.sweep_parent import mark_sweep_process, sweep_dir_of

log = logging.getLogger(__name__)


def expand_sweep(config: DictConfig) -> list[list[str]]:
    """The job override lists the basic sweeper will launch (``[]`` for another sweeper).

    The basic sweeper's expansion, through Hydra's public override parser
    (:mod:`hydra.core.override_parser`): the preset's ``hydra.sweeper.params`` then the command
    line's overrides, parsed; a key given twice keeps its first position and its last value; a
    discrete sweep (``a,b``, ``choice(...)``, ``range(...)``) expands to one override
    per value (``Override.sweep_string_iterator``), any other override stays one value; the jobs
    are the Cartesian product in that key order, the last key varying fastest.
    ``tests/test_experiments.py`` checks it against the jobs a real basic sweep launches.
    """
    import itertools

    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    target = str(config.hydra.sweeper.get("_target_", ""))
    if not target.endswith("BasicSweeper"):
        return []
    params = config.hydra.sweeper.get("params") or {}
    args = [f"{k}={v}" for k, v in params.items()]
    args += list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
    per_key: dict[str, list[str]] = {}
    for override in OverridesParser.create().parse_overrides(args):
        key = override.get_key_element()
        if not override.is_sweep_override():
            per_key[key] = [f"{key}={override.get_value_element_as_str()}"]
        elif override.is_discrete_sweep():
            per_key[key] = [f"{key}={value}" for value in override.sweep_string_iterator()]
        else:           # interval(...): only a searching sweeper (Optuna, Ax) samples it
            raise HydraException(f"BasicSweeper does not support sweep type : {override.value_type.name}")
    return [list(job) for job in itertools.product(*per_key.values())]


def variant_overrides(jobs: list[list[str]]) -> list[list[str]]:
    """The first job, plus one variant per other value of each swept key (one key changed)."""
    if not jobs:
        return []
    base = list(jobs[0])
    keys = [o.split("=", 1)[0] for o in base]
    variants, seen = [base], set()
    for job in jobs[1:]:
        for i, o in enumerate(job):
            if o != base[i] and (keys[i], o) not in seen:
                seen.add((keys[i], o))
                variants.append(base[:i] + [o] + base[i + 1:])
    return variants


def validate_sweep(config: DictConfig, jobs: list[list[str]]) -> None:
    """Validate the configuration of every distinct swept value; exit with one line on the first bad one."""
    from hydra import compose

    from experiments.errors import ConfigError
    from experiments.validate import exit_config_error, validate_config

    name = config.hydra.job.config_name
    for overrides in variant_overrides(jobs) or [[]]:
        try:
            cfg = compose(config_name=name, overrides=list(overrides))
            validate_config(OmegaConf.to_container(cfg, resolve=True), check_data=False)
        except ConfigError as e:
            exit_config_error(e)


def register_project_launcher(config: DictConfig) -> None:
    """Register the configured launcher with Hydra when it is this project's own
    (``hydra_plugins.sdtg_slurm``, ``hydra/launcher=submitit_slurm``).

    Hydra finds plugins by listing the ``hydra_plugins`` namespace package; an editable install
    (``pip install -e``) maps the project's part of it through a finder that such a listing
    does not see, unless the driver happens to run in the project root.  Registering the class
    by name works from anywhere; Hydra instantiates the launcher after this callback.
    """
    import importlib

    target = str(config.hydra.launcher.get("_target_", ""))
    if not target.startswith("hydra_plugins.sdtg_slurm."):
        return
    from hydra.core.plugins import Plugins

    module, name = target.rsplit(".", 1)
    Plugins.instance().register(getattr(importlib.import_module(module), name))


class SweepTracking(Callback):
    """Parent MLflow run per sweep; see the module docstring."""

    def __init__(self):
        self.store = None
        self.sweep_id = None
        self.t0 = None

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        from experiments.paths import PROJECT_ROOT
        from experiments.redact import install_log_redaction, redact
        from experiments.tracking import Store, git_commit

        install_log_redaction()
        register_project_launcher(config)
        # Job processes this one starts (joblib's workers) inherit it and stop when it is gone
        # (experiments.sweep_parent.stop_with_parent).
        mark_sweep_process()

        jobs = expand_sweep(config)
        validate_sweep(config, jobs)
        tracking = OmegaConf.to_container(config.tracking, resolve=True)
        self.store = Store.from_config(tracking)
        self.store.ensure_experiment()
        reaped = self.store.reap_stale_sweeps()
        if reaped:
            log.info("marked %d stale sweep(s) of dead processes KILLED: %s", len(reaped), ", ".join(reaped))
        command_line = list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
        overrides = [f"{k}={v}" for k, v in (config.hydra.sweeper.get("params") or {}).items()] + command_line
        name = "sweep-" + time.strftime("%Y%m%d-%H%M%S")
        self.sweep_id = self.store.start_sweep(sweep_dir_of(config.hydra), overrides, len(jobs),
                                               git_commit(PROJECT_ROOT), name, command_line=command_line)
        self.store.client.log_text(self.sweep_id, redact(OmegaConf.to_yaml(config, resolve=False)), "multirun.yaml")
        url = self._publish_dashboard(tracking["uri"])
        self.t0 = time.perf_counter()
        atexit.register(self._abandon)
        log.info("sweep %s: %d job(s), tracking %s, experiment %r; its runs: %s", self.sweep_id, len(jobs),
                 redact(tracking["uri"]), tracking["experiment"], url)

    def _publish_dashboard(self, uri: str, run_ids=()) -> str | None:
        """The sweep's shared runs views and its parent's description (:mod:`experiments.dashboard`);
        returns the URL of the sweep's runs, None (with a warning) if the store refused them: the
        views are a convenience, never a reason to stop a sweep."""
        from experiments import dashboard
        from experiments.redact import redact

        store, sid = self.store, self.sweep_id
        try:
            base = dashboard.ui_base(uri)
            key = dashboard.publish_sweep_views(store.client, store.experiment_id, sid, run_ids)
            store.client.set_tag(sid, dashboard.DESCRIPTION_TAG,
                                 dashboard.sweep_description(base, store.experiment_id, sid, redact(uri)))
        except Exception as e:
            log.warning("sweep %s: its dashboard views were not written (%s: %s)", sid, type(e).__name__, e)
            return None
        return dashboard.runs_url(base, store.experiment_id, key)

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        from experiments.tracking import ERROR_OUTCOME, TAG_OUTCOME, format_summary, summary_frame

        if self.store is None or self.sweep_id is None:
            return
        atexit.unregister(self._abandon)
        stopped = stop_idle_job_workers()     # every job has returned: nothing is lost
        if stopped:
            log.debug("stopped %d idle joblib worker(s)", stopped)
        from experiments.redact import redact_file

        redact_file(Path(sweep_dir_of(config.hydra)) / "multirun.yaml")
        store, sid = self.store, self.sweep_id
        killed = store.kill_unfinished(sid)
        children = store.sweep_children(sid)
        reused = store.reused_runs(sid)
        reused_runs = [store.client.get_run(rid) for rid in dict.fromkeys(reused.values())]
        df = summary_frame(children + reused_runs, reused_ids=[r.info.run_id for r in reused_runs])
        text = format_summary(df)
        elapsed = time.perf_counter() - self.t0
        header = (f"sweep {sid}: {len(children)} run(s) + {len(reused_runs)} reused, "
                  f"{elapsed:.1f} s wall time")
        print(f"\n{header}\n{text}\n", flush=True)
        store.client.log_text(sid, df.to_csv(index=False), "summary.csv")
        store.client.log_text(sid, f"{header}\n{text}\n", "summary.txt")
        store.client.log_batch(sid, metrics=[_metric("sweep_seconds", elapsed), _metric("n_runs", len(children)),
                                             _metric("n_reused", len(reused_runs))])
        crashed = [r.info.run_name for r in children if r.data.tags.get(TAG_OUTCOME) == ERROR_OUTCOME]
        dead = [r.info.run_name for r in children if r.info.run_id in killed]
        store.client.set_terminated(sid, "FINISHED")
        url = self._publish_dashboard(OmegaConf.to_container(config.tracking, resolve=True)["uri"],
                                      [r.info.run_id for r in children + reused_runs])
        if url:
            print(f"sweep {sid}: its runs in the dashboard (mlflow ui, README): {url}", flush=True)
        if crashed or dead:
            print(f"sweep {sid}: {len(crashed)} job(s) crashed ({', '.join(crashed) or '-'}), "
                  f"{len(dead)} died unfinished ({', '.join(dead) or '-'}); rerun the same command to "
                  "complete them", file=sys.stderr, flush=True)
            raise SystemExit(1)

    def _abandon(self) -> None:
        """At interpreter exit without ``on_multirun_end`` (the launcher raised, e.g. a worker died):
        close the parent FAILED and its unfinished children KILLED, so a rerun completes them."""
        if self.store is None or self.sweep_id is None:
            return
        try:
            stop_idle_job_workers()
        except Exception:                  # exiting anyway; the runs below matter more
            pass
        try:
            killed = self.store.kill_unfinished(self.sweep_id)
            from experiments.tracking import TAG_ABANDONED

            self.store.client.set_tag(self.sweep_id, TAG_ABANDONED, "the launcher stopped before the sweep ended")
            self.store.client.set_terminated(self.sweep_id, "FAILED")
            print(f"sweep {self.sweep_id} stopped early: parent FAILED, {len(killed)} unfinished job run(s) "
                  "marked KILLED; rerun the same command to complete what is missing", file=sys.stderr, flush=True)
        except Exception as e:    # exiting anyway: say so, never mask the original error
            print(f"sweep {self.sweep_id}: could not close its runs at exit ({e})", file=sys.stderr)


def stop_idle_job_workers() -> int:
    """Shut down joblib's reusable (loky) executor of this process, if it has one; returns how
    many worker processes it had.

    joblib keeps its workers for reuse and each leaves by itself only after ``idle_worker_timeout``
    (300 s); at interpreter exit the parent joins them, so without this a sweep whose summary is
    printed can wait up to five minutes to exit.  A no-op when joblib was never used here.
    """
    executors = sys.modules.get("joblib.externals.loky.reusable_executor")
    executor = getattr(executors, "_executor", None) if executors is not None else None
    if executor is None:
        return 0
    workers = len(getattr(executor, "_processes", None) or {})
    executor.shutdown(wait=True)
    return workers


def _metric(key: str, value: float):
    from mlflow.entities import Metric

    return Metric(key, float(value), int(time.time() * 1000), 0)
