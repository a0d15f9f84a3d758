"""The states' accelerations (sdtg.synthesis.accelerations): a delta-delta window beside MLPG.

Checked against group statistics computed independently, a closed-form quadratic, a dense solve of
the same normal equations (banded, sparse, and relinearised with a penalty), and real takes.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from sdtg.model import StyleHMM
from sdtg.synthesis import StateAccelerations, hold_bins, mlpg_trajectory
from sdtg.synthesis.mlpg.solvers import sparse_to_banded

from test_mlpg import DT, FREE, STATIC, T, VELOCITY, dense_W, random_model, states_of


def test_learned_gaussians_are_the_per_state_and_part_of_hold_statistics():
    rng = np.random.default_rng(0)
    dims = np.array([0, 2, 3])
    seqs = [rng.normal(size=(n, 5)).cumsum(axis=0) for n in (60, 45)]
    paths = [np.repeat(rng.integers(0, 3, size=12), 5)[:60], np.repeat(rng.integers(0, 3, size=9), 5)[:45]]
    acc = StateAccelerations.from_paths(paths, seqs, [[0.0], [1.0]], dims, DT, 3, phase_bins=2, min_samples=1)
    # reference: loop over the frames, group by (state, part of hold)
    groups = {}
    for q, x in zip(paths, seqs):
        b = hold_bins(q, 2)
        for t in range(1, len(x) - 1):
            groups.setdefault((q[t], b[t]), []).append((x[t + 1, dims] - 2 * x[t, dims] + x[t - 1, dims]) / DT ** 2)
    for (j, k), a in groups.items():
        a = np.array(a)
        np.testing.assert_allclose(acc.means([0.3])[j, k], a.mean(axis=0), rtol=1e-9)
        np.testing.assert_allclose(acc.variances[j, k], a.var(axis=0), rtol=1e-9)
        assert acc.counts[j, k] == len(a)


def test_style_dependent_means_are_the_line_through_each_styles_mean():
    rng = np.random.default_rng(1)
    q = np.repeat([0, 1, 0, 1, 0, 1], 10)
    # style 0 accelerates by +2, style 1 by -4 in state 0 (exact quadratics plus noise in dim 1)
    t = np.arange(q.size) * DT
    x0 = np.column_stack([t ** 2, rng.normal(size=q.size)])
    x1 = np.column_stack([-2 * t ** 2, rng.normal(size=q.size)])
    acc = StateAccelerations.from_paths([q, q], [x0, x1], [[0.0], [1.0]], [0], DT, 2, phase_bins=1,
                                        style_dependent=True)
    np.testing.assert_allclose(acc.means([0.0])[:, 0, 0], 2.0, rtol=1e-6)
    np.testing.assert_allclose(acc.means([1.0])[:, 0, 0], -4.0, rtol=1e-6)
    np.testing.assert_allclose(acc.means([0.25])[:, 0, 0], 0.5, rtol=1e-6)
    assert acc.variances.max() < 1e-4      # exact within each style: only round-off is left
    flat = StateAccelerations.from_paths([q, q], [x0, x1], [[0.0], [1.0]], [0], DT, 2, phase_bins=1)
    np.testing.assert_allclose(flat.means([0.0])[:, 0, 0], -1.0, rtol=1e-6)
    np.testing.assert_allclose(flat.variances[:, 0, 0], 9.0, rtol=1e-6)   # the two styles' spread


def test_a_sparse_part_of_a_hold_takes_its_states_gaussian():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(40, 2)).cumsum(axis=0)
    q = np.r_[np.zeros(36, int), np.ones(4, int)]      # state 1 held 4 frames: 3 samples, 1 per third
    a = (x[2:] - 2 * x[1:-1] + x[:-2]) / DT ** 2
    state1 = a[q[1:-1] == 1]
    assert len(state1) == 3
    acc = StateAccelerations.from_paths([q], [x], [[0.0]], [0, 1], DT, 2, phase_bins=3, min_samples=3)
    np.testing.assert_allclose(acc.means([0.0])[1], np.broadcast_to(state1.mean(axis=0), (3, 2)), rtol=1e-9)
    np.testing.assert_allclose(acc.variances[1], np.broadcast_to(state1.var(axis=0), (3, 2)), rtol=1e-9)
    np.testing.assert_allclose(acc.variances[0, 1], a[(q[1:-1] == 0) & (hold_bins(q, 3)[1:-1] == 1)].var(axis=0),
                               rtol=1e-9)
    # a state with fewer samples than that takes the pooled Gaussian of every state
    pooled = StateAccelerations.from_paths([q], [x], [[0.0]], [0, 1], DT, 2, phase_bins=3, min_samples=4)
    np.testing.assert_allclose(pooled.means([0.0])[1], np.broadcast_to(a.mean(axis=0), (3, 2)), rtol=1e-9)


def quadratic_model(mu=5.0):
    """One state, a static dim (mean ``mu``, variance 1) and its velocity (variance 1e12: no information)."""
    means = np.zeros((1, 1, 2, 2))
    means[0, 0, 0, 1] = mu
    return StyleHMM.from_params(np.ones(1), np.ones((1, 1)), np.ones((1, 1)), means,
                                np.array([[[1.0, 1e12]]]), structure="diag")


@pytest.mark.parametrize("solver", ["banded", "sparse"])
def test_an_acceleration_prior_alone_gives_the_least_squares_parabola(solver):
    """Where the acceleration prior is all the information about curvature, the trajectory is the
    parabola of that curvature nearest the static means (the static term's least squares)."""
    Tq, a, mu = 25, 3.0, 5.0
    model = quadratic_model(mu)
    q = np.zeros(Tq, dtype=int)
    acc = StateAccelerations(np.array([[[[0.0, a]]]]), np.array([[[1e-2]]]), [0], DT, np.ones((1, 1)))
    Y = mlpg_trajectory(model, [0.0], q, [0], [1], DT, prior=acc.prior(q, [0.0]), solver=solver)
    t = np.arange(Tq)
    curve = 0.5 * a * DT ** 2 * t ** 2
    (b, c), *_ = np.linalg.lstsq(np.column_stack([t, np.ones(Tq)]), mu - curve, rcond=None)
    np.testing.assert_allclose(Y[:, 0], curve + b * t + c, rtol=0, atol=1e-6 * mu)
    np.testing.assert_allclose(np.diff(Y[:, 0], 2) / DT ** 2, a, rtol=1e-5)
    # without the prior the static mean alone is the answer
    plain = mlpg_trajectory(model, [0.0], q, [0], [1], DT, solver=solver)
    np.testing.assert_allclose(plain[:, 0], mu, atol=1e-6)


def random_prior(seed, n_states=3, bins=3):
    rng = np.random.default_rng(seed)
    coef = rng.normal(scale=30.0, size=(n_states, bins, FREE.size, 2))
    var = rng.uniform(50.0, 400.0, size=(n_states, bins, FREE.size))
    return StateAccelerations(coef, var, FREE, DT, np.ones((n_states, bins)))


def dense_reference(model, theta, q, prior, H_extra=None, g_extra=None):
    """argmax of the model's frames plus the prior by a dense solve of the normal equations."""
    W = dense_W()
    mu = model.means_ @ np.append(theta, 1.0)
    comps = np.argmax(model.weights_, axis=1)[q]
    P = np.zeros((T * 8, T * 8))
    for t in range(T):
        P[t * 8:(t + 1) * 8, t * 8:(t + 1) * 8] = model.covariances_[q[t]][comps[t]].precision_
    m = np.concatenate([mu[q[t], comps[t]] for t in range(T)])
    nF = FREE.size
    D2 = np.zeros(((T - 2) * nF, T * nF))      # second differences, row by row
    for t in range(1, T - 1):
        for k in range(nF):
            for s, c in ((-1, 1.0), (0, -2.0), (1, 1.0)):
                D2[(t - 1) * nF + k, (t + s) * nF + k] = c / DT ** 2
    w = prior.precision.ravel()
    A = W.T @ P @ W + D2.T @ (w[:, None] * D2)
    b = W.T @ P @ m + D2.T @ (w * prior.mean.ravel())
    if H_extra is not None:
        A, b = A + H_extra, b + g_extra
    return (W @ np.linalg.solve(A, b)).reshape(T, 8)


@pytest.mark.parametrize("structure", ["full", "dtg", "diag", "pca"])
@pytest.mark.parametrize("solver", ["banded", "sparse"])
def test_prior_matches_a_dense_solve_of_the_same_normal_equations(structure, solver):
    model = random_model(structure, seed=3)
    q = states_of()
    theta = np.array([0.6])
    prior = random_prior(4).prior(q, theta)
    Y = mlpg_trajectory(model, theta, q, STATIC, VELOCITY, DT, prior=prior, solver=solver)
    ref = dense_reference(model, theta, q, prior)
    np.testing.assert_allclose(Y, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())
    plain = mlpg_trajectory(model, theta, q, STATIC, VELOCITY, DT, solver=solver)
    assert np.abs(plain - ref).max() > 1e-3 * np.abs(ref).max()     # the prior did something


@pytest.mark.parametrize("solver", ["banded", "sparse"])
def test_prior_and_a_penalty_together_in_the_relinearised_solve(solver):
    """A quadratic penalty forces the relinearised path (sparse assembly then a band of 3 frames)."""
    model = random_model("dtg", seed=5)
    q = states_of()
    theta = np.array([0.2])
    prior = random_prior(6).prior(q, theta)
    nF, k, lam = FREE.size, 1, 40.0
    idx = np.arange(T) * nF + k
    z = np.cos(np.arange(T) / 4.0)
    H = np.zeros((T * nF, T * nF))
    H[idx, idx] = 2 * lam
    g = np.zeros(T * nF)
    g[idx] = 2 * lam * z

    def penalty(Y, free):
        return sp.csc_matrix(H), g

    Y = mlpg_trajectory(model, theta, q, STATIC, VELOCITY, DT, prior=prior, penalty=penalty, solver=solver)
    ref = dense_reference(model, theta, q, prior, H, g)
    np.testing.assert_allclose(Y, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())


def test_em_with_a_prior_climbs_the_likelihood_plus_the_prior():
    model = random_model("dtg", seed=7)
    q = states_of()
    theta = np.array([0.5])
    prior = random_prior(8).prior(q, theta)
    Yd, infod = mlpg_trajectory(model, theta, q, STATIC, VELOCITY, DT, prior=prior, return_info=True)
    Ye, infoe = mlpg_trajectory(model, theta, q, STATIC, VELOCITY, DT, prior=prior, mixture="em",
                                return_info=True)
    assert infoe["log_likelihood"] + prior.log_density(Ye) >= infod["log_likelihood"] + prior.log_density(Yd) - 1e-9


def test_a_band_too_narrow_for_a_matrix_is_refused():
    A = sp.diags([np.ones(9), np.ones(7)], [0, 2]).tocsc()
    A = A + A.T
    with pytest.raises(ValueError, match="beyond the half-bandwidth 1"):
        sparse_to_banded(A, 1)
    np.testing.assert_array_equal(sparse_to_banded(A, 2)[2, :7], 1.0)


def test_the_prior_refuses_other_unknowns_and_lengths():
    prior = random_prior(9).prior(states_of(), [0.5])
    with pytest.raises(ValueError, match="unknowns"):
        prior.normal_equations(T, np.array([0, 1, 2]))
    with pytest.raises(ValueError, match="made for 20 frames"):
        prior.normal_equations(T + 1, FREE)


def test_a_prior_at_a_style_per_frame_takes_each_frames_own_mean():
    """theta (T, P): frame t's mean acceleration is the line of its state and part of hold at theta_t
    (the ML trajectory of a style path); a constant per-frame theta is the one-style prior."""
    acc = random_prior(10)
    q = states_of()
    theta = np.linspace(-0.5, 1.5, q.size)[:, None]
    per_frame = acc.prior(q, theta)
    b = hold_bins(q, acc.n_bins)
    expected = np.stack([acc.coefficients[q[t], b[t]] @ [theta[t, 0], 1.0] for t in range(1, q.size - 1)])
    np.testing.assert_allclose(per_frame.mean, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(acc.prior(q, np.full((q.size, 1), 0.6)).mean, acc.prior(q, [0.6]).mean,
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(per_frame.precision, acc.prior(q, [0.6]).precision)
    with pytest.raises(ValueError, match=r"per-frame theta must be \(T, P\)"):
        acc.prior(q, theta[:-1])
