"""Plausibility uses the gait measures (issue 21 item 4): a gliding, stomping, sinking or curving
synthesis is implausible, with its reason; real takes of the trained styles are not."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from sdtg.metrics.gait_reference import compare_gait, fit_gait_reference
from sdtg.metrics.motion_quality import grid_plausibility
from sdtg.metrics.plausibility import (MAX_ANKLE_ACCEL_P95_RATIO, MAX_ANKLE_ACCEL_PEAK_RATIO,
                                       MAX_FLOOR_PENETRATION_SHARE, MAX_HEADING_CHANGE_DEG_PER_10M, gait_checks)
from tests.support.gait_defects import curved, dropped_swings, glide, joint_positions, sunk

NORMAL = "dataset-1_walk_normal_001.bvh"
PAIR = [NORMAL, "dataset-1_walk_musical_002.bvh"]

GOOD = {"steps": 1.0, "ankle_accel_peak_ratio": 1.0, "ankle_accel_p95_ratio": 1.0, "floor_penetration_share": 0.0,
        "floor_penetration_depth_cm": 0.0, "heading_change_deg_per_10m": 2.0, "stride_rate_hz": [0.9, 0.9]}


@pytest.mark.parametrize("edit, check, reason", [
    ({"steps": 0.0, "stride_rate_hz": [0.0, 0.0]}, "not_stepping", "[0.00, 0.00] Hz"),
    ({"ankle_accel_peak_ratio": MAX_ANKLE_ACCEL_PEAK_RATIO + 0.01}, "stomping", "ankle_accel_peak_ratio 2.01 > 2"),
    ({"ankle_accel_p95_ratio": MAX_ANKLE_ACCEL_P95_RATIO + 0.5}, "stomping", "ankle_accel_p95_ratio 3.00 > 2.5"),
    ({"floor_penetration_share": 0.2, "floor_penetration_depth_cm": 2.5}, "sinking", "in 20.0% of frames > 5%"),
    ({"heading_change_deg_per_10m": 40.0}, "curving", "40.0 deg per 10 m > 15"),
])
def test_each_gait_check_fires_beyond_its_bound_with_its_reason(edit, check, reason):
    assert gait_checks(GOOD) == []
    failed = gait_checks({**GOOD, **edit})
    assert [c for c, _ in failed] == [check] and reason in failed[0][1]


def test_at_the_bounds_and_on_refused_ratios_nothing_fires():
    at = {**GOOD, "ankle_accel_peak_ratio": MAX_ANKLE_ACCEL_PEAK_RATIO,
          "ankle_accel_p95_ratio": MAX_ANKLE_ACCEL_P95_RATIO, "floor_penetration_share": MAX_FLOOR_PENETRATION_SHARE,
          "heading_change_deg_per_10m": MAX_HEADING_CHANGE_DEG_PER_10M}
    assert gait_checks(at) == []
    assert gait_checks({**GOOD, "ankle_accel_peak_ratio": float("nan"), "heading_change_deg_per_10m": float("nan")}) == []


@pytest.mark.shared_data
def test_defective_takes_are_implausible_and_the_captures_are_not(bandai):
    """Against normal_001 + musical_002 (as captured): the takes themselves pass; normal_001 curving at
    3 deg per metre, with swings dropped in one frame, lowered 3 cm for its middle third, and a frozen
    mid-stride pose gliding at 0.5 m/s each fail exactly their check, and implausible_thetas counts 4."""
    takes = [bandai[n] for n in PAIR]
    take = takes[0]
    ref = fit_gait_reference(takes)
    T = take.n_frames
    apex = int(np.argmax(joint_positions(take, "l_foot")[:60, 1]))
    motions = [take, takes[1], curved(take, 3.0), dropped_swings(take)[0], sunk(take, 3.0, T // 3, 2 * T // 3),
               glide(take, apex, 0.5, n_frames=300)]
    gait = [compare_gait(m, ref) for m in motions]
    assert [[c for c, _ in gait_checks(g)] for g in gait] == [[], [], ["curving"], ["stomping"], ["sinking"],
                                                               ["not_stepping"]]
    metrics, checks = grid_plausibility(motions, takes, gait)
    assert metrics["implausible_thetas"] == 4.0
    assert [c["plausible"] for c in checks] == [True, True, False, False, False, False]
    assert "deg per 10 m" in checks[2]["reasons"]["curving"]
    # without the gait figures the pose checks alone pass every one of them (the defects are in the gait)
    assert grid_plausibility(motions, takes)[0]["implausible_thetas"] == 0.0


@pytest.mark.slow
@pytest.mark.shared_data
def test_bounds_sit_above_every_real_take_of_a_trained_style(bandai):
    """The measurement behind the bounds (sdtg.metrics.plausibility): for every pair of takes of two
    styles that have two takes (the training pair of a run), the other take of each style against the
    pair's reference, as the model sees them (paper19, 33.3 fps) -- 728 comparisons.  None fails a gait
    check, and the largest figures are those quoted beside the bounds."""
    from sdtg.motion.features import PoseEncoder

    names = sorted(n for n, m in bandai.items() if m.n_frames >= 60)
    enc = PoseEncoder(joints="paper19", root="heading", fps=1000 / 30).fit([bandai[n] for n in names])
    takes = dict(zip(names, enc.inverse_transform(enc.transform([bandai[n] for n in names]))))
    style = {n: n.rsplit("_", 1)[0] for n in names}
    by_style = {s: [n for n in names if style[n] == s] for s in set(style.values())}
    by_style = {s: v for s, v in by_style.items() if len(v) == 2}
    worst = {"ankle_accel_peak_ratio": 0.0, "ankle_accel_p95_ratio": 0.0, "heading_change_deg_per_10m": 0.0,
             "floor_penetration_share": 0.0}
    n = 0
    for sa, sb in itertools.combinations(sorted(by_style), 2):
        for a, b in itertools.product(by_style[sa], by_style[sb]):
            ref = fit_gait_reference([takes[a], takes[b]])
            for other in [x for x in by_style[sa] if x != a] + [x for x in by_style[sb] if x != b]:
                g = compare_gait(takes[other], ref)
                assert gait_checks(g) == [], (other, a, b, gait_checks(g))
                worst = {k: max(v, g[k]) for k, v in worst.items()}
                n += 1
    assert n == 728
    assert worst["ankle_accel_peak_ratio"] == pytest.approx(1.78, abs=0.01)
    assert worst["ankle_accel_p95_ratio"] == pytest.approx(2.33, abs=0.01)
    assert worst["heading_change_deg_per_10m"] == pytest.approx(7.6, abs=0.1)
    assert worst["floor_penetration_share"] == 0.0
