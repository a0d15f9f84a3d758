"""The feet's positions and FK Jacobian (sdtg.synthesis.foot_kinematics) against the encoder's own
full decode of every joint: the chain-only decode must perform the same operations on the same numbers."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.motion.features import PoseEncoder
from sdtg.motion.walker import generate_walk
from sdtg.synthesis.foot_kinematics import STEP, ancestor_rotation_dims, foot_indices, foot_positions, kinematic_chain

FEET = ["Foot_L", "Foot_R"]


@pytest.fixture(scope="module", params=[("heading", "mean"), ("global", "mean"), ("global", "absolute")])
def encoded(request):
    root, chart = request.param
    walks = [generate_walk({"arm_raise": a}, n_frames=40, fps=1000 / 30, seed=s, noise=0.3)
             for a, s in [(0.0, 0), (1.0, 1)]]
    enc = PoseEncoder(joints="paper19", root=root, chart=chart).fit(walks)
    return enc, enc.transform(walks[0])


def full_decode_feet(enc, X, foot_idx, dims):
    """The feet by inverse_transform of every joint of every copy of the frames, the copies (one per
    dim, that dim moved by STEP) decoded as one motion, as the decoder would (heading root: at the
    root, hvel and yaw rate zeroed first); and the forward differences."""
    X = X.copy()
    if enc.root == "heading":
        X[:, enc._dims("hvel")[[0, 2]]] = 0.0
        X[:, enc._dims("yawrate")] = 0.0
    stack = np.repeat(X[None], len(dims) + 1, axis=0)
    for k, d in enumerate(dims):
        stack[k + 1, :, d] += STEP
    p = enc.inverse_transform(stack.reshape(-1, X.shape[1])).world_positions()[:, foot_idx]
    p = p.reshape(len(dims) + 1, len(X), len(foot_idx), 3)
    return p[0], np.moveaxis((p[1:] - p[0]) / STEP, 0, -1)


def test_chain_decode_equals_the_full_decode_bit_for_bit(encoded):
    """Positions and the forward-difference Jacobian equal those of inverse_transform on every joint
    of every perturbed copy, exactly (the dims: the feet's ancestors' rotations and a root
    translation; for the heading root also with its yaw rate, which turns every copy's root)."""
    enc, X = encoded
    foot_idx = foot_indices(enc, FEET)
    legs = ancestor_rotation_dims(enc, foot_idx)
    if enc.root == "heading":
        dim_sets = [legs | set(enc._dims("height")), legs | set(enc._dims("height")) | set(enc._dims("yawrate"))]
    else:
        dim_sets = [legs | set(enc._dims("pos"))]
    for dims in dim_sets:
        dims = np.array(sorted(int(d) for d in dims))
        p, J = foot_positions(enc, X, foot_idx, dims)
        p_ref, J_ref = full_decode_feet(enc, X, foot_idx, dims)
        np.testing.assert_array_equal(p, p_ref)
        np.testing.assert_array_equal(J, J_ref)
        assert np.abs(J).max() > 1.0                   # cm per radian: the legs do move the feet
        p_only, none = foot_positions(enc, X, foot_idx, dims, jacobian=False)
        assert none is None
        np.testing.assert_array_equal(p_only, p_ref)


def test_kinematic_chain_is_the_feet_and_their_ancestors(encoded):
    enc, _ = encoded
    parents = np.asarray(enc.skeleton_.parents)
    names = list(enc.skeleton_.names)
    chain, chain_parents = kinematic_chain(enc, foot_indices(enc, FEET))
    assert [names[j] for j in chain] == ["Hips", "UpperLeg_L", "LowerLeg_L", "Foot_L",
                                        "UpperLeg_R", "LowerLeg_R", "Foot_R"]
    np.testing.assert_array_equal(chain[chain_parents[1:]], parents[chain[1:]])
    assert chain_parents[0] == -1
