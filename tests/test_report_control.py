"""Claim 1's control runs (reports.control): which of a store's training-size runs control a sweep."""
from __future__ import annotations

import pandas as pd

import reports.studies.runs as study_runs
from reports.collect import CollectError, SweepData, derive
from reports.control import collect_control, encoding_label


def _row(run_id, structure, label, drop="null"):
    return {"run_id": run_id, "status": "FINISHED" if structure != "full" else "FAILED",
            "start_time": pd.Timestamp("2026-01-01", tz="UTC"), "params.structure.name": structure,
            "params.hmm.n_states": "1", "params.hmm.n_mix": "1", "params.hmm.seed": "0",
            "params.data.label": label, "params.features.drop_dependent": drop,
            "tags.sdtg.outcome": "singular" if structure == "full" else "ok", "tags.sdtg.config_hash": run_id,
            "metrics.fit_failed": float(structure == "full")}


def _data(rows):
    df = derive(pd.DataFrame(rows))
    return SweepData("sqlite://", "1", "test", None, df, df.iloc[0:0], pd.DataFrame(columns=["run_id", "key", "step", "value"]))


def test_control_runs_are_the_full_fits_of_the_same_data_set_not_already_judged(monkeypatch):
    judged = _data([_row("j0", "full", "bandai"), _row("j1", "dtg", "bandai")])
    store = _data([_row("c0", "full", "bandai"), _row("c1", "full", "walker"), _row("c2", "diag", "bandai"),
                   _row("j0", "full", "bandai"), _row("c3", "full", "bandai", drop="0.001")])
    asked = []

    def fake(uri, preset):
        asked.append(preset)
        if preset == "singular_control":
            raise CollectError("no sweep of experiment=singular_control")
        return store, []

    monkeypatch.setattr(study_runs, "collect_study", fake)
    control = collect_control("sqlite:////nowhere.db", judged)
    assert asked == ["training_size", "singular_control"]
    assert sorted(control["run_id"]) == ["c0", "c3"]        # walker, diag and the judged run left out
    assert [encoding_label(r) for _, r in control.sort_values("run_id").iterrows()] == [
        "as encoded", "dropped: dependent std < 0.001"]
    # a sweep whose runs name no data set has no control (and the store is never asked)
    asked.clear()
    assert collect_control("sqlite:////nowhere.db", _data([{**_row("x", "full", ""), "params.data.label": None}])) is None
    assert asked == []
