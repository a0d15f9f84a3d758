"""``hydra/launcher=submitit_slurm``: hydra-submitit-launcher's Slurm launcher, waiting for the whole array.

Defined only when the ``slurm`` extra is installed (Hydra imports this module at every start).

The plugin's own :class:`~hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher`
submits the sweep as one job array, then collects the results in job order and raises at the
first job that ended without one (``scancel``, a node lost, the memory limit).  The sweep's
driver then exits while the rest of the array is still queued or running: its parent run is
closed at exit (:mod:`experiments.callbacks`) and the jobs that start afterwards find no open
parent to log under.  This launcher waits until every job of the array has ended, then, if any
ended without a result, raises :class:`SlurmJobsDied` naming each of them (Slurm job id,
state, overrides, log file): the parent is closed FAILED and the dead jobs' runs KILLED
(``experiments.callbacks.SweepTracking._abandon``), and running the same sweep again
completes only those configurations.

A job that Slurm requeues (``scontrol requeue``, preemption, submitit's own requeue at a
time-out) is not dead: it runs again under the same job id and reopens its own run
(:meth:`experiments.tracking.Store.unfinished_attempt`).

Everything else -- the sbatch parameters, the pickled job, the working directory -- is the
plugin's (hydra-submitit-launcher 1.2, which ``pyproject.toml`` pins below 1.3).
"""
from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, Sequence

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
    """The plugin's Slurm launcher, returning only once every job of the array has ended.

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
        import submitit

        assert self.config is not None
        if not job_overrides:
            raise ValueError("hydra/launcher=submitit_slurm: no jobs to launch")
        # The executor as the plugin builds it (SlurmLauncher.launch, hydra-submitit-launcher 1.2).
        init_keys = {"submitit_folder", "max_num_timeout"}
        executor = submitit.AutoExecutor(cluster=self._EXECUTOR, folder=self.params["submitit_folder"],
                                         **{f"{self._EXECUTOR}_{k}": v for k, v in self.params.items()
                                            if k in init_keys - {"submitit_folder"}})
        base = set(OmegaConf.structured(BaseQueueConf).keys())
        executor.update_parameters(**{k if k in base else f"{self._EXECUTOR}_{k}": v
                                      for k, v in self.params.items() if k not in init_keys})
        sweep_dir = Path(str(self.config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        if "mode" in self.config.hydra.sweep:
            sweep_dir.chmod(int(str(self.config.hydra.sweep.mode), 8))
        log.info(f"Submitit '{self._EXECUTOR}' sweep output dir : {sweep_dir}")
        params = []
        for idx, overrides in enumerate(job_overrides, start=initial_job_idx):
            log.info(f"\t#{idx} : {' '.join(filter_overrides(overrides))}")
            params.append((list(overrides), "hydra.sweep.dir", idx, f"job_id_for_{idx}", Singleton.get_state()))
        jobs = executor.map_array(self, *zip(*params))
        log.info("submitted Slurm job array %s (%d job(s)); waiting for all of them",
                 jobs[0].job_id.split("_")[0], len(jobs))
        self.wait_all(jobs)
        return self.collect(jobs, job_overrides, initial_job_idx)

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

    def collect(self, jobs: list, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> list[JobReturn]:
        """The jobs' returns; raises :class:`SlurmJobsDied` naming every job that left none."""
        from submitit.core.utils import FailedJobError, UncompletedJobError

        returns, dead = [], []
        for idx, (job, overrides) in enumerate(zip(jobs, job_overrides), start=initial_job_idx):
            what = f"#{idx} {' '.join(filter_overrides(overrides))} (Slurm job {job.job_id}"
            # A job Slurm ended (CANCELLED, FAILED, NODE_FAIL, OUT_OF_MEMORY, ...) has no result to
            # wait for; a COMPLETED one's result file may show up late on a network file system.
            if not job.paths.result_pickle.exists() and not job.state.startswith("COMPLETED"):
                dead.append(f"{what}, {job.state}; log {job.paths.stderr})")
                continue
            try:
                returns.append(job.results()[0])
            except (UncompletedJobError, FailedJobError) as exc:
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                dead.append(f"{what}, {job.state}; log {job.paths.stderr}): {first}")
        if dead:
            raise SlurmJobsDied(f"{len(dead)} of {len(jobs)} Slurm job(s) ended without a result; their runs are "
                                "closed KILLED and running the same sweep again completes them:\n  "
                                + "\n  ".join(dead))
        return returns
