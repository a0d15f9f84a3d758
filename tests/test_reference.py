"""Arbitrary precision as the referee: the paper used MAPM because float64 underflows.

Log space answers that with numbers: on a 120-D sequence where the naive float64 forward
recursion gives exactly 0.0, the float64 log-space log-likelihood agrees with a 50-digit
mpmath forward recursion to 1e-10 relative.
"""
from __future__ import annotations

import mpmath
import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from sdtg.model import StyleHMM
from sdtg.model.forward_backward import forward
from sdtg.model.reference import forward_loglik_mpmath, naive_forward_float64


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


def test_fifty_digits_are_enough_for_the_referee(long_sequence):
    """The referee agrees with itself at 80 digits to ~45 significant digits."""
    model, X, le = long_sequence
    le = le[:120]
    r50 = forward_loglik_mpmath(model.startprob_, model.transmat_, le, dps=50)
    with mpmath.mp.workdps(80):
        r80 = forward_loglik_mpmath(model.startprob_, model.transmat_, le, dps=80)
        assert abs(r50 - r80) < mpmath.mpf(10) ** -45 * abs(r80)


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
