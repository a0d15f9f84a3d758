"""Gait measures over a long look (issue 21 item 3), each on motion that really has the defect and
on captures that do not.

Defects are edits of real takes or of the walker whose effect is known in closed form
(tests/support/gait_defects.py): a heading that integrates a constant bias, a swing that drops
its apex height in one frame, a body lowered into the floor, a frozen mid-stride pose translated
forward, footprints on the wrong sides.  The captures' figures quoted are measured on the shared
Bandai takes (docs/gait.md).
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.metrics.gait import (ankle_smoothness, cadence, floor_penetration, lateral_crossing_share, motion_gait,
                               path_turning, stride_rates, swing_clearances, vertical_derivatives)
from sdtg.metrics.gait_reference import STRIDE_RATE_MARGIN, compare_gait, fit_gait_reference, grid_gait
from sdtg.motion.walker import ANKLE_HEIGHT, FOOT_LIFT, generate_walk
from tests.support.gait_defects import crossed_walker, curved, dropped_swings, glide, joint_positions, sunk

NORMAL = "dataset-1_walk_normal_001.bvh"
#: Takes of four styles (a plain walk, a catwalk, a slow one, a fast one).
TAKES = [NORMAL, "dataset-1_walk_feminine_001.bvh", "dataset-1_walk_sad_001.bvh", "dataset-1_walk_angry_001.bvh"]


@pytest.fixture(scope="module")
def walk():
    return generate_walk(n_frames=300)


# -- the path -----------------------------------------------------------------------------------

def test_a_straight_line_and_a_circle_turn_as_their_geometry_says():
    """Closed forms: a straight line at 1.2 m/s turns 0 and is straight (1); a circle of radius r walked
    at v turns 1/r rad per metre, counter-clockwise seen from above (+), and its straightness is
    chord / arc."""
    fps, T = 30.0, 301
    t = np.arange(T) / fps
    line = np.column_stack([0.3 * np.ones(T), np.full(T, 90.0), 120.0 * t])          # cm, along +Z
    out = path_turning(line, fps, "cm")
    assert out["heading_change_deg"] == pytest.approx(0.0, abs=1e-9)
    assert out["straightness"] == pytest.approx(1.0)
    assert out["net_speed_m_s"] == pytest.approx(1.2)
    r, v = 20.0, 1.2                                                                     # m, m/s
    a = v * t / r
    circle = np.column_stack([r * (1 - np.cos(a)), np.zeros(T), r * np.sin(a)])         # from +Z toward +X
    out = path_turning(circle, fps, "m", period_s=1.0)
    assert out["heading_change_deg_per_m"] == pytest.approx(np.degrees(1 / r), rel=1e-3)
    assert out["heading_change_deg"] > 0
    arc = a[-1]
    assert out["straightness"] == pytest.approx(2 * np.sin(arc / 2) / arc, rel=1e-4)


def test_a_sway_of_one_cycle_leaves_the_heading_alone():
    """A root that sways 5 cm either side once per 1.1 s cycle, walking straight: averaged over the
    cycle the path is straight, so it turns 0 (to round-off), while its instantaneous direction swings
    by 2 atan(2 pi A / (v P)) = 27 degrees every cycle."""
    fps, period = 30.0, 1.1
    t = np.arange(331) / fps
    sway = np.column_stack([0.05 * np.sin(2 * np.pi * t / period), np.zeros_like(t), 1.2 * t])
    out = path_turning(sway, fps, "m", period_s=period)
    assert out["heading_change_deg_per_10m"] < 0.5


def test_a_walk_whose_heading_integrates_a_bias_turns_by_it(walk):
    """The walker (straight: 0 deg/10 m) turned by 3 deg per metre walked reads 30 deg per 10 m; the
    turning sign follows the bias."""
    assert motion_gait(walk)["heading_change_deg_per_10m"] < 0.5
    for bias in (3.0, -3.0):
        g = motion_gait(curved(walk, bias))
        assert g["heading_change_deg_per_10m"] == pytest.approx(10 * abs(bias), rel=0.05)
        assert np.sign(g["heading_change_deg"]) == np.sign(bias)
        assert g["straightness"] < motion_gait(walk)["straightness"]


@pytest.mark.shared_data
def test_real_takes_walk_straight_and_a_biased_one_curves(bandai):
    """The shared takes turn at most 7.6 deg per 10 m (docs/gait.md); normal_001 with 2 deg per metre
    added reads 20 deg per 10 m, give or take its own turning."""
    for name in TAKES:
        assert motion_gait(bandai[name])["heading_change_deg_per_10m"] < 8.0, name
    own = motion_gait(bandai[NORMAL])["heading_change_deg_per_10m"]
    bent = motion_gait(curved(bandai[NORMAL], 2.0))["heading_change_deg_per_10m"]
    assert abs(bent - 20.0) <= own + 1.0


# -- the ankles' smoothness -------------------------------------------------------------------------

def test_a_one_frame_drop_reads_its_closed_form_acceleration():
    """A height flat at h, a drop of d in one frame, flat again: second differences -d and +d times
    fps^2 and no more; third differences reach 2 d fps^3."""
    fps, d = 33.3, 0.10
    h = np.r_[np.full(10, 0.25), np.full(10, 0.25 - d)]
    a, j = vertical_derivatives(h, fps, "m")
    assert np.abs(a).max() == pytest.approx(d * fps ** 2)
    assert np.count_nonzero(np.abs(a) > 1e-9) == 2
    assert np.abs(j).max() == pytest.approx(2 * d * fps ** 3)
    s = ankle_smoothness(np.column_stack([h, np.full_like(h, 0.1)]) * 100, fps, "cm")
    assert s["accel_peak_m_s2"] == pytest.approx(d * fps ** 2)


def test_a_sine_swing_reads_its_amplitude_times_omega_squared():
    """h = A sin(w t): peak |a| = A w^2 (finite differences at 120 fps: within 0.1 %)."""
    fps, A, w = 120.0, 0.06, 2 * np.pi * 0.9
    h = A * np.sin(w * np.arange(600) / fps)
    assert ankle_smoothness(h, fps, "m")["accel_peak_m_s2"] == pytest.approx(A * w ** 2, rel=1e-3)


@pytest.mark.shared_data
def test_a_swing_that_drops_in_one_frame_stomps_and_the_capture_does_not(bandai):
    """normal_001's left swings held at their apex and landed in one frame: peak vertical ankle
    acceleration at least the drop times fps^2 (about 13 cm at 30 fps: > 100 m/s^2), 5x and more the
    capture's own (which, like every shared take, peaks at 9-24 m/s^2)."""
    take = bandai[NORMAL]
    own = motion_gait(take)["ankle_accel_peak_m_s2"]
    assert 9.0 < own < 24.0
    stomp, drop = dropped_swings(take)
    assert drop > 0.1
    peak = motion_gait(stomp)["ankle_accel_peak_m_s2"]
    assert peak >= drop * take.fps ** 2 * (1 - 1e-9)
    assert peak > 5 * own


# -- the floor ----------------------------------------------------------------------------------

def test_penetration_counts_frames_beyond_the_threshold_and_the_deepest():
    """Two ankles over 10 frames, floor 10 cm: the left sinks 0.5 cm in frames 2-3 (not counted) and
    2.5 cm in frames 6-7, the right 1.2 cm in frame 7: share 2/10, depth 2.5 cm."""
    h = np.full((10, 2), 10.0)
    h[2:4, 0] = 9.5
    h[6:8, 0] = 7.5
    h[7, 1] = 8.8
    out = floor_penetration(h, [10.0, 10.0], "cm")
    assert out["share"] == pytest.approx(0.2)
    assert out["depth_cm"] == pytest.approx(2.5)
    assert out["share_per_foot"].tolist() == pytest.approx([0.2, 0.1])
    assert floor_penetration(h, 7.0, "cm")["depth_cm"] == 0.0


@pytest.mark.shared_data
def test_a_body_pushed_under_the_floor_sinks_and_the_captures_do_not(bandai):
    """Against the captures' own floor a take has no frame 1 cm below it; lowered 3 cm in its middle
    third (sinking and rising over 10 frames), nearly every frame at full depth has an ankle within
    2 cm of the floor, so about a third of the frames, less the ramps, sink, 3 cm deep."""
    take = bandai[NORMAL]
    ref = fit_gait_reference([bandai[n] for n in TAKES])
    assert compare_gait(take, ref)["floor_penetration_share"] == 0.0
    T = take.n_frames
    low = compare_gait(sunk(take, 3.0, T // 3, 2 * T // 3, ramp=10), ref)
    third = (2 * T // 3 - T // 3) / T
    assert third - 20 / T <= low["floor_penetration_share"] <= third
    assert low["floor_penetration_depth_cm"] == pytest.approx(3.0, abs=0.1)


# -- swings and steps -----------------------------------------------------------------------------

def test_swing_clearance_is_each_swing_peak_above_the_floor():
    """Two feet: the left swings twice (peaks 12 and 9 above a floor of 7), the right never lands (it
    reads its peak over the clip)."""
    h = np.full((20, 2), 7.0)
    h[4:8, 0] = [10, 19, 15, 8]
    h[12:16, 0] = [9, 16, 12, 8]
    h[:, 1] = 7.0 + np.linspace(0, 4, 20)
    c = np.zeros((20, 2), bool)
    c[:4, 0] = c[8:12, 0] = c[16:, 0] = True
    left, right = swing_clearances(h, c, "cm", floor=[7.0, 7.0])
    assert left.tolist() == pytest.approx([0.12, 0.09])
    assert right.tolist() == pytest.approx([0.04])


def test_stride_rates_come_from_landings():
    """Landings every 30 frames at 30 fps: 1 stride per second; a foot that lands once in 4 s: 0.25;
    never: 0.  Cadence sums the feet."""
    c = np.zeros((121, 3), bool)
    for k in (10, 40, 70, 100):
        c[k:k + 12, 0] = True
    c[50:60, 1] = True
    assert stride_rates(c, 30.0).tolist() == pytest.approx([1.0, 0.25, 0.0])
    assert cadence(c, 30.0) == pytest.approx(1.25)


def test_the_walker_steps_at_its_cadence_and_lifts_its_feet(walk):
    """The walker at 1.2 m/s with 1.3 m strides lands each foot 1.2/1.3 times a second and lifts its
    ankle FOOT_LIFT = 12 cm above its floor in every swing."""
    from sdtg.motion.walker import WalkStyle

    g = motion_gait(walk)
    s = WalkStyle()
    assert g["stride_rate_hz"].tolist() == pytest.approx([s.speed / s.stride_length] * 2, rel=0.03)
    assert g["cadence_steps_per_s"] == pytest.approx(2 * s.speed / s.stride_length, rel=0.03)
    for swings in g["swing_clearance_m"]:
        assert swings * 100 == pytest.approx(np.full(len(swings), FOOT_LIFT), abs=0.05)
    assert joint_positions(walk, "l_foot")[:, 1].min() == pytest.approx(ANKLE_HEIGHT, abs=1e-6)


@pytest.mark.shared_data
def test_a_glide_does_not_step_and_the_captures_do(bandai):
    """A frozen mid-stride pose of normal_001 translated at 0.5 m/s for 10 s lands neither foot
    (stride rate 0: steps = 0) and its swing foot never clears the floor more than it did in that
    frame; the takes themselves step within their range."""
    take = bandai[NORMAL]
    ref = fit_gait_reference([bandai[n] for n in TAKES])
    for name in TAKES:
        assert compare_gait(bandai[name], ref)["steps"] == 1.0, name
    lo, hi = ref.stride_rate_hz
    assert 0.5 < lo < hi < 1.4                                   # the takes' strides per second
    left_y = joint_positions(take, "l_foot")[:, 1]
    mid = int(np.argmax(left_y[:60]))                            # the left foot's first swing apex
    g = compare_gait(glide(take, mid, 0.5, n_frames=300), ref)
    assert g["steps"] == 0.0 and g["stride_rate_hz"] == [0.0, 0.0] and g["cadence_steps_per_s"] == 0.0
    assert g["net_speed_m_s"] == pytest.approx(0.5, rel=1e-9)
    assert g["swing_clearance_ratio"] < 0.1


def test_a_shuffle_faster_than_the_captures_range_does_not_step(walk):
    """The walker sped up 4x in time (same poses, a quarter of the frame time) strides 3.7 times a
    second, beyond STRIDE_RATE_MARGIN x its own 0.92."""
    from sdtg.motion.motion import Motion

    ref = fit_gait_reference([walk])
    fast = Motion(walk.skeleton, walk.frame_time / 4, walk.rotations, walk.translations, walk.unit)
    g = compare_gait(fast, ref)
    assert g["stride_rate_hz"][0] > STRIDE_RATE_MARGIN * ref.stride_rate_hz[1]
    assert g["steps"] == 0.0
    assert compare_gait(walk, ref)["steps"] == 1.0


# -- crossing ---------------------------------------------------------------------------------------

def test_crossed_feet_cross_in_every_frame_and_the_walker_never(walk, monkeypatch):
    crossed = crossed_walker(monkeypatch)
    assert motion_gait(crossed)["lateral_crossing_share"] == 1.0
    assert motion_gait(walk)["lateral_crossing_share"] == 0.0


def test_crossing_is_judged_in_the_body_frame():
    """The same crossed stance seen walking along +Z and along -X (turned 90 degrees) reads the same."""
    T = 5
    la, ra = np.tile([-0.05, 0.1, 0.0], (T, 1)), np.tile([0.05, 0.1, 0.3], (T, 1))
    lh, rh = np.tile([0.1, 0.9, 0.1], (T, 1)), np.tile([-0.1, 0.9, 0.1], (T, 1))
    assert lateral_crossing_share(la, ra, lh, rh) == 1.0
    turn = np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])
    assert lateral_crossing_share(*(x @ turn.T for x in (la, ra, lh, rh))) == 1.0
    assert lateral_crossing_share(ra, la, lh, rh) == 0.0


@pytest.mark.shared_data
def test_real_takes_cross_their_feet_only_as_much_as_their_style(bandai):
    """normal_001 crosses in about 1 % of its frames; the catwalk of feminine_001 puts one foot in front
    of the other and crosses in most (72 %: crossing is a style, compared with the captures')."""
    assert motion_gait(bandai[NORMAL])["lateral_crossing_share"] < 0.02
    assert motion_gait(bandai["dataset-1_walk_feminine_001.bvh"])["lateral_crossing_share"] > 0.5


# -- against the captures ---------------------------------------------------------------------------

def test_ratios_to_a_still_capture_are_refused_with_a_reason(walk):
    """A glide of the walker against the walker: the captures' figures are real, so the ratios are;
    a reference whose swing clearance is 0 (its feet never lift) refuses the clearance ratio."""
    ref = fit_gait_reference([walk])
    g = compare_gait(walk, ref, target_speed_m_s=1.2)
    assert g["ankle_accel_peak_ratio"] == pytest.approx(1.0) and g["swing_clearance_ratio"] == pytest.approx(1.0)
    assert g["net_speed_relative_error"] == pytest.approx(0.0, abs=0.01) and g["refused"] == []
    still = fit_gait_reference([glide(walk, 0, 0.0)])
    g = compare_gait(walk, still)
    assert np.isnan(g["swing_clearance_ratio"]) and np.isnan(g["ankle_accel_peak_ratio"])
    assert any(r.startswith("swing_clearance_cm: the captures' figure 0 cm is below 1 cm") for r in g["refused"])


def test_grid_gait_compares_each_motion_with_one_reference(walk):
    slow = generate_walk({"speed": 0.8, "stride_length": 0.9}, n_frames=300)
    per, ref = grid_gait([walk, slow], [walk], target_speeds=[1.2, 1.2])
    assert [p["net_speed_relative_error"] for p in per] == pytest.approx([0.0, 1 / 3], abs=0.01)
    assert ref.train_metrics()["swing_clearance_cm_train"] == pytest.approx(FOOT_LIFT, abs=0.05)
    with pytest.raises(ValueError, match="2 motions"):
        grid_gait([walk, slow], [walk], target_speeds=[1.2])
    with pytest.raises(ValueError, match="Motion.to_unit"):
        compare_gait(walk.to_unit("m"), ref)
