"""Fault injection from the test side: Hydra callbacks that pause one job once its run is open
(:class:`PauseJob`) or in the middle of its EM fit (:class:`PauseMidFit`).

The product reads no fault-injection switch.  A test adds this callback on the command line::

    python -m experiments.run -m ... \\
        +hydra.callbacks.pause_job._target_=support.faults.PauseJob \\
        +hydra.callbacks.pause_job.run_name=dtg-N4-M2-s0-keypose-walker +hydra.callbacks.pause_job.seconds=600

(with ``tests/`` on ``PYTHONPATH`` of the driver and of the workers, see
:func:`support.cluster.procs.with_support_path`).  Hydra calls ``on_job_start`` in the
process that runs the job, before the task function: for the named job the callback wraps
:func:`experiments.pipeline.run` so that it first sleeps.  The job's MLflow run is already
open by then (``experiments.run`` opens it before calling the pipeline), so a test that kills
the worker during the pause kills it mid-job, however fast the machine is.
"""
from __future__ import annotations

import functools
import logging
import time

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger(__name__)


class PauseJob(Callback):
    """Sleep ``seconds`` at the start of the pipeline of the job named ``run_name``.

    Parameters
    ----------
    run_name : str
        :func:`experiments.tracking.run_name` of the job to pause (``dtg-N4-M2-s0-keypose-walker``);
        ``*`` pauses every job.
    seconds : float
        How long to sleep.
    """

    def __init__(self, run_name: str, seconds: float):
        self.run_name = str(run_name)
        self.seconds = float(seconds)
        self._original = None

    def on_job_start(self, config: DictConfig, **kwargs) -> None:
        from experiments import pipeline
        from experiments.tracking import run_name

        cfg = {k: OmegaConf.to_container(config[k], resolve=True) for k in ("structure", "hmm", "data", "synthesis")}
        if self.run_name != "*" and run_name(cfg) != self.run_name:
            return
        original = self._original = pipeline.run
        seconds, name = self.seconds, self.run_name

        @functools.wraps(original)
        def paused(*args, **kw):
            log.warning("[%s] pausing %s s (fault injection: support.faults.PauseJob)", name, seconds)
            time.sleep(seconds)
            return original(*args, **kw)

        pipeline.run = paused

    def on_job_end(self, config: DictConfig, job_return, **kwargs) -> None:
        # a worker process may run further jobs: they must not pause
        if self._original is not None:
            from experiments import pipeline

            pipeline.run, self._original = self._original, None


class PauseMidFit(PauseJob):
    """Sleep ``seconds`` inside the EM fit of the job named ``run_name``, after iteration
    ``at_iteration`` was logged (and flushed to the tracking store, so a test sees the fit
    under way before it kills the job).

    Only a job's first attempt pauses: an attempt Slurm started again after a requeue
    (``SLURM_RESTART_COUNT`` > 0) runs through, so a test can requeue the paused job and
    watch it finish.

    Parameters
    ----------
    run_name : str
        As for :class:`PauseJob`.
    seconds : float
        How long to sleep.
    at_iteration : int
        EM iteration after which to sleep (0 is the initial model).
    """

    def __init__(self, run_name: str, seconds: float, at_iteration: int = 2):
        super().__init__(run_name, seconds)
        self.at_iteration = int(at_iteration)

    def on_job_start(self, config: DictConfig, **kwargs) -> None:
        import os

        from experiments import pipeline
        from experiments.tracking import run_name

        cfg = {k: OmegaConf.to_container(config[k], resolve=True) for k in ("structure", "hmm", "data", "synthesis")}
        if self.run_name != "*" and run_name(cfg) != self.run_name:
            return
        if int(os.environ.get("SLURM_RESTART_COUNT", "0") or 0) > 0:
            log.warning("[%s] attempt %s after a requeue: not pausing (support.faults.PauseMidFit)",
                        self.run_name, int(os.environ["SLURM_RESTART_COUNT"]) + 1)
            return
        original = self._original = pipeline.run
        seconds, name, at = self.seconds, self.run_name, self.at_iteration

        @functools.wraps(original)
        def paused(*args, **kw):
            progress = kw["on_iteration"]

            def on_iteration(record, n_frames):
                progress(record, n_frames)
                if int(record["iter"]) == at:
                    progress.job_run.flush()
                    log.warning("[%s] pausing %s s after EM iteration %d (fault injection: "
                                "support.faults.PauseMidFit)", name, seconds, at)
                    time.sleep(seconds)

            kw["on_iteration"] = on_iteration
            return original(*args, **kw)

        pipeline.run = paused
