"""sdtg.metrics.heldout: interpolation (b), a model judged on takes it was not trained on.

The pose error against a copy raised by a known height is that height; the style error of a
walker walk against one at another speed knob is the knobs' difference; the style estimate of
a sequence sitting exactly on a one-state model's linear mean is that mean's theta.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from sdtg.metrics.heldout import heldout_motion_errors, style_estimate_errors
from sdtg.model import StyleHMM
from sdtg.model.style_estimation import StyleEstimationWarning
from sdtg.motion.motion import Motion
from sdtg.motion.walker import generate_walk


def _raised(motion: Motion, dy_cm: float) -> Motion:
    tr = motion.translations.copy()
    tr[:, 0, 1] += dy_cm
    return Motion(motion.skeleton, motion.frame_time, motion.rotations, tr, motion.unit)


def test_heldout_motion_errors_closed_forms():
    captured = [generate_walk({"speed": 1.0}, n_frames=80), generate_walk({"speed": 1.4}, n_frames=80)]
    synthesised = [generate_walk({"speed": 1.2}, n_frames=80), _raised(captured[1], 2.0)]
    # the pose comparison is against the decoded takes: here the takes themselves
    r = heldout_motion_errors(synthesised, captured, captured, "speed")
    assert r["style_error"] == pytest.approx([0.2, 0.0], abs=1e-5)          # |1.2 - 1.0|, |1.4 - 1.4|
    assert r["dtw_mpjpe_cm"][1] == pytest.approx(2.0, rel=1e-9)             # raised by 2 cm
    assert r["heldout_dtw_mpjpe_cm"] == pytest.approx(np.mean(r["dtw_mpjpe_cm"]), rel=1e-12)
    assert r["heldout_style_error"] == pytest.approx(0.1, abs=1e-5)
    with pytest.raises(ValueError, match="one motion per take"):
        heldout_motion_errors(synthesised, captured[:1], captured, "speed")


@pytest.fixture(scope="module")
def line_model():
    """One state, one component, D = 3, P = 1: mean (theta, 0, 0), unit variances; theta in [0, 1]
    searched within [-1, 2] (one span beyond, the default box)."""
    means = np.zeros((1, 1, 3, 2))
    means[0, 0, 0, 0] = 1.0
    return StyleHMM.from_params([1.0], [[1.0]], [[1.0]], means, np.ones((1, 1, 3)), structure="diag")


def test_style_estimate_error_of_sequences_on_the_model_mean(line_model):
    at = lambda theta: np.tile([theta, 0.0, 0.0], (40, 1))                      # noqa: E731
    r = style_estimate_errors(line_model, [at(0.3), at(0.8)], [[0.3], [0.5]], names=["a", "b"])
    assert r["style_estimate_error"] == pytest.approx([0.0, 0.3], abs=1e-6)     # estimates 0.3 and 0.8
    assert r["heldout_style_estimate_error"] == pytest.approx(0.15, abs=1e-6)


def test_style_estimate_warnings_name_their_take(line_model):
    """A sequence at theta 5 lies beyond the box: the estimate stops on its bound, 2, and the
    model's warning comes back with the take's name."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = style_estimate_errors(line_model, [np.tile([5.0, 0.0, 0.0], (40, 1))], [[5.0]], names=["far"])
    assert r["style_estimate_error"] == pytest.approx([3.0], abs=1e-6)
    (w,) = [w for w in caught if issubclass(w.category, StyleEstimationWarning)]
    assert str(w.message).startswith("estimate_style on far: the estimated style [2.0] lies on the search bound")
    with pytest.raises(ValueError, match="names must name every sequence"):
        style_estimate_errors(line_model, [np.zeros((5, 3))], [[0.0]], names=["a", "b"])


def test_given_estimates_give_the_same_errors_without_asking_the_model(line_model):
    """One estimate per take serves both the error and the placements: passing the estimates the
    model makes gives the same errors as estimating, and the model is not asked again."""
    at = lambda theta: np.tile([theta, 0.0, 0.0], (40, 1))                      # noqa: E731
    seqs, thetas = [at(0.3), at(0.8)], [[0.3], [0.5]]
    estimated = style_estimate_errors(line_model, seqs, thetas)
    hats = [line_model.estimate_style(x)[0] for x in seqs]

    class Unasked:
        def estimate_style(self, *a, **k):
            raise AssertionError("estimate_style called although the estimates were given")

    given = style_estimate_errors(Unasked(), seqs, thetas, theta_hats=hats)
    assert given == estimated
    assert given["style_estimate_error"] == pytest.approx([0.0, 0.3], abs=1e-6)
    with pytest.raises(ValueError, match="one estimate per sequence"):
        style_estimate_errors(line_model, seqs, thetas, theta_hats=[[0.3]])
