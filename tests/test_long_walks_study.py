"""The study view ``long_walks`` (reports.studies.long_walks): issue 21's table from logged (run, theta) figures.

Constructed runs as :func:`reports.studies.runs.collect_study` gives them (params, metrics per
theta): the cells are checked against medians, worst values and shares counted here by hand.
"""
from __future__ import annotations

import types

import numpy as np
import pandas as pd
import pytest

from reports.studies import views
from reports.studies.long_walks import synthesis_label, theta_frame

MLPG = {"params.synthesis.method": "mlpg", "params.synthesis.planted_feet": "True",
        "params.synthesis.accelerations": "True", "params.synthesis.floor": "True"}
GOOD = {"heading_change_deg_per_10m": 2.0, "net_speed_relative_error": 0.05, "ankle_accel_peak_ratio": 1.0,
        "ankle_accel_p95_ratio": 1.0, "floor_penetration_share": 0.0, "swing_clearance_ratio": 0.9, "steps": 1.0,
        "floor_penetration_depth_cm": 0.1, "ankle_jerk_p95_ratio": 1.0}


def _run(run_id, per_theta, implausible, slide=(0.6, 2.0), n_states=4, label="bandai"):
    row = {"run_id": run_id, "crashed": False, "ok": True, "label": "dtg", "params.hmm.n_states": str(n_states),
           "params.data.label": label, "params.data.pair_label": "a+b", "metrics.implausible_thetas": implausible,
           "metrics.median_contact_speed_cm_s_synth": slide[0], "metrics.median_contact_speed_cm_s_train": slide[1],
           **MLPG}
    for theta, changes in per_theta.items():
        for k, v in {**GOOD, **changes}.items():
            row[f"metrics.{k}/{theta}"] = v
    return row


@pytest.fixture()
def runs():
    return pd.DataFrame([
        # run a: theta 0 curves (12 deg / 10 m), theta 1 meets every bound
        _run("a", {"0.0": {"heading_change_deg_per_10m": 12.0}, "1.0": {}}, implausible=0),
        # run b: theta 0 stomps (peak 3x), theta 1 glides (steps 0, clearance 0.2) and is flagged once
        _run("b", {"0.0": {"ankle_accel_peak_ratio": 3.0}, "1.0": {"steps": 0.0, "swing_clearance_ratio": 0.2}},
             implausible=1, slide=(4.0, 2.0)),
        # run c: glides at both thetas, flagged at neither; its captures' contact feet never move (refused)
        _run("c", {"0.0": {"steps": 0.0}, "1.0": {"steps": 0.0}}, implausible=0, slide=(0.5, 1e-13)),
    ])


def _row(runs):
    table, keypose = views.study("long_walks").tables(types.SimpleNamespace(runs=runs))
    assert table.name == "summary" and keypose.name == "keypose" and keypose.rows == []   # mlpg runs only
    (row,) = table.rows
    return dict(zip(table.header, row))


def test_cells_are_median_worst_and_share_within_the_bound(runs):
    row = _row(runs)
    assert row["runs"] == "3" and row["N"] == "4" and row["synthesis"] == "mlpg + planted + accelerations + floor"
    # heading over 6 (run, theta): five at 2, one at 12 -> median 2, worst 12, 5 of 6 within 10
    assert row["heading deg/10 m"] == f"2 [12] {100 * 5 / 6:.0f}%"
    peak = np.array([1, 1, 3, 1, 1, 1.0])
    assert row["ankle accel peak / captures'"] == f"{np.median(peak):.3g} [3] {100 * 5 / 6:.0f}%"
    # clearance: worst is the smallest; one of six under 0.6
    assert row["swing clearance / captures'"] == f"0.9 [0.2] {100 * 5 / 6:.0f}%"
    assert row["steps"] == f"{np.median([1, 1, 1, 0, 0, 0]):.3g} [0] {100 * 3 / 6:.0f}%"
    # every bound at once: only a at theta 1 (a@0 curves, b@0 stomps, b@1 and c glide) -> 1 of 6
    assert row["every bound"] == f"{100 / 6:.0f}%"


def test_slide_ratio_is_per_run_and_refused_against_still_captures(runs):
    row = _row(runs)
    # a: 0.3, b: 2.0, c: refused (captures' 1e-13 cm/s) -> median 1.15, worst 2, 1 of 2 within 1.5x
    assert row["contact-foot speed / captures' (<= 1.5x, per run)"] == "1.15 [2] 50%"


def test_gliding_thetas_the_plausibility_flags_do_not_cover_are_counted(runs):
    row = _row(runs)
    # three gliding (run, theta): b's one is covered by its one implausible theta, c's two are not
    assert row["gliding (run, theta) / unflagged"] == "3 / 2"
    assert row["implausible thetas"] == "1 of 6"


def test_rows_split_by_data_and_n_and_refused_ratios_are_not_counted_as_met(runs):
    other = pd.DataFrame([_run("d", {"0.0": {"ankle_accel_p95_ratio": float("nan")}}, implausible=0, n_states=8,
                               label="cmu_like")])
    df = theta_frame(pd.concat([runs, other], ignore_index=True))
    assert sorted(set(zip(df["data"], df["N"]))) == [("bandai", 4), ("cmu_like", 8)]
    table, _ = views.study("long_walks").tables(types.SimpleNamespace(runs=pd.concat([runs, other])))
    cmu = dict(zip(table.header, next(r for r in table.rows if r[0] == "cmu_like")))
    assert cmu["ankle accel p95 / captures'"] == "-" and cmu["every bound"] == "0%"


def test_synthesis_labels_name_the_method_and_its_side_terms():
    assert synthesis_label({"synthesis.method": "keypose", "synthesis.keypose_phase_bins": "0"}) == \
        "keypose (state means)"
    assert synthesis_label({"synthesis.method": "keypose", "synthesis.keypose_phase_bins": "3"}) == \
        "keypose + 3 key poses per state"
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.planted_feet": "True",
                            "synthesis.accelerations": "False", "synthesis.floor": "False"}) == \
        "mlpg + planted (no side terms)"
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.planted_feet": "True", "synthesis.accelerations": "True",
                            "synthesis.floor": "True", "synthesis.mean_phase_bins": "3"}) == \
        "mlpg + planted + accelerations + floor + 3 means per state"
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.planted_feet": "True", "synthesis.floor": "True",
                            "synthesis.heading_hold": "True"}) == "mlpg + planted + floor + heading hold"
    assert synthesis_label({"synthesis.method": "keypose", "synthesis.heading_hold": "True"}) == \
        "keypose (state means) + heading hold"
    # issue 21's landings: contacts by style, phase means from whole passes, the jump chain's cycle
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.planted_feet": "True", "synthesis.planted_by_style": "True",
                            "synthesis.floor": "True", "synthesis.mean_phase_bins": "3",
                            "synthesis.mean_phase_interpolate": "True", "synthesis.mean_phase_passes": "True",
                            "synthesis.heading_hold": "True", "synthesis.cycle": "jump"}) == \
        "mlpg + planted by style + floor + 3 means per state (lines, passes) + heading hold + jump cycle"
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.planted_feet": "False",
                            "synthesis.planted_by_style": "True", "synthesis.cycle": "mean"}) == "mlpg (no side terms)"
    assert synthesis_label({"synthesis.method": "keypose", "synthesis.keypose_phase_bins": "3",
                            "synthesis.keypose_tangents": "spline"}) == "keypose + 3 key poses per state + spline tangents"
    assert synthesis_label({"synthesis.method": "keypose", "synthesis.keypose_phase_bins": "3",
                            "synthesis.keypose_phase_context": "True", "synthesis.keypose_min_key_frames": "2.5"}) == \
        "keypose + 3 key poses per state per visit >= 2.5 frames apart"
    # keypose with planted feet (pinned by IK after the curve), its height and blend named
    assert synthesis_label({"synthesis.method": "keypose", "synthesis.keypose_phase_bins": "3",
                            "synthesis.planted_feet": "True", "synthesis.floor": "True",
                            "synthesis.keypose_planted_blend": "swing", "synthesis.heading_hold": "True"}) == \
        "keypose + 3 key poses per state + planted by IK (at the contact height) + heading hold"
    assert synthesis_label({"synthesis.method": "keypose", "synthesis.planted_feet": "True", "synthesis.floor": "False",
                            "synthesis.keypose_planted_blend": "fade", "synthesis.keypose_planted_blend_frames": "4",
                            "synthesis.keypose_planted_anchor": "mean"}) == \
        "keypose (state means) + planted by IK (own heights, faded over 4 frames, mean anchor)"
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.mean_phase_bins": "3",
                            "synthesis.mean_phase_interpolate": "True", "synthesis.mean_phase_context": "True"}) == \
        "mlpg + 3 means per state (lines) per visit"
    # issue 21 at N = 16: the least frames per part of a hold; 0 (the old behaviour) is not named
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.planted_feet": "True", "synthesis.floor": "True",
                            "synthesis.cycle": "jump", "synthesis.min_part_frames": "2"}) == \
        "mlpg + planted + floor + jump cycle + parts >= 2 frames"
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.min_part_frames": "3",
                            "synthesis.planted_min_part_frames": "0"}) == "mlpg (no side terms) + parts >= 3 frames (contacts 0)"
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.floor": "True",
                            "synthesis.min_part_frames": "0"}) == "mlpg + floor"


def test_a_run_of_older_code_without_the_phase_params_is_labelled_without_them():
    # a store's frame holds NaN where an older run never logged a param (issue 21's stores mix code versions)
    nan = float("nan")
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.planted_feet": "True", "synthesis.floor": "True",
                            "synthesis.mean_phase_bins": nan}) == "mlpg + planted + floor"
    assert synthesis_label({"synthesis.method": "keypose", "synthesis.keypose_phase_bins": nan}) == \
        "keypose (state means)"


def test_the_keypose_table_holds_the_keypose_rows_alone(runs):
    kp = _run("k", {"0.0": {}}, implausible=0)
    kp.update({"params.synthesis.method": "keypose", "params.synthesis.keypose_phase_bins": "3",
               "params.synthesis.planted_feet": "True", "params.synthesis.floor": "True"})
    summary, keypose = views.study("long_walks").tables(types.SimpleNamespace(runs=pd.concat([runs, pd.DataFrame([kp])])))
    assert len(summary.rows) == 2 and summary.header == keypose.header
    (row,) = keypose.rows
    assert row[3] == "keypose + 3 key poses per state + planted by IK (at the contact height)" and row[4] == "1"
