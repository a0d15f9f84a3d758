"""Exact log-space forward-backward and Viterbi, compiled (DESIGN section 1, E-step).

Pure functions on log arrays: ``log_startprob`` (N,), ``log_transmat`` (N, N) with rows
indexed by the *from* state, and ``log_emission`` (T, N) = log b_j(x_t).  Zero
probabilities are ``-inf`` and stay exact: no NaN and no floating-point warnings arise
from them (an all-``-inf`` column simply propagates ``-inf``).

Every recursion step is an exact per-column log-sum-exp (Rabiner's alpha/beta recursions,
the E-step of the paper's Figure 4, in log space):

    log alpha_t(j) = logsumexp_i(log alpha_{t-1}(i) + log a_ij) + log b_t(j),
    log beta_t(i)  = logsumexp_j(log a_ij + log b_{t+1}(j) + log beta_{t+1}(j)),

each column shifted by its *own* largest term.  (Shifting a whole step by the single
largest log alpha, then ``exp`` and a matrix product, loses a state reachable only from a
state more than ~745 nats behind the leader: its terms underflow to 0.)  The recursions
run in numba-compiled loops (:mod:`sdtg.model._fb_kernels`, cached on disk after the first
compilation); :func:`forward_backward_batch` and :func:`viterbi_batch` run all sequences of a fit in one call.
:mod:`sdtg.model.reference` is the 50-digit mpmath referee the tests compare against.
"""
from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

_kernels = None


def _k():
    """The compiled kernels, imported on first use (numba's import is not free)."""
    global _kernels
    if _kernels is None:
        from sdtg.model import _fb_kernels
        _kernels = _fb_kernels
    return _kernels


def _as_log_array(a, name):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if np.isnan(a).any() or (a == np.inf).any():
        raise ValueError(f"{name} contains NaN or +inf (log-probabilities must be <= 0 or -inf "
                         f"for probabilities, finite or -inf for densities)")
    return a


def _check(log_startprob, log_transmat, log_emission):
    log_emission = np.asarray(log_emission, dtype=float)
    if log_emission.ndim != 2:
        raise ValueError(f"log_emission must be a (T, N) array; got shape {log_emission.shape}")
    T, N = log_emission.shape
    if T < 1 or N < 1:  # the kernels index frame 0 and state 0 unchecked
        raise ValueError(f"log_emission must have at least one frame and one state (T, N >= 1); "
                         f"got shape {log_emission.shape}")
    log_transmat = np.asarray(log_transmat, dtype=float)
    if log_transmat.shape != (N, N):
        raise ValueError(f"log_transmat must have shape ({N}, {N}) to match log_emission; "
                         f"got {log_transmat.shape}")
    if log_startprob is not None:
        log_startprob = np.asarray(log_startprob, dtype=float)
        if log_startprob.shape != (N,):
            raise ValueError(f"log_startprob must have shape ({N},); got {log_startprob.shape}")
        log_startprob = _as_log_array(log_startprob, "log_startprob")
    return (log_startprob, _as_log_array(log_transmat, "log_transmat"),
            _as_log_array(log_emission, "log_emission"))


def forward(log_startprob, log_transmat, log_emission):
    """Forward pass: log alpha_t(j) = log P(x_1..x_t, q_t = j).

    Parameters
    ----------
    log_startprob : ndarray (N,)
        log pi.
    log_transmat : ndarray (N, N)
        log A, ``log_transmat[i, j] = log P(q_{t+1} = j | q_t = i)``.
    log_emission : ndarray (T, N)
        log b_j(x_t).

    Returns
    -------
    log_alpha : ndarray (T, N)
    log_likelihood : float
        log P(x_1..x_T) = logsumexp_j log alpha_T(j) (``-inf`` for an impossible sequence).
    """
    log_startprob, log_transmat, log_emission = _check(log_startprob, log_transmat, log_emission)
    log_alpha = np.empty(log_emission.shape)
    ll = _k().forward_into(log_startprob, log_transmat, log_emission, log_alpha)
    return log_alpha, float(ll)


def backward(log_transmat, log_emission):
    """Backward pass: log beta_t(i) = log P(x_{t+1}..x_T | q_t = i), with beta_T = 1.

    Parameters
    ----------
    log_transmat : ndarray (N, N)
    log_emission : ndarray (T, N)

    Returns
    -------
    log_beta : ndarray (T, N)
    """
    _, log_transmat, log_emission = _check(None, log_transmat, log_emission)
    log_beta = np.empty(log_emission.shape)
    _k().backward_into(log_transmat, log_emission, log_beta)
    return log_beta


def posteriors(log_alpha, log_beta, log_transmat, log_emission, log_likelihood=None):
    """State posteriors gamma and the time-summed pair posteriors xi.

    gamma_t(j) = alpha_t(j) beta_t(j) / P(X);
    xi(i, j)   = sum_{t<T} alpha_t(i) a_ij b_j(x_{t+1}) beta_{t+1}(j) / P(X).

    Each term is exponentiated from log space after dividing by P(X), so it lies in [0, 1]:
    nothing overflows and only terms below ~1e-308 (negligible counts) flush to zero.  Each
    gamma_t and each xi_t is re-normalised to sum to 1 (as it does exactly), which removes
    the rounding common to all its terms (|log alpha| ~ 1e4 carries ~1e-12 of it).

    Parameters
    ----------
    log_alpha, log_beta : ndarray (T, N)
        From :func:`forward` and :func:`backward`.
    log_transmat : ndarray (N, N)
    log_emission : ndarray (T, N)
    log_likelihood : float, optional
        log P(X); recomputed from ``log_alpha`` when omitted.

    Returns
    -------
    gamma : ndarray (T, N)
        Rows sum to 1.
    xi_sum : ndarray (N, N)
        Expected transition counts; sums to T - 1.
    """
    _, log_transmat, log_emission = _check(None, log_transmat, log_emission)
    log_alpha = _as_log_array(log_alpha, "log_alpha")
    log_beta = _as_log_array(log_beta, "log_beta")
    if log_alpha.shape != log_emission.shape or log_beta.shape != log_emission.shape:
        raise ValueError(f"log_alpha {log_alpha.shape} and log_beta {log_beta.shape} must have the "
                         f"shape of log_emission {log_emission.shape}")
    if log_likelihood is None:
        with np.errstate(divide="ignore"):   # an all -inf row is rejected just below
            log_likelihood = logsumexp(log_alpha[-1])
    log_likelihood = float(log_likelihood)
    if not np.isfinite(log_likelihood):
        raise ValueError(f"log_likelihood is {log_likelihood}; posteriors are undefined")
    N = log_emission.shape[1]
    gamma = np.empty(log_emission.shape)
    xi_sum = np.zeros((N, N))
    _k().posteriors_into(log_alpha, log_beta, log_transmat, log_emission, log_likelihood, gamma, xi_sum)
    return gamma, xi_sum


def forward_backward(log_startprob, log_transmat, log_emission):
    """Forward, backward and posteriors in one call.

    Returns
    -------
    log_likelihood : float
    gamma : ndarray (T, N)
        NaN if the sequence is impossible (``log_likelihood == -inf``).
    xi_sum : ndarray (N, N)
        NaN if the sequence is impossible.
    """
    log_startprob, log_transmat, log_emission = _check(log_startprob, log_transmat, log_emission)
    T = len(log_emission)
    ll, gamma, first, xi_sum = _batch(log_startprob, log_transmat, log_emission, np.array([0, T]))
    return float(ll[0]), gamma, xi_sum


def forward_backward_batch(log_startprob, log_transmat, log_emission, bounds):
    """Forward-backward over all sequences of a fit at once (one compiled call).

    Parameters
    ----------
    log_startprob : ndarray (N,)
    log_transmat : ndarray (N, N)
    log_emission : ndarray (T, N)
        The sequences' log b_j(x_t) concatenated in time.
    bounds : array of int (K + 1,)
        Sequence k is rows ``bounds[k]:bounds[k + 1]``; ``bounds[0] = 0``, ``bounds[-1] = T``,
        strictly increasing (every sequence has at least one frame).

    Returns
    -------
    log_likelihood : ndarray (K,)
        log P(X_k) per sequence.
    gamma : ndarray (T, N)
        State posteriors; rows sum to 1 (NaN on the rows of an impossible sequence).
    first : ndarray (N,)
        sum_k gamma_k[0], the M-step's start counts.
    xi_sum : ndarray (N, N)
        Expected transition counts summed over time and sequences (sums to T - K).
        ``first`` and ``xi_sum`` are NaN if any sequence is impossible.
    """
    log_startprob, log_transmat, log_emission = _check(log_startprob, log_transmat, log_emission)
    return _batch(log_startprob, log_transmat, log_emission, _check_bounds(bounds, len(log_emission)))


def _check_bounds(bounds, T):
    bounds = np.asarray(bounds)
    if (bounds.ndim != 1 or len(bounds) < 2 or not np.issubdtype(bounds.dtype, np.integer)
            or bounds[0] != 0 or bounds[-1] != T or (np.diff(bounds) < 1).any()):
        raise ValueError(f"bounds must be strictly increasing integer offsets from 0 to "
                         f"{T} (the frames of log_emission); got {bounds!r}")
    return np.ascontiguousarray(bounds, dtype=np.int64)


def _batch(log_startprob, log_transmat, log_emission, bounds):
    T, N = log_emission.shape
    bounds = np.ascontiguousarray(bounds, dtype=np.int64)
    loglik = np.empty(len(bounds) - 1)
    gamma = np.empty((T, N))
    first = np.zeros(N)
    xi_sum = np.zeros((N, N))
    _k().forward_backward_batch_into(log_startprob, log_transmat, log_emission, bounds,
                                     loglik, gamma, first, xi_sum)
    return loglik, gamma, first, xi_sum


def viterbi(log_startprob, log_transmat, log_emission):
    """Most probable state path (Viterbi, max-product in log space).

    Parameters
    ----------
    log_startprob : ndarray (N,)
    log_transmat : ndarray (N, N)
    log_emission : ndarray (T, N)

    Returns
    -------
    path : ndarray of int (T,)
        argmax over state sequences of P(q, X); ties go to the lowest state index.
    log_prob : float
        log P(path, X).
    """
    log_startprob, log_transmat, log_emission = _check(log_startprob, log_transmat, log_emission)
    path = np.empty(len(log_emission), dtype=np.int64)
    log_prob = _k().viterbi_into(log_startprob, log_transmat, log_emission, path)
    return path.astype(np.intp, copy=False), float(log_prob)


def viterbi_batch(log_startprob, log_transmat, log_emission, bounds):
    """:func:`viterbi` for all sequences of a fit at once (one compiled call).

    Parameters
    ----------
    log_startprob : ndarray (N,)
    log_transmat : ndarray (N, N)
    log_emission : ndarray (T, N)
        The sequences' log b_j(x_t) concatenated in time.
    bounds : array of int (K + 1,)
        As in :func:`forward_backward_batch`.

    Returns
    -------
    paths : ndarray of int (T,)
        Rows ``bounds[k]:bounds[k + 1]`` hold sequence k's most probable path.
    log_prob : ndarray (K,)
        log P(path_k, X_k).
    """
    log_startprob, log_transmat, log_emission = _check(log_startprob, log_transmat, log_emission)
    bounds = _check_bounds(bounds, len(log_emission))
    paths = np.empty(len(log_emission), dtype=np.int64)
    log_prob = np.empty(len(bounds) - 1)
    _k().viterbi_batch_into(log_startprob, log_transmat, log_emission, bounds, paths, log_prob)
    return paths.astype(np.intp, copy=False), log_prob
