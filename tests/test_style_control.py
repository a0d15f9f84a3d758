"""sdtg.metrics.style_control: the style measures of a synthesis along a theta grid.

Closed forms on made-up numbers (the linear targets and their errors), and the procedural
walker's known knobs (its speed and arm raise) for the measures taken on motion.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sdtg.metrics.style_control import (interpolation_test, reproduction_test, speed_test, style_measure,
                                        walker_truth_comparison)
from sdtg.motion.motion import Motion
from sdtg.motion.walker import generate_walk


def _shifted(motion: Motion, dy_cm: float) -> Motion:
    """The motion raised by ``dy_cm`` (every joint moves up by that much)."""
    tr = motion.translations.copy()
    tr[:, 0, 1] += dy_cm
    return Motion(motion.skeleton, motion.frame_time, motion.rotations, tr, motion.unit)


@pytest.mark.parametrize("speed", [1.0, 1.2, 1.4])
def test_speed_measure_is_the_walker_speed_knob(speed):
    # the walker advances 100 * speed cm per second; its hip sway ends where it began to 1e-5
    assert style_measure("speed", generate_walk({"speed": speed})) == pytest.approx(speed, rel=1e-5)


def test_style_measure_is_nan_for_a_motion_too_short_to_have_footfalls():
    walk = generate_walk()
    assert style_measure("stride_length", walk) == pytest.approx(1.3, rel=1e-9)   # the knob
    assert math.isnan(style_measure("stride_length", walk.slice(0, 2)))
    with pytest.raises(KeyError, match="hand_height_right"):                       # lists the known ones
        style_measure("height_of_the_moon", walk)


def test_interpolation_test_against_the_line_through_the_end_means():
    # two takes at theta 0 (measures 2.0, 2.2: end mean 2.1) and one at theta 1 (4.0)
    train_theta, train_measure = np.array([[0.0], [0.0], [1.0]]), [2.0, 2.2, 4.0]
    grid = np.array([[0.0], [0.5], [1.0]])
    y = [2.1, 3.25, 4.0]
    t = interpolation_test(grid, y, train_theta, train_measure)
    target = np.array([2.1, 3.05, 4.0])
    np.testing.assert_allclose(t.target, target, rtol=1e-12)
    assert t.train_theta == (0.0, 1.0) and t.train_measure == pytest.approx((2.1, 4.0), rel=1e-12)
    m = t.as_metrics()
    assert m["interp_mae"] == pytest.approx(0.2 / 3, rel=1e-9)
    assert m["interp_max_error"] == pytest.approx(0.2, rel=1e-9)
    assert m["interp_relative_error"] == pytest.approx(0.2 / 3 / 1.9, rel=1e-9)
    r2 = 1 - 0.2 ** 2 / np.sum((target - target.mean()) ** 2)
    assert m["interp_r2"] == pytest.approx(r2, rel=1e-9)
    assert m["interp_monotone"] == 1.0 and m["interp_spearman"] == pytest.approx(1.0)


def test_interpolation_test_has_no_line_to_test_without_two_ends_or_with_a_nan():
    grid = np.array([0.0, 1.0])
    assert interpolation_test(grid, [1.0, 2.0], np.array([0.5, 0.5]), [1.0, 1.0]) is None      # one theta
    assert interpolation_test(grid, [1.0, math.nan], np.array([0.0, 1.0]), [1.0, 2.0]) is None
    assert interpolation_test(grid, [1.0, 2.0], np.array([0.0, 1.0]), [1.0, math.nan]) is None
    two_styles = np.array([[0.0, 0.0], [1.0, 1.0]])
    assert interpolation_test(two_styles, [1.0, 2.0], two_styles, [1.0, 2.0]) is None
    # a grid of one synthesis (the studies' synthesis.thetas=[0.5]) has no accuracy to report; it
    # used to raise and cost the run every later metric
    assert interpolation_test([0.5], [1.5], np.array([0.0, 1.0]), [1.0, 2.0]) is None
    assert interpolation_test([0.5, 1.0], [1.5, 2.0], np.array([0.0, 1.0]), [1.0, 2.0]) is not None


def test_speed_test_closed_form():
    t = speed_test([0.0, 0.5, 1.0], [1.0, 1.4, 2.0], np.array([0.0, 1.0]), [1.0, 2.0])
    np.testing.assert_allclose(t.target, [1.0, 1.5, 2.0], rtol=1e-12)
    assert t.as_metrics()["speed_relative_error"] == pytest.approx(0.1 / 1.5, rel=1e-12)
    assert speed_test([0.0, 1.0], [1.0, math.nan], np.array([0.0, 1.0]), [1.0, 2.0]).as_metrics() == {}


def test_speed_test_on_walker_walks_at_known_speeds():
    """Takes at 1.0 m/s (theta 0) and 1.4 m/s (theta 1); the walks at 1.0, 1.2, 1.4 m/s are
    exactly on the line: target 1.2 m/s in the middle, relative error only the measure's 1e-5."""
    speeds = [style_measure("speed", generate_walk({"speed": v})) for v in (1.0, 1.2, 1.4)]
    t = speed_test([0.0, 0.5, 1.0], speeds, np.array([[0.0], [1.0]]), [speeds[0], speeds[2]])
    assert t.target[1] == pytest.approx(1.2, rel=1e-5)
    assert t.as_metrics()["speed_relative_error"] < 1e-5


@pytest.fixture(scope="module")
def arm_walks():
    """Walker walks at arm_raise 0, 0.25, 0.5, 1 (noise-free, 80 frames)."""
    return {a: generate_walk({"arm_raise": a}, n_frames=80) for a in (0.0, 0.25, 0.5, 1.0)}


def test_reproduction_of_the_training_walks_by_themselves_is_exact(arm_walks):
    train = [arm_walks[0.0], arm_walks[1.0]]
    measure = [style_measure("hand_height_right", m) for m in train]
    grid = np.array([0.0, 0.5, 1.0])
    synth = [arm_walks[0.0], arm_walks[0.5], arm_walks[1.0]]
    r = reproduction_test(grid, synth, np.array([0.0, 1.0]), measure, train, "hand_height_right")
    assert r["reproduce_style_error"] == 0.0 and r["reproduce_dtw_mpjpe_cm"] == 0.0
    assert r["reproduce_dtw_ratio"] == 0.0                 # own take at distance 0, the other end's farther
    # a grid without the training ends has nothing to reproduce
    assert reproduction_test(np.array([0.5]), [arm_walks[0.5]], np.array([0.0, 1.0]), measure, train,
                             "hand_height_right") == {}


def test_reproduction_error_is_a_fraction_of_the_ends_span(arm_walks):
    """The synthesis at theta 0 is the arm_raise 0.25 walk: its hand-height error is
    (h(0.25) - h(0)) / (h(1) - h(0)) of the span; at theta 1 it is exact."""
    h = {a: style_measure("hand_height_right", m) for a, m in arm_walks.items()}
    train = [arm_walks[0.0], arm_walks[1.0]]
    r = reproduction_test(np.array([0.0, 1.0]), [arm_walks[0.25], arm_walks[1.0]], np.array([0.0, 1.0]),
                          [h[0.0], h[1.0]], train, "hand_height_right")
    assert r["reproduce_style_error"] == pytest.approx((h[0.25] - h[0.0]) / (h[1.0] - h[0.0]), rel=1e-12)
    assert 0 < r["reproduce_dtw_ratio"] < 1                # the 0.25 walk is still nearer 0 than 1


def test_walker_truth_comparison_of_a_raised_copy(arm_walks):
    """Raising every joint by 3 cm: the root-relative DTW error is 3 cm exactly (vertical offsets
    are not removed), and the hand height above the hips is unchanged."""
    truths = [arm_walks[0.0], arm_walks[1.0]]
    synth = [_shifted(m, 3.0) for m in truths]
    measure = [style_measure("hand_height_right", m) for m in synth]
    metrics, truth_measure = walker_truth_comparison(synth, truths, measure, "hand_height_right")
    assert metrics["walker_mpjpe_cm"] == pytest.approx(3.0, rel=1e-9)
    assert metrics["walker_style_mae"] == pytest.approx(0.0, abs=1e-12)
    assert truth_measure == pytest.approx(measure, abs=1e-12)
    # a NaN measure leaves the style error out, the pose error stays
    metrics, _ = walker_truth_comparison(synth, truths, [math.nan, measure[1]], "hand_height_right")
    assert "walker_style_mae" not in metrics and metrics["walker_mpjpe_cm"] == pytest.approx(3.0, rel=1e-9)
