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

import itertools
import numbers
import warnings

import numpy as np

from sdtg.model import emissions as em
from sdtg.model.forward_backward import forward_backward

#: Grid points per style dimension of the coarse search that picks EM's starting point.
GRID_POINTS = {1: 21, 2: 9, 3: 5}


class StyleEstimationWarning(UserWarning):
    """The estimated style is not well determined: flat likelihood, or stopped at the bound."""


def _posteriors(model, X, theta):
    omega = np.broadcast_to(np.append(theta, 1.0), (len(X), len(theta) + 1))
    log_comp = em.component_log_likelihoods(X, omega, model.weights_, model.means_, model.covariances_)
    log_b = em.mixture_log_likelihoods(log_comp)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        ll, gamma, _ = forward_backward(np.log(model.startprob_), np.log(model.transmat_), log_b)
    if not np.isfinite(ll) or not np.isfinite(gamma).all():
        return -np.inf, None
    return float(ll), em.component_responsibilities(gamma, log_comp, log_b)


def style_box(model, bound: float) -> tuple[np.ndarray, np.ndarray]:
    """The search box: the training style range widened by ``bound`` spans on each side.

    A dimension whose training values do not vary (span 0) gets a unit span.
    """
    lo = np.atleast_1d(np.asarray(getattr(model, "style_min_", np.zeros(model.n_style_)), dtype=float))
    hi = np.atleast_1d(np.asarray(getattr(model, "style_max_", np.ones(model.n_style_)), dtype=float))
    span = np.where(hi - lo > 0, hi - lo, 1.0)
    return lo - bound * span, hi + bound * span


def estimate_style(model, X, init=None, n_iter: int = 100, tol: float = 1e-8, bound: float = 1.0):
    """Maximum-likelihood style theta of sequence ``X`` under a fitted StyleHMM, within a box.

    The search is confined to the training style range widened by ``bound`` times its span on
    each side (``bound=1``: a model trained on theta in [0, 1] answers in [-1, 2]): outside it
    the linear mean ``Z [theta; 1]`` is an extrapolation the data never supported.  A coarse
    grid over the box (:data:`GRID_POINTS` per dimension) picks the start, unless ``init`` is
    given; then EM steps (module docstring) projected on the box, each accepted only if the
    log-likelihood does not fall (otherwise halved towards the current theta), so the result
    never diverges.

    Parameters
    ----------
    model : StyleHMM
        A fitted model with P >= 1 style dimensions.
    X : ndarray (T, D)
    init : array-like (P,), optional
        Starting theta (clipped to the box); default the best point of the coarse grid.
    n_iter : int
        Maximum EM iterations (>= 0).
    tol : float
        Stop when the log-likelihood gains less than ``tol`` (relative to |LL|, with a floor of 1).
    bound : float
        Half-width of the box beyond the training range, in training spans (>= 0).

    Returns
    -------
    theta : ndarray (P,)
    log_likelihood : float
        log P(X | theta) at the returned theta.

    Warns
    -----
    StyleEstimationWarning
        When the log-likelihood varies by less than 1e-6 nats per frame over the whole box
        (theta is not determined by ``X``), or when the maximum lies on the box's boundary.

    Raises
    ------
    ValueError
        Bad arguments, or ``X`` has zero likelihood at every grid point of the box.
    """
    model._check_fitted()
    X = model._check_sequence(X)
    P = model.n_style_
    if P < 1:
        raise ValueError("the model has no style dimensions (P = 0): there is nothing to estimate")
    if isinstance(n_iter, bool) or not isinstance(n_iter, numbers.Integral) or n_iter < 0:
        raise ValueError(f"n_iter must be an integer >= 0; got {n_iter!r}")
    if not isinstance(tol, numbers.Real) or not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be a finite number >= 0; got {tol!r}")
    if not isinstance(bound, numbers.Real) or not np.isfinite(bound) or bound < 0:
        raise ValueError(f"bound must be a finite number >= 0 (training spans); got {bound!r}")
    lo, hi = style_box(model, float(bound))

    def loglik(theta):
        return _posteriors(model, X, theta)[0]

    axes = [np.linspace(a, b, GRID_POINTS.get(P, 4)) for a, b in zip(lo, hi)]
    grid = [np.array(t) for t in itertools.product(*axes)]
    grid_ll = np.array([loglik(t) for t in grid])
    if init is None:
        if not np.isfinite(grid_ll).any():
            raise ValueError("X has zero likelihood under the model at every style of the search box "
                             f"[{lo.tolist()}, {hi.tolist()}]: it is not motion of this model's kind")
        theta = grid[int(np.argmax(grid_ll))]
    else:
        theta = np.atleast_1d(np.asarray(init, dtype=float)).ravel()
        if theta.shape != (P,) or not np.isfinite(theta).all():
            raise ValueError(f"init must be {P} finite value(s); got {init!r}")
        theta = np.clip(theta, lo, hi)
    finite = grid_ll[np.isfinite(grid_ll)]
    if finite.size and np.ptp(finite) < 1e-6 * len(X):
        warnings.warn(f"the log-likelihood is flat in theta over [{lo.tolist()}, {hi.tolist()}] "
                      f"(range {np.ptp(finite):.3g} nats over {len(X)} frames): the style is not "
                      "determined by this sequence", StyleEstimationWarning, stacklevel=3)

    W = model.means_[..., :P]          # (N, M, D, P)
    mu = model.means_[..., P]          # (N, M, D)
    N, M = model.weights_.shape
    K = np.stack([[model.covariances_[j][m].precision_ for m in range(M)] for j in range(N)])
    KW = K @ W                          # (N, M, D, P)
    WKW = np.swapaxes(W, -1, -2) @ KW   # (N, M, P, P)
    ll, resp = _posteriors(model, X, theta)
    for _ in range(int(n_iter)):
        if resp is None:
            break
        G = resp.sum(axis=0)                                            # (N, M)
        r = np.einsum("tnm,td->nmd", resp, X) - G[..., None] * mu       # (N, M, D)
        A = np.einsum("nm,nmpq->pq", G, WKW)
        b = np.einsum("nmdp,nmd->p", KW, r)
        if not (np.isfinite(A).all() and np.isfinite(b).all()):
            break
        # a tiny ridge keeps a flat direction (A singular) at the current theta
        ridge = 1e-12 * max(np.trace(A) / P, np.finfo(float).tiny)
        target = np.clip(np.linalg.solve(A + ridge * np.eye(P), b + ridge * theta), lo, hi)
        step = target - theta
        for _halving in range(20):   # projected step: accept only a non-decreasing likelihood
            new_ll, new_resp = _posteriors(model, X, theta + step)
            if new_ll >= ll:
                break
            step = 0.5 * step
        else:
            break
        gain = new_ll - ll
        theta, ll, resp = theta + step, new_ll, new_resp
        if gain <= tol * max(1.0, abs(ll)):
            break
    span = hi - lo
    if np.any(np.isclose(theta, lo, rtol=0, atol=1e-9 * span)) or np.any(np.isclose(theta, hi, rtol=0,
                                                                                     atol=1e-9 * span)):
        warnings.warn(f"the estimated style {theta.tolist()} lies on the search bound "
                      f"[{lo.tolist()}, {hi.tolist()}] ({bound:g} training spans beyond the training "
                      "range): the likelihood still rises outside it", StyleEstimationWarning, stacklevel=3)
    return theta, float(ll)


def style_profile(model, X, theta, n_points: int = 21, bound: float = 1.0):
    """The log-likelihood of ``X`` along each style axis through ``theta``, over the search box.

    For dimension ``p`` the other dimensions stay at ``theta``; ``theta_p`` runs over
    ``n_points`` evenly spaced values of the box of :func:`style_box` (``bound`` training spans
    beyond the training range).  A profile whose range is a fraction of a nat says that the
    sequence does not determine that dimension: e.g. a take whose frames a state with zero style
    slope absorbs (its emission does not depend on theta, so neither does the likelihood).

    Parameters
    ----------
    model : StyleHMM
        Fitted, P >= 1.
    X : ndarray (T, D)
    theta : array-like (P,)
        The point the axes pass through (typically :func:`estimate_style`'s answer).
    n_points : int
        Values per axis (>= 2).
    bound : float
        Half-width of the box beyond the training range, in training spans (>= 0).

    Returns
    -------
    axes : ndarray (P, n_points)
        The values of each dimension.
    log_likelihood : ndarray (P, n_points)
        ``log P(X | theta with theta_p = axes[p, i])``; -inf where X has zero likelihood.
    """
    model._check_fitted()
    X = model._check_sequence(X)
    P = model.n_style_
    theta = np.atleast_1d(np.asarray(theta, dtype=float)).ravel()
    if theta.shape != (P,) or not np.isfinite(theta).all():
        raise ValueError(f"theta must be {P} finite value(s); got {theta.tolist()}")
    if isinstance(n_points, bool) or not isinstance(n_points, numbers.Integral) or n_points < 2:
        raise ValueError(f"n_points must be an integer >= 2; got {n_points!r}")
    if not isinstance(bound, numbers.Real) or not np.isfinite(bound) or bound < 0:
        raise ValueError(f"bound must be a finite number >= 0 (training spans); got {bound!r}")
    lo, hi = style_box(model, float(bound))
    axes = np.linspace(lo, hi, int(n_points)).T          # (P, n_points)
    ll = np.empty_like(axes)
    for p in range(P):
        for i, value in enumerate(axes[p]):
            point = theta.copy()
            point[p] = value
            ll[p, i] = _posteriors(model, X, point)[0]
    return axes, ll


def zero_slope_share(model, X, theta) -> np.ndarray:
    """Per style dimension, the share of ``X``'s frames that components without a style slope explain.

    A component (j, m) has no slope on dimension ``p`` when ``W_jm[:, p]`` is exactly zero (as
    the fit leaves a component that one training style alone feeds, or a model built so).  The
    share is the posterior responsibility of those components at ``theta``, averaged over
    frames: 1 means theta_p has no say in this sequence's likelihood.

    Returns
    -------
    ndarray (P,)
        In [0, 1]; NaN when X has zero likelihood at ``theta``.
    """
    model._check_fitted()
    X = model._check_sequence(X)
    P = model.n_style_
    theta = np.atleast_1d(np.asarray(theta, dtype=float)).ravel()
    if theta.shape != (P,):
        raise ValueError(f"theta must be {P} value(s); got {theta.tolist()}")
    _, resp = _posteriors(model, X, theta)
    if resp is None:
        return np.full(P, np.nan)
    flat = np.all(model.means_[..., :P] == 0.0, axis=2)   # (N, M, P): W_jm[:, p] == 0
    per_frame = resp.sum(axis=0) / len(X)                  # (N, M)
    return np.einsum("nm,nmp->p", per_frame, flat.astype(float))
