"""Claim 1's control runs: full covariances along a training-size axis, from the store's control studies.

A sweep that judges claim 1 (the main job, ``experiment=real_pairs``) fits full covariances at one
training size, below the dimension D on the shared takes, so it cannot tell "singular for lack of
data" from "singular for its features".  The control is made by its own presets,
:data:`CONTROL_PRESETS` (``experiment=training_size``: takes x N x M from 0.2 D to 55 D frames per
component; ``experiment=singular_control``: the same axis as encoded and without dependent or
near-constant dimensions).  :func:`collect_control` reads their full-covariance runs on the same
data set (``data.label``) as the judged runs, so that claim 1 is judged with its control beside it;
:func:`encoding_label` says which encoding a run used, since a control only controls runs of its own
encoding.
"""
from __future__ import annotations

import pandas as pd

from reports.collect import CollectError, SweepData, param

#: The study presets whose full-covariance runs are claim 1's control (reports.studies.runs).
CONTROL_PRESETS = ("training_size", "singular_control")
#: The encoding options that change which dimensions a full covariance is fitted to, with how they read.
ENCODING_PARAMS = (("features.drop_near_constant", "near-constant std <"),
                   ("features.drop_dependent", "dependent std <"))
_UNSET = ("", "None", "null", "nan")


def encoding_label(row) -> str:
    """``"as encoded"``, or which dimensions the run's encoding dropped (``"dropped: dependent std < 0.001"``),
    from a run row's ``features.drop_near_constant`` / ``features.drop_dependent`` params."""
    parts = []
    for key, text in ENCODING_PARAMS:
        v = row.get(param(key))
        if v is not None and str(v) not in _UNSET:
            parts.append(f"{text} {v}")
    return "as encoded" if not parts else "dropped: " + ", ".join(parts)


def encodings(runs: pd.DataFrame) -> pd.Series:
    """:func:`encoding_label` of every run (same index; empty for no runs)."""
    if runs.empty:
        return pd.Series(dtype=object, index=runs.index)
    return runs.apply(encoding_label, axis=1).astype(str)


def data_labels(runs: pd.DataFrame) -> set:
    """The data sets (``data.label``) the runs were trained on."""
    col = param("data.label")
    return set(runs[col].dropna().astype(str)) - set(_UNSET) if col in runs else set()


def collect_control(tracking_uri: str, data: SweepData, presets=CONTROL_PRESETS) -> pd.DataFrame | None:
    """The full-covariance runs of the control studies in ``tracking_uri`` on the data set of ``data``'s runs.

    Parameters
    ----------
    tracking_uri : str
    data : SweepData
        The judged runs; their own runs are left out (a control sweep judged on itself keeps its runs
        in ``data``), and only control runs whose ``data.label`` is one of theirs are kept.
    presets : sequence of str
        Study presets to read (:data:`CONTROL_PRESETS`).

    Returns
    -------
    pandas.DataFrame or None
        Derived run rows (:func:`reports.collect.derive`) of ``structure = full``, not crashed; None
        when the store has no sweep of any preset or none of their runs is on this data set.
    """
    from reports.studies.runs import collect_study

    labels = data_labels(data.runs)
    if not labels:
        return None
    frames = []
    for preset in presets:
        try:
            found, _ = collect_study(tracking_uri, preset)
        except CollectError:          # no sweep of this preset in the store: no control from it
            continue
        runs = found.runs
        keep = (runs["structure"] == "full") & ~runs["crashed"] & ~runs["run_id"].isin(set(data.runs["run_id"]))
        if param("data.label") in runs:
            keep &= runs[param("data.label")].astype(str).isin(labels)
        else:
            keep &= False
        frames.append(runs[keep])
    frames = [f for f in frames if not f.empty]
    if not frames:
        return None
    return pd.concat(frames, ignore_index=True).drop_duplicates("run_id").reset_index(drop=True)
