"""Log-space forward-backward and Viterbi against textbook numbers, brute-force enumeration and
a 50-digit mpmath referee (sparse and left-to-right chains with emission gaps of 100-1000 nats)."""
from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from sdtg.model.forward_backward import (backward, forward, forward_backward, forward_backward_batch,
                                         posteriors, viterbi, viterbi_batch)
from sdtg.model.reference import forward_backward_mpmath, forward_loglik_mpmath, viterbi_mpmath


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


@pytest.mark.parametrize("func", [forward, forward_backward, viterbi])
@pytest.mark.parametrize("shape", [(0, 2), (3, 0)])
def test_no_frames_or_no_states_is_a_clear_error(func, shape):
    N = shape[1]
    with pytest.raises(ValueError, match="at least one frame and one state"):
        func(np.zeros(N), np.zeros((N, N)), np.zeros(shape))


def test_shape_mismatch_is_a_clear_error():
    with pytest.raises(ValueError, match="log_transmat must have shape"):
        forward(np.log([0.5, 0.5]), np.log(np.full((3, 3), 1 / 3)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="log_emission contains NaN"):
        forward(np.log([0.5, 0.5]), np.log(UMBRELLA_A), np.array([[0.0, np.nan]]))


# ----------------------------------------------------------------------------- large gaps vs mpmath
def test_state_reachable_only_from_a_state_800_nats_behind_the_leader():
    """Issue 11 item 1.  State 0 leads by 800 nats at t = 0 but is a dead end (absorbing, and
    impossible at t = 2); state 2 is reachable only through state 1.  Shifting a whole step by
    the leader's log alpha underflows exp(-800) to 0 and lost this mass (it returned
    log P = -5000.69); the exact per-column log-sum-exp keeps it.

    Closed form: the surviving paths are 1,1,2 (prob .5*.5*.5) and 1,2,2 (.5*.5*1), each times
    e^-800, so P = .375 e^-800; gamma_1 = <0, 1/3, 2/3>; xi(1,1) = 1/3, xi(1,2) = 1, xi(2,2) = 2/3.
    """
    pi = np.array([0.5, 0.5, 0.0])
    A = np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]])
    le = np.array([[0.0, -800.0, -np.inf], [0.0, 0.0, 0.0], [-5000.0, -5000.0, 0.0]])
    lp, lA, _ = logs(pi, A, np.ones(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ll, gamma, xi = forward_backward(lp, lA, le)
        path, log_prob = viterbi(lp, lA, le)
    expected = -800.0 + np.log(0.375)
    assert ll == pytest.approx(expected, rel=1e-15)
    assert float(forward_loglik_mpmath(pi, A, le)) == pytest.approx(expected, rel=1e-15)
    # log alpha ~ -5800 at t = 2: its ~5800 eps of rounding is ~1e-12 relative on each posterior.
    np.testing.assert_allclose(gamma, [[0, 1, 0], [0, 1 / 3, 2 / 3], [0, 0, 1]], rtol=1e-12, atol=0)
    np.testing.assert_allclose(xi, [[0, 0, 0], [0, 1 / 3, 1], [0, 0, 2 / 3]], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(path, [1, 2, 2])
    assert log_prob == pytest.approx(-800.0 + 2 * np.log(0.5), rel=1e-15)


def sparse_chain(rng, N):
    """Random transition matrix with ~half the entries exactly zero (self-loops kept)."""
    A = rng.dirichlet(np.ones(N), size=N)
    A[rng.random((N, N)) < 0.5] = 0.0
    A[np.arange(N), np.arange(N)] += 0.2
    return rng.dirichlet(np.ones(N)), A / A.sum(axis=1, keepdims=True)


def left_to_right_chain(rng, N):
    """Start in state 0; i -> i or i + 1 only; the last state absorbs."""
    stay = rng.uniform(0.5, 0.95, size=N)
    A = np.diag(stay) + np.diag(1.0 - stay[:-1], k=1)
    A[-1, -1] = 1.0
    pi = np.zeros(N)
    pi[0] = 1.0
    return pi, A


def gapped_emissions(rng, T, N, gap):
    """Each frame one random state is best and the others trail it by up to ``gap`` nats, so
    the states' log alpha drift hundreds of nats apart and keep trading the lead."""
    le = -gap * rng.random((T, N)) - 5.0 * rng.random((T, N))
    le[np.arange(T), rng.integers(N, size=T)] = -rng.random(T)
    return le


def trailing_chain_emissions(rng, T, gap):
    """4 states: state 0 is an absorbing dead end that leads by ``gap`` nats for the first half
    and is ~5 gap behind in the second; states 1 -> 2 -> 3 (left to right) are reachable only
    from state 1, which starts ``gap`` nats behind the leader."""
    pi = np.array([0.6, 0.4, 0.0, 0.0])
    A = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.8, 0.2, 0.0], [0.0, 0.0, 0.7, 0.3], [0.0, 0.0, 0.0, 1.0]])
    le = -rng.random((T, 4))
    le[: T // 2, 1:] -= gap / (T // 2)           # the chain falls `gap` nats behind state 0 ...
    le[T // 2:, 0] -= 10.0 * gap / (T - T // 2)  # ... and state 0 then falls 10 gap behind it
    return pi, A, le


CASES = [(kind, gap, seed) for kind in ("sparse", "left-to-right", "trailing")
         for gap, seed in ((100.0, 0), (400.0, 1), (1000.0, 2))]


def make_case(kind, gap, seed, N=4, T=40):
    rng = np.random.default_rng(seed)
    if kind == "trailing":
        return trailing_chain_emissions(rng, T, gap)
    pi, A = sparse_chain(rng, N) if kind == "sparse" else left_to_right_chain(rng, N)
    return pi, A, gapped_emissions(rng, T, N, gap)


@pytest.mark.parametrize("kind, gap, seed", CASES)
def test_forward_backward_matches_mpmath_with_large_gaps(kind, gap, seed):
    pi, A, le = make_case(kind, gap, seed)
    ref_ll, ref_gamma, ref_xi = forward_backward_mpmath(pi, A, le, dps=50)
    lp, lA, _ = logs(pi, A, np.ones(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ll, gamma, xi = forward_backward(lp, lA, le)
    assert np.isfinite(float(ref_ll))
    assert ll == pytest.approx(float(ref_ll), rel=1e-13)
    # |log alpha| reaches ~1e4 here, so each gamma carries ~1e4 eps of relative rounding.
    np.testing.assert_allclose(gamma, ref_gamma, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(xi, ref_xi, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(gamma.sum(axis=1), 1.0, rtol=1e-14)
    assert xi.sum() == pytest.approx(len(le) - 1, rel=1e-13)
    assert np.all(xi[A == 0] == 0.0)
    # The parts agree with the whole.
    log_alpha, ll_f = forward(lp, lA, le)
    assert ll_f == ll
    g2, xi2 = posteriors(log_alpha, backward(lA, le), lA, le)
    np.testing.assert_array_equal(g2, gamma)
    np.testing.assert_array_equal(xi2, xi)


@pytest.mark.parametrize("kind, gap, seed", CASES)
def test_viterbi_matches_mpmath_max_product_with_large_gaps(kind, gap, seed):
    pi, A, le = make_case(kind, gap, seed)
    ref_path, ref_lp = viterbi_mpmath(pi, A, le, dps=50)
    lp, lA, _ = logs(pi, A, np.ones(1))
    path, log_prob = viterbi(lp, lA, le)
    np.testing.assert_array_equal(path, ref_path)
    assert log_prob == pytest.approx(float(ref_lp), rel=1e-13)


def log_brute_force_viterbi(lp, lA, le):
    """max over all N^T paths of log P(path, X), summed in log space (no underflow)."""
    T, N = le.shape
    paths = np.array(list(itertools.product(range(N), repeat=T)))
    score = lp[paths[:, 0]] + le[0, paths[:, 0]]
    for t in range(1, T):
        score = score + lA[paths[:, t - 1], paths[:, t]] + le[t, paths[:, t]]
    best = int(np.argmax(score))                  # first maximum = lexicographically lowest path
    return paths[best], score[best]


@pytest.mark.parametrize("kind, gap, seed", CASES)
def test_viterbi_matches_enumeration_on_short_gapped_sequences(kind, gap, seed):
    pi, A, le = make_case(kind, gap, seed, N=4, T=7)
    lp, lA, _ = logs(pi, A, np.ones(1))
    ref_path, ref_score = log_brute_force_viterbi(lp, lA, le)
    path, log_prob = viterbi(lp, lA, le)
    np.testing.assert_array_equal(path, ref_path)
    assert log_prob == pytest.approx(ref_score, rel=1e-14)


def test_state_without_incoming_transitions_is_exactly_zero_after_the_start():
    """Column 0 of A is all zero (an all -inf column of log A): state 0 can only be the start."""
    rng = np.random.default_rng(4)
    pi = np.array([0.7, 0.2, 0.1])
    A = np.array([[0.0, 0.5, 0.5], [0.0, 0.9, 0.1], [0.0, 0.3, 0.7]])
    le = gapped_emissions(rng, 12, 3, 500.0)
    lp, lA, _ = logs(pi, A, np.ones(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ll, gamma, xi = forward_backward(lp, lA, le)
    ref_ll, ref_gamma, ref_xi = forward_backward_mpmath(pi, A, le)
    assert ll == pytest.approx(float(ref_ll), rel=1e-13)
    assert np.all(gamma[1:, 0] == 0.0) and np.all(xi[:, 0] == 0.0)
    np.testing.assert_allclose(gamma, ref_gamma, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(xi, ref_xi, rtol=1e-10, atol=1e-12)


def test_impossible_frame_in_the_middle_gives_minus_inf_and_nan_posteriors_quietly():
    """An all -inf emission row: every state impossible at t = 3."""
    le = np.zeros((6, 2))
    le[3] = -np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log_alpha, ll = forward(np.log(UMBRELLA_PI), np.log(UMBRELLA_A), le)
        log_beta = backward(np.log(UMBRELLA_A), le)
        ll2, gamma, xi = forward_backward(np.log(UMBRELLA_PI), np.log(UMBRELLA_A), le)
    assert ll == -np.inf and ll2 == -np.inf
    assert np.all(log_alpha[3:] == -np.inf) and np.isfinite(log_alpha[:3]).all()
    assert np.all(log_beta[:3] == -np.inf) and np.isfinite(log_beta[3:]).all()
    assert np.isnan(gamma).all() and np.isnan(xi).all()
    with pytest.raises(ValueError, match="posteriors are undefined"):
        posteriors(log_alpha, log_beta, np.log(UMBRELLA_A), le)


# ----------------------------------------------------------------------------- batched entry point
def test_batch_equals_each_sequence_alone_and_mpmath():
    """Sequences of 1, 9, 30 and 17 frames in one call: per-sequence log P and gamma as if run
    alone, first = sum_k gamma_k[0], xi summed over sequences (total T - K)."""
    rng = np.random.default_rng(21)
    pi, A = sparse_chain(rng, 4)
    lengths = [1, 9, 30, 17]
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    le = gapped_emissions(rng, bounds[-1], 4, 700.0)
    lp, lA, _ = logs(pi, A, np.ones(1))
    lls, gamma, first, xi = forward_backward_batch(lp, lA, le, bounds)
    assert lls.shape == (4,) and gamma.shape == (57, 4) and first.shape == (4,) and xi.shape == (4, 4)
    xi_ref = np.zeros((4, 4))
    first_ref = np.zeros(4)
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        ref_ll, ref_gamma, ref_xi = forward_backward_mpmath(pi, A, le[a:b])
        assert lls[k] == pytest.approx(float(ref_ll), rel=1e-13)
        np.testing.assert_allclose(gamma[a:b], ref_gamma, rtol=1e-10, atol=1e-13)
        xi_ref += ref_xi
        first_ref += ref_gamma[0]
        ll_k, g_k, xi_k = forward_backward(lp, lA, le[a:b])
        assert ll_k == lls[k]
        np.testing.assert_array_equal(g_k, gamma[a:b])
    np.testing.assert_allclose(first, first_ref, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(xi, xi_ref, rtol=1e-10, atol=1e-12)
    assert first.sum() == pytest.approx(4.0, rel=1e-14)
    assert xi.sum() == pytest.approx(57 - 4, rel=1e-13)


def test_batch_with_an_impossible_sequence_reports_it_and_poisons_the_sums():
    le = np.zeros((7, 2))
    le[5] = -np.inf                               # second sequence (rows 4..6) impossible
    lls, gamma, first, xi = forward_backward_batch(np.log(UMBRELLA_PI), np.log(UMBRELLA_A), le, [0, 4, 7])
    assert np.isfinite(lls[0]) and lls[1] == -np.inf
    assert np.isfinite(gamma[:4]).all() and np.isnan(gamma[4:]).all()
    assert np.isnan(first).all() and np.isnan(xi).all()


@pytest.mark.parametrize("bounds", [[0, 3], [1, 5], [0, 2, 2, 5], [0, 3, 2, 5], [0.0, 5.0], [[0, 5]]])
def test_batch_rejects_bounds_that_do_not_tile_the_frames(bounds):
    with pytest.raises(ValueError, match="bounds must be strictly increasing integer offsets from 0 to 5"):
        forward_backward_batch(np.log(UMBRELLA_PI), np.log(UMBRELLA_A), np.zeros((5, 2)), bounds)


def test_viterbi_batch_equals_each_sequence_alone_and_mpmath():
    rng = np.random.default_rng(22)
    pi, A = left_to_right_chain(rng, 4)
    lengths = [1, 12, 25]
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    le = gapped_emissions(rng, bounds[-1], 4, 900.0)
    lp, lA, _ = logs(pi, A, np.ones(1))
    paths, log_probs = viterbi_batch(lp, lA, le, bounds)
    assert paths.shape == (38,) and log_probs.shape == (3,)
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        ref_path, ref_lp = viterbi_mpmath(pi, A, le[a:b])
        np.testing.assert_array_equal(paths[a:b], ref_path)
        assert log_probs[k] == pytest.approx(float(ref_lp), rel=1e-13)
        path_k, lp_k = viterbi(lp, lA, le[a:b])
        np.testing.assert_array_equal(path_k, paths[a:b])
        assert lp_k == log_probs[k]
    with pytest.raises(ValueError, match="bounds must be strictly increasing"):
        viterbi_batch(lp, lA, le, [0, 20])


def test_importing_the_model_does_not_import_numba():
    """numba's import costs ~1 s; only the first forward-backward call should pay it."""
    import subprocess
    import sys
    code = ("import sys, numpy as np, sdtg.model\n"
            "assert 'numba' not in sys.modules, 'imported at import time'\n"
            "sdtg.model.forward(np.zeros(2), np.log(np.full((2, 2), 0.5)), np.zeros((3, 2)))\n"
            "assert 'numba' in sys.modules, 'kernels did not load'\n")
    subprocess.run([sys.executable, "-c", code], check=True)
