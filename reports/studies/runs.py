"""A study's tracked runs: the sweeps of its experiment preset, wherever they were logged.

A study is run by the experiment app as a preset (``python -m experiments.run
experiment=<preset> ...``).  Each sweep's parent run records its command-line overrides (tag
``sdtg.overrides``), so the study's sweeps are the parent runs whose overrides name
``experiment=<preset>``, in any experiment of the store (one per data set: the walker's and each
real set's).  A study that was run in slices (``data.pair=0``, then ``data.pair=1``, ...) is the
union of those sweeps; a configuration run twice counts once, the newest run (same config hash).
"""
from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from reports.collect import (DONE_STATUSES, CollectError, SweepData, _dedupe, _in_filter, _reused_ids, _search,
                             derive, tag)

from experiments.tracking import TAG_COMMAND_LINE, TAG_OVERRIDES, TAG_ROLE, TAG_SWEEP_ID

#: How a study's runs are made: the experiment app's command line, before the sweep's overrides.
RUN_COMMAND = "python -m experiments.run"


@dataclass(frozen=True)
class StudySweep:
    """One tracked sweep of a study preset.

    Attributes
    ----------
    experiment : str
        The MLflow experiment it was logged in.
    experiment_id : str
    run_id : str
        The sweep's parent run (its sweep id).
    start_time : pandas.Timestamp
    overrides : str
        Its expanded overrides as recorded (the preset's sweeper params, then the command line's;
        credentials redacted when recorded).
    command_line : str
        The command line's overrides alone, shell-quoted ("" for a sweep recorded before they
        were kept apart, tag ``sdtg.command_line``).
    """

    experiment: str
    experiment_id: str
    run_id: str
    start_time: pd.Timestamp
    overrides: str
    command_line: str = ""

    @property
    def command(self) -> str:
        """The command that made the sweep's runs: ``python -m experiments.run -m <command line>``, or,
        for a sweep that did not record its command line apart, its expanded overrides (see
        :attr:`command_known`)."""
        if self.command_line:
            return f"{RUN_COMMAND} -m {self.command_line}"       # -m: a sweep, whatever the preset's mode
        return f"{RUN_COMMAND} {self.overrides}".strip()

    @property
    def command_known(self) -> bool:
        """True when :attr:`command` is the command line as typed (shell-quoted, runnable as it is)."""
        return bool(self.command_line)


def names_preset(overrides: str, preset: str) -> bool:
    """True when the recorded overrides select ``experiment=<preset>`` (one word of the command line)."""
    try:
        words = shlex.split(overrides or "")
    except ValueError:              # an unbalanced quote in a recorded value: plain words then
        words = (overrides or "").split()
    return f"experiment={preset}" in words or f"+experiment={preset}" in words


def study_sweeps(tracking_uri: str, preset: str) -> list[StudySweep]:
    """Every sweep of ``preset`` in the store, newest first (ties by run id)."""
    from mlflow.entities import ViewType
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=tracking_uri)
    found = []
    for exp in client.search_experiments(view_type=ViewType.ACTIVE_ONLY):
        parents = _search(tracking_uri, exp.experiment_id, f"tags.`{TAG_ROLE}` = 'sweep'")
        col, line = tag(TAG_OVERRIDES), tag(TAG_COMMAND_LINE)
        for _, p in parents.iterrows():
            overrides = str(p.get(col) or "")
            command_line = p.get(line)
            command_line = "" if pd.isna(command_line) else str(command_line)
            if names_preset(command_line or overrides, preset):
                found.append(StudySweep(exp.name, exp.experiment_id, str(p["run_id"]), p["start_time"], overrides,
                                        command_line))
    return sorted(found, key=lambda s: (-pd.Timestamp(s.start_time).value, s.run_id))


def collect_study(tracking_uri: str, preset: str, sweep_id: str | None = None) -> tuple[SweepData, list[StudySweep]]:
    """The runs of a study: every sweep of ``preset`` (or the one ``sweep_id``), their jobs and the runs
    they reused, the newest run per configuration.

    Returns
    -------
    data : SweepData
        Its ``parent`` is the newest sweep's parent run; ``runs`` the finished and failed runs of all.
    sweeps : list of StudySweep
        The sweeps whose commands make the runs again (:func:`making_sweeps`), newest first.

    Raises
    ------
    CollectError
        No sweep of the preset in the store (the message says how to make one), ``sweep_id`` is not
        one of them, or none of their runs has finished.
    """
    if tracking_uri.startswith("sqlite:///"):
        if not Path(tracking_uri[len("sqlite:///"):]).is_file():
            raise CollectError(f"tracking store {tracking_uri[len('sqlite:///'):]} does not exist; run the study "
                               f"first: {RUN_COMMAND} experiment={preset}")
    sweeps = study_sweeps(tracking_uri, preset)
    if sweep_id is not None:
        sweeps = [s for s in sweeps if s.run_id == sweep_id]
        if not sweeps:
            raise CollectError(f"sweep id {sweep_id!r} is not a sweep of experiment={preset} in {tracking_uri}")
    if not sweeps:
        raise CollectError(f"no sweep of experiment={preset} in {tracking_uri}; run it first: "
                           f"{RUN_COMMAND} experiment={preset}")
    frames, reused, experiments = [], set(), sorted({(s.experiment_id, s.experiment) for s in sweeps})
    covers = {}                     # sweep -> the runs it ran or reused
    for s in sweeps:
        jobs = _search(tracking_uri, s.experiment_id,
                       f"tags.`{TAG_SWEEP_ID}` = '{s.run_id}' AND tags.`{TAG_ROLE}` = 'job'")
        frames.append(jobs)
        parent = _search(tracking_uri, s.experiment_id, f"attributes.run_id = '{s.run_id}'").iloc[0]
        ids = _reused_ids(parent)
        reused |= set(ids)
        covers[s.run_id] = set(ids) | (set(jobs["run_id"]) if not jobs.empty else set())
        for i in range(0, len(ids), 100):
            frames.append(_search(tracking_uri, s.experiment_id, _in_filter(ids[i:i + 100])))
    frames = [f for f in frames if not f.empty]
    if not frames:
        raise CollectError(f"the {len(sweeps)} sweep(s) of experiment={preset} have no runs yet")
    runs = pd.concat(frames, ignore_index=True).drop_duplicates("run_id")
    runs, n_dup = _dedupe(runs)
    runs = derive(runs, reused)
    done = runs["status"].isin(DONE_STATUSES)
    if not done.any():
        raise CollectError(f"none of the {len(runs)} runs of experiment={preset} has finished or failed yet")
    newest = sweeps[0]
    parent = _search(tracking_uri, newest.experiment_id, f"attributes.run_id = '{newest.run_id}'").iloc[0]
    name = ", ".join(n for _, n in experiments)
    data = SweepData(tracking_uri, newest.experiment_id, name, parent, runs[done].reset_index(drop=True),
                     runs[~done].reset_index(drop=True), pd.DataFrame(columns=["run_id", "key", "step", "value"]),
                     n_dup)
    return data, making_sweeps(sweeps, covers, set(runs["run_id"]))


def making_sweeps(sweeps: list[StudySweep], covers: dict, run_ids: set) -> list[StudySweep]:
    """The sweeps whose commands make ``run_ids`` again: newest first, each kept only if it ran or
    reused a run no newer kept sweep did (a sweep whose runs a later rerun reused adds no command)."""
    left, kept = set(run_ids), []
    for s in sweeps:
        if covers.get(s.run_id, set()) & left:
            kept.append(s)
            left -= covers[s.run_id]
    return kept
