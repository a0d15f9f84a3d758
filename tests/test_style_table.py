"""experiments.style_table: the docs table from tracked runs' metrics."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from experiments.style_table import markdown, summarise


def test_rows_per_structure_and_measure_summarise_the_seeds():
    runs = pd.DataFrame({
        "structure": ["dtg", "dtg", "dtg", "diag"], "measure": ["speed"] * 4,
        "heldout_style_spearman": [0.9, 0.7, np.nan, 0.5], "heldout_style_not_placeable": [0, 2, 1, 0],
        "calibrated_style_error": [0.05, 0.08, 0.02, 0.3], "uncalibrated_style_error": [0.1, 0.2, 0.15, 0.4]})
    table = summarise(runs).set_index("structure")
    dtg = table.loc["dtg"]
    assert dtg["runs"] == 3
    assert dtg["Spearman held-out θ̂ vs measured"] == "0.80 (0.70 to 0.90)"        # NaN seed left out
    assert dtg["not placeable (takes, all seeds)"] == "3"
    assert dtg["calibrated request: worst miss / range"] == "0.05 (0.02 to 0.08)"
    assert "unidentified components" not in table.columns                           # tracked by no run
    assert table.loc["diag", "raw θ request: worst miss / range"] == "0.40 (0.40 to 0.40)"
    md = markdown(summarise(runs)).splitlines()
    assert md[0].startswith("| structure | measure | runs |") and len(md) == 4


def test_two_dimensions_get_a_column_each():
    runs = pd.DataFrame({"structure": ["dtg", "dtg"], "measure": ["[speed, hand]"] * 2,
                         "heldout_style_spearman": [0.5, 0.7], "heldout_style_spearman/speed": [0.9, 0.8],
                         "heldout_style_spearman/hand": [0.5, 0.7]})
    row = summarise(runs).iloc[0]
    assert row["Spearman speed"] == "0.85 (0.80 to 0.90)" and row["Spearman hand"] == "0.60 (0.50 to 0.70)"


def test_the_spearman_per_held_out_kind_gets_its_columns_and_is_not_taken_for_a_dimension():
    runs = pd.DataFrame({"structure": ["dtg", "dtg"], "measure": ["[speed, hand]"] * 2,
                         "heldout_style_spearman": [0.5, 0.7], "heldout_style_spearman/speed": [0.9, 0.8],
                         "heldout_style_spearman/hand": [0.5, 0.7],
                         "heldout_style_spearman/within_style": [0.4, 0.6],
                         "heldout_style_spearman/speed/within_style": [1.0, 0.8],
                         "heldout_style_spearman/hand/within_style": [0.4, 0.6]})
    row = summarise(runs).iloc[0]
    assert row["Spearman within_style"] == "0.50 (0.40 to 0.60)"
    assert row["Spearman speed within_style"] == "0.90 (0.80 to 1.00)"
    assert row["Spearman hand within_style"] == "0.50 (0.40 to 0.60)"
    # the kinds are not dimensions, and a kind no run logged has no column
    assert not any(c in row.index for c in ("Spearman speed/within_style", "Spearman other_style"))
    one = summarise(pd.DataFrame({"structure": ["dtg"], "measure": ["speed"], "heldout_style_spearman": [0.7],
                                  "heldout_style_spearman/speed": [0.7],
                                  "heldout_style_spearman/other_style": [0.2]})).iloc[0]
    assert one["Spearman other_style"] == "0.20 (0.20 to 0.20)" and "Spearman speed other_style" not in one.index


def test_runs_with_and_without_the_prior_are_kept_apart_and_the_joint_calibrations_get_columns():
    runs = pd.DataFrame({"structure": ["dtg"] * 4, "shrinkage": ["0.0", "0.0", "auto", "auto"],
                         "measure": ["[speed, hand]"] * 4, "heldout_style_spearman": [0.7, 0.8, 0.3, 0.5],
                         "calibrated_style_error_grid": [0.1, 0.2, 0.3, 0.3],
                         "calibrated_style_error_grid/speed": [0.1, 0.2, 0.3, 0.3],
                         "calibrated_style_error_grid/hand": [0.05, 0.1, 0.2, 0.2],
                         "calibrated_unreachable_grid": [1, 0, 2, 0]})
    table = summarise(runs).set_index("shrinkage")
    assert table.loc["0.0", "Spearman held-out θ̂ vs measured"] == "0.75 (0.70 to 0.80)"
    assert table.loc["auto", "runs"] == 2
    assert table.loc["0.0", "joint grid calibration: worst miss / range"] == "0.15 (0.10 to 0.20)"
    assert table.loc["auto", "out of its reach (all seeds)"] == "2"
    assert table.loc["0.0", "grid-calibrated miss hand"] == "0.08 (0.05 to 0.10)"      # median 0.075
    # one prior setting only: no shrinkage column
    assert "shrinkage" not in summarise(runs[runs["shrinkage"] == "auto"]).columns


def test_runs_of_two_estimators_and_two_calibration_grids_are_kept_apart():
    from experiments.style_table import runs_frame

    searched = pd.DataFrame({
        "run_id": ["a", "b", "c", "d"], "tags.sdtg.role": ["job"] * 4,
        "params.structure.name": ["dtg"] * 4, "params.data.style_measure": ["speed"] * 4,
        # the oldest run predates metrics.style_estimator: it placed its takes by the likelihood
        "params.metrics.style_estimator": [None, "likelihood", "between_takes", "between_takes"],
        "params.synthesis.calibration_thetas": ["[0, 1]", "[0, 1]", "[0, 1]", "[0, 0.5, 1]"],
        "metrics.heldout_style_spearman": [0.3, 0.5, 0.9, 0.8],
        "metrics.heldout_style_spearman_by_label": [0.4, 0.4, 0.4, 0.4]})
    table = summarise(runs_frame(searched))
    rows = {(r["estimator"], r["calibration grid"]): r for _, r in table.iterrows()}
    assert set(rows) == {("likelihood", "2 points, 0..1"), ("between_takes", "2 points, 0..1"),
                         ("between_takes", "3 points, 0..1")}
    assert rows[("likelihood", "2 points, 0..1")]["Spearman held-out θ̂ vs measured"] == "0.40 (0.30 to 0.50)"
    assert rows[("between_takes", "3 points, 0..1")]["Spearman by the style label alone"] == "0.40 (0.40 to 0.40)"


def test_request_blocks_count_each_fit_once_and_skip_placement_only_sweeps():
    """Requests, calibrations and ramps are the fit's: two sweeps placing the same fits differently give one row
    per fit and seed (the newest), and a sweep without requests gives none."""
    from reports.studies.style_control import _fits_once

    runs = pd.DataFrame({
        "params.structure.name": ["dtg"] * 4, "params.data.style_measure": ["speed"] * 4,
        "params.synthesis.method": ["keypose"] * 4, "params.synthesis.calibration_thetas": ["[0, 1]"] * 4,
        "params.hmm.seed": ["0", "0", "1", "1"],
        "start_time": pd.to_datetime(["2026-12-17 23:00", "2026-12-17 23:30", "2026-12-17 23:10",
                                      "2026-12-17 23:40"]),
        "metrics.calibrated_style_error": [0.1, 0.2, 0.3, np.nan],     # the last: a placement-only sweep's run
    })
    kept = _fits_once(runs)
    assert sorted(kept["metrics.calibrated_style_error"].tolist()) == [0.2, 0.3]


def test_the_per_take_block_gives_each_takes_residual_and_spread_distance_over_seeds(tmp_path):
    import json
    from types import SimpleNamespace

    from reports.studies.style_control import takes_block

    def estimates(run, hats, distances):
        rows = [{"take": f"walk_{name}_002.bvh", "dimension": "hand_height_right", "theta": theta,
                 "theta_hat": hat, "spread_distance": d}
                for (name, theta), hat, d in zip([("old", 0.34), ("tired", -0.01)], hats, distances)]
        rows.append({"take": "walk_old_002.bvh", "dimension": "speed", "theta": 0.1, "theta_hat": 0.9,
                     "spread_distance": 99.0})                       # another dimension: not this block's
        path = tmp_path / run / "style_estimates.json"
        path.parent.mkdir()
        path.write_text(json.dumps({"takes": rows}))

    estimates("a", [-0.66, 0.0], [5.0, 0.5])
    estimates("b", [-0.16, None], [13.0, 0.3])                       # tired not placeable on run b
    estimates("c", [0.5, 0.5], [1.0, 1.0])                           # read every dimension: left out
    runs = pd.DataFrame({"run_id": ["a", "b", "c"], "status": "FINISHED", "params.structure.name": "dtg",
                         "params.metrics.between_takes_directions": ["measures", "measures", "all"],
                         "params.metrics.between_takes_reading": ["linear", "linear", None]})
    data = SimpleNamespace(runs=runs, artifact=lambda run_id, path: tmp_path / run_id / path)
    lines = takes_block(data).splitlines()
    assert lines[0] == "| take | θ (measured) | θ̂ − θ dtg linear | spread distance dtg linear |"
    # sorted by measured theta; old: residuals -1.00 and -0.50 (median -0.75), distances 5 and 13
    assert lines[2] == "| tired_002 | -0.01 | 0.01 (0.01 to 0.01) | 0.40 (0.30 to 0.50) |"
    assert lines[3] == "| old_002 | 0.34 | -0.75 (-1.00 to -0.50) | 9.00 (5.00 to 13.00) |"


def test_the_reading_views_take_only_runs_that_record_a_reading_and_refuse_a_store_without_any():
    from types import SimpleNamespace

    from reports.collect import CollectError
    from reports.studies.style_control import _with_reading

    runs = pd.DataFrame({"run_id": ["old", "new", "full"],
                         "params.metrics.between_takes_reading": [None, "quadratic", "linear"],
                         "metrics.calibrated_style_error": [0.1, None, 0.02]})
    kept = _with_reading(SimpleNamespace(runs=runs, artifact=None))
    assert list(kept.runs["run_id"]) == ["new"]                        # placement-only: no requests met
    assert list(_with_reading(SimpleNamespace(runs=runs, artifact=None), synthesised=True).runs["run_id"]) == ["full"]
    with pytest.raises(CollectError, match="metrics.between_takes_reading"):
        _with_reading(SimpleNamespace(runs=runs.iloc[:1], artifact=None))
    with pytest.raises(CollectError):
        _with_reading(SimpleNamespace(runs=pd.DataFrame({"run_id": ["x"]}), artifact=None))
