"""Style interpolation accuracy (DESIGN section 5, interpolation (a) and (c)).

(a) The paper's test (section III, Fig. 7 c): motion synthesised at theta = 0, .25, .5,
.75, 1 should show style features "approximately linearly interpolated between the two
training samples".  :func:`interpolation_accuracy` measures how far from linear.
(c) On the procedural walker the truth is known exactly: :func:`walker_style_error`
compares the features of a synthesised motion with those of the walker generated at the
same knob.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def _features(x, name: str) -> tuple[np.ndarray, bool]:
    """(K, F) float array and whether the input was one feature (K,)."""
    a = np.asarray(x, dtype=float)
    single = a.ndim == 1
    if single:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"{name} must have shape (K,) or (K, F); got {np.shape(x)}")
    return a, single


def average_ranks(x) -> np.ndarray:
    """Ranks 1..n of ``x``, ties sharing their mean rank (``scipy.stats.rankdata(method="average")``)."""
    x = np.asarray(x, dtype=float)
    order = np.argsort(x, kind="stable")
    ranks = np.empty(x.size)
    ranks[order] = np.arange(1, x.size + 1)
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse.ravel(), weights=ranks)
    return sums[inverse.ravel()] / counts[inverse.ravel()]


def spearman(x, y) -> float:
    """Spearman's rank correlation: Pearson's of the average ranks (``scipy.stats.spearmanr``'s
    statistic; NaN when either side is constant).  Here so that every run need not import
    ``scipy.stats``, which costs 1-3 s."""
    rx, ry = average_ranks(x), average_ranks(y)
    rx, ry = rx - rx.mean(), ry - ry.mean()
    denom = np.sqrt((rx @ rx) * (ry @ ry))
    return float(rx @ ry / denom) if denom > 0 else float("nan")


def interpolation_accuracy(thetas, measured, theta_train=(0.0, 1.0), measured_train=None) -> dict:
    """How linearly a style feature follows the style value between two training motions.

    The target at each ``theta`` is the linear interpolation (or extrapolation) of the
    training measures: ``m0 + (theta - t0) / (t1 - t0) * (m1 - m0)``.

    Parameters
    ----------
    thetas : array_like, shape (K,)
        Style values at which motion was synthesised (the paper: 0, .25, .5, .75, 1).
    measured : array_like, shape (K,) or (K, F)
        The style feature(s) measured on each synthesised motion, in the feature's unit.
    theta_train : (float, float)
        Style values of the two training motions ``(t0, t1)``, distinct.
    measured_train : (m0, m1)
        The feature(s) measured on the training motions (floats, or arrays of F).

    Returns
    -------
    dict
        Per feature (floats for a 1-D ``measured``, arrays of F otherwise):
        ``target`` (K[, F]); ``abs_error`` (K[, F]) ``|measured - target|`` in the
        feature's unit; ``mean_abs_error``; ``max_abs_error``; ``relative_error``: the
        mean absolute error divided by ``|m1 - m0|`` (NaN when the training values are
        equal); ``r2``: coefficient of determination of the measures as predictions of the
        targets, ``1 - sum (measured - target)^2 / sum (target - mean target)^2`` (1 when
        exact; it penalises offsets and wrong slopes, not only scatter; NaN when the
        targets do not vary); ``monotone`` (bool): the measures, in theta order, never
        step against the direction ``m1 - m0``; ``spearman_rho``: Spearman rank
        correlation of measures with theta (:func:`spearman`, as ``scipy.stats.spearmanr``), signed so that +1
        means ordered as the training values are.
    """
    th = np.asarray(thetas, dtype=float).ravel()
    y, single = _features(measured, "measured")
    if len(th) != len(y):
        raise ValueError(f"thetas and measured must have the same length; got {len(th)} and {len(y)}")
    if len(th) < 2:
        raise ValueError(f"need at least two synthesised motions; got {len(th)}")
    if measured_train is None:
        raise ValueError("measured_train must give the feature(s) measured on the two training motions (m0, m1)")
    t0, t1 = (float(t) for t in theta_train)
    if t0 == t1:
        raise ValueError(f"theta_train must hold two distinct style values; got {theta_train}")
    m0, m1 = (np.broadcast_to(np.asarray(m, dtype=float).ravel(), (y.shape[1],)) for m in measured_train)

    target = m0 + ((th - t0) / (t1 - t0))[:, None] * (m1 - m0)
    err = np.abs(y - target)
    span = np.abs(m1 - m0)
    ss_tot = ((target - target.mean(axis=0)) ** 2).sum(axis=0)
    ss_res = ((y - target) ** 2).sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.where(span > 0, err.mean(axis=0) / span, np.nan)
        r2 = np.where(ss_tot > 0, 1.0 - ss_res / ss_tot, np.nan)

    order = np.argsort(th, kind="stable")
    direction = np.sign(m1 - m0) * np.sign(t1 - t0)        # +1: features grow with theta
    steps = np.diff(y[order], axis=0) * direction
    monotone = np.all(steps >= 0, axis=0)
    rho = np.array([spearman(th, y[:, f]) if np.ptp(y[:, f]) > 0 else np.nan
                    for f in range(y.shape[1])]) * np.where(direction == 0, 1.0, direction)

    out = {
        "target": target,
        "abs_error": err,
        "mean_abs_error": err.mean(axis=0),
        "max_abs_error": err.max(axis=0),
        "relative_error": relative,
        "r2": r2,
        "monotone": monotone,
        "spearman_rho": rho,
    }
    if single:
        out = {k: (v[:, 0] if v.ndim == 2 else (bool(v[0]) if v.dtype == bool else float(v[0])))
               for k, v in out.items()}
    return out


def _measure_table(measures, name: str, measure=None):
    """(K, F) array and feature names from a list of motions, of dicts, or an array."""
    if not isinstance(measures, np.ndarray) and len(measures) and hasattr(measures[0], "world_positions"):
        if measure is None:
            from sdtg.motion.styles import measure_styles as measure  # lazy: only for motions
        measures = [measure(m) for m in measures]
    if isinstance(measures, np.ndarray) or not len(measures) or not isinstance(measures[0], Mapping):
        a, _ = _features(measures, name)
        return a, None
    keys = [k for k in measures[0] if all(k in m for m in measures)]
    return np.array([[float(m[k]) for k in keys] for m in measures]), keys


def walker_style_error(measured, truth, measure=None) -> dict:
    """Style-feature error of synthesised motions against the walker at the same knobs.

    Parameters
    ----------
    measured : list of Motion, list of dict, or array_like (K, F)
        K synthesised motions, or their features: dicts as returned by
        ``sdtg.motion.styles.measure_styles``, or an array.
    truth : list of Motion, list of dict, or array_like (K, F)
        The procedural walker generated at the same style knobs (matched one to one with
        ``measured``), or its features.
    measure : callable, optional
        Motion -> dict of features, used for motions (default
        ``sdtg.motion.styles.measure_styles``).

    Returns
    -------
    dict
        ``abs_error`` (K, F); ``mean_abs_error``, ``max_abs_error`` and
        ``relative_error`` (mean absolute error over the spread ``max - min`` of the truth,
        NaN if it does not vary) per feature, as dicts keyed by feature name when the
        inputs are dicts (only the features present in every dict), else arrays (F,).
    """
    y, ky = _measure_table(measured, "measured", measure)
    t, kt = _measure_table(truth, "truth", measure)
    if len(y) != len(t):
        raise ValueError(f"measured and truth must hold the same number of motions; got {len(y)} and {len(t)}")
    keys = None
    if ky is not None and kt is not None:
        keys = [k for k in ky if k in kt]
        if not keys:
            raise ValueError(f"measured and truth share no feature: {ky} vs {kt}")
        y = y[:, [ky.index(k) for k in keys]]
        t = t[:, [kt.index(k) for k in keys]]
    elif (ky is None) != (kt is None):
        raise ValueError("measured and truth must both be lists of dicts or both arrays")
    if y.shape != t.shape:
        raise ValueError(f"measured and truth must have the same shape; got {y.shape} and {t.shape}")
    err = np.abs(y - t)
    spread = np.ptp(t, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.where(spread > 0, err.mean(axis=0) / spread, np.nan)
    stats = {"mean_abs_error": err.mean(axis=0), "max_abs_error": err.max(axis=0), "relative_error": relative}
    if keys is not None:
        stats = {name: dict(zip(keys, map(float, v))) for name, v in stats.items()}
    return {"abs_error": err, **stats}
