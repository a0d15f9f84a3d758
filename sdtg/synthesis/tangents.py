"""Tangents of the keypose Hermite curve (issue 21: keypose with key poses per part of a hold stomps).

The paper's curve passes through each key pose with the key's velocity dims as its slope.  With
three key poses per state (:class:`~sdtg.synthesis.keypose.PhaseKeyPoses`) keys sit a few frames
apart, and a key's mean velocity need not agree with the secants to its neighbours: a cubic whose
end slopes disagree with its chord bends by ``(6 delta - 4 m0 - 2 m1) / h`` over an interval of
``h`` seconds, so close keys with off slopes overshoot and land hard.

:data:`TANGENTS` are the choices of :func:`~sdtg.synthesis.keypose.hermite_frames`:

* ``"velocity"`` (the paper): the keys' velocity dims, as they are;
* ``"limited"``: the same slopes limited as Fritsch & Carlson (1980) do for a monotone cubic
  (:func:`limited_tangents`): zero where the key is a local extremum of its neighbours or the slope
  points against a chord, and at most three times the smaller adjacent chord, so no interval
  overshoots its two keys;
* ``"spline"``: slopes from the key positions alone, a C2 cubic spline through them (periodic for a
  looped cycle), the interpolant of least integrated squared second derivative.
"""
from __future__ import annotations

import numpy as np

#: Choices of the Hermite curve's slopes at the key poses.
TANGENTS = ("velocity", "limited", "spline")

#: Fritsch-Carlson's bound: a slope of at most 3x the adjacent chord keeps the cubic monotone.
MONOTONE_SLOPE_BOUND = 3.0


def limited_tangents(times: np.ndarray, values: np.ndarray, slopes: np.ndarray) -> np.ndarray:
    """The slopes ``slopes`` at the keys, limited so each Hermite interval stays between its keys.

    Parameters
    ----------
    times : ndarray (K,)
        Increasing key times.
    values : ndarray (K, d)
        Key values.
    slopes : ndarray (K, d)
        Slopes at the keys (per unit of ``times``).

    Returns
    -------
    ndarray (K, d)
        Each slope with its sign kept where it agrees with both adjacent chords (one at the ends),
        zero where it does not or where a chord is flat (the key is an extremum), and its magnitude
        at most :data:`MONOTONE_SLOPE_BOUND` times the smaller adjacent chord's.

    Raises
    ------
    ValueError
        Shapes disagree or ``times`` is not increasing.
    """
    t = np.asarray(times, dtype=float).ravel()
    y, m = np.asarray(values, dtype=float), np.asarray(slopes, dtype=float)
    if y.ndim != 2 or y.shape != m.shape or len(t) != len(y):
        raise ValueError(f"limited_tangents: times (K,), values and slopes (K, d) expected; got {t.shape}, "
                         f"{y.shape}, {m.shape}")
    if len(t) < 2:
        return m.copy()
    h = np.diff(t)
    if not np.all(h > 0):
        raise ValueError("limited_tangents: times must be increasing")
    chord = np.diff(y, axis=0) / h[:, None]                              # (K - 1, d)
    before = np.vstack([chord[:1], chord])                               # the chord into each key
    after = np.vstack([chord, chord[-1:]])                               # and out of it
    agree = (np.sign(m) == np.sign(before)) & (np.sign(m) == np.sign(after)) & (before != 0) & (after != 0)
    bound = MONOTONE_SLOPE_BOUND * np.minimum(np.abs(before), np.abs(after))
    return np.where(agree, np.sign(m) * np.minimum(np.abs(m), bound), 0.0)
