"""Log-space forward-backward and Viterbi against textbook numbers and brute-force enumeration."""
from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from sdtg.model.forward_backward import backward, forward, forward_backward, posteriors, viterbi


# Russell & Norvig, AIMA (umbrella world): state 0 = rain, 1 = no rain.
UMBRELLA_A = np.array([[0.7, 0.3], [0.3, 0.7]])
UMBRELLA_PI = np.array([0.5, 0.5])          # P(R_1) = sum_r0 P(R_1 | r0) P(r0) with P(R_0) = <.5, .5>
P_UMBRELLA = np.array([0.9, 0.2])           # P(umbrella | rain), P(umbrella | no rain)


def umbrella_log_emission(observed):
    b = np.array([P_UMBRELLA if u else 1.0 - P_UMBRELLA for u in observed])
    return np.log(b)


def brute_force(pi, A, B):
    """Joint P(path, X) for every one of the N^T paths, from linear-space products."""
    T, N = B.shape
    paths = np.array(list(itertools.product(range(N), repeat=T)))          # (N^T, T)
    p = pi[paths[:, 0]] * B[0, paths[:, 0]]
    for t in range(1, T):
        p = p * A[paths[:, t - 1], paths[:, t]] * B[t, paths[:, t]]
    return paths, p


def brute_posteriors(pi, A, B):
    paths, p = brute_force(pi, A, B)
    T, N = B.shape
    total = p.sum()
    gamma = np.array([[p[paths[:, t] == j].sum() for j in range(N)] for t in range(T)]) / total
    xi = np.zeros((N, N))
    for t in range(T - 1):
        np.add.at(xi, (paths[:, t], paths[:, t + 1]), p / total)
    return total, gamma, xi, paths[np.argmax(p)], p.max()


def random_hmm(rng, N, T, zero_frac=0.0):
    pi = rng.dirichlet(np.ones(N))
    A = rng.dirichlet(np.ones(N), size=N)
    if zero_frac:
        A[rng.random((N, N)) < zero_frac] = 0.0
        np.fill_diagonal(A, np.maximum(np.diag(A), 0.1))
        A /= A.sum(axis=1, keepdims=True)
    B = np.exp(rng.normal(scale=2.0, size=(T, N)))       # emission densities, any positive values
    return pi, A, B


def logs(pi, A, B):
    with np.errstate(divide="ignore"):
        return np.log(pi), np.log(A), np.log(B)


# ----------------------------------------------------------------------------- textbook values
def test_umbrella_two_days_filtering_and_smoothing():
    """AIMA: P(R1 | u1) = <.818, .182>, P(R2 | u1, u2) = <.883, .117>, P(R1 | u1, u2) = <.883, .117>."""
    le = umbrella_log_emission([True, True])
    log_alpha, ll = forward(np.log(UMBRELLA_PI), np.log(UMBRELLA_A), le)
    # By hand: alpha_1 = <.5*.9, .5*.2> = <.45, .1>;
    # alpha_2 = <(.45*.7 + .1*.3)*.9, (.45*.3 + .1*.7)*.2> = <.3105, .041>; P(u1, u2) = .3515.
    np.testing.assert_allclose(np.exp(log_alpha), [[0.45, 0.1], [0.3105, 0.041]], rtol=1e-13)
    assert ll == pytest.approx(np.log(0.3515), rel=1e-14)
    filtered = np.exp(log_alpha - log_alpha.max(axis=1, keepdims=True))
    filtered /= filtered.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(filtered, [[0.818, 0.182], [0.883, 0.117]], atol=5e-4)   # book, 3 digits
    log_beta = backward(np.log(UMBRELLA_A), le)
    # beta_1 = <.9*.7 + .2*.3, .9*.3 + .2*.7> = <.69, .41>
    np.testing.assert_allclose(np.exp(log_beta), [[0.69, 0.41], [1.0, 1.0]], rtol=1e-13)
    gamma, xi = posteriors(log_alpha, log_beta, np.log(UMBRELLA_A), le)
    np.testing.assert_allclose(gamma[0], [0.883, 0.117], atol=5e-4)                    # book smoothing
    assert xi.sum() == pytest.approx(1.0, rel=1e-14)


def test_umbrella_viterbi_matches_the_book():
    """AIMA Fig. 'Viterbi for the umbrella world': evidence T,T,F,T,T; path rain,rain,no,rain,rain;
    final message m_1:5 = <.0210, .0024> (normalised by P(u1) = .55)."""
    le = umbrella_log_emission([True, True, False, True, True])
    path, log_prob = viterbi(np.log(UMBRELLA_PI), np.log(UMBRELLA_A), le)
    np.testing.assert_array_equal(path, [0, 0, 1, 0, 0])
    # The path's probability by hand: .45 * (.7*.9) * (.3*.8) * (.3*.9) * (.7*.9) = 0.011573604
    assert np.exp(log_prob) == pytest.approx(0.011573604, rel=1e-12)
    assert np.exp(log_prob) / 0.55 == pytest.approx(0.0210, abs=5e-5)


def test_ice_cream_forward_lattice():
    """Jurafsky & Martin's ice-cream HMM (states hot, cold), observations 3 1 3."""
    pi = np.array([0.8, 0.2])
    A = np.array([[0.6, 0.4], [0.5, 0.5]])
    B_of = {1: [0.2, 0.5], 2: [0.4, 0.4], 3: [0.4, 0.1]}
    B = np.array([B_of[o] for o in (3, 1, 3)])
    log_alpha, ll = forward(np.log(pi), np.log(A), np.log(B))
    # alpha_1 = <.8*.4, .2*.1> = <.32, .02>
    # alpha_2 = <(.32*.6 + .02*.5)*.2, (.32*.4 + .02*.5)*.5> = <.0404, .069>
    # alpha_3 = <(.0404*.6 + .069*.5)*.4, (.0404*.4 + .069*.5)*.1> = <.023496, .005066>
    expected = np.array([[0.32, 0.02], [0.0404, 0.069], [0.023496, 0.005066]])
    np.testing.assert_allclose(np.exp(log_alpha), expected, rtol=1e-13)
    assert np.exp(ll) == pytest.approx(0.028562, rel=1e-12)


# ----------------------------------------------------------------------------- brute force
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_against_enumeration_of_all_paths(seed):
    rng = np.random.default_rng(seed)
    pi, A, B = random_hmm(rng, N=3, T=6)
    total, gamma_ref, xi_ref, path_ref, pmax = brute_posteriors(pi, A, B)
    ll, gamma, xi = forward_backward(*logs(pi, A, B))
    assert ll == pytest.approx(np.log(total), rel=1e-13, abs=1e-13)
    np.testing.assert_allclose(gamma, gamma_ref, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(xi, xi_ref, rtol=1e-11, atol=1e-14)
    assert xi.sum() == pytest.approx(5.0, rel=1e-12)
    path, log_prob = viterbi(*logs(pi, A, B))
    np.testing.assert_array_equal(path, path_ref)
    assert log_prob == pytest.approx(np.log(pmax), rel=1e-13, abs=1e-13)


def test_zero_transitions_stay_exact_without_warnings():
    """A left-to-right chain: impossible states get exactly zero posterior, and no NaN or
    floating-point warning arises from log(0) = -inf."""
    rng = np.random.default_rng(5)
    pi = np.array([1.0, 0.0, 0.0])
    A = np.array([[0.6, 0.4, 0.0], [0.0, 0.7, 0.3], [0.0, 0.0, 1.0]])
    B = np.exp(rng.normal(size=(7, 3)))
    total, gamma_ref, xi_ref, path_ref, pmax = brute_posteriors(pi, A, B)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lp, lA, lB = logs(pi, A, B)
        ll, gamma, xi = forward_backward(lp, lA, lB)
        path, log_prob = viterbi(lp, lA, lB)
    assert ll == pytest.approx(np.log(total), rel=1e-13)
    np.testing.assert_allclose(gamma, gamma_ref, rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(xi, xi_ref, rtol=1e-11, atol=1e-15)
    assert np.array_equal(gamma[0], [1.0, 0.0, 0.0])          # start is certain
    assert gamma[1, 2] == 0.0                                  # state 2 unreachable at t = 1
    assert xi[1, 0] == 0.0 and xi[2, 0] == 0.0 and xi[2, 1] == 0.0 and xi[0, 2] == 0.0
    assert np.isfinite(gamma).all() and np.isfinite(xi).all()
    np.testing.assert_array_equal(path, path_ref)
    assert log_prob == pytest.approx(np.log(pmax), rel=1e-13)


def test_impossible_sequence_gives_minus_inf_quietly():
    """Start certain in state 0, whose emission density is exactly 0 at t = 0."""
    with np.errstate(divide="ignore"):
        lp = np.log(np.array([1.0, 0.0]))
        le = np.log(np.array([[0.0, 1.0], [1.0, 1.0]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log_alpha, ll = forward(lp, np.log(UMBRELLA_A), le)
    assert ll == -np.inf
    assert np.all(log_alpha == -np.inf)


def test_random_long_chain_with_sparse_transitions_matches_enumeration():
    rng = np.random.default_rng(11)
    pi, A, B = random_hmm(rng, N=3, T=8, zero_frac=0.4)
    total, gamma_ref, xi_ref, path_ref, _ = brute_posteriors(pi, A, B)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ll, gamma, xi = forward_backward(*logs(pi, A, B))
    assert ll == pytest.approx(np.log(total), rel=1e-13)
    np.testing.assert_allclose(gamma, gamma_ref, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(xi, xi_ref, rtol=1e-10, atol=1e-15)
    assert np.all(xi[A == 0] == 0.0)


def test_shape_mismatch_is_a_clear_error():
    with pytest.raises(ValueError, match="log_transmat must have shape"):
        forward(np.log([0.5, 0.5]), np.log(np.full((3, 3), 1 / 3)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="log_emission contains NaN"):
        forward(np.log([0.5, 0.5]), np.log(UMBRELLA_A), np.array([[0.0, np.nan]]))
