"""sdtg.metrics.motion_quality: skate, penetration and plausibility summarised over motions.

Ground truth from the procedural walker: its feet are planted exactly (no skate) and its body
never self-penetrates; a walk whose root drifts forward by v cm/s drags its planted feet at
exactly v; an upper arm turned into the torso penetrates it.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdtg.metrics.motion_quality import QUALITY_KEYS, foot_locked, grid_plausibility, motion_quality
from sdtg.metrics.penetration import motion_penetration
from sdtg.motion.motion import Motion
from sdtg.motion.walker import generate_walk

#: the experiments' default thresholds (conf/metrics/default.yaml)
THRESHOLDS = {"contact_height": 0.03, "speed_threshold": 0.5, "contact_speed": 1.5}


def _drifting(motion: Motion, cm_per_s: float) -> Motion:
    """The motion with its root pushed forward (+Z) at ``cm_per_s``: planted feet slide at that speed."""
    tr = motion.translations.copy()
    tr[:, 0, 2] += cm_per_s * motion.frame_time * np.arange(motion.n_frames)
    return Motion(motion.skeleton, motion.frame_time, motion.rotations, tr, motion.unit)


def _turned(motion: Motion, joint: str, axis, degrees: float) -> Motion:
    """The motion with ``joint``'s local rotation turned by ``degrees`` about ``axis`` at every frame."""
    rot = motion.rotations.copy()
    j = motion.joint_names.index(joint)
    rot[:, j] = (Rotation.from_quat(rot[:, j]) * Rotation.from_rotvec(np.radians(degrees) * np.asarray(axis))).as_quat()
    return Motion(motion.skeleton, motion.frame_time, rot, motion.translations, motion.unit)


@pytest.fixture(scope="module")
def walk():
    return generate_walk(n_frames=120)


def test_planted_walker_feet_do_not_skate_and_a_drift_drags_them_at_its_speed(walk):
    q = motion_quality([walk], **THRESHOLDS)
    assert tuple(q) == QUALITY_KEYS
    assert q["skate_ratio"] == 0.0 and q["slide_speed_cm_s"] == pytest.approx(0.0, abs=1e-9)
    assert q["penetration_max_cm"] == 0.0 and q["penetration_ratio"] == 0.0
    drift = motion_quality([_drifting(walk, 50.0)], **THRESHOLDS)
    assert drift["slide_speed_cm_s"] == pytest.approx(50.0, rel=1e-9)
    assert drift["median_contact_speed_cm_s"] == pytest.approx(50.0, rel=1e-9)
    assert drift["skate_ratio"] > 0.1
    # over both: the mean of the two motions' values
    both = motion_quality([walk, _drifting(walk, 50.0)], **THRESHOLDS)
    assert both["skate_ratio"] == pytest.approx(drift["skate_ratio"] / 2, rel=1e-12)


def test_penetration_summary_is_the_deepest_and_the_mean(walk):
    arm_in = _turned(walk, "UpperArm_L", [0, 0, 1], -60.0)       # the left arm swung into the torso
    p = motion_penetration(arm_in)
    assert p["max_depth_cm"] > 5.0                              # it does penetrate
    q = motion_quality([walk, arm_in], **THRESHOLDS)
    assert q["penetration_max_cm"] == p["max_depth_cm"]         # the deepest of the two, not a mean
    assert q["penetration_mean_cm"] == pytest.approx(p["mean_depth_cm"] / 2, rel=1e-12)
    assert q["penetration_ratio"] == pytest.approx(p["penetration_ratio"] / 2, rel=1e-12)
    with pytest.raises(ValueError, match="empty"):
        motion_quality([], **THRESHOLDS)


def test_foot_lock_pins_the_dragged_feet(walk):
    drift = _drifting(walk, 50.0)
    locked = motion_quality([foot_locked(drift)], **THRESHOLDS)
    before = motion_quality([drift], **THRESHOLDS)
    assert before["median_contact_speed_cm_s"] == pytest.approx(50.0, rel=1e-9)
    assert locked["median_contact_speed_cm_s"] < 1.0             # pinned: the contacts stand still
    assert locked["skate_ratio"] < before["skate_ratio"] / 5


def test_grid_plausibility_counts_the_motions_outside_the_training_ranges(walk):
    training = [walk, generate_walk({"arm_raise": 1.0}, n_frames=120)]
    metrics, checks = grid_plausibility(training, training)
    # the training takes lie within their own ranges by construction
    assert metrics == {"implausible_thetas": 0.0, "rotation_out_of_range_max": 0.0}
    assert [c["plausible"] for c in checks] == [True, True]
    flipped = _turned(walk, "LowerLeg_L", [1, 0, 0], 150.0)     # a knee bent far beyond any stride
    metrics, checks = grid_plausibility([walk, flipped], training)
    assert metrics == {"implausible_thetas": 1.0, "rotation_out_of_range_max": 1.0}
    assert [c["plausible"] for c in checks] == [True, False]
    assert "rotation_out_of_range_per_joint" not in checks[1]            # per-joint tables left out
    assert checks[1]["failed_checks"][0] == "rotation_out_of_range_ratio" and checks[1]["reasons"] == {}
