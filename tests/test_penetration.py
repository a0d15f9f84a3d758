"""The penetration metric on motion that really self-intersects, and on motion that does not.

Self-intersecting motion is built by editing one joint's local rotation of a real take (or
the walker) so that its bone points *through* a chosen point of the body: the upper arm
through the chest joint (which ends both torso capsules), the left thigh through the
midpoint of the right thigh.  The bone's centre line then passes exactly through the other
capsule's centre line, so the closest distance is 0 and the depth is, in closed form, the
sum of the two radii -- and the radii are, in closed form, 0.05 (limbs) or 0.15 (torso)
times bone lengths read independently from the skeleton's rest offsets.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdtg.metrics import DEFAULT_RADIUS_RATIOS, default_capsules, motion_penetration, penetration
from sdtg.motion.motion import Motion
from sdtg.motion.presets import joint_for_role
from sdtg.motion.walker import generate_walk

EDITED = range(40, 60)
NORMAL = "dataset-1_walk_normal_001.bvh"


def _ix(motion, role):
    return motion.joint_names.index(joint_for_role(motion.joint_names, role))


def point_bone_through(motion, role, child_role, target, frames):
    """``motion`` with ``role``'s local rotation changed in ``frames`` so that the bone from
    it to ``child_role`` points at ``target(world_positions_of_frame)`` (whole child chain
    carried along, rigidly)."""
    j, c = _ix(motion, role), _ix(motion, child_role)
    p = motion.skeleton.parents[j]
    R, X = motion.global_transforms()
    q = motion.rotations.copy()
    for t in frames:
        align, _ = Rotation.align_vectors([target(X[t]) - X[t, j]], [X[t, c] - X[t, j]])
        q[t, j] = Rotation.from_matrix(R[t, p].T @ align.as_matrix() @ R[t, j]).as_quat()
    return Motion(motion.skeleton, motion.frame_time, q, motion.translations.copy(), motion.unit)


def _rest_length(motion, a, b):
    """Length of the bone chain from role ``a`` down to role ``b``, from the rest offsets."""
    sk = motion.skeleton
    j, stop, total = _ix(motion, b), _ix(motion, a), 0.0
    while j != stop:
        total += np.linalg.norm(sk.offsets[j])
        j = sk.parents[j]
    return total


def _arm_through_torso(m):
    return point_bone_through(m, "l_upperarm", "l_forearm", lambda X: X[_ix(m, "chest")], EDITED)


def _leg_through_leg(m):
    mid = lambda X: (X[_ix(m, "r_upleg")] + X[_ix(m, "r_leg")]) / 2  # noqa: E731
    return point_bone_through(m, "l_upleg", "l_leg", mid, EDITED)


@pytest.fixture(scope="module")
def walk():
    return generate_walk(n_frames=120)


@pytest.fixture(scope="module")
def normal(bandai):
    return bandai[NORMAL]


def _motions(request, name):
    return request.getfixturevalue(name)


@pytest.mark.parametrize("name", ["walk", pytest.param("normal", marks=pytest.mark.shared_data)])
def test_radii_are_proportions_of_the_skeletons_own_bones(request, name):
    m = _motions(request, name)
    caps = default_capsules(m.joint_names, m.world_positions(), m.unit)
    radius = dict(zip(caps.names, caps.radii * 100.0))      # cm
    r = DEFAULT_RADIUS_RATIOS
    for side in ("l", "r"):
        assert radius[f"{side}_upperarm"] == pytest.approx(
            r["upperarm"] * _rest_length(m, f"{side}_upperarm", f"{side}_forearm"), rel=1e-6)
        assert radius[f"{side}_upperarm_distal"] == radius[f"{side}_upperarm"]
        assert radius[f"{side}_forearm"] == pytest.approx(
            r["forearm"] * _rest_length(m, f"{side}_forearm", f"{side}_hand"), rel=1e-6)
        assert radius[f"{side}_thigh"] == pytest.approx(
            r["thigh"] * _rest_length(m, f"{side}_upleg", f"{side}_leg"), rel=1e-6)
        assert radius[f"{side}_shin"] == pytest.approx(
            r["shin"] * _rest_length(m, f"{side}_leg", f"{side}_foot"), rel=1e-6)
    # torso: 0.15 x (hips-chest + chest-neck), each a straight chord between the role joints
    X = m.world_positions()
    chord = lambda a, b: np.median(np.linalg.norm(X[:, _ix(m, a)] - X[:, _ix(m, b)], axis=-1))  # noqa: E731
    torso = r["torso"] * (chord("hips", "chest") + chord("chest", "neck"))
    assert radius["lower_torso"] == pytest.approx(torso, rel=1e-9)
    assert radius["upper_torso"] == pytest.approx(torso, rel=1e-9)


def test_a_bigger_body_gets_proportionally_bigger_capsules(walk):
    X = walk.world_positions()
    small = default_capsules(walk.joint_names, X, "cm")
    big = default_capsules(walk.joint_names, 1.5 * X, "cm")
    np.testing.assert_allclose(big.radii, 1.5 * small.radii, rtol=1e-12)
    in_metres = default_capsules(walk.joint_names, X / 100.0, "m")
    np.testing.assert_allclose(in_metres.radii, small.radii, rtol=1e-12)


@pytest.mark.parametrize("style", [None, {"arm_swing": 60.0}, {"arm_raise": 1.0}, {"stride_length": 0.9}])
def test_clean_walker_reads_zero(style):
    r = motion_penetration(generate_walk(style, n_frames=200))
    assert r["max_depth_cm"] == 0.0
    assert r["penetration_ratio"] == 0.0


@pytest.mark.shared_data
def test_every_clean_shared_take_reads_zero(bandai):
    assert len(bandai) == 30
    depths = {name: motion_penetration(m)["max_depth_cm"] for name, m in bandai.items()}
    assert depths == {name: 0.0 for name in bandai}


def _check_through(m, edited, pair, first, second):
    """The edited frames, and only they, penetrate; ``pair``'s depth there is the radii sum."""
    caps = default_capsules(m.joint_names, m.world_positions(), m.unit)
    r = motion_penetration(edited)
    k = r["pairs"].index(pair)
    radius = dict(zip(caps.names, caps.radii * 100.0))
    expected = radius[first] + radius[second]
    np.testing.assert_allclose(r["depth_cm"][list(EDITED), k], expected, atol=1e-6)
    others = np.setdiff1d(np.arange(m.n_frames), list(EDITED))
    assert np.all(r["depth_cm"][others] == 0.0)
    assert r["penetration_ratio"] == pytest.approx(len(EDITED) / m.n_frames)
    assert r["max_depth_cm"] >= expected - 1e-6
    return r


@pytest.mark.parametrize("name", ["walk", pytest.param("normal", marks=pytest.mark.shared_data)])
def test_arm_swung_through_the_torso_fires(request, name):
    m = _motions(request, name)
    edited = _arm_through_torso(m)
    # the edit really puts the elbow half of the upper arm through the chest joint
    X = edited.world_positions()
    a, b, c = X[:, _ix(m, "l_upperarm")], X[:, _ix(m, "l_forearm")], X[:, _ix(m, "chest")]
    s = np.einsum("ti,ti->t", c - a, b - a) / np.einsum("ti,ti->t", b - a, b - a)
    assert np.all((s[list(EDITED)] > 0.5) & (s[list(EDITED)] < 1.0))
    _check_through(m, edited, "l_upperarm_distal-lower_torso", "l_upperarm", "lower_torso")
    _check_through(m, edited, "l_upperarm_distal-upper_torso", "l_upperarm", "upper_torso")


@pytest.mark.parametrize("name", ["walk", pytest.param("normal", marks=pytest.mark.shared_data)])
def test_leg_rotated_through_the_other_fires(request, name):
    m = _motions(request, name)
    _check_through(m, _leg_through_leg(m), "l_thigh-r_thigh", "l_thigh", "r_thigh")


@pytest.mark.shared_data
def test_a_leg_pointing_up_the_body_fires(normal):
    # the left thigh turned by pi: it points from the hip up along the torso
    up = lambda X: 2 * X[_ix(normal, "l_upleg")] - X[_ix(normal, "l_leg")]  # noqa: E731
    r = motion_penetration(point_bone_through(normal, "l_upleg", "l_leg", up, EDITED))
    assert r["max_depth_cm"] > 1.0
    assert 0 < r["penetration_ratio"] <= len(EDITED) / normal.n_frames


def test_spans_shorten_the_capsule():
    # Segment 0: x from 0 to 10 at y = 0; segment 1: a point-like capsule at x = 2, y = 1.
    X = np.array([[[0, 0, 0], [10, 0, 0], [2, 1, 0], [2, 1, 0]]], dtype=float)
    whole = penetration(X, [(0, 1), (2, 3)], [0.01, 0.01], [(0, 1)], "cm")
    distal = penetration(X, [(0, 1), (2, 3)], [0.01, 0.01], [(0, 1)], "cm", spans=[(0.5, 1.0), (0.0, 1.0)])
    assert whole["distance_cm"][0, 0] == pytest.approx(1.0)
    assert distal["distance_cm"][0, 0] == pytest.approx(np.hypot(5 - 2, 1))
    assert whole["max_depth_cm"] == pytest.approx(1.0)
    assert distal["max_depth_cm"] == 0.0


def test_bad_spans_and_ratios_are_rejected(walk):
    X = np.zeros((1, 4, 3))
    with pytest.raises(ValueError, match="spans"):
        penetration(X, [(0, 1), (2, 3)], [0.01, 0.01], [(0, 1)], "cm", spans=[(0.6, 0.4), (0, 1)])
    with pytest.raises(KeyError, match="radius_ratios"):
        default_capsules(walk.joint_names, walk.world_positions(), "cm", {"elbow": 0.1})
    with pytest.raises(ValueError, match="radius_ratios"):
        default_capsules(walk.joint_names, walk.world_positions(), "cm", {"torso": -0.1})
    with pytest.raises(ValueError, match="joints"):
        default_capsules(walk.joint_names, walk.world_positions()[:, :5], "cm")
