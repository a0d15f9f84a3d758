"""How a sweep's jobs find and follow the sweep's main process.

Two links, shared by the sweep callback (:mod:`experiments.callbacks`, in the main process) and
the job (:mod:`experiments.run`, in whatever process or machine runs it):

- the sweep directory (:func:`sweep_dir_of`) tags the sweep's parent run; a job finds its parent
  by it;
- the main process's pid, in the environment (:data:`SWEEP_PID_ENV`, set by
  :func:`mark_sweep_process`), which the job processes it starts inherit: they stop when it is
  gone (:func:`stop_with_parent`).

This module imports neither of the two, so they import it without importing each other.
"""
from __future__ import annotations

import os
import threading
import time
from pathlib import Path

#: Set by the sweep's main process (:func:`mark_sweep_process`): a job process whose parent it is
#: stops when that parent is gone.
SWEEP_PID_ENV = "SDTG_SWEEP_PID"


def sweep_dir_of(hydra_cfg) -> str:
    """The sweep directory (``hydra.sweep.dir``) as an absolute path: the key jobs find their parent by.

    ``hydra_cfg`` is the ``hydra`` node: ``config.hydra`` in a callback, ``HydraConfig.get()`` in a job.
    """
    return str(Path(str(hydra_cfg.sweep.dir)).expanduser().resolve())


def mark_sweep_process() -> None:
    """Record this process as a sweep's main process for the job processes it will start."""
    os.environ[SWEEP_PID_ENV] = str(os.getpid())


def _proc_stat(pid: int) -> tuple[str, int, int] | None:
    """``(state, parent pid, start time)`` of a process from ``/proc`` (None if it is gone)."""
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return fields[0], int(fields[1]), int(fields[19])


def _is_ancestor(pid: int, of: int) -> bool:
    while of > 1:
        stat = _proc_stat(of)
        if stat is None:
            return False
        of = stat[1]
        if of == pid:
            return True
    return False


def stop_with_parent(poll_seconds: float = 0.5) -> bool:
    """In a job process started (directly or not) by the sweep's main process -- joblib's
    workers -- exit as soon as that process is gone.

    A SIGKILLed main process cannot stop its workers; each worker watches it from a daemon
    thread (by pid and start time, so a reused pid does not fool it) and leaves at once, so
    nothing keeps computing -- or holding the store -- for a sweep that no longer exists.  Its
    run stays RUNNING and the next sweep on this host marks it KILLED.  Returns True if a
    watch runs.
    """
    sweep_pid = os.environ.get(SWEEP_PID_ENV, "")
    if not sweep_pid.isdigit() or int(sweep_pid) == os.getpid():
        return False          # not in a sweep, or the main process itself (basic launcher)
    sweep_pid = int(sweep_pid)
    stat = _proc_stat(sweep_pid)
    if stat is None or not _is_ancestor(sweep_pid, os.getpid()):
        return False          # a process some other launcher made (Ray, Slurm): they handle their own
    if getattr(stop_with_parent, "_watching", False):
        return True
    started = stat[2]

    def watch():
        while True:
            now = _proc_stat(sweep_pid)
            if now is None or now[0] in ("Z", "X") or now[2] != started:
                os._exit(1)   # no cleanup to wait for: the sweep that wanted the result is gone
            time.sleep(poll_seconds)

    threading.Thread(target=watch, name="sdtg-parent-watch", daemon=True).start()
    stop_with_parent._watching = True
    return True
