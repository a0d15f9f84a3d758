"""Pose vectors without near-constant and dependent dimensions (sdtg.motion.reduced_encoder).

The walker has exactly constant dimensions (a knee's off-axis rotations): they are the ones
dropped, decoded at their mean, and the kept dimensions pass through unchanged.  On the shared
Bandai takes Chest.rot is about twice Spine.rot: the dependent test drops one of them, decodes it by
regression within its residual, and the full covariance of the reduced features is then within
the condition bound where the encoded features are not.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.motion.features import PoseEncoder
from sdtg.motion.reduced_encoder import ReducedPoseEncoder
from sdtg.motion.walker import generate_walk
from sdtg.structure.diagnostics import covariance_diagnostics


@pytest.fixture(scope="module")
def walks():
    motions = [generate_walk({"arm_raise": a}, n_frames=90, fps=30, seed=i, noise=0.5)
               for i, a in enumerate((0.0, 1.0))]
    return motions, PoseEncoder(joints="paper19", root="heading", fps=30).fit(motions)


def test_near_constant_dims_are_the_ones_below_the_threshold(walks):
    motions, enc = walks
    X = np.concatenate(enc.transform(motions))
    red = ReducedPoseEncoder(enc, near_constant_std=1e-6).fit(motions)
    expected = [enc.feature_names_[d] for d in np.flatnonzero(X.std(axis=0) < 1e-6)]
    assert expected and [d.name for d in red.dropped_] == expected
    assert all(d.kind == "near-constant" for d in red.dropped_)
    assert red.n_features_out_ == X.shape[1] - len(expected) == len(red.feature_names_)
    Xr = np.concatenate(red.transform(motions))
    assert np.array_equal(Xr, X[:, red.kept_])
    full = red.expand(Xr)
    assert np.array_equal(full[:, red.kept_], Xr)
    dropped = [d.index for d in red.dropped_]
    assert np.allclose(full[:, dropped], X[:, dropped].mean(axis=0), atol=0)
    # the reduced layout: names follow the kept dims, pairs map back to the encoder's pairs
    assert red.feature_names_ == [enc.feature_names_[d] for d in red.kept_]
    s, v = red.velocity_pairs()
    full_pairs = set(zip(*(a.tolist() for a in enc.velocity_pairs())))
    assert {(int(red.kept_[a]), int(red.kept_[b])) for a, b in zip(s, v)} == \
        {p for p in full_pairs if p[0] in set(red.kept_) and p[1] in set(red.kept_)}
    rec = red.dropped_record()
    assert rec["n_features_kept"] == red.n_features_out_ and len(rec["dropped"]) == len(expected)


def test_decoding_keeps_the_kept_dims(walks):
    motions, enc = walks
    red = ReducedPoseEncoder(enc, near_constant_std=1e-6).fit(motions)
    Xr = red.transform(motions[0])
    back = red.transform(red.inverse_transform(Xr, **enc.initial_state(motions[0])))
    rot = np.array([".rot." in n or ".height." in n for n in red.feature_names_])
    assert np.abs(back - Xr)[:-1][:, rot].max() < 1e-9          # the static dims decode exactly


def test_bad_thresholds_are_refused(walks):
    _, enc = walks
    with pytest.raises(ValueError, match="near_constant_std"):
        ReducedPoseEncoder(enc, near_constant_std=-1.0)
    with pytest.raises(ValueError, match="fitted"):
        ReducedPoseEncoder(PoseEncoder(), dependent_std=0.1)


def test_bandai_chest_and_spine_are_dependent(mocap_dir):
    from sdtg.motion import read_bvh

    folder = mocap_dir / "bandai_dataset1_walk"
    names = ["normal_001", "musical_002", "tired_001", "happy_002", "sad_001", "proud_002"]
    motions = [read_bvh(folder / f"dataset-1_walk_{n}.bvh") for n in names]
    enc = PoseEncoder(joints="paper19", root="heading", fps=33.3).fit(motions)
    X = np.concatenate(enc.transform(motions))
    before = covariance_diagnostics(np.cov(X, rowvar=False, bias=True))
    assert before.condition_number > 1e12                       # "singular" at ~1,700 frames for 119 dims
    red = ReducedPoseEncoder(enc, dependent_std=0.001).fit(motions)
    torso = {d.name for d in red.dropped_ if d.name.split(".")[0] in ("Spine", "Chest") and ".rot." in d.name}
    assert len(torso) == 3 and all(d.residual_std < 2e-4 for d in red.dropped_ if d.name in torso)
    Xr = np.concatenate(red.transform(motions))
    after = covariance_diagnostics(np.cov(Xr, rowvar=False, bias=True))
    assert after.rank_deficiency == 0 and after.condition_number < 1e12
    # the regression decode reproduces the dropped dims within their recorded residual
    full = red.expand(Xr)
    for d in red.dropped_:
        assert np.std(full[:, d.index] - X[:, d.index]) == pytest.approx(d.residual_std, rel=1e-6)
