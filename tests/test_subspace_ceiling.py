"""The training takes through a PCA model's subspace (sdtg.metrics.subspace_ceiling.subspace_gait).

Checked on the procedural walker against an independent reconstruction (numpy's SVD of the centred
frames, not the learner's eigendecomposition): with every direction kept the projected takes are the
takes and measure as they do; with three kept, as the SVD's reconstruction does (whose swings differ).
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.metrics.aggregate import finite_mean
from sdtg.metrics.gait_reference import grid_gait
from sdtg.metrics.subspace_ceiling import SUBSPACE_KEYS, subspace_gait
from sdtg.motion.features import PoseEncoder
from sdtg.motion.walker import generate_walk
from sdtg.structure import PCACovariance


@pytest.fixture(scope="module")
def takes():
    walks = [generate_walk(n_frames=240), generate_walk(n_frames=240, phase=0.3)]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    X = enc.transform(walks)
    return enc, X, enc.inverse_transform(X)


def _svd_reconstruction(X, k):
    frames = np.concatenate(X)
    centre = frames.mean(axis=0)
    _, _, vt = np.linalg.svd(frames - centre, full_matrices=False)
    V = vt[:k].T
    return [centre + (x - centre) @ V @ V.T for x in X]


@pytest.mark.parametrize("k", [None, 3])
def test_projected_takes_measure_as_the_svd_reconstruction_does(takes, k):
    enc, X, captures = takes
    D = X[0].shape[1]
    learner = PCACovariance(n_components=D if k is None else k)
    learner.prepare(np.concatenate(X))
    out = subspace_gait(learner, enc, X, captures)
    reference = _svd_reconstruction(X, D if k is None else k)
    gait, _ = grid_gait([enc.inverse_transform(x) for x in reference], captures)
    assert set(out) == {f"subspace_{name}" for name in SUBSPACE_KEYS}
    for name in SUBSPACE_KEYS:
        np.testing.assert_allclose(out[f"subspace_{name}"], finite_mean([g[name] for g in gait]), rtol=1e-6, atol=1e-9)
    if k is None:        # every direction kept: the takes themselves, which step
        direct, _ = grid_gait(captures, captures)
        assert out["subspace_steps"] == 1.0
        assert out["subspace_swing_clearance_ratio"] == pytest.approx(
            finite_mean([g["swing_clearance_ratio"] for g in direct]), rel=1e-6)
    else:                # three directions change the swings (the walker's overshoot: 1.17x), so a projection
        # that returned the takes unchanged would fail the comparison above
        assert abs(out["subspace_swing_clearance_ratio"] - 1.0) > 0.05


def test_refuses_takes_and_captures_of_different_numbers(takes):
    enc, X, captures = takes
    learner = PCACovariance(n_components=3)
    learner.prepare(np.concatenate(X))
    with pytest.raises(ValueError, match="2 sequences but 1 captures"):
        subspace_gait(learner, enc, X, captures[:1])
