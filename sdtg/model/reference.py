"""Arbitrary precision as the referee for the float64 log-space forward pass (DESIGN section 1).

The paper (section III) ran its EM in the MAPM arbitrary-precision library because products
of many small probabilities underflow in float64.  :func:`naive_forward_float64` shows the
underflow (the unscaled linear-space recursion reaches exactly 0.0); :func:`forward_loglik_mpmath`
runs the same linear-space recursion at 50+ significant digits, where nothing underflows,
and serves as the exact reference the log-space implementation is tested against.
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
        mpf = mpmath.mpf
        pi = [mpf(float(p)) for p in startprob]
        A = [[mpf(float(a)) for a in row] for row in transmat]
        if log_emission:
            B = [[mpmath.exp(mpf(float(v))) for v in row] for row in emission]
        else:
            B = [[mpf(float(v)) for v in row] for row in emission]
        alpha = [pi[j] * B[0][j] for j in range(N)]
        for t in range(1, T):
            alpha = [mpmath.fsum(alpha[i] * A[i][j] for i in range(N)) * B[t][j] for j in range(N)]
        total = mpmath.fsum(alpha)
        return mpmath.log(total) if total > 0 else mpf("-inf")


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
