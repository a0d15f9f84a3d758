"""``hydra/launcher=submitit_slurm``: hydra-submitit-launcher's Slurm launcher, waiting for the whole array.

Defined only when the ``slurm`` extra is installed (Hydra imports this module at every start).
Two things differ from the plugin's own
:class:`~hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher`:

- **It waits for every job of the array.**  The plugin collects the results in job order and
  raises at the first job that ended without one (``scancel``, a node lost, the memory limit):
  the sweep's driver then exits while the rest of the array is still queued or running, its
  parent run is closed at exit (:mod:`experiments.callbacks`) and the jobs that start afterwards
  find no open parent to log under.  This one waits until every job has ended, then, if any
  ended without a result, raises :class:`SlurmJobsDied` naming each of them (Slurm job id,
  state, overrides, log file): the parent is closed FAILED and the dead jobs' runs KILLED
  (``experiments.callbacks.SweepTracking._abandon``), and running the same sweep again
  completes only those configurations.
- **It does not submit configurations that already have a completed run**
  (:meth:`SlurmLauncher.reuse_completed`): the rerun of a sweep is an array of what is missing.

A job that Slurm requeues (``scontrol requeue``, preemption) is not dead: it runs again under
the same job id and reopens its own run (:meth:`experiments.tracking.Store.unfinished_attempt`).

Everything else -- the sbatch parameters, the pickled job, the working directory -- is the
plugin's (hydra-submitit-launcher 1.2, which ``pyproject.toml`` pins below 1.3).
"""
from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Sequence

from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, filter_overrides
from omegaconf import OmegaConf

try:
    from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf
    from hydra_plugins.hydra_submitit_launcher.submitit_launcher import SlurmLauncher as _PluginSlurmLauncher
except ImportError:
    # No slurm extra: SlurmLauncher below is then no Hydra plugin (and Hydra, which imports this
    # module at every start, warns about nothing).
    _PluginSlurmLauncher = object

log = logging.getLogger(__name__)


class SlurmJobsDied(RuntimeError):
    """Jobs of a Slurm array ended without a result (cancelled, killed, failed outside the task)."""


class SlurmLauncher(_PluginSlurmLauncher):
    """The plugin's Slurm launcher: submits only configurations without a completed run, and
    returns only once every job of the array has ended.

    Attributes
    ----------
    poll_seconds : float
        How often the jobs' result files are looked for (a file test each).
    state_poll_seconds : float
        How often Slurm is asked (one ``sacct`` call for the array) for jobs that ended
        without a result file; submitit alone asks ever less often, up to every 10 minutes.
    """

    poll_seconds = 1.0
    state_poll_seconds = 15.0

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        assert self.config is not None
        if not job_overrides:
            raise ValueError("hydra/launcher=submitit_slurm: no jobs to launch")
        sweep_dir = Path(str(self.config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        if "mode" in self.config.hydra.sweep:
            sweep_dir.chmod(int(str(self.config.hydra.sweep.mode), 8))
        log.info(f"Submitit '{self._EXECUTOR}' sweep output dir : {sweep_dir}")
        numbered = list(enumerate(job_overrides, start=initial_job_idx))
        returns = self.reuse_completed(numbered)
        todo = [(idx, overrides) for idx, overrides in numbered if idx not in returns]
        if todo:
            executor = self.executor()
            params = []
            for idx, overrides in todo:
                log.info(f"\t#{idx} : {' '.join(filter_overrides(overrides))}")
                params.append((list(overrides), "hydra.sweep.dir", idx, f"job_id_for_{idx}", Singleton.get_state()))
            jobs = executor.map_array(self, *zip(*params))
            # submitit submits a single job as a plain job, several as one array (<id>_<task>)
            log.info("submitted %d Slurm job(s) as %s %s; waiting for all of them", len(jobs),
                     "array" if len(jobs) > 1 else "job", jobs[0].job_id.split("_")[0])
            self.wait_all(jobs)
            returns.update(self.collect(jobs, todo))
        else:
            log.info("every configuration of the sweep has a completed run: nothing to submit")
        return [returns[idx] for idx, _ in numbered]

    def executor(self):
        """The submitit executor, its parameters mapped as the plugin maps them (its
        ``SlurmLauncher.launch``, hydra-submitit-launcher 1.2)."""
        import submitit

        init_keys = {"submitit_folder", "max_num_timeout"}
        executor = submitit.AutoExecutor(cluster=self._EXECUTOR, folder=self.params["submitit_folder"],
                                         **{f"{self._EXECUTOR}_{k}": v for k, v in self.params.items()
                                            if k in init_keys - {"submitit_folder"}})
        base = set(OmegaConf.structured(BaseQueueConf).keys())
        executor.update_parameters(**{k if k in base else f"{self._EXECUTOR}_{k}": v
                                      for k, v in self.params.items() if k not in init_keys})
        return executor

    def reuse_completed(self, numbered: list) -> dict[int, JobReturn]:
        """The jobs whose configuration already has a completed run, which are not submitted.

        Every job checks this itself when it starts (``experiments.run.run_job``) and skips;
        asking here first spares the array one task per finished configuration (a queue slot,
        an interpreter, MLflow's import), so running a sweep again costs only what is missing.
        Each reused run is recorded on the parent as the job would (``sdtg.reused.<config
        hash>``).  A job whose configuration does not resolve here, or whose store or parent is
        not found, is submitted and decides for itself.
        """
        from hydra.core.utils import JobStatus
        from omegaconf import open_dict

        from experiments.callbacks import sweep_dir_of
        from experiments.tracking import TAG_CONFIG_HASH, TAG_REUSED_PREFIX, Store, config_hash, run_name

        stores, reused = {}, {}
        sweep_dir = sweep_dir_of(self.config.hydra)
        for idx, overrides in numbered:
            try:
                cfg = self.hydra_context.config_loader.load_sweep_config(self.config, list(overrides))
                with open_dict(cfg):
                    del cfg["hydra"]
                container = OmegaConf.to_container(cfg, resolve=True)
            except Exception as exc:      # noqa: BLE001 -- the job itself will say what is wrong
                log.debug("#%d: not resolved in the driver (%s); submitted", idx, exc)
                continue
            if container.get("force"):
                continue
            tracking = container["tracking"]
            key = (str(tracking["uri"]), str(tracking["experiment"]))
            if key not in stores:
                store = Store.from_config(tracking)
                # a first sweep into an experiment has nothing to reuse: no lookup per job then
                anything = store.search(f"tags.`{TAG_CONFIG_HASH}` LIKE '%'", max_results=1)
                stores[key] = (store, store.find_parent(sweep_dir) if anything else None)
            store, parent = stores[key]
            if parent is None:
                break         # nothing to reuse (or no parent to record it on): the jobs decide for themselves
            chash = config_hash(container)
            done = store.completed_run(chash)
            if done is None:
                continue
            store.client.set_tag(parent, TAG_REUSED_PREFIX + chash, done.info.run_id)
            log.info("\t#%d : [%s] not submitted: configuration %s already completed as run %s (%s)", idx,
                     run_name(container), chash, done.info.run_id, done.info.status)
            reused[idx] = JobReturn(overrides=list(overrides), status=JobStatus.COMPLETED,
                                    _return_value={"run_id": done.info.run_id, "status": "skipped",
                                                   "config_hash": chash})
        return reused

    def wait_all(self, jobs: list) -> None:
        """Block until every job has a result file or a final Slurm state (not pending, running
        or requeued)."""
        watcher = type(jobs[0]).watcher
        last_state_poll = time.monotonic()
        waiting = list(jobs)
        while waiting:
            if time.monotonic() - last_state_poll >= self.state_poll_seconds:
                watcher.update()
                last_state_poll = time.monotonic()
            waiting = [job for job in waiting if not job.done()]
            if waiting:
                time.sleep(self.poll_seconds)

    def collect(self, jobs: list, numbered: list) -> dict[int, JobReturn]:
        """``{job number: its return}``; raises :class:`SlurmJobsDied` naming every job that left none."""
        from submitit.core.utils import FailedJobError, UncompletedJobError

        returns, dead = {}, []
        for job, (idx, overrides) in zip(jobs, numbered):
            what = f"#{idx} {' '.join(filter_overrides(overrides))} (Slurm job {job.job_id}"
            # A job Slurm ended (CANCELLED, FAILED, NODE_FAIL, OUT_OF_MEMORY, ...) has no result to
            # wait for; a COMPLETED one's result file may show up late on a network file system.
            if not job.paths.result_pickle.exists() and not job.state.startswith("COMPLETED"):
                dead.append(f"{what}, {job.state}; log {job.paths.stderr})")
                continue
            try:
                returns[idx] = job.results()[0]
            except (UncompletedJobError, FailedJobError) as exc:
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                dead.append(f"{what}, {job.state}; log {job.paths.stderr}): {first}")
        if dead:
            raise SlurmJobsDied(f"{len(dead)} of {len(jobs)} Slurm job(s) ended without a result; their runs are "
                                "closed KILLED and running the same sweep again completes them:\n  "
                                + "\n  ".join(dead))
        return returns
