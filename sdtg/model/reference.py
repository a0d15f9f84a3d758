"""Arbitrary precision as the referee for the float64 log-space recursions (DESIGN section 1).

The paper (section III) ran its EM in the MAPM arbitrary-precision library because products
of many small probabilities underflow in float64.  :func:`naive_forward_float64` shows the
underflow (the unscaled linear-space recursion reaches exactly 0.0); :func:`forward_loglik_mpmath`
runs the same linear-space recursion at 50+ significant digits, where nothing underflows,
and serves as the exact reference the log-space implementation is tested against.
:func:`forward_backward_mpmath` (alpha, beta, gamma, time-summed xi) and
:func:`viterbi_mpmath` (max-product) do the same for the backward pass, the posteriors and
the Viterbi path.  They are textbook linear-space recursions with no shifting or scaling at
all: an error in the float64 code's log-sum-exp bookkeeping cannot be shared by them.
"""
from __future__ import annotations

import mpmath
import numpy as np


def _inputs(startprob, transmat, emission):
    startprob = np.asarray(startprob, dtype=float)
    transmat = np.asarray(transmat, dtype=float)
    emission = np.asarray(emission, dtype=float)
    if emission.ndim != 2:
        raise ValueError(f"emission must be a (T, N) array; got shape {emission.shape}")
    N = emission.shape[1]
    if startprob.shape != (N,) or transmat.shape != (N, N):
        raise ValueError(f"startprob {startprob.shape} and transmat {transmat.shape} must be "
                         f"({N},) and ({N}, {N}) to match emission {emission.shape}")
    return startprob, transmat, emission


def _mp_arrays(startprob, transmat, emission, log_emission):
    """pi, A, B as nested lists of mpf at the current working precision (exact conversions)."""
    mpf = mpmath.mpf
    pi = [mpf(float(p)) for p in startprob]
    A = [[mpf(float(a)) for a in row] for row in transmat]
    if log_emission:
        B = [[mpmath.exp(mpf(float(v))) for v in row] for row in emission]
    else:
        B = [[mpf(float(v)) for v in row] for row in emission]
    return pi, A, B


def forward_loglik_mpmath(startprob, transmat, emission, dps: int = 50,
                          log_emission: bool = True) -> mpmath.mpf:
    """log P(X) by the linear-space forward recursion in ``dps``-digit arithmetic.

    alpha_1(j) = pi_j b_j(x_1);  alpha_t(j) = [sum_i alpha_{t-1}(i) a_ij] b_j(x_t);
    P(X) = sum_j alpha_T(j).

    Parameters
    ----------
    startprob : array (N,)
    transmat : array (N, N)
    emission : array (T, N)
        log b_j(x_t) (``log_emission=True``, the default: exponentiated in mpmath, so even
        log-densities of -1e5 are represented exactly) or b_j(x_t) itself.
    dps : int, default 50
        Decimal digits of working precision (>= 50 recommended).

    Returns
    -------
    mpmath.mpf
        Natural log of the likelihood (``-inf`` if the sequence is impossible).  The float64
        inputs are converted exactly, so the only error is the ``dps``-digit rounding.
    """
    startprob, transmat, emission = _inputs(startprob, transmat, emission)
    T, N = emission.shape
    with mpmath.mp.workdps(int(dps)):
        pi, A, B = _mp_arrays(startprob, transmat, emission, log_emission)
        alpha = [pi[j] * B[0][j] for j in range(N)]
        for t in range(1, T):
            alpha = [mpmath.fsum(alpha[i] * A[i][j] for i in range(N)) * B[t][j] for j in range(N)]
        total = mpmath.fsum(alpha)
        return mpmath.log(total) if total > 0 else mpmath.mpf("-inf")


def forward_backward_mpmath(startprob, transmat, emission, dps: int = 50, log_emission: bool = True):
    """log P(X), gamma and the time-summed xi by linear-space recursions in ``dps`` digits.

    alpha as in :func:`forward_loglik_mpmath`; beta_T(i) = 1,
    beta_t(i) = sum_j a_ij b_j(x_{t+1}) beta_{t+1}(j);
    gamma_t(j) = alpha_t(j) beta_t(j) / P(X);
    xi(i, j) = sum_{t<T} alpha_t(i) a_ij b_j(x_{t+1}) beta_{t+1}(j) / P(X).

    Parameters
    ----------
    startprob, transmat, emission, dps, log_emission
        As in :func:`forward_loglik_mpmath`.

    Returns
    -------
    log_likelihood : mpmath.mpf
    gamma : ndarray (T, N)
        Rounded to float64 only at the end (values below ~1e-308 become 0.0).
    xi_sum : ndarray (N, N)

    Raises
    ------
    ValueError
        If the sequence is impossible (P(X) = 0): the posteriors are undefined.
    """
    startprob, transmat, emission = _inputs(startprob, transmat, emission)
    T, N = emission.shape
    with mpmath.mp.workdps(int(dps)):
        pi, A, B = _mp_arrays(startprob, transmat, emission, log_emission)
        alpha = [[pi[j] * B[0][j] for j in range(N)]]
        for t in range(1, T):
            alpha.append([mpmath.fsum(alpha[-1][i] * A[i][j] for i in range(N)) * B[t][j]
                          for j in range(N)])
        beta = [[mpmath.mpf(1)] * N]
        for t in range(T - 2, -1, -1):
            nxt = beta[0]
            beta.insert(0, [mpmath.fsum(A[i][j] * B[t + 1][j] * nxt[j] for j in range(N))
                            for i in range(N)])
        total = mpmath.fsum(alpha[-1])
        if not total > 0:
            raise ValueError("the sequence is impossible (P(X) = 0): posteriors are undefined")
        gamma = np.array([[float(alpha[t][j] * beta[t][j] / total) for j in range(N)]
                          for t in range(T)])
        xi = np.array([[float(mpmath.fsum(alpha[t][i] * A[i][j] * B[t + 1][j] * beta[t + 1][j]
                                          for t in range(T - 1)) / total)
                        for j in range(N)] for i in range(N)])
        return mpmath.log(total), gamma, xi


def viterbi_mpmath(startprob, transmat, emission, dps: int = 50, log_emission: bool = True):
    """Most probable path by the linear-space max-product recursion in ``dps`` digits.

    delta_1(j) = pi_j b_j(x_1);  delta_t(j) = max_i delta_{t-1}(i) a_ij b_j(x_t).

    Parameters
    ----------
    startprob, transmat, emission, dps, log_emission
        As in :func:`forward_loglik_mpmath`.

    Returns
    -------
    path : ndarray of int (T,)
        Ties go to the lowest state index.
    log_prob : mpmath.mpf
        log P(path, X) (``-inf`` if every path is impossible).
    """
    startprob, transmat, emission = _inputs(startprob, transmat, emission)
    T, N = emission.shape
    with mpmath.mp.workdps(int(dps)):
        pi, A, B = _mp_arrays(startprob, transmat, emission, log_emission)
        delta = [pi[j] * B[0][j] for j in range(N)]
        back = []
        for t in range(1, T):
            arg = [max(range(N), key=lambda i: (delta[i] * A[i][j], -i)) for j in range(N)]
            delta = [delta[arg[j]] * A[arg[j]][j] * B[t][j] for j in range(N)]
            back.append(arg)
        path = [max(range(N), key=lambda j: (delta[j], -j))]
        for arg in reversed(back):
            path.insert(0, arg[path[0]])
        best = delta[path[-1]]
        return np.array(path, dtype=np.intp), (mpmath.log(best) if best > 0 else mpmath.mpf("-inf"))


def naive_forward_float64(startprob, transmat, emission, log_emission: bool = True) -> float:
    """P(X) by the unscaled linear-space forward recursion in float64 (underflows).

    The textbook recursion without scaling or logs: alpha_t = (alpha_{t-1} A) * b(x_t).
    With 120-D densities (log b ~ -100 per frame) it reaches exactly 0.0 within a few frames
    -- the failure that made the paper reach for arbitrary precision.

    Parameters
    ----------
    startprob, transmat, emission
        As in :func:`forward_loglik_mpmath` (``emission`` exponentiated in float64 when
        ``log_emission`` is True).

    Returns
    -------
    float
        The likelihood itself (not its log).
    """
    startprob, transmat, emission = _inputs(startprob, transmat, emission)
    B = np.exp(emission) if log_emission else emission
    with np.errstate(under="ignore"):
        alpha = startprob * B[0]
        for t in range(1, len(B)):
            alpha = (alpha @ transmat) * B[t]
    return float(alpha.sum())
