"""A finished joblib sweep leaves no idle worker behind for the interpreter's exit to wait on.

joblib keeps its loky workers for reuse for 300 s; a sweep process's exit joined them, so a sweep
could sit for minutes after its summary (seen with gdb: ``os.waitpid`` on an idle LokyProcess).
"""
from __future__ import annotations

import os
import time

from joblib import Parallel, delayed

from experiments.callbacks import stop_idle_job_workers


def _pid():
    return os.getpid()


def _alive(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def test_idle_workers_of_a_finished_parallel_run_are_stopped():
    pids = set(Parallel(n_jobs=2, backend="loky")(delayed(_pid)() for _ in range(8)))
    assert os.getpid() not in pids and pids, "the jobs ran in worker processes"
    assert all(_alive(p) for p in pids), "joblib keeps its workers after the run (the cause)"
    stopped = stop_idle_job_workers()
    assert stopped == 2, "both of the run's workers were still there to stop"
    gone_by = time.monotonic() + 10
    while time.monotonic() < gone_by and any(_alive(p) for p in pids):
        time.sleep(0.1)
    assert not [p for p in pids if _alive(p)], "a worker outlived the sweep's end"
    assert stop_idle_job_workers() == 0, "a second call finds nothing to stop"
