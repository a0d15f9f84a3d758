"""A single run's tracking in a second process, so that MLflow's import overlaps the fit.

``import mlflow`` and opening its SQLAlchemy store cost a single run 4-5 s of CPU, under the
GIL (a thread cannot hide it).  With ``tracking.process=sidecar`` (or ``auto``, the default, for
a single run in a process that has not imported MLflow, on a machine with a free core) the job starts
``python -m experiments.tracking_sidecar`` at once and sends it every tracking call as a JSON
line (:mod:`experiments.tracking_sidecar` applies them through the same
:class:`~experiments.tracking.Store` calls as an in-process run); the job's process never
imports MLflow.

The run is opened without waiting: the job fits meanwhile.  Unless ``force=true`` the opening
first asks the store whether the configuration already completed; the answer arrives during
the fit, which then stops (:class:`AlreadyCompleted`) -- a few EM iterations are the price.

Nothing is lost when the tracking process fails: every command is kept, and when the process
cannot start, dies or reports an error, its stderr is logged and the job's process opens the
store itself and applies the commands the process had not stored (the same
:class:`~experiments.tracking_sidecar.Applier`); a store that cannot be opened in this process
either raises, naming the store.
"""
from __future__ import annotations

import json
import logging
import os
import queue
import subprocess
import sys
import tempfile
import threading
from collections.abc import Mapping

from experiments.paths import PROJECT_ROOT
from experiments.redact import redact

log = logging.getLogger("experiments.run")

#: ``tracking.process`` values: ``inline`` (MLflow in the job's process), ``sidecar`` (a second
#: process for a single run) or ``auto`` (sidecar for a single run when MLflow is not imported yet
#: and a core is free).
PROCESS_MODES = ("inline", "sidecar", "auto")
#: The module the tracking process runs (``python -m``).
SIDECAR_MODULE = "experiments.tracking_sidecar"
#: Characters of the tracking process's stderr shown when it failed.
STDERR_TAIL = 4000


def sidecar_argv() -> list[str]:
    """The command that starts the tracking process: this interpreter, ``-m`` :data:`SIDECAR_MODULE`."""
    return [sys.executable, "-m", SIDECAR_MODULE]


def uses_sidecar(tracking: Mapping, multirun: bool, spare: bool | None = None) -> bool:
    """Whether a job tracks through a second process: never in a sweep (its jobs share worker
    processes, parents and resume logic, :mod:`experiments.callbacks`); for a single run with
    ``tracking.process`` ``sidecar``, or ``auto`` (the default) when MLflow is not yet imported
    and a core is free (``spare``, else :func:`experiments.forked.spare_core`: on a saturated
    machine the second process is only more work)."""
    mode = str(tracking.get("process", "auto"))
    if multirun or mode == "inline":
        return False
    if mode == "sidecar":
        return True
    from experiments.forked import spare_core

    return "mlflow" not in sys.modules and (spare_core() if spare is None else spare)


#: The tracking process :func:`start_early` started for this process's single run, until taken.
_early: "SidecarTracking | None" = None


def start_early() -> None:
    """Start the tracking process now, before Hydra composes the job's configuration, when the
    command line is a single run (:func:`experiments.run.app` knows that before composing); the
    job takes it (:func:`take_sidecar`).  MLflow's import is the longest path of a single run:
    each second earlier is a second off its wall time."""
    from experiments.forked import spare_core

    global _early
    if _early is None and "mlflow" not in sys.modules and spare_core():
        _early = SidecarTracking()


def take_sidecar(tracking: Mapping, multirun: bool) -> "SidecarTracking | None":
    """The job's tracking process (:func:`uses_sidecar`): the one :func:`start_early` started, or a
    new one; None for in-process tracking (a process started early is then let go: it exits)."""
    global _early
    early, _early = _early, None
    # a process started early was started because a core was free: the same answer now
    if uses_sidecar(tracking, multirun, spare=True if early is not None else None):
        return early or SidecarTracking()
    if early is not None:
        early.discard()
    return None


class AlreadyCompleted(Exception):
    """Raised from the fit's progress callback: the store answered that this configuration
    already completed (``run_id``, ``status``, ``outcome``), so the job is skipped."""

    def __init__(self, answer: dict):
        super().__init__(f"configuration already completed as run {answer['run_id']}")
        self.answer = answer


class SidecarTracking:
    """The job's end of the tracking process: sends commands, reads answers, falls back.

    Parameters
    ----------
    argv : list of str, optional
        The command that starts the tracking process (default ``python -m`` :data:`SIDECAR_MODULE`).
    """

    def __init__(self, argv: list[str] | None = None):
        self.argv = argv or sidecar_argv()
        self.journal: list[dict] = []
        self.answers: queue.Queue = queue.Queue()
        self.acked = -1
        self.run_id: str | None = None
        self.open_answer: dict | None = None    # "opened" (run_id) or "skipped" (the completed run)
        self.local = None                   # the fallback Applier, once the process failed
        self._local_answers: dict[str, dict] = {}
        self.tracking: Mapping | None = None
        self._stderr = tempfile.TemporaryFile(mode="w+b")
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PROJECT_ROOT), env.get("PYTHONPATH", "")) if p)
        try:
            self.proc = subprocess.Popen(self.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=self._stderr, env=env, text=True, bufsize=1)
        except OSError as exc:
            self.proc = None
            self._start_error = f"{type(exc).__name__}: {exc}"
            return
        self._start_error = None
        threading.Thread(target=self._read_answers, name="sdtg-tracking-answers", daemon=True).start()

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    # -- the pipe ----------------------------------------------------------------------------------------
    def _read_answers(self) -> None:
        for line in self.proc.stdout:
            try:
                self.answers.put(json.loads(line))
            except ValueError:
                continue
        self.answers.put(None)              # the process closed its answers: it is gone

    def _take(self, block: bool):
        """The next answer (acks are absorbed), None when the process is gone, or ``queue.Empty``."""
        while True:
            item = self.answers.get(block=block)
            if item is None:
                self.answers.put(None)      # stays gone for every later reader
                return None
            if "ack" in item:
                self.acked = max(self.acked, int(item["ack"]))
                continue
            self._note(item)
            return item

    def _note(self, item: dict) -> None:
        if item.get("op") in ("opened", "skipped"):
            self.open_answer = item
            if item["op"] == "opened":
                self.run_id = item["run_id"]

    def open_store(self, tracking: Mapping) -> None:
        """Send the store to open (the first command; after the configuration is valid)."""
        self.tracking = tracking
        self.send({"op": "store", "uri": str(tracking["uri"]), "experiment": str(tracking["experiment"]),
                   "artifact_location": tracking.get("artifact_location")})

    def send(self, cmd: dict) -> dict | None:
        """Send (or, after a fallback, apply) one command; returns a local answer, if any."""
        cmd = {**cmd, "seq": len(self.journal)}
        self.journal.append(cmd)
        if self.local is not None:
            return self._apply_locally(cmd)
        if self.proc is None:
            return self._fall_back(f"the tracking process could not start ({self._start_error})")
        try:
            self.proc.stdin.write(json.dumps(cmd) + "\n")
            self.proc.stdin.flush()
        except (OSError, ValueError):
            return self._fall_back(f"the tracking process exited (code {self.proc.poll()})")
        return None

    def request(self, cmd: dict, answer: str) -> dict:
        """Send ``cmd`` and wait for its answer ``answer`` (falling back if the process fails)."""
        local = self.send(cmd)
        if local is not None:
            return local
        return self.wait_for(answer)

    def wait_for(self, answer: str, block: bool = True) -> dict | None:
        """The answer ``answer`` (or ``skipped`` / ``opened`` for an ``open``); None if not there yet
        and ``block`` is false."""
        if answer == "opened" and self.open_answer is not None:
            return self.open_answer
        if self.local is not None:
            return self._local_answers.pop(answer, None)
        while True:
            try:
                item = self._take(block)
            except queue.Empty:
                return None
            if item is None:
                return self._fall_back(f"the tracking process exited (code {self.proc.wait()})", answer)
            if item.get("op") == "error":
                return self._fall_back(f"the tracking process failed: {item.get('message')}", answer)
            if item.get("op") == answer or (answer == "opened" and item.get("op") == "skipped"):
                return item

    # -- falling back --------------------------------------------------------------------------------------
    def stderr_text(self) -> str:
        self._stderr.seek(0)
        return self._stderr.read().decode(errors="replace")[-STDERR_TAIL:]

    def _fall_back(self, why: str, awaited: str | None = None):
        """Apply, in this process, every command the tracking process had not stored; returns
        the answer ``awaited`` if one of those commands gave it."""
        from experiments.tracking_sidecar import Applier

        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            while self._take(block=True) is not None:     # the answers it wrote before it went
                pass
        err = self.stderr_text().strip()
        uri = redact(str((self.tracking or {}).get("uri", "?")))
        log.warning("tracking store %s: %s; tracking this run in the job's own process from now on%s", uri, why,
                    f"\n--- the tracking process's stderr ---\n{redact(err)}" if err else "")
        pending = [c for c in self.journal if c["seq"] > self.acked]
        store_cmd = next(c for c in self.journal if c["op"] == "store")
        try:
            from experiments.tracking import Store

            store = Store(store_cmd["uri"], store_cmd["experiment"], store_cmd.get("artifact_location"))
            _ = store.experiment_id
        except Exception as exc:
            raise RuntimeError(f"tracking store {uri}: {why}, and opening the store in the job's process failed "
                               f"too: {type(exc).__name__}: {redact(str(exc))}") from exc
        self.local = Applier(store, run_id=self.run_id)
        for cmd in pending:
            if cmd["op"] == "store" or (cmd["op"] == "open" and self.run_id is not None):
                continue
            self._apply_locally(cmd)
        return self._local_answers.pop(awaited, None) if awaited else None

    def _apply_locally(self, cmd: dict) -> dict | None:
        reply = self.local.apply(cmd)
        if reply is not None:
            self._note(reply)
            self._local_answers[reply["op"]] = reply
        return reply

    def discard(self) -> None:
        """Let the process go unused: its stdin closed before any command, it exits at once."""
        if self.proc is not None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass

    # -- the end -------------------------------------------------------------------------------------------
    def close(self) -> None:
        """Close the process's stdin and wait for it to exit (after ``end``)."""
        if self.proc is None or self.local is not None:
            return
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        code = self.proc.wait()
        if code != 0:
            log.warning("the tracking process exited with code %s:\n%s", code, redact(self.stderr_text()))
            return
        # what MLflow printed there ("View run ... at: <server>/#/...", its warnings) reaches the terminal as it
        # would have from the job's own process (already redacted there; redacted again here)
        self._stderr.seek(0)
        printed = self._stderr.read().decode(errors="replace")
        if printed:
            sys.stdout.write(redact(printed))
            sys.stdout.flush()


class SidecarJob:
    """A single run's :class:`~experiments.tracking.JobRun` over a :class:`SidecarTracking`:
    the same methods :func:`experiments.run.run_job` calls.

    ``on_open(run_id)`` is called once the store has opened the run (during the fit, or before the
    result is logged); an answer that the configuration already completed raises
    :class:`AlreadyCompleted` from the next EM iteration (or from :meth:`wait_open`).
    """

    def __init__(self, tracking: SidecarTracking, on_open=None):
        self.tracking = tracking
        self.on_open = on_open
        self._opened = None

    def _check(self, block: bool) -> None:
        if self._opened is not None:
            return
        self.tracking.wait_for("opened", block=block)
        answer = self.tracking.open_answer
        if answer is None:
            if block:
                raise RuntimeError("the tracking store never answered the run's opening")
            return
        self._opened = answer
        if answer["op"] == "skipped":
            raise AlreadyCompleted(answer)
        if self.on_open is not None:
            self.on_open(answer["run_id"])

    def wait_open(self) -> str:
        """The run's id, waiting for the store if need be (raises :class:`AlreadyCompleted`)."""
        self._check(block=True)
        if self._opened["op"] == "skipped":
            raise AlreadyCompleted(self._opened)
        return self._opened["run_id"]

    @property
    def run_id(self) -> str:
        return self.wait_open()

    def log_iteration(self, record: Mapping, n_frames: int) -> None:
        rec = {k: (None if v is None else float(v)) if k != "iter" else int(v) for k, v in record.items()
               if k in ("iter", "log_likelihood", "delta", "seconds")}
        self.tracking.send({"op": "iteration", "record": rec, "n_frames": int(n_frames)})
        self._check(block=False)

    def flush(self) -> None:
        self.tracking.send({"op": "flush"})

    def set_tags(self, tags: Mapping[str, str]) -> None:
        self.tracking.send({"op": "tags", "tags": {str(k): str(v) for k, v in tags.items()}})

    def log_text(self, text: str, name: str) -> None:
        self.tracking.send({"op": "text", "text": str(text), "name": str(name)})

    def log_result(self, result) -> None:
        """As :meth:`JobRun.log_result`, values made strings and floats as it makes them; waits
        until the artifacts are stored (the job removes their folder afterwards)."""
        from experiments.tracking import result_tag

        metrics = {str(k): float(v) for k, v in result.metrics.items() if v is not None}
        params = {str(k): "null" if v is None else str(v) for k, v in (getattr(result, "params", None) or {}).items()}
        tags = {result_tag(k): str(v) for k, v in (result.tags or {}).items()}
        self.wait_open()
        self.tracking.request({"op": "result", "metrics": metrics, "params": params, "tags": tags,
                               "artifact_dir": str(result.artifact_dir)}, "logged")

    def end(self, status: str) -> None:
        """Close the run ``status`` and wait for the tracking process to exit."""
        self.tracking.request({"op": "end", "status": str(status)}, "ended")
        self.tracking.close()
