"""Style placement of held-out takes: estimates, profile flatness, "not placeable", rank correlation."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import spearmanr

from sdtg.metrics.style_placement import (MIN_PROFILE_NATS, StylePlacement, place_style, place_styles,
                                          placement_rows, placement_spearman)
from sdtg.model import StyleHMM

SIGMA = 0.5
SLOPE = 3.0
OFFSET = 10.0


def two_state_model():
    """State 0 has no style slope (W = 0, mean 0); state 1 has mean (10 + 3 theta, 10).
    Unit box: training range [0, 1], search box [-1, 2]."""
    means = np.zeros((2, 1, 2, 2))                        # (N, M, D, P + 1)
    means[1, 0, :, 1] = OFFSET
    means[1, 0, 0, 0] = SLOPE
    model = StyleHMM.from_params(np.array([0.5, 0.5]), np.array([[0.9, 0.1], [0.1, 0.9]]), np.ones((2, 1)),
                                 means, np.full((2, 1, 2), SIGMA ** 2), structure="diag")
    model.style_min_, model.style_max_ = np.zeros(1), np.ones(1)
    return model


def placement(name, theta, placeable):
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    P = theta.size
    return StylePlacement(name, theta, 0.0, np.full(P, 10.0), np.full(P, 0.1), np.zeros(P), np.zeros(P, bool),
                          np.atleast_1d(placeable), [])


def test_a_take_of_the_sloped_state_is_placed_at_the_closed_form_estimate():
    model = two_state_model()
    rng = np.random.default_rng(0)
    theta_true, T = 0.3, 80
    X = np.column_stack([OFFSET + SLOPE * theta_true + SIGMA * rng.standard_normal(T),
                         OFFSET + SIGMA * rng.standard_normal(T)])
    pl = place_style(model, X, "sloped")
    # every frame is state 1's (state 0's mean is 20 sigma away): theta_hat = mean(x0 - 10) / 3
    expected = np.mean(X[:, 0] - OFFSET) / SLOPE
    assert pl.theta_hat[0] == pytest.approx(expected, abs=1e-6)
    # the profile is the Gaussian's quadratic: range over the 21-point grid of [-1, 2] is
    # T slope^2 / (2 sigma^2) (farthest^2 - nearest^2) around theta_hat
    grid = np.linspace(-1.0, 2.0, 21)
    d = np.abs(grid - expected)
    quad = T * SLOPE ** 2 / (2 * SIGMA ** 2)
    assert pl.profile_range_nats[0] == pytest.approx(quad * (d.max() ** 2 - d.min() ** 2), rel=1e-6)
    assert pl.profile_range_per_frame[0] == pytest.approx(pl.profile_range_nats[0] / T)
    assert pl.placeable[0] and not pl.at_bound[0]
    assert pl.zero_slope_share[0] == pytest.approx(0.0, abs=1e-12)
    assert pl.reason(0) == ""


def test_a_take_absorbed_by_the_zero_slope_state_is_not_placeable():
    model = two_state_model()
    rng = np.random.default_rng(1)
    X = SIGMA * rng.standard_normal((60, 2))              # state 0's frames: theta has no say
    pl = place_style(model, X, "absorbed")
    assert not pl.placeable[0]
    assert pl.profile_range_nats[0] < 1e-6
    assert pl.zero_slope_share[0] == pytest.approx(1.0, abs=1e-9)
    rows = placement_rows([pl], [[0.8]], [[0.4]], ["speed"], to_units=[lambda t: 2 * t])
    row = rows[0]
    # reported as not placeable, not as the value the search stopped at
    assert row["theta_hat"] is None and row["theta_hat_measured"] is None
    assert row["theta_hat_search"] == pytest.approx(float(pl.theta_hat[0]))
    assert row["status"].startswith("not placeable on speed") and "zero style slope" in row["status"]
    assert row["zero_slope_share"] == pytest.approx(1.0, abs=1e-9)


def test_placement_spearman_matches_scipy_over_the_placeable_takes():
    rng = np.random.default_rng(2)
    theta = np.round(rng.random((12, 2)), 1)                 # ties on purpose
    measured = theta + 0.3 * rng.standard_normal((12, 2))
    measured[3, 0] = measured[5, 0]
    placeable = np.ones((12, 2), bool)
    placeable[[0, 7], 0] = False
    placeable[4, 1] = False
    pls = [StylePlacement(f"t{h}", theta[h], 0.0, np.ones(2), np.ones(2), np.zeros(2), np.zeros(2, bool),
                          placeable[h], []) for h in range(12)]
    rho = placement_spearman(pls, measured)
    for p in range(2):
        keep = placeable[:, p]
        assert rho[p] == pytest.approx(spearmanr(theta[keep, p], measured[keep, p]).statistic, abs=1e-12)


def test_placement_spearman_is_nan_with_too_few_placeable_takes():
    pls = [placement("a", 0.1, True), placement("b", 0.5, True), placement("c", 0.9, False)]
    assert np.isnan(placement_spearman(pls, [1.0, 2.0, 3.0])[0])
    pls[2] = placement("c", 0.9, True)
    assert placement_spearman(pls, [1.0, 2.0, 3.0])[0] == pytest.approx(1.0)
    assert placement_spearman(pls, [3.0, 2.0, 1.0])[0] == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="one value per take"):
        placement_spearman(pls, [1.0, 2.0])


@pytest.mark.slow
def test_walker_takes_are_placed_at_their_knob_and_ranked_by_measured_hand_height():
    """A DTG trained on arm_raise 0 and 1 places held-out walks at their knob (the ground truth),
    and their ranks follow the measured right-hand height exactly."""
    from sdtg.motion.features import PoseEncoder
    from sdtg.motion.styles import hand_height
    from sdtg.motion.walker import generate_walk

    fps = 1000 / 30
    walks = [generate_walk({"arm_raise": a}, n_frames=n, fps=fps, seed=s, noise=0.3)
             for a, n, s in [(0.0, 180, 0), (1.0, 160, 1)]]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    model = StyleHMM(n_states=4, n_mix=2, structure="dtg", n_iter=15, random_state=0).fit(enc.transform(walks),
                                                                                          [0.0, 1.0])
    knobs = [0.15, 0.4, 0.6, 0.85]
    held = [generate_walk({"arm_raise": k}, n_frames=120, fps=fps, seed=20 + i, noise=0.3)
            for i, k in enumerate(knobs)]
    pls = place_styles(model, enc.transform(held), [f"arm_raise {k}" for k in knobs])
    got = np.array([pl.theta_hat[0] for pl in pls])
    np.testing.assert_allclose(got, knobs, atol=0.06)
    assert all(pl.placeable[0] and pl.profile_range_nats[0] > 100 * MIN_PROFILE_NATS for pl in pls)
    assert placement_spearman(pls, [hand_height(w) for w in held])[0] == pytest.approx(1.0)
