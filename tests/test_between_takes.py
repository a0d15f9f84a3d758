"""Between-take style estimation (sdtg.model.between_takes): the spread, the closed form, and why it is needed."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.metrics.style_placement import MIN_PROFILE_NATS, place_style
from sdtg.model import StyleHMM
from sdtg.model.between_takes import (QuadraticMeasures, TakeSpread, component_statistics,
                                      estimate_style_between_takes, held_pose_measures, measure_curvatures,
                                      measure_directions, spread_distance)

SIGMA = 0.5                    # frames' standard deviation about the take's mean, both dimensions
SLOPES = np.array([2.0, 1.0])  # dimension 0 carries the style cleanly; dimension 1 also slopes...
OFFSETS = np.array([5.0, -3.0])
TAKE_SD = np.array([0.02, 1.5])  # ...but each take strays from the line in dimension 1 by ~1.5 (its own pose)


def one_component_model():
    """One state, one component: x_t ~ N(OFFSETS + SLOPES theta, SIGMA^2 I); training range [0, 1]."""
    means = np.zeros((1, 1, 2, 2))                         # (N, M, D, P + 1)
    means[0, 0, :, 0] = SLOPES
    means[0, 0, :, 1] = OFFSETS
    model = StyleHMM.from_params(np.ones(1), np.ones((1, 1)), np.ones((1, 1)), means,
                                 np.full((1, 1, 2), SIGMA ** 2), structure="diag")
    model.style_min_, model.style_max_ = np.zeros(1), np.ones(1)
    return model


def take(theta, offset, T, rng):
    """A take at ``theta`` whose mean strays from the line by ``offset`` (its own way of walking)."""
    return OFFSETS + SLOPES * theta + offset + SIGMA * rng.standard_normal((T, 2))


def training_takes(rng, K=12, T=200):
    thetas = np.linspace(0.0, 1.0, K)[:, None]
    X = [take(th[0], TAKE_SD * rng.standard_normal(2), T, rng) for th in thetas]
    return X, thetas


def test_the_spread_is_the_takes_mean_square_deviation_from_the_line_with_the_lines_degrees_of_freedom():
    rng = np.random.default_rng(0)
    model = one_component_model()
    X, thetas = training_takes(rng)
    spread = TakeSpread.learn(model, X, thetas, shrinkage=0.0)
    # one component: every frame is its own, the take's component mean is its plain mean
    dev = np.array([x.mean(axis=0) - (OFFSETS + SLOPES * th[0]) for x, th in zip(X, thetas)])
    K, P = len(X), 1
    assert spread.scales[0, 0] == pytest.approx(np.sqrt((dev ** 2).sum(axis=0) / (K - P - 1)), rel=1e-9)
    # the pooled correlation of the standardised deviations (about zero, not about their mean)
    z = dev / spread.scales[0, 0]
    r = (z[:, 0] @ z[:, 1]) / np.sqrt((z[:, 0] @ z[:, 0]) * (z[:, 1] @ z[:, 1]))
    assert spread.correlation == pytest.approx(np.array([[1.0, r], [r, 1.0]]), abs=1e-12)
    half = TakeSpread.learn(model, X, thetas, shrinkage=0.5)
    assert half.correlation[0, 1] == pytest.approx(0.5 * r, abs=1e-12)
    assert spread.n_takes == K


def test_leave_one_out_deviations_are_those_from_the_line_refitted_without_the_take():
    rng = np.random.default_rng(6)
    K = 9
    thetas = np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 1.0])[:, None]    # one take alone at the top
    frames = rng.integers(80, 300, K)
    X = [take(th[0], TAKE_SD * rng.standard_normal(2), T, rng) for th, T in zip(thetas, frames)]
    means = np.array([x.mean(axis=0) for x in X])
    Z = np.column_stack([thetas[:, 0], np.ones(K)])

    def frame_weighted_line(rows):
        w = np.sqrt(frames[rows].astype(float))[:, None]
        return np.linalg.lstsq(Z[rows] * w, means[rows] * w, rcond=None)[0]           # (2, D): slope, offset

    # the model's line is the EM's M-step of one component: the frame-weighted least squares of the take means
    model = one_component_model()
    model.means_[0, 0] = frame_weighted_line(np.arange(K)).T
    spread = TakeSpread.learn(model, X, thetas, shrinkage=0.0, residuals="leave_one_out")
    # the reference: each take's deviation from the line refitted on the other takes
    loo = np.array([means[k] - Z[k] @ frame_weighted_line(np.delete(np.arange(K), k)) for k in range(K)])
    assert spread.residuals == "leave_one_out"
    assert spread.scales[0, 0] == pytest.approx(np.sqrt((loo ** 2).mean(axis=0)), rel=1e-9)
    in_sample = TakeSpread.learn(model, X, thetas, shrinkage=0.0)
    dev = means - Z @ frame_weighted_line(np.arange(K))
    assert in_sample.scales[0, 0] == pytest.approx(np.sqrt((dev ** 2).sum(axis=0) / (K - 2)), rel=1e-9)
    with pytest.raises(ValueError, match="residuals must be one of"):
        TakeSpread.learn(model, X, thetas, residuals="jackknife")


def test_the_measures_gradient_is_taken_at_the_components_pose_on_the_line():
    model = one_component_model()
    a, c = np.array([0.3, -1.2]), np.array([0.5, 2.0])

    def quadratic(X):           # (n, 2) -> (n, 2): a linear and a quadratic measure of each pose
        return np.column_stack([X @ a, 0.5 * (X ** 2) @ c])

    U = measure_directions(model, quadratic, steps=np.array([1e-3, 1e-3]), theta=[0.25])
    x0 = OFFSETS + SLOPES * 0.25
    assert U.shape == (1, 1, 2, 2)
    np.testing.assert_allclose(U[0, 0, 0], a, rtol=1e-9)          # central differences are exact for quadratics
    np.testing.assert_allclose(U[0, 0, 1], c * x0, rtol=1e-9)
    centre = measure_directions(model, quadratic, steps=np.array([1e-3, 1e-3]))
    np.testing.assert_allclose(centre[0, 0, 1], c * (OFFSETS + SLOPES * 0.5), rtol=1e-9)
    with pytest.raises(ValueError, match="steps must be 2 positive"):
        measure_directions(model, quadratic, steps=np.array([1e-3, 0.0]))


def test_reading_only_a_measures_direction_ignores_the_offsets_it_does_not_see():
    rng = np.random.default_rng(7)
    model = one_component_model()
    X, thetas = training_takes(rng)
    spread = TakeSpread.learn(model, X, thetas, shrinkage=0.5)
    x = take(0.4, np.array([0.0, 2.0]), 150, rng)                   # a large offset in dimension 1 only
    full = estimate_style_between_takes(model, x, spread).theta[0]
    # every direction, mixed by any invertible matrix: the same estimate (only the rows' span matters)
    mix = rng.standard_normal((2, 2)) + 2 * np.eye(2)
    mixed = estimate_style_between_takes(model, x, spread.reading(mix[None, None])).theta[0]
    assert mixed == pytest.approx(full, abs=1e-9)
    # reading dimension 0 alone: theta is its own line's inverse, (xbar_0 - mu_0) / w_0, whatever dimension 1 does
    first = estimate_style_between_takes(model, x, spread.reading(np.array([[[[1.0, 0.0]]]]))).theta[0]
    assert first == pytest.approx((x[:, 0].mean() - OFFSETS[0]) / SLOPES[0], abs=1e-9)
    with pytest.raises(ValueError, match="directions must be finite"):
        spread.reading(np.ones((1, 1, 1, 3)))


#: A closed-form quadratic measure of a 2-D pose, with a cross term: f(x) = a . x + 1/2 x^T H x.
LINEAR_PART = np.array([1.0, 0.0])
HESSIAN = np.array([[0.2, 0.3], [0.3, 1.0]])


def quadratic_measure(X):
    """(n, 2) -> (n, 1)."""
    X = np.asarray(X, dtype=float)
    return (X @ LINEAR_PART + 0.5 * np.einsum("nd,de,ne->n", X, HESSIAN, X))[:, None]


def test_the_measures_curvature_is_their_hessian_at_the_components_pose_and_zero_where_none_depends():
    model = one_component_model()

    def with_constant_dimension(X):      # a third dimension no measure depends on
        return quadratic_measure(X[:, :2])

    means = np.zeros((1, 1, 3, 2))
    means[0, 0, :2, 0], means[0, 0, :2, 1], means[0, 0, 2, 1] = SLOPES, OFFSETS, 7.0
    three = StyleHMM.from_params(np.ones(1), np.ones((1, 1)), np.ones((1, 1)), means, np.full((1, 1, 3), 0.25),
                                 structure="diag")
    three.style_min_, three.style_max_ = np.zeros(1), np.ones(1)
    q = measure_curvatures(three, with_constant_dimension, steps=np.full(3, 1e-3), theta=[0.25])
    c = OFFSETS + SLOPES * 0.25
    assert isinstance(q, QuadraticMeasures)
    np.testing.assert_allclose(q.centres[0, 0], [*c, 7.0])
    np.testing.assert_allclose(q.values[0, 0, 0], quadratic_measure(c[None])[0, 0], rtol=1e-12)
    np.testing.assert_allclose(q.gradients[0, 0, 0, :2], LINEAR_PART + HESSIAN @ c, rtol=1e-8)
    # second central differences are exact for a quadratic (to rounding at steps of 1e-2)
    np.testing.assert_allclose(q.hessians[0, 0, 0, :2, :2], HESSIAN, atol=1e-5)
    assert np.all(q.hessians[0, 0, 0, 2] == 0) and np.all(q.hessians[0, 0, 0, :, 2] == 0)
    # the quadratic model is the measure itself anywhere, and its gradient the measure's
    x = np.array([[[3.0, 1.0, -2.0]]])
    np.testing.assert_allclose(q.value(x)[0, 0, 0], quadratic_measure(x[0, :, :2])[0, 0], atol=1e-4)
    np.testing.assert_allclose(q.gradient(x)[0, 0, 0, :2], LINEAR_PART + HESSIAN @ x[0, 0, :2], atol=1e-4)
    with pytest.raises(ValueError, match="quadratic must be QuadraticMeasures"):
        TakeSpread.learn(model, *training_takes(np.random.default_rng(0))).reading_curved(q)


def test_the_curvature_aware_reading_is_exact_for_a_quadratic_measure_where_the_linear_one_is_off():
    rng = np.random.default_rng(8)
    model = one_component_model()
    X, thetas = training_takes(rng)
    spread = TakeSpread.learn(model, X, thetas)
    # a take at theta 0.8 that holds dimension 1 two units above the line: its frames' mean is exactly xbar
    xbar = OFFSETS + SLOPES * 0.8 + np.array([0.0, 2.0])
    x = xbar + np.array([[0.3, -0.2], [-0.3, 0.2]]).repeat(50, axis=0)
    steps = np.array([1e-3, 1e-3])
    linear = estimate_style_between_takes(model, x, spread.reading(measure_directions(model, quadratic_measure,
                                                                                       steps))).theta[0]
    curved = estimate_style_between_takes(model, x, spread.reading_curved(
        measure_curvatures(model, quadratic_measure, steps)), tol=1e-9).theta[0]
    # one component, one measure: the curvature-aware theta is where the model's pose measures as the take's
    # mean does, f(mu + W theta) = f(xbar), a quadratic in theta (its root inside the box [-1, 2])
    target = quadratic_measure(xbar[None])[0, 0]
    roots = np.roots([0.5 * SLOPES @ HESSIAN @ SLOPES, SLOPES @ (LINEAR_PART + HESSIAN @ OFFSETS),
                      quadratic_measure(OFFSETS[None])[0, 0] - target])
    root = float(np.real(roots[(np.abs(np.imag(roots)) < 1e-12) & (roots.real > -1) & (roots.real < 2)][0]))
    assert curved == pytest.approx(root, abs=1e-6)
    # the linear reading: along the gradient at the centre's pose c0, theta = 0.5 + g0 . (xbar - c0) / (g0 . W)
    c0 = OFFSETS + SLOPES * 0.5
    g0 = LINEAR_PART + HESSIAN @ c0
    assert linear == pytest.approx(0.5 + g0 @ (xbar - c0) / (g0 @ SLOPES), abs=1e-6)
    # ... off by the curvature: here 1.05 training spans (0.16 against 1.22)
    assert root == pytest.approx(1.2185, abs=1e-4) and linear == pytest.approx(0.16364, abs=1e-4)


def test_the_spread_distance_is_the_takes_standardised_deviation_in_the_dimensions_the_estimate_reads():
    rng = np.random.default_rng(9)
    model = one_component_model()
    X, thetas = training_takes(rng)
    spread = TakeSpread.learn(model, X, thetas, shrinkage=1.0)          # R = I: C is diagonal
    x = take(0.4, np.array([0.1, 6.0]), 150, rng)                       # four times the takes' spread in dim 1
    d = x.mean(axis=0) - (OFFSETS + SLOPES * 0.4)
    c = spread.scales[0, 0] ** 2 + SIGMA ** 2 / len(x)
    np.testing.assert_allclose(spread_distance(model, x, spread, [0.4]), [np.mean(d ** 2 / c)], rtol=1e-9)
    # reading dimension 0 alone: only its deviation counts (dimension 1's large offset is not read)
    first = spread.reading(np.array([[[[1.0, 0.0]]]]))
    np.testing.assert_allclose(spread_distance(model, x, first, [0.4]), [d[0] ** 2 / c[0]], rtol=1e-9)
    # the training takes stray as the spread says: their squared deviations sum to (K - 2) s^2 per dimension,
    # read against s^2 + Sigma / T (every training take has T = 200 frames)
    inside = np.mean([spread_distance(model, xk, spread, th)[0] for xk, th in zip(X, thetas)])
    K, s2 = len(X), spread.scales[0, 0] ** 2
    assert inside == pytest.approx(np.mean((K - 2) / K * s2 / (s2 + SIGMA ** 2 / 200)), rel=1e-9)
    pl = place_style(model, x, "far", spread=spread)
    assert pl.spread_distance == pytest.approx(spread_distance(model, x, spread, pl.theta_hat), rel=1e-12)
    assert pl.spread_distance[0] > 4 * inside          # far beyond the training takes


@pytest.mark.slow
@pytest.mark.parametrize("reading", ["linear", "quadratic"])
def test_on_the_walker_both_readings_place_held_out_arm_raises_at_their_knob(reading):
    from sdtg.motion.features import PoseEncoder
    from sdtg.motion.walker import generate_walk

    def walk(knob, seed):
        return generate_walk({"arm_raise": knob}, n_frames=120, fps=33.3, seed=seed, noise=0.3)

    knobs = [0.0, 0.25, 0.5, 0.75, 1.0]
    train = [walk(k, i) for i, k in enumerate(knobs)]
    encoder = PoseEncoder(root="heading").fit(train)
    X = encoder.transform(train)
    thetas = np.array(knobs)[:, None]                       # theta is the knob: the walker's ground truth
    model = StyleHMM(n_states=4, n_mix=1, structure="dtg", n_iter=8, random_state=0).fit(X, thetas)
    spread = TakeSpread.learn(model, X, thetas)
    pose_measures = held_pose_measures(encoder, ["hand_height_right"])
    steps = 1e-3 * np.maximum(np.concatenate(X).std(axis=0), 1e-9)
    spread = (spread.reading(measure_directions(model, pose_measures, steps)) if reading == "linear"
              else spread.reading_curved(measure_curvatures(model, pose_measures, steps)))
    held = [0.2, 0.5, 0.8, 0.35]
    estimates = [estimate_style_between_takes(model, x, spread).theta[0]
                 for x in encoder.transform([walk(k, 100 + i) for i, k in enumerate(held)])]
    np.testing.assert_allclose(estimates, held, atol=0.03)


def test_a_held_poses_hand_height_is_that_frames_through_forward_kinematics():
    from sdtg.motion.features import PoseEncoder
    from sdtg.motion.styles import walking_speed
    from sdtg.motion.walker import generate_walk

    motion = generate_walk({"speed": 1.2, "arm_raise": 0.6}, n_frames=60, fps=30.0, seed=0, noise=0.0)
    encoder = PoseEncoder(root="heading").fit([motion])
    X = encoder.transform([motion])[0]
    decoded = encoder.inverse_transform(X)
    hips, hand = (decoded.joint_names.index(n) for n in ("Hips", "Hand_R"))
    p = decoded.world_positions() / 100.0                           # cm -> m
    frames = [5, 30, 47]
    values = held_pose_measures(encoder, ["hand_height_right", "speed"])(X[frames])
    np.testing.assert_allclose(values[:, 0], p[frames, hand, 1] - p[frames, hips, 1], atol=1e-9)
    # the held pose walks at its own root velocity: about the take's speed (the walker's is steady)
    np.testing.assert_allclose(values[:, 1], walking_speed(motion), rtol=0.15)
    with pytest.raises(ValueError, match="STYLE_MEASURES"):
        held_pose_measures(encoder, ["tallness"])


def test_the_estimate_is_the_generalised_least_squares_of_the_component_mean():
    rng = np.random.default_rng(1)
    model = one_component_model()
    X, thetas = training_takes(rng)
    spread = TakeSpread.learn(model, X, thetas, shrinkage=1.0)     # R = I: C is diagonal
    x = take(0.4, np.array([0.0, 2.0]), 150, rng)
    est = estimate_style_between_takes(model, x, spread)
    c = spread.scales[0, 0] ** 2 + SIGMA ** 2 / len(x)
    expected = np.sum(SLOPES / c * (x.mean(axis=0) - OFFSETS)) / np.sum(SLOPES ** 2 / c)
    assert est.converged
    assert est.theta[0] == pytest.approx(expected, abs=1e-9)
    assert est.information[0, 0] == pytest.approx(np.sum(SLOPES ** 2 / c), rel=1e-9)
    # the quadratic profile's range over the box [-1, 2]: from theta_hat to its farthest end
    far = max(expected + 1.0, 2.0 - expected)
    assert est.profile_range_nats[0] == pytest.approx(0.5 * np.sum(SLOPES ** 2 / c) * far ** 2, rel=1e-9)


def test_a_takes_own_pose_offset_moves_the_likelihood_estimate_but_not_the_between_take_one():
    rng = np.random.default_rng(2)
    model = one_component_model()
    X, thetas = training_takes(rng)
    spread = TakeSpread.learn(model, X, thetas)
    theta_true, pose = 0.3, np.array([0.0, 2.0])            # the take holds dimension 1 two units high
    x = take(theta_true, pose, 300, rng)
    ml, _ = model.estimate_style(x)
    # the likelihood counts both dimensions at SIGMA per frame: theta moves by sum(s d) / sum(s^2) = 2 / 5
    assert ml[0] - theta_true == pytest.approx(SLOPES @ pose / (SLOPES @ SLOPES), abs=0.02)
    between = estimate_style_between_takes(model, x, spread).theta
    # dimension 1's spread (~1.5) gives it a weight ~1/100 of dimension 0's: the offset moves theta by < 0.02
    assert abs(between[0] - theta_true) < 0.02


def test_placement_with_a_spread_reports_the_between_take_estimate_and_its_profile():
    rng = np.random.default_rng(3)
    model = one_component_model()
    X, thetas = training_takes(rng)
    spread = TakeSpread.learn(model, X, thetas)
    x = take(0.7, np.array([0.0, -2.0]), 120, rng)
    pl = place_style(model, x, "offset", spread=spread)
    est = estimate_style_between_takes(model, x, spread)
    assert pl.theta_hat == pytest.approx(est.theta)
    assert pl.profile_range_nats == pytest.approx(est.profile_range_nats)
    assert pl.placeable[0] and pl.profile_range_nats[0] > MIN_PROFILE_NATS
    G, xbar = component_statistics(model, x, pl.theta_hat)
    assert G[0, 0] == pytest.approx(len(x)) and xbar[0, 0] == pytest.approx(x.mean(axis=0))


def test_a_spread_needs_more_takes_than_the_lines_coefficients():
    model = one_component_model()
    rng = np.random.default_rng(4)
    X, thetas = training_takes(rng, K=2)
    with pytest.raises(ValueError, match="at least P \\+ 2 = 3 training takes"):
        TakeSpread.learn(model, X, thetas)
    X, thetas = training_takes(rng, K=4)
    with pytest.raises(ValueError, match="shrinkage must be a number in \\[0, 1\\]"):
        TakeSpread.learn(model, X, thetas, shrinkage=1.5)


def test_the_run_falls_back_to_the_likelihood_with_too_few_takes_and_refuses_an_unknown_estimator():
    from experiments.errors import ConfigError
    from experiments.heldout_styles import take_spread

    model = one_component_model()
    rng = np.random.default_rng(5)
    X, thetas = training_takes(rng, K=2)
    assert take_spread(model, X, thetas, {"style_estimator": "between_takes"}) is None
    assert take_spread(model, X, thetas, {"style_estimator": "likelihood"}) is None
    X, thetas = training_takes(rng, K=5)
    spread = take_spread(model, X, thetas, {"style_estimator": "between_takes", "between_takes_shrinkage": 0.5})
    assert spread is not None and spread.shrinkage == 0.5
    with pytest.raises(ConfigError, match="metrics.style_estimator"):
        take_spread(model, X, thetas, {"style_estimator": "bayes"})


def test_the_label_reference_ranks_held_out_takes_by_their_styles_training_take():
    from types import SimpleNamespace

    from experiments.heldout_styles import label_spearman

    def t(label, value):
        return SimpleNamespace(label=label, measured=value, measures=None, name=f"{label}_{value}")

    train = [t("a", 1.0), t("b", 2.0), t("c", 3.0), t("d", 4.0)]
    # the held-out takes of a, b, c, d measure 1.5, 3.5, 2.5, 4.5: ranks 1, 3, 2, 4 against the labels' 1, 2, 3, 4
    held = [t("a", 1.5), t("b", 3.5), t("c", 2.5), t("d", 4.5), t("unseen", 9.0)]
    rho = label_spearman(SimpleNamespace(train=train, heldout=held), 1)
    assert rho[0] == pytest.approx(1 - 6 * (0 + 1 + 1 + 0) / (4 * (16 - 1)))      # Spearman's closed form: 0.8


@pytest.mark.parametrize("override, fragment", [("metrics.style_estimator=bayes", "metrics.style_estimator = bayes"),
                                                ("metrics.between_takes_shrinkage=1.5",
                                                 "metrics.between_takes_shrinkage = 1.5"),
                                                ("metrics.between_takes_residuals=jackknife",
                                                 "metrics.between_takes_residuals = jackknife"),
                                                ("metrics.between_takes_directions=arms",
                                                 "metrics.between_takes_directions = arms"),
                                                ("metrics.between_takes_reading=cubic",
                                                 "metrics.between_takes_reading = cubic"),
                                                ("metrics.between_takes_reading=quadratic",
                                                 "metrics.between_takes_reading = quadratic")])
def test_a_bad_estimator_setting_is_refused_before_any_work(override, fragment):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from experiments.errors import ConfigError
    from experiments.paths import CONF_DIR
    from experiments.validate import validate_config

    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("config", overrides=[override]), resolve=True)
    with pytest.raises(ConfigError) as err:
        validate_config(cfg, check_data=False)
    assert str(err.value).startswith(fragment)
