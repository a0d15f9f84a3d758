"""The tracking process of a single run: ``python -m experiments.tracking_sidecar`` (started by
:mod:`experiments.tracking_process`, never by hand).

It imports MLflow and opens the store while the job's process validates, loads the data and
fits, then applies the job's tracking commands, one JSON object per line on its stdin, through
the very :class:`~experiments.tracking.Store` / :class:`~experiments.tracking.JobRun` calls an
in-process run makes (:class:`Applier`), so the stored run is the same.  Why a process and not
a thread: ``import mlflow`` (3-4 s of CPU) holds the GIL, a thread would not overlap it with the fit.

Commands (``op`` and its fields; ``seq`` numbers them):

- ``store``: ``uri``, ``experiment``, ``artifact_location``: open the store (first command);
- ``open``: ``chash``, ``force``, ``name``, ``params``, ``tags``, ``config_yaml``, ``inputs``
  (:func:`experiments.dataset_inputs.dataset_input_fields`), ``pid`` (the job's process): unless ``force``, answer
  ``skipped`` with the completed run of config hash ``chash``; else create the run, log
  ``config.yaml`` and the dataset inputs, answer ``opened`` with its ``run_id``;
- ``iteration`` (``record``, ``n_frames``), ``flush``, ``tags`` (``tags``), ``text``
  (``text``, ``name``), ``result`` (``metrics``, ``params``, ``tags``, ``artifact_dir``;
  answered ``logged``), ``end`` (``status``; answered ``ended``).

Answers go to stdout, one JSON object per line: the answers above, ``{"ack": seq}`` once a
command's effects are all in the store (what a fallback in the job's process need not apply
again), and ``{"op": "error", ...}`` before the process exits 1 on an error (its traceback on
stderr).  Anything else the libraries print goes to stderr.  Stdin closed without an ``end``
(the job's process died, or was interrupted: this process ignores SIGINT): the run is closed KILLED.
"""
from __future__ import annotations

import json
import os
import queue
import sys
import threading
import traceback
from types import SimpleNamespace


class Applier:
    """Applies tracking commands (see the module docstring) to a store; returns their answers.

    Used by the tracking process and, when that process is gone, by the job's own process
    (:class:`experiments.tracking_process.SidecarTracking` falls back to it).

    Parameters
    ----------
    store : experiments.tracking.Store or None
        None until a ``store`` command opens one.
    run_id : str or None
        A run already opened (by the process that is gone): commands go to it.
    """

    def __init__(self, store=None, run_id: str | None = None):
        self.store = store
        self.job = None
        self.skipped = False
        if run_id is not None:
            from experiments.tracking import JobRun

            self.job = JobRun(store.client, run_id)

    def settled(self) -> bool:
        """Whether every command applied so far is in the store (no EM iteration still buffered)."""
        return self.job is None or not self.job._buffer

    def apply(self, cmd: dict) -> dict | None:
        """Apply one command; its answer (a dict) or None."""
        op = cmd["op"]
        if op == "store":
            from experiments.tracking import Store

            self.store = Store(cmd["uri"], cmd["experiment"], cmd.get("artifact_location"))
            _ = self.store.experiment_id        # the tables and the experiment, before any run
            return None
        if op == "open":
            return self._open(cmd)
        if self.skipped:
            return {"op": "ended"} if op == "end" else ({"op": "logged"} if op == "result" else None)
        job = self.job
        if op == "iteration":
            job.log_iteration(cmd["record"], int(cmd["n_frames"]))
        elif op == "flush":
            job.flush()
        elif op == "tags":
            job.set_tags(cmd["tags"])
        elif op == "text":
            job.log_text(cmd["text"], cmd["name"])
        elif op == "result":
            job.log_result(SimpleNamespace(metrics=cmd["metrics"], params=cmd["params"], tags=cmd["tags"],
                                           artifact_dir=cmd["artifact_dir"]))
            return {"op": "logged"}
        elif op == "end":
            job.end(cmd["status"])
            return {"op": "ended"}
        else:
            raise ValueError(f"tracking command {op!r}: unknown; expected store, open, iteration, flush, tags, "
                             "text, result or end")
        return None

    def _open(self, cmd: dict) -> dict:
        from experiments.dataset_inputs import inputs_from_fields
        from experiments.tracking import TAG_OUTCOME

        if not cmd["force"]:
            done = self.store.completed_run(cmd["chash"])
            if done is not None:
                self.skipped = True
                return {"op": "skipped", "run_id": done.info.run_id, "status": done.info.status,
                        "outcome": done.data.tags.get(TAG_OUTCOME, "?")}
        self.job = self.store.start_job(cmd["name"], cmd["params"], cmd["tags"], None, pid=cmd.get("pid"))
        self.job.log_text(cmd["config_yaml"], "config.yaml")
        self.job.log_inputs(inputs_from_fields(cmd["inputs"]))
        return {"op": "opened", "run_id": self.job.run_id}


#: The URI of the ``store`` command, once read (by the reader thread).
_store_uri: list[str] = []


def _read_commands(stream, commands: queue.Queue) -> None:
    """Reader thread: every line of ``stream`` into ``commands`` (None at the end), read from the
    start, while MLflow imports, so the job's process never waits on a full pipe.  Stdin closed
    before any command (the job did not need this process: a sweep, ``tracking.process=inline``,
    a configuration error): exit at once, mid-import."""
    received = False
    for line in stream:
        if line.strip():
            cmd = json.loads(line)
            if cmd.get("op") == "store":
                _store_uri.append(str(cmd.get("uri")))
            received = True
            commands.put(cmd)
    if not received:
        os._exit(0)
    commands.put(None)


def main() -> int:
    import signal

    # Ctrl-C reaches the whole process group: the job's process handles it; this one closes the
    # run when the job's process is gone (its stdin ends), instead of dying with the run open
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # the answers get their own descriptor; whatever MLflow or a library prints goes to stderr
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "w", buffering=1)
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    commands: queue.Queue = queue.Queue()
    threading.Thread(target=_read_commands, args=(sys.stdin, commands), name="sdtg-commands", daemon=True).start()

    def answer(obj: dict) -> None:
        answers.write(json.dumps(obj) + "\n")

    from experiments.redact import install_log_redaction, install_stream_redaction

    install_log_redaction()
    install_stream_redaction()
    from mlflow.tracking import MlflowClient  # noqa: F401  (the reason this process exists: its import)

    from experiments.tracking_uri import opens_database

    if not _store_uri or opens_database(_store_uri[0]):
        # the store a database URI opens (a sqlite: file by default), imported before its URI has
        # arrived if need be: this process would otherwise wait for it idle
        import mlflow.store.tracking.sqlalchemy_store  # noqa: F401

    applier = Applier()
    while True:
        cmd = commands.get()
        if cmd is None:                       # stdin closed
            if applier.job is not None and not applier.skipped:
                applier.job.end("KILLED")     # the job's process left without closing its run
            return 0
        try:
            reply = applier.apply(cmd)
        except Exception as exc:  # noqa: BLE001 -- reported to the job's process, which falls back
            traceback.print_exc()
            answer({"op": "error", "seq": cmd.get("seq"), "message": f"{type(exc).__name__}: {exc}"})
            return 1
        if reply is not None:
            answer({**reply, "seq": cmd.get("seq")})
        if applier.settled():
            answer({"ack": cmd.get("seq")})
        if cmd["op"] == "end":
            return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)      # no teardown of MLflow's and SQLAlchemy's modules (about a second)
