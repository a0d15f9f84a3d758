"""StyleCalibration: a monotone map theta -> synthesised measure, and its inverse for requests in physical units."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.synthesis.calibration import StyleCalibration, measure_turnover


def test_the_inverse_of_a_known_smooth_monotone_map():
    # f(theta) = 0.3 + 0.5 tanh(2 theta): inverse theta = arctanh((m - 0.3) / 0.5) / 2
    grid = np.linspace(0.0, 1.0, 41)
    cal = StyleCalibration.fit(grid, 0.3 + 0.5 * np.tanh(2 * grid))
    for theta_true in (0.1, 0.37, 0.5, 0.83):
        target = 0.3 + 0.5 * np.tanh(2 * theta_true)
        theta, reachable = cal.theta_for([target])
        assert reachable[0]
        assert theta[0] == pytest.approx(np.arctanh((target - 0.3) / 0.5) / 2, abs=2e-4)
        assert cal.measure_at(theta)[0] == pytest.approx(target, abs=1e-12)     # exact round trip
    np.testing.assert_allclose(cal.theta_for([cal.values_[0][7]])[0], [grid[7]], atol=1e-12)


def test_a_falling_measure_is_inverted_too():
    grid = np.linspace(-0.5, 1.5, 21)
    cal = StyleCalibration.fit(grid[:, None], (1.2 - grid ** 3 / 4)[:, None])
    assert not cal.increasing_[0]
    theta, ok = cal.theta_for(1.2 - 0.9 ** 3 / 4)
    assert ok[0] and theta[0] == pytest.approx(0.9, abs=5e-3)


def test_a_violation_is_pooled_and_its_flat_stretch_answers_with_its_middle():
    # pool adjacent violators: 0.5 and 0.4 at theta 1/3 and 2/3 become their mean 0.45
    cal = StyleCalibration.fit([0.0, 1 / 3, 2 / 3, 1.0], [0.0, 0.5, 0.4, 1.0])
    np.testing.assert_allclose(cal.values_[0], [0.0, 0.45, 0.45, 1.0])
    assert cal.theta_for(0.45)[0][0] == pytest.approx(0.5)
    # between stretches: from the lower one's last knot to the upper one's first
    assert cal.theta_for(0.2)[0][0] == pytest.approx(0.2 / 0.45 * (1 / 3))
    assert cal.theta_for(0.9)[0][0] == pytest.approx(2 / 3 + (0.9 - 0.45) / 0.55 * (1 / 3))
    assert cal.theta_for(-0.5)[0][0] == 0.0
    theta, reachable = cal.theta_for(1.3)
    assert not reachable[0] and theta[0] == 1.0
    np.testing.assert_allclose(cal.reach(), [[0.0, 1.0]])


def test_a_request_beyond_a_turnover_is_answered_at_the_peak_not_where_the_synthesis_sank():
    # DTG seed 1's hand by the ML trajectory (h-hand store, calibration.json): the synthesis rises to 0.193 m
    # at theta 1 and sinks to 0.184 and 0.143 at 1.25 and 1.5; the isotonic fit pools the three to 0.173
    grid = np.array([-0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5])
    measured = np.array([-0.019, -0.061, -0.066, -0.016, 0.073, 0.155, 0.193, 0.184, 0.143])
    cal = StyleCalibration.fit(grid, measured)
    np.testing.assert_allclose(cal.values_[0][6:], (0.193 + 0.184 + 0.143) / 3)
    theta, reachable = cal.theta_for(0.212)              # 75 % of the training range: beyond the reach
    assert not reachable[0] and theta[0] == 1.0          # the peak (0.193 m: 0.05 of the range short), not 1.5
    # below the reach the same: the bottom stretch (-0.5 .. 0 pooled, the synthesis lowest at 0) answers with 0
    theta, reachable = cal.theta_for(-0.09)
    assert not reachable[0] and theta[0] == 0.0
    # falling measures mirror it: their fit's top stretch is at the low thetas
    falling = StyleCalibration.fit(grid, -measured)
    assert falling.theta_for(-0.212)[0][0] == 1.0 and falling.theta_for(0.09)[0][0] == 0.0


def test_each_dimension_is_calibrated_on_its_own_measure():
    g = np.array([(a, b) for a in np.linspace(0, 1, 5) for b in np.linspace(0, 1, 5)])
    measured = np.column_stack([1.0 + 0.5 * g[:, 0] ** 2, 0.2 - 0.1 * g[:, 1]])
    cal = StyleCalibration.fit(g, measured)
    theta, ok = cal.theta_for([1.0 + 0.5 * 0.75 ** 2, 0.2 - 0.1 * 0.25])
    assert ok.all()
    np.testing.assert_allclose(theta, [0.75, 0.25], atol=1e-12)      # both targets on the grid's knots


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="two or more distinct thetas"):
        StyleCalibration.fit([0.5, 0.5], [1.0, 2.0])
    with pytest.raises(ValueError, match="one measure per theta"):
        StyleCalibration.fit([0.0, 1.0], [1.0, 2.0, 3.0])
    cal = StyleCalibration.fit([0.0, 1.0, np.nan], [1.0, 2.0, 5.0])      # NaN rows left out
    np.testing.assert_allclose(cal.values_[0], [1.0, 2.0])
    with pytest.raises(ValueError, match="target must be 1 finite"):
        cal.theta_for([np.nan])


def _grid(values=(-0.25, 0.5, 1.25)):
    return np.array([[a, b] for a in values for b in values])


def test_a_joint_quadric_is_recovered_and_inverted_where_the_pooled_calibration_misses():
    """Measures exactly quadratic in theta with an interaction (measure 1 rises with theta_1 more at
    high theta_0): the joint fit recovers the coefficients, meets any interior request exactly, and
    the per-dimension calibration, pooling theta_0, misses it."""
    from sdtg.synthesis.calibration import JointStyleCalibration, StyleCalibration

    def truth(th):
        th = np.atleast_2d(th)
        return np.column_stack([0.5 + 1.2 * th[:, 0] + 0.1 * th[:, 1],
                                0.1 - 0.05 * th[:, 0] + 0.2 * th[:, 1] + 0.15 * th[:, 0] * th[:, 1]
                                + 0.05 * th[:, 1] ** 2])

    grid = _grid()
    joint = JointStyleCalibration.fit(grid, truth(grid), "quadratic")
    # features 1, t0, t1, t0^2, t0 t1, t1^2
    np.testing.assert_allclose(joint.coef_[:, 1], [0.1, -0.05, 0.2, 0.0, 0.15, 0.05], atol=1e-12)
    assert joint.monotone_.all()
    wanted = np.array([0.3, 0.9])
    theta, reachable = joint.theta_for(truth(wanted)[0])
    np.testing.assert_allclose(theta, wanted, atol=1e-8)
    assert reachable.all()
    pooled = StyleCalibration.fit(grid, truth(grid))
    theta_pooled, _ = pooled.theta_for(truth(wanted)[0])
    assert np.abs(truth(theta_pooled)[0, 1] - truth(wanted)[0, 1]) > 0.01       # the pooled map is off
    # a request beyond what the box reaches is answered on the box's edge, not met
    far, ok = joint.theta_for([truth([[2.0, 0.5]])[0, 0], 0.2])
    assert far[0] == pytest.approx(1.25) and not ok[0]


def test_a_plane_is_the_least_squares_plane_and_a_turning_quadric_is_not_monotone():
    from sdtg.metrics.style_axes import style_effects
    from sdtg.synthesis.calibration import JointStyleCalibration

    rng = np.random.default_rng(0)
    grid = _grid()
    measured = rng.normal(size=grid.shape)
    plane = JointStyleCalibration.fit(grid, measured, "linear")
    np.testing.assert_allclose(plane.coef_[1:].T, style_effects(grid, measured), atol=1e-12)   # the same slopes
    bowl = np.column_stack([(grid[:, 0] - 0.5) ** 2, grid[:, 1]])              # measure 0 turns at theta_0 0.5
    turning = JointStyleCalibration.fit(grid, bowl, "quadratic")
    assert turning.monotone_.tolist() == [False, True]
    with pytest.raises(ValueError, match="do not determine them"):
        JointStyleCalibration.fit(grid[:4], measured[:4], "quadratic")
    with pytest.raises(ValueError, match="kind must be one of"):
        JointStyleCalibration.fit(grid, measured, "cubic")


def test_a_grid_calibration_reads_each_measure_at_the_requested_other_dimension():
    """On a tensor grid with an interaction (the hand's rise with theta_1 grows with theta_0) and a
    bilinear truth, the grid map is exact: it meets an interior request at its theta, where the
    pooled per-dimension map misses; a non-monotone line is made monotone; a missing grid point refuses."""
    from sdtg.synthesis.calibration import GridStyleCalibration, StyleCalibration, fit_joint_calibration

    def truth(th):
        th = np.atleast_2d(th)
        return np.column_stack([0.5 + 1.2 * th[:, 0] + 0.1 * th[:, 1],
                                0.1 - 0.05 * th[:, 0] + 0.2 * th[:, 1] + 0.3 * th[:, 0] * th[:, 1]])

    grid = _grid()
    cal = GridStyleCalibration.fit(grid, truth(grid))
    assert [a.tolist() for a in cal.axes_] == [[-0.25, 0.5, 1.25]] * 2
    wanted = np.array([0.3, 0.9])
    np.testing.assert_allclose(cal.measure_at(wanted), truth(wanted)[0], atol=1e-12)      # bilinear: exact
    theta, ok = cal.theta_for(truth(wanted)[0])
    np.testing.assert_allclose(theta, wanted, atol=1e-6)
    assert ok.all()
    pooled, _ = StyleCalibration.fit(grid, truth(grid)).theta_for(truth(wanted)[0])
    assert abs(truth(pooled)[0, 1] - truth(wanted)[0, 1]) > 0.01
    # a spike along measure 0's own dimension (theta = (0.5, 0.5) at 2.5, above the 2.05 of (1.25, 0.5)) is
    # pooled with its neighbour into one level, their mean: the line is monotone
    spike = truth(grid)
    spike[(grid[:, 0] == 0.5) & (grid[:, 1] == 0.5), 0] = 2.5
    line = GridStyleCalibration.fit(grid, spike).values_[:, 1, 0]
    np.testing.assert_allclose(line, [0.25, 2.275, 2.275], atol=1e-12)
    with pytest.raises(ValueError, match="every combination"):
        GridStyleCalibration.fit(grid[1:], truth(grid[1:]))
    assert isinstance(fit_joint_calibration(grid, truth(grid), "grid"), GridStyleCalibration)
    with pytest.raises(ValueError, match="kind must be one of"):
        fit_joint_calibration(grid, truth(grid), "spline")


def test_the_turnover_is_the_largest_fall_below_the_running_peak_along_each_dimension():
    # one dimension: 0, 2, 1.5, 0.5, 3 rises to 2, falls to 0.5 (1.5 below the peak), then rises past it
    assert measure_turnover([0, 1, 2, 3, 4], [0.0, 2.0, 1.5, 0.5, 3.0])[0] == pytest.approx(1.5)
    # a falling measure turns over where it rises again: 3, 1, 2 in its own (falling) direction
    assert measure_turnover([0, 1, 2, 3], [4.0, 3.0, 1.0, 2.0])[0] == pytest.approx(1.0)
    assert measure_turnover(np.linspace(0, 1, 9), np.tanh(np.linspace(0, 1, 9)))[0] == 0.0
    # a tensor grid: measure 1 (hand) rises along theta_1 everywhere but at theta_0 = 1, where it falls by 0.4
    # after a peak of 0.6; measure 0 (speed) rises with theta_0 on every line; repeated points are averaged
    t0, t1 = np.meshgrid([0.0, 0.5, 1.0], [0.0, 0.5, 1.0], indexing="ij")
    hand = np.where(t0 == 1.0, np.array([0.0, 0.6, 0.2])[None, :].repeat(3, 0), t1)
    grid = np.column_stack([t0.ravel(), t1.ravel()])
    measured = np.column_stack([t0.ravel() + 0.1 * t1.ravel(), hand.ravel()])
    twice = np.vstack([grid, grid]), np.vstack([measured, measured])
    np.testing.assert_allclose(measure_turnover(*twice), [0.0, 0.4], atol=1e-12)
    with pytest.raises(ValueError, match="one measure per theta"):
        measure_turnover([0, 1, 2], [0.0, 1.0])
