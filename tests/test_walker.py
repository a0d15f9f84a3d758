"""The procedural walker: skeleton, planted feet, knob ground truth, determinism, BVH validity."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdtg.motion import presets
from sdtg.motion.bvh import read_bvh, write_bvh
from sdtg.motion.motion import Motion
from sdtg.motion.styles import arm_swing, cadence, hand_height, stride_length, walking_speed
from sdtg.motion.walker import (
    ANKLE_HEIGHT,
    SHIN,
    THIGH,
    WalkStyle,
    generate_walk,
    walker_skeleton,
)

FLOOR_CONTACT = 5.0          # cm: "within ~5 cm of the floor"
MAX_CONTACT_SPEED = 1.0      # cm/s allowed for a foot in contact
MAX_JOINT_SPEED = 1000.0     # cm/s: no body joint moves faster than 10 m/s while walking

STYLES = [
    {},
    {"speed": 0.6, "stride_length": 0.9},
    {"speed": 1.8, "stride_length": 1.6},
    {"arm_raise": 1.0, "hip_sway": 6.0, "bounce": 4.0},
]


def _feet(motion):
    """World positions (T, 3) of the foot joints and their toe End Sites, by name."""
    sk = motion.skeleton
    pos = motion.world_positions()
    ends = motion.end_site_positions()
    out = {}
    for side in "LR":
        j = sk.index(f"Foot_{side}")
        out[f"ankle_{side}"] = pos[:, j]
        out[f"toe_{side}"] = ends[j]
    return out


def _contact_runs(mask):
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.diff(padded)
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


# -- skeleton ------------------------------------------------------------------------------------

def test_skeleton_uses_bandai_names_for_the_paper19_roles():
    sk = walker_skeleton()
    assert sk.names == presets.paper19_joints(sk.names)
    assert sk.names == [presets.SKELETON_ROLE_MAPS["bandai"][r] for r in presets.PAPER19_ROLES]
    assert presets.detect_skeleton(sk.names) == "bandai"
    assert sk.channels[0] == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    assert all(c == ("Zrotation", "Xrotation", "Yrotation") for c in sk.channels[1:])
    assert sorted(sk.names[j] for j in sk.end_sites) == sorted(["Head", "Hand_L", "Hand_R", "Foot_L", "Foot_R"])


def test_rest_pose_has_human_proportions_and_toes_on_the_floor():
    sk = walker_skeleton()
    rest = Motion(sk, 1 / 30, np.tile([0.0, 0.0, 0.0, 1.0], (1, sk.n_joints, 1)),
                  sk.offsets[None].copy())
    pos = rest.world_positions()[0]
    ends = {sk.names[j]: p[0] for j, p in rest.end_site_positions().items()}
    height = ends["Head"][1]
    assert 165.0 <= height <= 175.0
    # toe tips on the floor, ahead of the ankle; left side at +X (facing +Z, Y up)
    for side, sign in (("L", 1), ("R", -1)):
        assert ends[f"Foot_{side}"][1] == pytest.approx(0.0, abs=1e-12)
        assert ends[f"Foot_{side}"][2] > pos[sk.index(f"Foot_{side}"), 2] + 10.0
        assert np.sign(pos[sk.index(f"UpperLeg_{side}"), 0]) == sign
        assert np.sign(pos[sk.index(f"Hand_{side}"), 0]) == sign
    # anthropometric ratios (Drillis & Contini): hip ~0.53 H, shoulder ~0.82 H, wrist ~0.48 H
    assert pos[sk.index("UpperLeg_L"), 1] / height == pytest.approx(0.53, abs=0.03)
    assert pos[sk.index("UpperArm_L"), 1] / height == pytest.approx(0.82, abs=0.03)
    assert pos[sk.index("Hand_L"), 1] / height == pytest.approx(0.485, abs=0.03)


# -- style knobs ------------------------------------------------------------------------------------

def test_style_validation_and_interpolation():
    with pytest.raises(ValueError, match="arm_raise.*stride_length"):
        generate_walk({"arm_height": 0.5}, n_frames=10)
    with pytest.raises(ValueError, match="arm_raise"):
        WalkStyle(arm_raise=1.5)
    with pytest.raises(ValueError, match="steps per minute"):
        WalkStyle(speed=2.0, stride_length=0.5)               # 480 steps/min is not a walk
    with pytest.raises(ValueError, match="n_frames"):
        generate_walk(n_frames=1)
    a, b = WalkStyle(arm_raise=0.0, speed=1.0), {"arm_raise": 1.0, "speed": 1.4}
    mid = WalkStyle.interpolate(a, b, 0.25)
    assert mid.arm_raise == pytest.approx(0.25) and mid.speed == pytest.approx(1.1)
    assert mid.stride_length == WalkStyle().stride_length
    assert WalkStyle.interpolate(a, b, 0.0) == a
    assert WalkStyle.coerce(None) == WalkStyle()


# -- planted feet -----------------------------------------------------------------------------------

@pytest.mark.parametrize("style", STYLES)
def test_feet_in_contact_do_not_slide(style):
    m = generate_walk(style, n_frames=240, noise=1.0)
    contact_frames = 0
    for name, p in _feet(m).items():
        near = p[:, 1] < FLOOR_CONTACT
        both = near[1:] & near[:-1]
        speed = np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1) * m.fps   # cm/s
        if name.startswith("toe"):
            contact_frames += both.sum()
            assert both.sum() > 0.4 * len(both), f"{name} is hardly ever on the floor"
        assert np.all(speed[both] < MAX_CONTACT_SPEED), f"{name} slides {speed[both].max():.3g} cm/s"
    assert contact_frames > 0


def test_stance_toe_on_floor_and_footprints_one_stride_apart():
    style = WalkStyle(stride_length=1.1, speed=1.0)
    m = generate_walk(style, n_frames=300)
    feet = _feet(m)
    for side in "LR":
        toe, ankle = feet[f"toe_{side}"], feet[f"ankle_{side}"]
        planted = np.abs(toe[:, 1]) < 1e-9
        runs = [(a, b) for a, b in _contact_runs(planted) if 0 < a and b < m.n_frames]
        assert len(runs) >= 3
        prints = []
        for a, b in runs:
            # a planted foot is flat and motionless: ankle ANKLE_HEIGHT above the toe, no drift
            assert np.allclose(ankle[a:b, 1], ANKLE_HEIGHT, atol=1e-9)
            assert np.ptp(toe[a:b], axis=0).max() < 1e-9
            prints.append(toe[a])
        steps = np.diff(np.array(prints)[:, 2])
        assert np.allclose(steps, 100 * style.stride_length, atol=1e-9)
        # swing feet clear the floor
        assert toe[:, 1].max() > 8.0


def test_knee_is_a_forward_bending_hinge_and_legs_keep_their_length():
    m = generate_walk({"stride_length": 1.6, "speed": 1.5}, n_frames=150)
    sk = m.skeleton
    for side in "LR":
        rv = Rotation.from_quat(m.rotations[:, sk.index(f"LowerLeg_{side}")]).as_rotvec()
        assert np.abs(rv[:, 1:]).max() < 1e-9                      # only about the lateral X axis
        flexion = np.degrees(rv[:, 0])                             # shin swings back: +X rotation
        assert flexion.min() > 0.0 and flexion.max() < 90.0
        pos = m.world_positions()
        hip_to_ankle = np.linalg.norm(pos[:, sk.index(f"Foot_{side}")] - pos[:, sk.index(f"UpperLeg_{side}")], axis=1)
        assert hip_to_ankle.max() <= THIGH + SHIN


def test_bone_lengths_are_constant_and_no_joint_jumps():
    m = generate_walk({"speed": 1.8, "stride_length": 1.6, "arm_raise": 0.6}, n_frames=200, noise=2.0, seed=4)
    pos = m.world_positions()
    sk = m.skeleton
    for j, p in enumerate(sk.parents):
        if p >= 0:
            length = np.linalg.norm(pos[:, j] - pos[:, p], axis=1)
            assert np.allclose(length, np.linalg.norm(sk.offsets[j]), atol=1e-9), sk.names[j]
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=2) * m.fps
    assert speed.max() < MAX_JOINT_SPEED
    # the hips advance at the commanded speed every frame (no jumps in the root either)
    assert np.allclose(np.diff(pos[:, 0, 2]) * m.fps, 180.0, rtol=1e-12)


# -- knobs are measurable ground truth ---------------------------------------------------------

def test_right_hand_height_rises_monotonically_and_nearly_linearly_with_arm_raise():
    grid = np.linspace(0.0, 1.0, 5)
    right = np.array([hand_height(generate_walk({"arm_raise": r}, n_frames=120)) for r in grid])
    left = np.array([hand_height(generate_walk({"arm_raise": r}, n_frames=120), "left") for r in grid])
    assert np.all(np.diff(right) > 0.05)                   # each quarter raises the hand > 5 cm
    fit = np.polyfit(grid, right, 1)
    r2 = 1 - np.sum((right - np.polyval(fit, grid)) ** 2) / np.sum((right - right.mean()) ** 2)
    assert r2 > 0.98
    assert np.ptp(left) < 1e-9                             # the left arm is not affected


@pytest.mark.parametrize("speed", [0.6, 1.0, 1.3, 1.6])
def test_measured_speed_and_stride_track_the_knobs(speed):
    for stride in (1.0, 1.3, 1.6):
        m = generate_walk({"speed": speed, "stride_length": stride}, n_frames=200, noise=1.0, seed=1)
        assert walking_speed(m) == pytest.approx(speed, rel=0.02)
        assert stride_length(m) == pytest.approx(stride, rel=0.03)
        assert cadence(m) == pytest.approx(120 * speed / stride, rel=0.02)


def test_arm_swing_is_monotone_in_the_knob():
    grid = [0.0, 10.0, 20.0, 30.0, 45.0]
    for side in ("left", "right"):
        amp = [arm_swing(generate_walk({"arm_swing": a}, n_frames=120), side) for a in grid]
        assert np.all(np.diff(amp) > 0.02), (side, amp)


@pytest.mark.parametrize("amplitude", [10.0, 20.0, 30.0, 45.0])
def test_arm_swing_matches_the_arm_chain_in_closed_form(amplitude):
    """The hand's fore-aft half-range from the walker's arm chain alone: upper arm (30 cm)
    turned by s = A cos(phase) about the lateral axis, forearm (25 cm) bent a further
    ELBOW_BASE + ELBOW_SWING (A - s) degrees; plus the shoulder's own fore-aft swing, which
    the pelvis and thorax yaw (a few degrees at 17 cm from the spine) add in phase."""
    from sdtg.motion.walker import ELBOW_BASE, ELBOW_SWING

    m = generate_walk({"arm_swing": amplitude}, n_frames=120)
    s = np.radians(amplitude * np.cos(np.linspace(0.0, 2 * np.pi, 4001)))
    elbow = np.radians(ELBOW_BASE + ELBOW_SWING * (amplitude - np.degrees(s)))
    x = np.zeros_like(s)
    forearm = Rotation.from_rotvec(np.c_[-elbow, x, x]).apply([0.0, -25.0, 0.0])
    hand = Rotation.from_rotvec(np.c_[s, x, x]).apply(forearm + [0.0, -30.0, 0.0])
    half_range = lambda z: (np.percentile(z, 95) - np.percentile(z, 5)) / 2 / 100  # noqa: E731  m
    chain = half_range(hand[:, 2])
    X = m.world_positions()
    for side in ("right", "left"):
        shoulder = half_range(X[:, m.skeleton.index(f"UpperArm_{side[0].upper()}"), 2] - X[:, 0, 2])
        assert 0.005 < shoulder < 0.015
        assert arm_swing(m, side) == pytest.approx(chain + shoulder, abs=0.004), side


# -- determinism and noise ---------------------------------------------------------------------

def test_deterministic_for_a_seed_and_noise_has_the_requested_size():
    a = generate_walk(n_frames=400, noise=2.0, seed=7)
    b = generate_walk(n_frames=400, noise=2.0, seed=7)
    c = generate_walk(n_frames=400, noise=2.0, seed=8)
    clean = generate_walk(n_frames=400)
    assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.translations, b.translations)
    assert np.abs(a.rotations - c.rotations).max() > 1e-3
    assert np.array_equal(generate_walk(n_frames=50, seed=1).rotations, generate_walk(n_frames=50, seed=2).rotations)
    sk = a.skeleton
    upper = [sk.index(n) for n in ("Spine", "Chest", "Neck", "Head", "UpperArm_L", "LowerArm_R", "Hand_R")]
    rel = (Rotation.from_quat(clean.rotations[:, upper].reshape(-1, 4)).inv()
           * Rotation.from_quat(a.rotations[:, upper].reshape(-1, 4))).as_rotvec()
    assert np.degrees(np.sqrt(np.mean(rel ** 2))) == pytest.approx(2.0, rel=0.15)
    legs = [sk.index(n) for n in ("Hips", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Foot_R")]
    assert np.allclose(a.rotations[:, legs], clean.rotations[:, legs], atol=1e-12)


def test_phase_shifts_the_gait_cycle():
    # speed == stride: one cycle per second; at 40 fps a quarter cycle is 10 frames
    style = {"speed": 1.2, "stride_length": 1.2}
    base = generate_walk(style, n_frames=80, fps=40.0)
    shifted = generate_walk(style, n_frames=60, fps=40.0, phase=0.25)
    dots = np.abs(np.sum(base.rotations[10:70] * shifted.rotations, axis=-1))
    assert np.allclose(dots, 1.0, atol=1e-9)
    assert np.allclose(base.translations[10:70, 0, :2], shifted.translations[:, 0, :2], atol=1e-9)
    assert np.allclose(base.translations[10:70, 0, 2] - 30.0, shifted.translations[:, 0, 2], atol=1e-9)


# -- BVH ---------------------------------------------------------------------------------------

def test_bvh_round_trip_reproduces_world_positions(tmp_path):
    m = generate_walk({"arm_raise": 1.0, "speed": 1.5}, n_frames=90, noise=3.0, seed=2)
    path = tmp_path / "walker.bvh"
    write_bvh(m, path)
    back = read_bvh(path)
    assert back.skeleton.names == m.skeleton.names
    assert back.frame_time == m.frame_time
    assert np.abs(back.world_positions() - m.world_positions()).max() < 1e-6
    ends, ends_back = m.end_site_positions(), back.end_site_positions()
    assert max(np.abs(ends[j] - ends_back[j]).max() for j in ends) < 1e-6


def test_written_bvh_agrees_with_an_independent_parser(tmp_path):
    pybvh = pytest.importorskip("pybvh")
    m = generate_walk({"arm_raise": 0.5}, n_frames=40, noise=1.0)
    path = tmp_path / "walker.bvh"
    write_bvh(m, path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = pybvh.read_bvh_file(path)
        ref_pos = pybvh.frames_to_node_positions(ref)
    names = [n.name for n in ref.nodes]
    pos = m.world_positions()
    for j, name in enumerate(m.skeleton.names):
        assert np.abs(ref_pos[:, names.index(name)] - pos[:, j]).max() < 1e-5, name
    toe = m.end_site_positions()[m.skeleton.index("Foot_L")]
    assert np.abs(ref_pos[:, names.index("EndSiteFoot_L")] - toe).max() < 1e-5
