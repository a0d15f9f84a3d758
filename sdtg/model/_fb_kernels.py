"""Compiled (numba) kernels of :mod:`sdtg.model.forward_backward`; import that module, not this one.

Kept apart so that ``import sdtg`` does not import numba: the kernels load (from numba's
on-disk cache after the first run, ``cache=True``) on the first forward-backward call.

Every kernel works on float64 C-contiguous arrays that the caller has validated (no NaN,
no +inf) and writes into buffers the caller allocates, so each compiles for exactly one
type signature.  Zero probabilities are -inf: ``exp(-inf) = 0`` and ``-inf + finite = -inf``
are exact, and a column whose terms are all -inf is set to -inf explicitly (never
``-inf - -inf = NaN``).
"""
from __future__ import annotations

import time

_STARTED = time.perf_counter()   # numba's import and the compilation below: sdtg.compiled

import math  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402

from sdtg._jit import f8, i8, inp, out  # noqa: E402

NEG_INF = -np.inf


def _jit(*signature):
    """One explicit signature per kernel (:mod:`sdtg._jit`): compiled, or loaded from numba's
    cache, when this module is imported."""
    return numba.njit(signature, cache=True, nogil=True, error_model="numpy")


@_jit(inp(f8, 1), inp(f8, 2), inp(f8, 2), out(f8, 2))
def forward_into(log_pi, log_A, log_b, log_alpha):
    """log alpha_t(j) = logsumexp_i(log alpha_{t-1}(i) + log a_ij) + log b_t(j); returns log P(X).

    Each column is shifted by *its own* maximum term, so no term that matters for that
    column is scaled below exp's range (the exact per-column log-sum-exp).
    """
    T, N = log_b.shape
    for j in range(N):
        log_alpha[0, j] = log_pi[j] + log_b[0, j]
    for t in range(1, T):
        for j in range(N):
            m = NEG_INF
            for i in range(N):
                v = log_alpha[t - 1, i] + log_A[i, j]
                if v > m:
                    m = v
            if m == NEG_INF:
                log_alpha[t, j] = NEG_INF
                continue
            s = 0.0
            for i in range(N):
                s += math.exp(log_alpha[t - 1, i] + log_A[i, j] - m)
            log_alpha[t, j] = m + math.log(s) + log_b[t, j]
    m = NEG_INF                         # log P(X) = logsumexp_j log alpha_T(j)
    for j in range(N):
        if log_alpha[T - 1, j] > m:
            m = log_alpha[T - 1, j]
    if m == NEG_INF:
        return NEG_INF
    s = 0.0
    for j in range(N):
        s += math.exp(log_alpha[T - 1, j] - m)
    return m + math.log(s)


@_jit(inp(f8, 2), inp(f8, 2), out(f8, 2))
def backward_into(log_A, log_b, log_beta):
    """log beta_t(i) = logsumexp_j(log a_ij + log b_{t+1}(j) + log beta_{t+1}(j)), beta_T = 1."""
    T, N = log_b.shape
    nxt = np.empty(N)
    for i in range(N):
        log_beta[T - 1, i] = 0.0
    for t in range(T - 2, -1, -1):
        for j in range(N):
            nxt[j] = log_b[t + 1, j] + log_beta[t + 1, j]
        for i in range(N):
            m = NEG_INF
            for j in range(N):
                v = log_A[i, j] + nxt[j]
                if v > m:
                    m = v
            if m == NEG_INF:
                log_beta[t, i] = NEG_INF
                continue
            s = 0.0
            for j in range(N):
                s += math.exp(log_A[i, j] + nxt[j] - m)
            log_beta[t, i] = m + math.log(s)


@_jit(inp(f8, 2), inp(f8, 2), inp(f8, 2), inp(f8, 2), f8, out(f8, 2), out(f8, 2))
def posteriors_into(log_alpha, log_beta, log_A, log_b, log_lik, gamma, xi_sum):
    """gamma_t(j) = alpha_t(j) beta_t(j) / P(X), each row re-normalised; ADDS the time-summed
    xi(i, j) = sum_t alpha_t(i) a_ij b_{t+1}(j) beta_{t+1}(j) / P(X) to ``xi_sum`` (each
    xi_t re-normalised to sum to 1).

    Every term is a probability (its log is <= 0 up to round-off), so it is exponentiated
    directly: nothing overflows, and a term below 1e-308 is lost only in absolute terms
    (an expected count, not a ratio).  ``gamma`` may be the same array as ``log_alpha``
    (row t of log alpha is read before it is overwritten).
    """
    T, N = log_b.shape
    right = np.empty(N)
    xi_t = np.empty((N, N))
    for t in range(T):
        if t + 1 < T:
            for j in range(N):
                right[j] = log_b[t + 1, j] + log_beta[t + 1, j] - log_lik
            s = 0.0
            for i in range(N):
                la = log_alpha[t, i]
                for j in range(N):
                    x = math.exp(la + log_A[i, j] + right[j]) if la != NEG_INF else 0.0
                    xi_t[i, j] = x
                    s += x
            # sum_ij xi_t(i, j) = 1 exactly; dividing removes the common rounding of the
            # exponents (|log alpha| ~ 1e4 carries ~1e-12 of it), as for gamma below.
            if s > 0.0:
                for i in range(N):
                    for j in range(N):
                        xi_sum[i, j] += xi_t[i, j] / s
        s = 0.0
        for j in range(N):
            g = math.exp(log_alpha[t, j] + log_beta[t, j] - log_lik)
            gamma[t, j] = g
            s += g
        if s > 0.0:  # removes the O(T eps) drift between the forward and backward sums
            for j in range(N):
                gamma[t, j] /= s


@_jit(inp(f8, 1), inp(f8, 2), inp(f8, 2), inp(i8, 1), out(f8, 1), out(f8, 2), out(f8, 1), out(f8, 2))
def forward_backward_batch_into(log_pi, log_A, log_b, bounds, loglik, gamma, first, xi_sum):
    """All sequences of a fit (rows ``bounds[k]:bounds[k+1]`` of ``log_b``) in one call.

    Writes ``loglik[k]``, ``gamma`` (T, N), and adds to ``first`` (sum_k gamma_k[0]) and
    ``xi_sum``.  An impossible sequence (log P = -inf) gets NaN gamma rows, which also make
    ``first`` and ``xi_sum`` NaN: its posteriors are undefined.
    """
    K = bounds.shape[0] - 1
    N = log_b.shape[1]
    longest = 0
    for k in range(K):
        if bounds[k + 1] - bounds[k] > longest:
            longest = bounds[k + 1] - bounds[k]
    log_beta_buf = np.empty((longest, N))
    for k in range(K):
        a, b = bounds[k], bounds[k + 1]
        lb = log_b[a:b]
        g = gamma[a:b]              # holds log alpha until _posteriors_into overwrites it
        beta = log_beta_buf[:b - a]
        ll = forward_into(log_pi, log_A, lb, g)
        loglik[k] = ll
        if not math.isfinite(ll):
            for t in range(b - a):
                for j in range(N):
                    g[t, j] = np.nan
            for j in range(N):
                first[j] = np.nan
                for i in range(N):
                    xi_sum[i, j] = np.nan
            continue
        backward_into(log_A, lb, beta)
        posteriors_into(g, beta, log_A, lb, ll, g, xi_sum)
        for j in range(N):
            first[j] += g[0, j]


@_jit(inp(f8, 1), inp(f8, 2), inp(f8, 2), out(i8, 1))
def viterbi_into(log_pi, log_A, log_b, path):
    """Max-product recursion in log space (additions only: exact in float64); writes the
    arg-max path (ties to the lowest state index) and returns log P(path, X)."""
    T, N = log_b.shape
    back = np.empty((T, N), dtype=np.int64)
    delta = np.empty(N)
    new = np.empty(N)
    for j in range(N):
        delta[j] = log_pi[j] + log_b[0, j]
        back[0, j] = 0
    for t in range(1, T):
        for j in range(N):
            best = delta[0] + log_A[0, j]
            arg = 0
            for i in range(1, N):
                v = delta[i] + log_A[i, j]
                if v > best:
                    best = v
                    arg = i
            back[t, j] = arg
            new[j] = best + log_b[t, j]
        for j in range(N):
            delta[j] = new[j]
    last = 0
    for j in range(1, N):
        if delta[j] > delta[last]:
            last = j
    path[T - 1] = last
    for t in range(T - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return delta[last]


@_jit(inp(f8, 1), inp(f8, 2), inp(f8, 2), inp(i8, 1), out(i8, 1), out(f8, 1))
def viterbi_batch_into(log_pi, log_A, log_b, bounds, paths, log_probs):
    """:func:`viterbi_into` for every sequence ``bounds[k]:bounds[k+1]`` of ``log_b``."""
    for k in range(bounds.shape[0] - 1):
        a, b = bounds[k], bounds[k + 1]
        log_probs[k] = viterbi_into(log_pi, log_A, log_b[a:b], paths[a:b])


from sdtg.compiled import record_import  # noqa: E402

record_import(__name__, _STARTED)
