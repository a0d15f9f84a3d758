"""Log-space forward-backward and Viterbi for one sequence (DESIGN section 1, E-step).

Pure functions on log arrays: ``log_startprob`` (N,), ``log_transmat`` (N, N) with rows
indexed by the *from* state, and ``log_emission`` (T, N) = log b_j(x_t).  Zero
probabilities are ``-inf`` and stay exact: no NaN and no floating-point warnings arise
from them (an all-``-inf`` column simply propagates ``-inf``).

Why not ``scipy.special.logsumexp`` inside the time loop: each recursion step is a
log-sum-exp over N terms, and in SciPy >= 1.15 one ``logsumexp`` call costs ~170 us of
dispatch overhead (array-API layer), which would make the Python loop over time the
dominant cost of an EM iteration.  The step below is the same operation written out --
shift by the maximum, exponentiate, matrix-vector product with the *linear* transition
matrix, log, shift back -- so it has exactly logsumexp's accuracy (every term is scaled
into [0, 1] before summing) at ~5 us per step.  ``scipy.special.logsumexp`` is used for
the reductions outside the loop (likelihood, time-summed xi), and
:mod:`sdtg.model.reference` checks the whole recursion against mpmath at 50 digits.
"""
from __future__ import annotations

import numpy as np
from scipy.special import logsumexp


def _check(log_startprob, log_transmat, log_emission):
    log_emission = np.asarray(log_emission, dtype=float)
    if log_emission.ndim != 2:
        raise ValueError(f"log_emission must be a (T, N) array; got shape {log_emission.shape}")
    T, N = log_emission.shape
    if T < 1:
        raise ValueError("log_emission must have at least one frame (T >= 1)")
    log_transmat = np.asarray(log_transmat, dtype=float)
    if log_transmat.shape != (N, N):
        raise ValueError(f"log_transmat must have shape ({N}, {N}) to match log_emission; "
                         f"got {log_transmat.shape}")
    if log_startprob is not None:
        log_startprob = np.asarray(log_startprob, dtype=float)
        if log_startprob.shape != (N,):
            raise ValueError(f"log_startprob must have shape ({N},); got {log_startprob.shape}")
    for name, a in (("log_startprob", log_startprob), ("log_transmat", log_transmat),
                    ("log_emission", log_emission)):
        if a is not None and (np.isnan(a).any() or (a == np.inf).any()):
            raise ValueError(f"{name} contains NaN or +inf (log-probabilities must be <= 0 or -inf "
                             f"for probabilities, finite or -inf for densities)")
    return log_startprob, log_transmat, log_emission


def _finite_max(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """Maximum along ``axis`` with -inf maxima replaced by 0 (so a - max never gives NaN)."""
    m = a.max(axis=axis, keepdims=True)
    m[~np.isfinite(m)] = 0.0
    return m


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
        log P(x_1..x_T) = logsumexp_j log alpha_T(j).
    """
    log_startprob, log_transmat, log_emission = _check(log_startprob, log_transmat, log_emission)
    T, N = log_emission.shape
    transmat = np.exp(log_transmat)
    log_alpha = np.empty((T, N))
    log_alpha[0] = log_startprob + log_emission[0]
    prev = log_alpha[0]
    with np.errstate(divide="ignore"):  # log(0) = -inf is the intended value for impossible states
        for t in range(1, T):
            c = prev.max()
            if c == -np.inf:  # every state impossible: keep -inf, never -inf - -inf = NaN
                c = 0.0
            row = log_alpha[t]
            np.log(np.dot(np.exp(prev - c), transmat), out=row)
            row += log_emission[t]
            row += c
            prev = row
    return log_alpha, float(logsumexp(log_alpha[-1]))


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
    T, N = log_emission.shape
    transmat = np.exp(log_transmat)
    log_beta = np.empty((T, N))
    log_beta[-1] = 0.0
    with np.errstate(divide="ignore"):
        for t in range(T - 2, -1, -1):
            nxt = log_emission[t + 1] + log_beta[t + 1]
            c = nxt.max()
            if c == -np.inf:
                c = 0.0
            row = log_beta[t]
            np.log(np.dot(transmat, np.exp(nxt - c)), out=row)
            row += c
    return log_beta


def posteriors(log_alpha, log_beta, log_transmat, log_emission, log_likelihood=None):
    """State posteriors gamma and the time-summed pair posteriors xi.

    gamma_t(j) = alpha_t(j) beta_t(j) / P(X);
    xi(i, j)   = sum_{t<T} alpha_t(i) a_ij b_j(x_{t+1}) beta_{t+1}(j) / P(X).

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
    log_alpha = np.asarray(log_alpha, dtype=float)
    log_beta = np.asarray(log_beta, dtype=float)
    _, log_transmat, log_emission = _check(None, log_transmat, log_emission)
    if log_likelihood is None:
        log_likelihood = float(logsumexp(log_alpha[-1]))
    if not np.isfinite(log_likelihood):
        raise ValueError(f"log_likelihood is {log_likelihood}; posteriors are undefined")
    gamma = np.exp(log_alpha + log_beta - log_likelihood)
    # Re-normalise each row: removes the O(T eps) drift between the forward and backward sums.
    gamma /= gamma.sum(axis=1, keepdims=True)
    T, N = log_emission.shape
    if T < 2:
        return gamma, np.zeros((N, N))
    # log xi_t(i, j) without forming (T-1, N, N) logs of zero transitions through NaN:
    # -inf + finite = -inf, and the sums below only ever add -inf to finite numbers.
    right = log_emission[1:] + log_beta[1:]                      # (T-1, N)
    log_xi = log_alpha[:-1, :, None] + log_transmat[None] + right[:, None, :] - log_likelihood
    with np.errstate(divide="ignore"):
        xi_sum = np.exp(logsumexp(log_xi, axis=0))
    return gamma, xi_sum


def forward_backward(log_startprob, log_transmat, log_emission):
    """Forward, backward and posteriors in one call.

    Returns
    -------
    log_likelihood : float
    gamma : ndarray (T, N)
    xi_sum : ndarray (N, N)
    """
    log_alpha, ll = forward(log_startprob, log_transmat, log_emission)
    if not np.isfinite(ll):
        T, N = np.shape(log_emission)
        return ll, np.full((T, N), np.nan), np.full((N, N), np.nan)
    log_beta = backward(log_transmat, log_emission)
    gamma, xi_sum = posteriors(log_alpha, log_beta, log_transmat, log_emission, ll)
    return ll, gamma, xi_sum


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
    T, N = log_emission.shape
    delta = log_startprob + log_emission[0]
    back = np.empty((T, N), dtype=np.intp)
    back[0] = 0
    for t in range(1, T):
        scores = delta[:, None] + log_transmat          # (from, to); -inf stays -inf
        back[t] = scores.argmax(axis=0)
        delta = scores[back[t], np.arange(N)] + log_emission[t]
    path = np.empty(T, dtype=np.intp)
    path[-1] = int(delta.argmax())
    for t in range(T - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path, float(delta[path[-1]])
