"""One call run in a forked copy of this process while this one goes on (Linux), or later in this
process where ``fork`` is not safe or not there.

A single run draws its figures this way beside its last metrics (:func:`experiments.pipeline.run`
with ``figures_beside=True``): the copy sees the fitted model and the synthesis as they were at
the fork, which is all the figures read, and writes its PNG files into the run's artifact folder.
"""
from __future__ import annotations

import os
import pickle
import sys
import traceback
from collections.abc import Callable
from pathlib import Path


def runnable_others(loadavg: str | None = None) -> int | None:
    """Processes runnable right now besides this one, from ``/proc/loadavg``'s ``running/total``
    field (``loadavg``: that file's text); None where there is no such file."""
    if loadavg is None:
        try:
            loadavg = Path("/proc/loadavg").read_text()
        except OSError:
            return None
    try:
        return max(int(loadavg.split()[3].split("/")[0]) - 1, 0)
    except (IndexError, ValueError):
        return None


def spare_core(load: float | None = None, cpus: int | None = None, others: int | None = None) -> bool:
    """Whether a second process of this job would find a core to itself: the 1-minute load
    average (``load``, else the system's) or the processes runnable right now besides this one
    (``others``, else :func:`runnable_others`), whichever is lower, is below the CPU count
    (``cpus``) less one half.

    A second process (the tracking process, a forked copy drawing figures) shortens a single run
    only on a free core; on a saturated machine it is extra work -- another interpreter, numpy
    and pandas imported twice -- that slows every process alike (measured:
    ``benchmarks/bench_paper_run.py``, docs/experiments.md).  The load average alone remembers
    the last minute (runs just finished, as in a benchmark's back-to-back runs); the runnable
    count alone is one instant: either one saying "free" is taken.
    """
    if load is None:
        try:
            load = os.getloadavg()[0]
        except OSError:          # no load average (some platforms): assume the machine is ours
            return True
    if others is None:
        others = runnable_others()
    cpus = (os.cpu_count() or 1) if cpus is None else cpus
    busy = load if others is None else min(load, others)
    return busy < cpus - 0.5


def can_fork() -> bool:
    """Linux only: macOS's system libraries are not safe in a forked copy, Windows has no fork."""
    return hasattr(os, "fork") and sys.platform.startswith("linux")


class Forked:
    """``fn()`` started in a forked copy of this process; :meth:`wait` joins it and raises what it
    raised.  Without :func:`can_fork`, ``fn()`` runs in :meth:`wait`, in this process."""

    def __init__(self, fn: Callable[[], object]):
        self.fn = fn
        self.pid = None
        if not can_fork():
            return
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:                                   # the copy: run, report a failure, leave at once
            os.close(read)
            code = 0
            try:
                fn()
            except BaseException as exc:  # noqa: BLE001 -- handed to the parent, which raises it
                code = 1
                try:
                    blob = pickle.dumps(exc)
                except Exception:  # noqa: BLE001 -- an exception that does not pickle: its text
                    blob = pickle.dumps(RuntimeError(f"{type(exc).__name__}: {exc}"))
                tb = traceback.format_exc().encode()
                with os.fdopen(write, "wb") as fh:
                    pickle.dump((blob, tb), fh)
            # no exit handlers, no flushing of buffers copied from the parent (they would print twice)
            os._exit(code)
        os.close(write)
        self.pid, self._read = pid, read

    def wait(self) -> None:
        """Wait for the copy; raise the exception ``fn`` raised there (its traceback text attached
        as a note), or run ``fn`` here when there was no copy."""
        if self.pid is None:
            self.fn()
            return
        with os.fdopen(self._read, "rb") as fh:
            report = fh.read()
        _, status = os.waitpid(self.pid, 0)
        if report:
            blob, tb = pickle.loads(report)
            exc = pickle.loads(blob)
            exc.add_note(f"raised in the forked process {self.pid}:\n{tb.decode(errors='replace')}")
            raise exc
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError(f"the forked process {self.pid} ended with status "
                               f"{os.waitstatus_to_exitcode(status)} without a report")
