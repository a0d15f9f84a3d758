"""Does each style dimension move its own measure?  Direct and cross effects over a theta grid (P >= 2).

With P style dimensions and one measure per dimension, the synthesis along a grid of thetas gives
``measured[g, p]``.  The least-squares plane ``measured[:, p] ~ a_p + sum_q S[p, q] theta[:, q]``
gives the effect matrix ``S`` (measure units per unit theta): ``S[p, p]`` is dimension ``p``'s
direct effect on its own measure, ``S[p, q]`` (q != p) the cross-effect of dimension ``q`` on
measure ``p``.  The issue's bar: every cross-effect under a third of the direct one,
``|S[p, q]| / |S[p, p]| < 1/3``.
"""
from __future__ import annotations

import numpy as np


def style_effects(thetas, measured) -> np.ndarray:
    """The effect matrix ``S`` (P, P): least-squares slopes of each measure on every dimension.

    Parameters
    ----------
    thetas : array_like (G, P)
        The grid (it must span every dimension: the design ``[theta, 1]`` of full column rank).
    measured : array_like (G, P)
        Measure ``p`` of the motion synthesised at ``thetas[g]``; rows with a NaN are left out.

    Returns
    -------
    ndarray (P, P)
        ``S[p, q]``: change of measure ``p`` per unit of theta_q.

    Raises
    ------
    ValueError
        Shapes disagree, or the finite rows do not span the dimensions.
    """
    th = np.asarray(thetas, dtype=float)
    y = np.asarray(measured, dtype=float)
    if th.ndim != 2 or y.shape != th.shape:
        raise ValueError(f"thetas and measured must both be (G, P); got {np.shape(thetas)} and {np.shape(measured)}")
    ok = np.isfinite(th).all(axis=1) & np.isfinite(y).all(axis=1)
    design = np.column_stack([th[ok], np.ones(int(ok.sum()))])
    if np.linalg.matrix_rank(design) < design.shape[1]:
        raise ValueError(f"the grid's {int(ok.sum())} finite rows do not span the {th.shape[1]} style dimensions")
    coef, *_ = np.linalg.lstsq(design, y[ok], rcond=None)     # (P + 1, P): column p is measure p's plane
    return coef[:-1].T


def cross_effect_ratios(effects) -> np.ndarray:
    """``|S[p, q]| / |S[p, p]|`` (P, P), NaN on the diagonal (and inf where a direct effect is 0)."""
    S = np.asarray(effects, dtype=float)
    direct = np.abs(np.diag(S))[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.abs(S) / direct
    np.fill_diagonal(r, np.nan)
    return r
