"""The Hydra app: ``python -m experiments.run [overrides]`` (``-m`` for a sweep).

One job = validate the configuration -> skip it if an identical configuration already
completed (unless ``force=true``) -> open an MLflow run (nested under the sweep's parent in
a multirun) -> :func:`experiments.pipeline.run` -> log metrics, tags, artifacts -> close the
run FINISHED, or FAILED for a failed fit (with its reason) or a crash (with the traceback).

In a sweep a crashing job is recorded and the sweep goes on; the sweep then exits non-zero
(see :mod:`experiments.callbacks`).  A single run re-raises.
"""
from __future__ import annotations

import logging
import os
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

import experiments  # noqa: F401  (registers the ${sdtg.*} resolvers before Hydra composes)
from experiments import pipeline
from experiments.errors import ConfigError
from experiments.paths import CONF_DIR, PROJECT_ROOT
from experiments.tracking import (ERROR_OUTCOME, TAG_CONFIG_HASH, TAG_ERROR, TAG_GIT_COMMIT, TAG_OUTCOME,
                                  TAG_OUTCOME_DETAIL, TAG_OVERRIDES, TAG_REUSED_PREFIX, Store, config_hash,
                                  flatten, git_commit, result_config, run_name)
from experiments.validate import check_group_overrides, exit_config_error, validate_config

log = logging.getLogger("experiments.run")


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


PAUSE_ENV = "SDTG_PAUSE_JOB"


def pause_for_fault_injection(name: str) -> None:
    """Sleep once the run is open when ``$SDTG_PAUSE_JOB`` is ``<run name>:<seconds>``.

    For failure tests only (tests/test_scaling.py kills a worker while it sleeps here), so
    that "killed mid-job" does not depend on how fast the job happens to be; unset, it does
    nothing.
    """
    spec = os.environ.get(PAUSE_ENV, "")
    target, _, seconds = spec.rpartition(":")
    if spec and target == name:
        log.warning("[%s] pausing %s s ($%s, fault injection)", name, seconds, PAUSE_ENV)
        time.sleep(float(seconds))


def run_job(cfg: DictConfig) -> dict:
    """The task function body (see the module docstring); returns a small status dict."""
    container = OmegaConf.to_container(cfg, resolve=True)
    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    try:
        dataset = validate_config(container)
    except ConfigError as e:
        if multirun:
            # The sweep callback validated every swept value before launching; a combination that is
            # still bad fails this job through Hydra (a worker must not exit the process).
            raise
        exit_config_error(e)
    store = Store.from_config(container["tracking"])
    chash = config_hash(container)
    name = run_name(container)

    parent = None
    if multirun:
        from experiments.callbacks import sweep_dir_of

        parent = store.find_parent(sweep_dir_of(hc), wait_seconds=5.0)
        if parent is None:
            log.warning("[%s] no open sweep parent found for %s; logging as a top-level run", name,
                        sweep_dir_of(hc))
    if not container["force"]:
        done = store.completed_run(chash)
        if done is not None:
            log.info("[%s] skipped: configuration %s already completed as run %s (%s, outcome %s); "
                     "force=true reruns it", name, chash, done.info.run_id, done.info.status,
                     done.data.tags.get(TAG_OUTCOME, "?"))
            if parent:
                store.client.set_tag(parent, TAG_REUSED_PREFIX + chash, done.info.run_id)
            return {"run_id": done.info.run_id, "status": "skipped", "config_hash": chash}

    commit = git_commit(PROJECT_ROOT)
    tags = {TAG_CONFIG_HASH: chash, TAG_GIT_COMMIT: commit,
            TAG_OVERRIDES: " ".join(OmegaConf.to_container(hc.overrides.task, resolve=False))}
    if commit != "unknown":
        tags["mlflow.source.git.commit"] = commit.replace("+dirty", "")
    job = store.start_job(name, flatten(result_config(container)), tags, parent)
    job.log_text(OmegaConf.to_yaml(cfg, resolve=True), "config.yaml")
    log.info("[%s] run %s (config %s)%s", name, job.run_id, chash, f", sweep {parent}" if parent else "")
    pause_for_fault_injection(name)

    workdir = Path(tempfile.mkdtemp(prefix="sdtg-run-"))
    t0 = time.perf_counter()
    try:
        result = pipeline.run(container, workdir, on_iteration=Progress(name, job), dataset=dataset)
        job.log_metrics(result.metrics)
        job.set_tags({TAG_OUTCOME: result.tags["outcome"], TAG_OUTCOME_DETAIL: result.tags["outcome_detail"]})
        job.log_artifacts(result.artifact_dir)
    except Exception as exc:   # a crash, not a fit outcome: record it, keep the sweep going
        job.flush()
        job.set_tags({TAG_OUTCOME: ERROR_OUTCOME, TAG_ERROR: f"{type(exc).__name__}: {exc}"})
        job.log_text(traceback.format_exc(), "error.txt")
        job.end("FAILED")
        log.error("[%s] crashed: %s: %s (recorded in run %s)", name, type(exc).__name__, exc, job.run_id)
        if not multirun:
            raise
        return {"run_id": job.run_id, "status": "error", "config_hash": chash}
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    status = "FAILED" if result.outcome.failed else "FINISHED"
    job.end(status)
    m = result.metrics
    log.info("[%s] %s  outcome %s  train ll/frame %s  held-out ll/frame %s  skate %s  %.1f s", name, status,
             result.outcome.status, _fmt(m.get("train_loglik_per_frame")), _fmt(m.get("heldout_loglik_per_frame")),
             _fmt(m.get("skate_ratio_synth")), time.perf_counter() - t0)
    if result.outcome.failed:
        log.info("[%s] reason: %s", name, result.outcome.detail)
    return {"run_id": job.run_id, "status": status, "config_hash": chash}


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.5g}"


# An absolute config path: the app finds conf/ whether it runs as ``python -m experiments.run``
# (file-based lookup) or is imported (module-based lookup would look for a package "conf").
@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def app(cfg: DictConfig) -> dict:
    """Hydra entry point (see :func:`run_job`)."""
    return run_job(cfg)


def main(argv=None) -> None:
    """Check the command line's config-group choices, then hand over to Hydra."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        check_group_overrides(argv)
    except ConfigError as e:
        exit_config_error(e)
    sys.argv = [sys.argv[0]] + argv
    app()


if __name__ == "__main__":
    main()
