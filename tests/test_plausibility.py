"""Plausibility checks: real walks pass against the others, a leg turned by pi does not.

Ground truth comes from edits whose effect is known in closed form: a joint's world
rotation composed with a rotation about a world axis (the thigh turned by pi points up the
body), the walker's exact knobs (its right arm raised 80 degrees at ``arm_raise=1``), a
heading turned about the vertical (must change nothing), and a hip joint moved down by a
known length (the root height over leg length moves by that length over the leg).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdtg.metrics.plausibility import (
    PLAUSIBLE_MAX_FRACTION,
    PlausibilityReference,
    _tilt,
    fit_plausibility,
    plausibility,
)
from sdtg.motion import select_joints
from sdtg.motion.motion import Motion
from sdtg.motion.presets import PAPER19_ROLES, joint_for_role
from sdtg.motion.walker import THIGH, SHIN, generate_walk

# The hardest held-out takes (their poses lie furthest outside the others'), and two plain ones.
HELD_OUT = ["dataset-1_walk_musical_001.bvh", "dataset-1_walk_proud_002.bvh",
            "dataset-1_walk_normal_001.bvh", "dataset-1_walk_giant_001.bvh"]


def turn_joint(motion, role, axis, angle, frames=None):
    """``motion`` with ``role``'s world rotation pre-multiplied by a rotation of ``angle``
    about the world ``axis`` in ``frames`` (all by default): the limb below it turns rigidly."""
    j = motion.joint_names.index(joint_for_role(motion.joint_names, role))
    p = motion.skeleton.parents[j]
    R, _ = motion.global_transforms()
    W = Rotation.from_rotvec(np.asarray(axis, dtype=float) * angle).as_matrix()
    q = motion.rotations.copy()
    fr = np.arange(motion.n_frames) if frames is None else np.asarray(frames)
    local = np.transpose(R[fr, p], (0, 2, 1)) @ W @ R[fr, j] if p >= 0 else W @ R[fr, j]
    q[fr, j] = Rotation.from_matrix(local).as_quat()
    return Motion(motion.skeleton, motion.frame_time, q, motion.translations.copy(), motion.unit)


def _lateral(motion):
    """The walk's horizontal left-right axis (from the hips' travel)."""
    X = motion.world_positions()
    hips = motion.joint_names.index(joint_for_role(motion.joint_names, "hips"))
    travel = X[-1, hips] - X[0, hips]
    travel[1] = 0.0
    return np.cross([0.0, 1.0, 0.0], travel / np.linalg.norm(travel))


@pytest.fixture(scope="module")
def walk():
    return generate_walk(n_frames=100)


@pytest.fixture(scope="module")
def walk_reference(walk):
    return fit_plausibility(walk)


# --------------------------------------------------------------------------- real takes

@pytest.mark.shared_data
@pytest.mark.parametrize("held_out", HELD_OUT)
def test_every_real_take_is_plausible_against_the_others(bandai, held_out):
    ref = fit_plausibility([m for name, m in bandai.items() if name != held_out])
    assert ref.n_frames == sum(m.n_frames for name, m in bandai.items() if name != held_out)
    r = plausibility(bandai[held_out], ref)
    assert r["plausible"], r["failed_checks"]
    assert r["rotation_out_of_range_ratio"] == 0.0
    assert r["foot_above_hip_ratio"] == 0.0
    assert r["root_height_ratio_range"] == 0.0


@pytest.fixture(scope="module")
def normal_and_reference(bandai):
    held = "dataset-1_walk_normal_001.bvh"
    return bandai[held], fit_plausibility([m for name, m in bandai.items() if name != held])


@pytest.mark.shared_data
def test_a_thigh_turned_by_pi_is_implausible(normal_and_reference):
    take, ref = normal_and_reference
    up = turn_joint(take, "l_upleg", _lateral(take), np.pi)
    r = plausibility(up, ref)
    assert not r["plausible"]
    assert r["rotation_out_of_range_per_joint"]["l_upleg"] == 1.0
    assert {k: v for k, v in r["rotation_out_of_range_per_joint"].items() if k != "l_upleg"} == \
        {k: 0.0 for k in ref.roles if k != "l_upleg"}          # the edit touches no other joint
    # pointing up the body: the left ankle is above the hips in every frame
    X = up.world_positions()
    y = lambda role: X[:, up.joint_names.index(joint_for_role(up.joint_names, role)), 1]  # noqa: E731
    assert np.all(y("l_foot") > y("hips"))
    assert r["foot_above_hip_ratio"] == 1.0
    assert "foot_above_hip_ratio" in r["failed_checks"]


@pytest.mark.shared_data
def test_a_leg_pointing_sideways_is_implausible(normal_and_reference):
    take, ref = normal_and_reference
    forward = np.cross(_lateral(take), [0.0, 1.0, 0.0])
    for angle in (np.pi / 2, -np.pi / 2):
        r = plausibility(turn_joint(take, "l_upleg", forward, angle), ref)
        assert not r["plausible"]
        assert r["rotation_out_of_range_per_joint"]["l_upleg"] > 0.5


@pytest.mark.shared_data
def test_threshold_is_the_documented_fraction_of_frames(normal_and_reference):
    take, ref = normal_and_reference
    n_ok = int(np.floor(PLAUSIBLE_MAX_FRACTION * take.n_frames))   # at the threshold: still plausible
    few = plausibility(turn_joint(take, "l_upleg", _lateral(take), np.pi, frames=range(n_ok)), ref)
    assert few["rotation_out_of_range_ratio"] == pytest.approx(n_ok / take.n_frames)
    assert few["plausible"]
    many = plausibility(turn_joint(take, "l_upleg", _lateral(take), np.pi, frames=range(n_ok + 2)), ref)
    assert many["rotation_out_of_range_ratio"] == pytest.approx((n_ok + 2) / take.n_frames)
    assert not many["plausible"]


@pytest.mark.shared_data
def test_a_19_joint_synthesis_is_compared_with_22_joint_takes(normal_and_reference):
    take, ref = normal_and_reference
    assert ref.roles == list(PAPER19_ROLES)
    full = plausibility(take, ref)
    reduced = plausibility(select_joints(take), ref)           # joint_Root and toes dropped
    assert reduced["rotation_out_of_range_per_joint"] == full["rotation_out_of_range_per_joint"]
    assert reduced["root_height_ratio_min"] == pytest.approx(full["root_height_ratio_min"], rel=1e-9)


# --------------------------------------------------------------------------- walker

def test_walker_is_plausible_against_itself(walk, walk_reference):
    r = plausibility(walk, walk_reference)
    assert r["plausible"]
    assert r["rotation_out_of_range_ratio"] == 0.0
    assert r["max_angle_excess_deg"] == 0.0


def test_walker_between_two_strides_is_plausible():
    ref = fit_plausibility([generate_walk({"stride_length": s}, n_frames=100) for s in (1.2, 1.6)])
    assert plausibility(generate_walk({"stride_length": 1.4}, n_frames=100), ref)["plausible"]


def test_walker_raised_arm_leaves_the_hanging_arms_range(walk_reference):
    # arm_raise = 1 lifts the right upper arm 80 degrees (RAISE_SHOULDER); hanging, the
    # arm swings at most a few tens of degrees from its mean, so 80 is beyond the 45 margin
    assert walk_reference.max_angle_deg[walk_reference.roles.index("r_upperarm")] + 45 < 80
    r = plausibility(generate_walk({"arm_raise": 1.0}, n_frames=100), walk_reference)
    assert r["rotation_out_of_range_per_joint"]["r_upperarm"] == 1.0
    assert r["rotation_out_of_range_per_joint"]["l_upperarm"] == 0.0
    assert r["rotation_out_of_range_per_joint"]["l_upleg"] == 0.0
    assert not r["plausible"]


def test_heading_does_not_matter_but_a_tilted_pelvis_does(walk, walk_reference):
    turned = turn_joint(walk, "hips", [0.0, 1.0, 0.0], 1.3)
    turned.translations[:, 0] = Rotation.from_rotvec([0.0, 1.3, 0.0]).apply(walk.translations[:, 0])
    a, b = plausibility(walk, walk_reference), plausibility(turned, walk_reference)
    assert b["rotation_out_of_range_ratio"] == 0.0
    assert b["root_height_ratio_min"] == pytest.approx(a["root_height_ratio_min"], rel=1e-9)
    tilted = plausibility(turn_joint(walk, "hips", [1.0, 0.0, 0.0], np.radians(70)), walk_reference)
    assert tilted["rotation_out_of_range_per_joint"]["hips"] == 1.0


def test_tilt_removes_exactly_the_rotation_about_the_vertical():
    rng = np.random.default_rng(3)
    yaw = Rotation.from_rotvec(np.outer(rng.uniform(-np.pi, np.pi, 50), [0, 1, 0]))
    axis = np.column_stack([np.cos(a := rng.uniform(0, 2 * np.pi, 50)), np.zeros(50), np.sin(a)])
    tilt = Rotation.from_rotvec(axis * rng.uniform(0, 2.5, 50)[:, None])      # horizontal axes
    got = Rotation.from_quat(_tilt((yaw * tilt).as_quat()))
    assert np.max((got.inv() * tilt).magnitude()) < 1e-9


def test_root_height_ratio_moves_by_the_hip_drop_over_the_leg(walk, walk_reference):
    # Both hip joints 10 cm lower in the pelvis: the legs (and feet) move down rigidly, so the
    # hips stand 10 cm higher above the ankles, 10 / (THIGH + SHIN) leg lengths.
    sk = walk.skeleton.copy()
    tr = walk.translations.copy()
    for s in ("L", "R"):
        j = sk.index(f"UpperLeg_{s}")
        sk.offsets[j, 1] -= 10.0
        tr[:, j, 1] -= 10.0
    lowered = Motion(sk, walk.frame_time, walk.rotations.copy(), tr, walk.unit)
    a, b = plausibility(walk, walk_reference), plausibility(lowered, walk_reference)
    assert b["root_height_ratio_min"] - a["root_height_ratio_min"] == pytest.approx(10 / (THIGH + SHIN), rel=0.02)
    assert walk_reference.root_height_ratio[1] + walk_reference.height_margin < b["root_height_ratio_min"]
    assert b["root_height_ratio_range"] == 1.0
    assert not b["plausible"]


def test_bad_input_is_named(walk, walk_reference):
    with pytest.raises(ValueError, match="training_motions is empty"):
        fit_plausibility([])
    with pytest.raises(TypeError, match="training_motions\\[1\\]"):
        fit_plausibility([walk, "walk.bvh"])
    with pytest.raises(ValueError, match="angle_margin_deg"):
        fit_plausibility(walk, angle_margin_deg=-1)
    with pytest.raises(TypeError, match="PlausibilityReference"):
        plausibility(walk, {"roles": []})
    short = PlausibilityReference(**{**walk_reference.__dict__, "roles": walk_reference.roles[:-1]})
    with pytest.raises(ValueError, match="roles"):
        plausibility(walk, short)


def test_reference_survives_json(walk, walk_reference):
    import json

    back = PlausibilityReference.from_dict(json.loads(json.dumps(walk_reference.to_dict())))
    arm = generate_walk({"arm_raise": 1.0}, n_frames=100)
    assert plausibility(arm, back) == plausibility(arm, walk_reference)
    with pytest.raises(KeyError, match="max_angle_deg"):
        PlausibilityReference.from_dict({k: v for k, v in walk_reference.to_dict().items() if k != "max_angle_deg"})
