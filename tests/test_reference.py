"""Arbitrary precision as the referee: the paper used MAPM because float64 underflows.

Log space answers that with numbers: on a 120-D sequence where the naive float64 forward
recursion gives exactly 0.0, the float64 log-space log-likelihood agrees with a 50-digit
mpmath forward recursion to 1e-10 relative.  The referee itself is checked against closed
forms (an i.i.d. chain) and enumeration of all paths, never against itself.
"""
from __future__ import annotations

import itertools

import mpmath
import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from sdtg.model import StyleHMM
from sdtg.model.forward_backward import forward
from sdtg.model.reference import (forward_backward_mpmath, forward_loglik_mpmath, naive_forward_float64,
                                  viterbi_mpmath)


def paper_sized_model(rng, D=120, N=4, M=2):
    """A random StyleHMM with 120-D full covariances (the paper's pose space)."""
    startprob = rng.dirichlet(np.ones(N))
    transmat = 0.7 * np.eye(N) + 0.3 * rng.dirichlet(np.ones(N), size=N)
    weights = rng.dirichlet(np.ones(M) * 3, size=N)
    means = np.concatenate([rng.normal(scale=0.5, size=(N, M, D, 1)),
                            rng.normal(scale=2.0, size=(N, M, D, 1))], axis=-1)
    L = rng.normal(size=(N, M, D, D)) / np.sqrt(D)
    covs = L @ np.swapaxes(L, -1, -2) + 0.2 * np.eye(D)
    return StyleHMM.from_params(startprob, transmat, weights, means, covs, structure="full")


def scipy_log_emission(model, X, theta):
    """log b_j(x_t) computed independently with scipy.stats (not the model's own code)."""
    N, M = model.weights_.shape
    mu = model.means_ @ np.array([theta, 1.0])
    comp = np.stack([np.stack([np.log(model.weights_[j, m]) + multivariate_normal(
        mu[j, m], model.covariances_[j][m].covariance()).logpdf(X) for m in range(M)], -1)
        for j in range(N)], 1)
    return logsumexp(comp, axis=2)


@pytest.fixture(scope="module")
def long_sequence():
    rng = np.random.default_rng(2024)
    model = paper_sized_model(rng)
    X, _ = model.sample(400, style=0.4, random_state=rng)
    return model, X, scipy_log_emission(model, X, 0.4)


def test_naive_float64_underflows_to_exactly_zero(long_sequence):
    model, X, le = long_sequence
    assert le.max() < -60                    # each 120-D density is tiny ...
    assert naive_forward_float64(model.startprob_, model.transmat_, le) == 0.0   # ... the product is 0


def test_log_space_matches_50_digit_mpmath(long_sequence):
    model, X, le = long_sequence
    reference = forward_loglik_mpmath(model.startprob_, model.transmat_, le, dps=50)
    assert mpmath.isfinite(reference) and reference < -20000
    ours = model.score(X, 0.4)                                    # the model's own emissions
    assert abs(ours - float(reference)) <= 1e-10 * abs(float(reference))
    # The recursion alone, on the independently computed emissions.
    _, ll = forward(np.log(model.startprob_), np.log(model.transmat_), le)
    assert abs(ll - float(reference)) <= 1e-12 * abs(float(reference))


def iid_chain(rng, N):
    """A chain whose rows all equal pi: the states are i.i.d. over time, so every quantity the
    referee computes by recursion has a closed form frame by frame."""
    pi = rng.dirichlet(np.ones(N))
    return pi, np.tile(pi, (N, 1))


def test_referee_matches_the_iid_closed_form_to_45_digits(long_sequence):
    """With A = 1 pi^T, P(X) = prod_t sum_j pi_j b_j(x_t): a product of per-frame sums with no
    recursion, evaluated here at 100 digits.  The 50-digit referee must agree to ~45 digits
    over 400 frames of 120-D log-densities (each ~ -100 nats), so 50 digits are enough."""
    model, X, le = long_sequence
    pi, A = iid_chain(np.random.default_rng(6), 4)
    r50 = forward_loglik_mpmath(pi, A, le, dps=50)
    with mpmath.mp.workdps(100):
        closed = mpmath.fsum(mpmath.log(mpmath.fsum(mpmath.mpf(float(p)) * mpmath.exp(mpmath.mpf(float(v)))
                                                    for p, v in zip(pi, row))) for row in le)
        assert closed < -20000
        assert abs(r50 - closed) < mpmath.mpf(10) ** -45 * abs(closed)


def test_referee_posteriors_and_viterbi_match_the_iid_closed_form():
    """A = 1 pi^T: gamma_t(j) = pi_j b_j(x_t) / sum_i pi_i b_i(x_t), xi = sum_t gamma_t gamma_{t+1}^T,
    and the Viterbi path picks argmax_j pi_j b_j(x_t) frame by frame.  Gaps of ~1000 nats."""
    rng = np.random.default_rng(12)
    le = -1000.0 * rng.random((25, 3))
    pi, A = iid_chain(rng, 3)
    w = np.log(pi) + le
    gamma_closed = np.exp(w - logsumexp(w, axis=1, keepdims=True))
    xi_closed = gamma_closed[:-1].T @ gamma_closed[1:]
    ll, gamma, xi = forward_backward_mpmath(pi, A, le, dps=50)
    assert float(ll) == pytest.approx(logsumexp(w, axis=1).sum(), rel=1e-14)
    np.testing.assert_allclose(gamma, gamma_closed, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(xi, xi_closed, rtol=1e-12, atol=1e-300)
    path, log_prob = viterbi_mpmath(pi, A, le, dps=50)
    np.testing.assert_array_equal(path, w.argmax(axis=1))
    assert float(log_prob) == pytest.approx(w.max(axis=1).sum(), rel=1e-14)


def test_referee_posteriors_and_viterbi_match_enumeration_of_all_paths():
    """A sparse chain, linear inputs: every quantity by summing/maximising over all N^T paths."""
    rng = np.random.default_rng(13)
    N, T = 3, 6
    pi = rng.dirichlet(np.ones(N))
    A = np.array([[0.5, 0.5, 0.0], [0.0, 0.3, 0.7], [0.4, 0.0, 0.6]])
    B = rng.random((T, N))
    paths = np.array(list(itertools.product(range(N), repeat=T)))
    p = pi[paths[:, 0]] * B[0, paths[:, 0]]
    for t in range(1, T):
        p = p * A[paths[:, t - 1], paths[:, t]] * B[t, paths[:, t]]
    gamma_ref = np.array([[p[paths[:, t] == j].sum() for j in range(N)] for t in range(T)]) / p.sum()
    xi_ref = np.zeros((N, N))
    for t in range(T - 1):
        np.add.at(xi_ref, (paths[:, t], paths[:, t + 1]), p / p.sum())
    ll, gamma, xi = forward_backward_mpmath(pi, A, B, log_emission=False)
    assert float(ll) == pytest.approx(np.log(p.sum()), rel=1e-14)
    np.testing.assert_allclose(gamma, gamma_ref, rtol=1e-13)
    np.testing.assert_allclose(xi, xi_ref, rtol=1e-13, atol=1e-16)
    path, log_prob = viterbi_mpmath(pi, A, B, log_emission=False)
    np.testing.assert_array_equal(path, paths[np.argmax(p)])
    assert float(log_prob) == pytest.approx(np.log(p.max()), rel=1e-14)


def test_referee_rejects_an_impossible_sequence_for_posteriors():
    with pytest.raises(ValueError, match="impossible"):
        forward_backward_mpmath([1.0, 0.0], [[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]],
                                log_emission=False)


def test_linear_inputs_and_short_sequence_agree_with_float64():
    """On a short sequence with moderate densities, nothing underflows: all three agree."""
    rng = np.random.default_rng(3)
    pi = rng.dirichlet(np.ones(3))
    A = rng.dirichlet(np.ones(3), size=3)
    B = rng.random((6, 3))
    naive = naive_forward_float64(pi, A, B, log_emission=False)
    ref = forward_loglik_mpmath(pi, A, B, log_emission=False)
    ref_log = forward_loglik_mpmath(pi, A, np.log(B))
    assert float(ref) == pytest.approx(np.log(naive), rel=1e-14)
    # float64 log(B) carries ~1e-16 relative rounding, so the two inputs differ at that level.
    assert float(ref_log) == pytest.approx(float(ref), rel=1e-14)
    _, ll = forward(np.log(pi), np.log(A), np.log(B))
    assert ll == pytest.approx(float(ref), rel=1e-14)


def test_extreme_log_densities():
    """log-densities near -1e5 per frame (far beyond exp's range) are still exact in log space."""
    rng = np.random.default_rng(8)
    pi = rng.dirichlet(np.ones(2))
    A = rng.dirichlet(np.ones(2), size=2)
    le = -1e5 + rng.normal(scale=50.0, size=(30, 2))
    ref = forward_loglik_mpmath(pi, A, le, dps=60)
    _, ll = forward(np.log(pi), np.log(A), le)
    assert naive_forward_float64(pi, A, le) == 0.0
    assert abs(ll - float(ref)) <= 1e-13 * abs(float(ref))
