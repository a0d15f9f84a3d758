"""Does the style value steer the motion?  Measures of syntheses along a theta grid.

The paper's test (section IV, interpolation (a)) measures a style feature -- a named measure
of :data:`sdtg.motion.styles.STYLE_MEASURES`, e.g. the right hand's height -- on motion
synthesised at each theta of a grid and compares it with the straight line through the same
measure of the two training ends.  Beside it:

- :func:`speed_test`: the forward speed along the grid against the same straight line drawn
  through the training takes' speeds (a synthesis that keeps its style but stops walking
  fails it);
- :func:`reproduction_test`: the grid's training values (theta = the ends) against their own
  takes: the style measure, and the poses after DTW, closer to the own end than to the other;
- :func:`walker_truth_comparison`: interpolation (c), for the procedural walker, whose motion
  at any theta is known exactly.

All functions take one style dimension (theta of shape (K,) or (K, 1)); the linear tests
answer None for more dimensions or for training takes that share one theta (no line to draw).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdtg.metrics.aggregate import finite_mean


def style_measure(name: str, motion) -> float:
    """A named style measure of a motion, NaN where the motion is too degenerate to have one.

    Parameters
    ----------
    name : str
        A key of :data:`sdtg.motion.styles.STYLE_MEASURES` (``"speed"``, ``"hand_height_right"``, ...).
    motion : Motion

    Returns
    -------
    float
        The measure in its unit (m, m/s, steps/min), or NaN when the measure cannot be taken on
        this motion (it raises ValueError, FloatingPointError or IndexError: e.g. a synthesis too
        short or too still to have footfalls).

    Raises
    ------
    KeyError
        ``name`` is not a style measure (the message lists the known ones).
    """
    from sdtg.motion.styles import STYLE_MEASURES

    if name not in STYLE_MEASURES:
        raise KeyError(f"style measure {name!r} is unknown; known: {sorted(STYLE_MEASURES)}")
    try:
        return float(STYLE_MEASURES[name](motion))
    except (ValueError, FloatingPointError, IndexError):
        return math.nan


def _one_style(theta, name: str) -> np.ndarray | None:
    """``theta`` as a 1-D float array for one style dimension ((K,) or (K, 1)); None for more."""
    a = np.asarray(theta, dtype=float)
    if a.ndim == 2 and a.shape[1] == 1:
        return a[:, 0]
    if a.ndim == 1:
        return a
    if a.ndim == 2:
        return None
    raise ValueError(f"{name} must have shape (K,) or (K, P); got {a.shape}")


def _line_ends(train_theta) -> tuple | None:
    """``(t, lo, hi)``: one-style training thetas and their ends, or None when there is no line."""
    t = _one_style(train_theta, "train_theta")
    if t is None or np.ptp(t) <= 0:
        return None
    return t, t.min(), t.max()


def _end_means(values, theta, lo, hi) -> tuple[float, float]:
    """Mean of ``values`` over the takes at ``lo`` and over those at ``hi`` (finite values only)."""
    values = list(values)
    return (finite_mean([v for v, th in zip(values, theta) if th == lo]),
            finite_mean([v for v, th in zip(values, theta) if th == hi]))


@dataclass
class InterpolationTest:
    """Interpolation (a): a style measure along the grid against the line through the training ends.

    Attributes
    ----------
    target : ndarray (G,)
        The line at each grid theta (measure units).
    train_theta : (float, float)
        The training ends ``(lo, hi)``.
    train_measure : (float, float)
        The measure at each end: mean over the training takes at that end.
    accuracy : dict
        :func:`sdtg.metrics.interpolation_accuracy`'s result.
    """

    target: np.ndarray
    train_theta: tuple
    train_measure: tuple
    accuracy: dict

    def as_metrics(self) -> dict:
        """``interp_mae``, ``interp_max_error`` (measure units), ``interp_relative_error`` (of the
        ends' span), ``interp_r2``, ``interp_monotone`` (0/1), ``interp_spearman``."""
        acc = self.accuracy
        return {"interp_mae": acc["mean_abs_error"], "interp_max_error": acc["max_abs_error"],
                "interp_relative_error": acc["relative_error"], "interp_r2": acc["r2"],
                "interp_monotone": float(acc["monotone"]), "interp_spearman": acc["spearman_rho"]}


def interpolation_test(grid_theta, synth_measure, train_theta, train_measure) -> InterpolationTest | None:
    """The paper's interpolation test (a) of a style measure over a theta grid.

    Parameters
    ----------
    grid_theta : array_like (G,) or (G, 1)
        The thetas motion was synthesised at.
    synth_measure : array_like (G,)
        The style measure of each synthesis (:func:`style_measure`).
    train_theta : array_like (K,) or (K, P)
        The training takes' thetas.
    train_measure : array_like (K,)
        The same measure of each training take (as captured).

    Returns
    -------
    InterpolationTest or None
        None when there is no line to test against: more than one style dimension, one
        training theta only, or a measure that is NaN on a synthesis or at an end; and for a
        grid of one theta (a study that synthesises once), whose accuracy (R², monotonicity,
        rank correlation) is undefined.
    """
    ends = _line_ends(train_theta)
    if ends is None or np.size(synth_measure) < 2:
        return None
    t, lo, hi = ends
    m0, m1 = _end_means(train_measure, t, lo, hi)
    y = np.array(synth_measure)
    if not (np.isfinite(y).all() and np.isfinite([m0, m1]).all()):
        return None
    from sdtg.metrics.interpolation import interpolation_accuracy

    acc = interpolation_accuracy(_one_style(grid_theta, "grid_theta"), y, (lo, hi), (m0, m1))
    return InterpolationTest(acc["target"], (float(lo), float(hi)), (m0, m1), acc)


@dataclass
class SpeedTest:
    """Forward speed along the grid against the line through the training takes' speeds.

    Attributes
    ----------
    target : ndarray (G,)
        The line at each grid theta (m/s).
    relative_error : ndarray (G,)
        ``|speed - target| / |target|`` at each grid theta.
    """

    target: np.ndarray
    relative_error: np.ndarray

    def as_metrics(self) -> dict:
        """``speed_relative_error``: the largest relative miss over the grid (absent if one is NaN)."""
        if not np.isfinite(self.relative_error).all():
            return {}
        return {"speed_relative_error": float(self.relative_error.max())}


def speed_test(grid_theta, synth_speed, train_theta, train_speed) -> SpeedTest | None:
    """The synthesised walking speed against the linear interpolation of the training takes'.

    Parameters
    ----------
    grid_theta : array_like (G,) or (G, 1)
    synth_speed : array_like (G,)
        ``style_measure("speed", motion)`` of each synthesis (m/s).
    train_theta : array_like (K,) or (K, P)
    train_speed : array_like (K,)
        The training takes' speeds (m/s).

    Returns
    -------
    SpeedTest or None
        None for more than one style dimension or one training theta only.
    """
    ends = _line_ends(train_theta)
    if ends is None:
        return None
    t, lo, hi = ends
    v = np.asarray(train_speed, dtype=float)
    v0, v1 = finite_mean(v[t == lo]), finite_mean(v[t == hi])
    th = _one_style(grid_theta, "grid_theta")
    target = v0 + (th - lo) / (hi - lo) * (v1 - v0)
    rel = np.abs(np.array(synth_speed) - target) / np.maximum(np.abs(target), 1e-9)
    return SpeedTest(target, rel)


def _mean_dtw(motion, takes, band) -> float:
    from sdtg.metrics.dtw import dtw_mpjpe

    x = motion.world_positions()
    return finite_mean([dtw_mpjpe(x, t.world_positions(), t.unit, band=band) for t in takes])


def reproduction_test(grid_theta, synthesised, train_theta, train_measure, train_decoded, measure: str,
                      band: float | None = None) -> dict:
    """Does the synthesis at a training end reproduce that end's takes?

    For each end (lowest and highest training theta) that the grid holds: the style measure of
    the synthesis there against its takes' (as the model saw them: ``train_decoded``), as a
    fraction of the span between the ends' measures; and the DTW per-joint error
    (:func:`sdtg.metrics.dtw_mpjpe`) to its own takes and to the other end's.

    Parameters
    ----------
    grid_theta : array_like (G,) or (G, 1)
    synthesised : sequence of Motion (G,)
        The synthesis at each grid theta.
    train_theta : array_like (K,) or (K, P)
    train_measure : array_like (K,)
        The style measure of each training take as captured (it sets the span).
    train_decoded : sequence of Motion (K,)
        The training takes through the model's encoder and back (same skeleton as the synthesis).
    measure : str
        The style measure's name (:func:`style_measure`).
    band : float, optional
        Sakoe-Chiba band of the DTW.

    Returns
    -------
    dict
        ``reproduce_style_error``: the larger of the two ends' errors (fraction of the span);
        ``reproduce_dtw_mpjpe_cm``: mean over the ends of the error to the own takes (cm);
        ``reproduce_dtw_ratio``: the larger ratio own / other (< 1: each end is closer to its
        own takes).  Empty when the grid holds neither end, or for more than one style dimension.
    """
    ends = _line_ends(train_theta)
    if ends is None:
        return {}
    t, lo, hi = ends
    th = _one_style(grid_theta, "grid_theta")
    m = np.asarray(train_measure, dtype=float)
    span = abs(finite_mean(m[t == hi]) - finite_mean(m[t == lo]))
    takes = {end: [d for d, th_k in zip(train_decoded, t) if th_k == end] for end in (lo, hi)}
    style_errs, dtw_own, dtw_other = [], [], []
    for end, other in ((lo, hi), (hi, lo)):
        i = int(np.argmin(np.abs(th - end)))
        if not np.isclose(th[i], end):
            continue
        own = finite_mean([style_measure(measure, d) for d in takes[end]])
        style_errs.append(abs(style_measure(measure, synthesised[i]) - own) / max(span, 1e-12))
        dtw_own.append(_mean_dtw(synthesised[i], takes[end], band))
        dtw_other.append(_mean_dtw(synthesised[i], takes[other], band))
    if not style_errs:
        return {}
    return {"reproduce_style_error": float(max(style_errs)),
            "reproduce_dtw_mpjpe_cm": finite_mean(dtw_own),
            "reproduce_dtw_ratio": float(max(a / b for a, b in zip(dtw_own, dtw_other)))}


def walker_truth_comparison(synthesised, truths, synth_measure, measure: str,
                            band: float | None = None) -> tuple[dict, list[float]]:
    """Interpolation (c): each synthesis against the exact motion at its theta (the walker's).

    Parameters
    ----------
    synthesised : sequence of Motion (G,)
    truths : sequence of Motion (G,)
        The true motion at each grid theta (for the walker: generated noise-free at that knob,
        then through the model's encoder and back, so that skeleton and frame rate match).
    synth_measure : array_like (G,)
        ``style_measure(measure, s)`` of each synthesis.
    measure : str
        The style measure's name.
    band : float, optional
        Sakoe-Chiba band of the DTW.

    Returns
    -------
    metrics : dict
        ``walker_mpjpe_cm``: mean DTW per-joint error (cm); ``walker_style_mae``: mean absolute
        style-measure error (measure units; absent when a measure is NaN).
    truth_measure : list of float
        The measure of each truth.
    """
    from sdtg.metrics.dtw import dtw_mpjpe
    from sdtg.metrics.interpolation import walker_style_error

    out = {"walker_mpjpe_cm": finite_mean([dtw_mpjpe(s.world_positions(), t.world_positions(), s.unit, band=band)
                                           for s, t in zip(synthesised, truths)])}
    truth_measure = [style_measure(measure, t) for t in truths]
    if np.isfinite(truth_measure).all() and np.isfinite(synth_measure).all():
        err = walker_style_error(np.array(synth_measure)[:, None], np.array(truth_measure)[:, None])
        out["walker_style_mae"] = float(err["mean_abs_error"][0])
    return out, truth_measure
