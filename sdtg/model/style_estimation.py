"""Style estimation: the theta that best explains an observed motion (beyond the paper).

This is the recognition step of the parametric HMM (Wilson & Bobick 1999, the paper's
reference [9]): with the model fixed, EM over theta alone.  Given the posteriors
gamma_t(j, m) at the current theta, the expected complete-data log-likelihood is a
quadratic in theta,

    Q(theta) = -1/2 sum_t sum_jm gamma_t(j,m) (x_t - W_jm theta - mu_jm)^T K_jm (x_t - W_jm theta - mu_jm),

maximised in closed form by

    theta = [sum_jm G_jm W_jm^T K_jm W_jm]^-1 sum_jm W_jm^T K_jm r_jm,
    G_jm = sum_t gamma_t(j,m),  r_jm = sum_t gamma_t(j,m) (x_t - mu_jm),

where K_jm is the structured precision of component (j, m).  Each step cannot lower the
likelihood (generalised EM), so iterating converges to a local maximum.
"""
from __future__ import annotations

import numpy as np

from sdtg.model import emissions as em
from sdtg.model.forward_backward import forward_backward


def _posteriors(model, X, theta):
    omega = np.broadcast_to(np.append(theta, 1.0), (len(X), len(theta) + 1))
    log_comp = em.component_log_likelihoods(X, omega, model.weights_, model.means_, model.covariances_)
    log_b = em.mixture_log_likelihoods(log_comp)
    with np.errstate(divide="ignore"):
        ll, gamma, _ = forward_backward(np.log(model.startprob_), np.log(model.transmat_), log_b)
    return ll, em.component_responsibilities(gamma, log_comp, log_b)


def estimate_style(model, X, init=None, n_iter: int = 100, tol: float = 1e-8):
    """Maximum-likelihood style theta of sequence ``X`` under a fitted StyleHMM.

    Parameters
    ----------
    model : StyleHMM
        A fitted model with P >= 1 style dimensions.
    X : ndarray (T, D)
    init : array-like (P,), optional
        Starting theta; default the midpoint of the training style range (or 0).
    n_iter : int
        Maximum EM iterations.
    tol : float
        Stop when the log-likelihood gains less than ``tol`` (relative to |LL|, with a floor of 1).

    Returns
    -------
    theta : ndarray (P,)
    log_likelihood : float
        log P(X | theta) at the returned theta.
    """
    model._check_fitted()
    X = model._check_sequence(X)
    P = model.n_style_
    if P < 1:
        raise ValueError("the model has no style dimensions (P = 0): there is nothing to estimate")
    if init is None:
        lo, hi = getattr(model, "style_min_", None), getattr(model, "style_max_", None)
        theta = 0.5 * (np.asarray(lo) + np.asarray(hi)) if lo is not None else np.zeros(P)
    else:
        theta = np.atleast_1d(np.asarray(init, dtype=float)).ravel()
        if theta.shape != (P,) or not np.isfinite(theta).all():
            raise ValueError(f"init must be {P} finite value(s); got {init!r}")
    W = model.means_[..., :P]          # (N, M, D, P)
    mu = model.means_[..., P]          # (N, M, D)
    N, M = model.weights_.shape
    K = np.stack([[model.covariances_[j][m].precision_ for m in range(M)] for j in range(N)])
    KW = K @ W                          # (N, M, D, P)
    WKW = np.swapaxes(W, -1, -2) @ KW   # (N, M, P, P)
    ll, resp = _posteriors(model, X, theta)
    for _ in range(n_iter):
        G = resp.sum(axis=0)                                            # (N, M)
        r = np.einsum("tnm,td->nmd", resp, X) - G[..., None] * mu       # (N, M, D)
        A = np.einsum("nm,nmpq->pq", G, WKW)
        b = np.einsum("nmdp,nmd->p", KW, r)
        theta = np.linalg.lstsq(A, b, rcond=None)[0]
        new_ll, resp = _posteriors(model, X, theta)
        gain = new_ll - ll
        ll = new_ll
        if abs(gain) <= tol * max(1.0, abs(ll)):
            break
    return theta, float(ll)
