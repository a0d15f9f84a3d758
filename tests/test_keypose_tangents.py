"""The keypose Hermite curve's slopes (sdtg.synthesis.tangents, hermite_frames(tangents=)).

Closed forms of Fritsch & Carlson's limiter, the no-overshoot property it exists for, and the
minimum-curvature property of the periodic cubic spline among periodic interpolants of the same keys.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.synthesis import hermite_frames
from sdtg.synthesis.tangents import MONOTONE_SLOPE_BOUND, limited_tangents


def test_limited_tangents_closed_forms():
    t = np.array([0.0, 1.0, 2.0, 4.0])
    y = np.array([[0.0], [1.0], [3.0], [3.0]])                  # chords 1, 2, 0
    m = np.array([[0.5], [10.0], [-1.0], [0.2]])
    out = limited_tangents(t, y, m)[:, 0]
    # key 0: agrees with its one chord (1), below 3x it; key 1: 10 clipped to 3 x min(1, 2) = 3;
    # key 2: against its chord into it, and the chord out is flat: 0; key 3: the flat chord: 0
    np.testing.assert_allclose(out, [0.5, MONOTONE_SLOPE_BOUND * 1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="increasing"):
        limited_tangents(t[::-1], y, m)


def test_limited_slopes_do_not_overshoot_where_the_keys_velocities_do():
    """Keys 3 frames apart rising 0, 1, 1.1, 2.5 with a key velocity of 40 units/s at the second: the paper's
    curve overshoots the third key between them; with the slopes limited it stays between each pair of keys."""
    dt = 1 / 30
    t = np.arange(4) * 3 * dt
    keys = np.column_stack([[0.0, 1.0, 1.1, 2.5], [10.0, 40.0, 10.0, 10.0]])      # static, its velocity
    frames = np.linspace(0, t[-1], 400)
    paper = hermite_frames(keys, t, frames, np.array([0]), np.array([1]))[:, 0]
    limited = hermite_frames(keys, t, frames, np.array([0]), np.array([1]), tangents="limited")[:, 0]
    inside = (frames > t[1]) & (frames < t[2])
    assert paper[inside].max() > 1.1 + 0.1
    for a, b in zip(range(3), range(1, 4)):
        seg = (frames >= t[a]) & (frames <= t[b])
        assert limited[seg].min() >= keys[a, 0] - 1e-12 and limited[seg].max() <= keys[b, 0] + 1e-12
    np.testing.assert_allclose(np.interp(t, frames, limited), keys[:, 0], atol=1e-9)


def test_the_periodic_spline_bends_least_of_the_periodic_curves_through_the_keys():
    """Among C1 periodic interpolants of the same keys, the periodic cubic spline has the least integral of
    the squared second derivative (Holladay's theorem): less than the Hermite curve with the keys' own
    (random) velocities; its velocity dim is its derivative."""
    rng = np.random.default_rng(2)
    K = 9
    t = np.cumsum(np.r_[0.0, rng.uniform(0.05, 0.2, K - 1)])
    y = rng.normal(size=K)
    y[-1] = y[0]
    v = rng.normal(scale=5.0, size=K)
    v[-1] = v[0]
    keys = np.column_stack([y, v])
    frames = np.linspace(0, t[-1], 20001)
    step = frames[1] - frames[0]

    def bending(curve):
        return float(np.sum(np.gradient(np.gradient(curve, step), step) ** 2) * step)

    spline = hermite_frames(keys, t, frames, np.array([0]), np.array([1]), periodic=True, tangents="spline")
    paper = hermite_frames(keys, t, frames, np.array([0]), np.array([1]), periodic=True)
    np.testing.assert_allclose(np.interp(t, frames, spline[:, 0]), y, atol=1e-6)   # read off the sampled curve
    np.testing.assert_allclose(spline[:, 1], np.gradient(spline[:, 0], step), rtol=1e-3, atol=1e-3 * np.abs(spline[:, 1]).max())
    assert bending(spline[:, 0]) < bending(paper[:, 0])
    with pytest.raises(ValueError, match="tangents must be one of"):
        hermite_frames(keys, t, frames, np.array([0]), np.array([1]), tangents="catmull")
