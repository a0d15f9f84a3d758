"""What a synthesis returns, and the check of the style it is asked for."""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from sdtg.motion.motion import Motion


class ExtrapolationWarning(UserWarning):
    """A style value outside the range seen in training: the result is an extrapolation."""


@dataclass
class SynthesisResult:
    """Output of :func:`~sdtg.synthesis.synthesize`.

    Attributes
    ----------
    poses : ndarray (T, D)
        Synthesised pose vectors in the encoder's feature layout.
    motion : Motion
        ``poses`` decoded through the encoder (``.world_positions()`` works).
    state_path : ndarray of int
        The states visited, in order, one entry per key pose.
    key_times : ndarray
        Time (s) of each key pose.
    durations : ndarray
        Frames each state on the path is held for.
    frame_time : float
        Seconds per output frame.
    style : ndarray (P,)
    key_poses : ndarray (K, D) or None
        The key pose of each path entry.
    heading : dict or None
        With ``synthesize(heading=...)``: the turning the model made and the correction
        (:func:`~sdtg.synthesis.heading_hold.hold_heading`'s info).
    cycle_edges : ndarray of int (n_cycles + 1,) or None
        :func:`~sdtg.synthesis.synthesize_style_path`: the frame where each gait cycle starts (and the
        walk's end), so a style is measured per cycle on the cycles themselves when holds that follow the
        style make them unequal.
    """

    poses: np.ndarray
    motion: Motion
    state_path: np.ndarray
    key_times: np.ndarray
    durations: np.ndarray
    frame_time: float
    style: np.ndarray
    key_poses: np.ndarray = field(repr=False, default=None)
    heading: dict | None = None
    cycle_edges: np.ndarray | None = field(repr=False, default=None)


def check_style(model, style) -> np.ndarray:
    """Validate ``style`` against the model: right dimension, finite; warn if extrapolating.

    Parameters
    ----------
    model : StyleHMM
        Fitted (``n_style_``; ``style_min_``/``style_max_`` if known).
    style : array-like (P,)

    Returns
    -------
    ndarray (P,)

    Warns
    -----
    ExtrapolationWarning
        ``style`` lies outside the training range.
    """
    P = model.n_style_
    theta = np.atleast_1d(np.asarray(style, dtype=float)).ravel()
    if theta.shape != (P,):
        raise ValueError(f"style must have {P} value(s) (the model's style dimension); got {theta.shape[0]}")
    if not np.isfinite(theta).all():
        raise ValueError(f"style must be finite; got {theta.tolist()}")
    lo, hi = getattr(model, "style_min_", None), getattr(model, "style_max_", None)
    if lo is not None and hi is not None:
        tol = 1e-9 * np.maximum(1.0, np.abs(hi - lo))
        if np.any(theta < lo - tol) or np.any(theta > hi + tol):
            warnings.warn(
                f"style {theta.tolist()} lies outside the training range "
                f"[{np.asarray(lo).tolist()}, {np.asarray(hi).tolist()}]: extrapolating",
                ExtrapolationWarning, stacklevel=3)
    return theta
