"""Style measures: closed-form motions, walker ground truth, and the Bandai manifest."""
from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdtg.motion.bvh import read_bvh
from sdtg.motion.motion import Motion
from sdtg.motion.skeleton import resample, select_joints
from sdtg.motion.styles import (
    arm_swing,
    cadence,
    footfalls,
    hand_height,
    measure_styles,
    stride_length,
    walking_speed,
)
from sdtg.motion.walker import WalkStyle, generate_walk, walker_skeleton

KEYS = {"speed", "hand_height_right", "hand_height_left", "stride_length",
        "arm_swing_right", "arm_swing_left", "cadence"}


def _still(T, fps):
    """The walker skeleton standing in its rest pose for T frames (identity rotations)."""
    sk = walker_skeleton()
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (T, sk.n_joints, 1))
    tr = np.tile(sk.offsets, (T, 1, 1))
    return Motion(sk, 1.0 / fps, rot, tr, unit="cm")


def _chain_offset(sk, joint, ancestor):
    """Sum of rest offsets from ``ancestor`` down to ``joint`` (the closed form for identity rotations)."""
    total, j = np.zeros(3), sk.index(joint)
    while j != sk.index(ancestor):
        total += sk.offsets[j]
        j = sk.parents[j]
    return total


# -- closed forms ------------------------------------------------------------------------------

def test_walking_speed_of_a_translating_body():
    T, fps = 101, 25.0
    m = _still(T, fps)
    t = np.arange(T) / fps
    # 30 cm/s along X and 40 along Z: 0.5 m/s; vertical bob and a lateral detour do not count
    m.translations[:, 0] = np.column_stack([30 * t + 20 * np.sin(np.pi * t / t[-1]),
                                            95 + 3 * np.sin(9 * t), 40 * t])
    assert walking_speed(m) == pytest.approx(0.5, rel=1e-12)
    assert walking_speed(m.to_unit("m")) == pytest.approx(0.5, rel=1e-12)
    assert walking_speed(m.to_unit("in")) == pytest.approx(0.5, rel=1e-12)


def test_hand_height_closed_form():
    T = 40
    m = _still(T, 30.0)
    m.translations[:, 0, 1] += 4 * np.sin(np.arange(T))   # the hips bob: heights are relative
    sk = m.skeleton
    down = _chain_offset(sk, "Hand_R", "Hips")[1] / 100
    assert hand_height(m) == pytest.approx(down, abs=1e-12)
    assert hand_height(m, side="left") == pytest.approx(_chain_offset(sk, "Hand_L", "Hips")[1] / 100, abs=1e-12)
    # the right arm turned straight up (180 degrees about X): the hand 55 cm above the shoulder
    m.rotations[:, sk.index("UpperArm_R")] = Rotation.from_euler("x", 180, degrees=True).as_quat()
    shoulder = _chain_offset(sk, "UpperArm_R", "Hips")[1]
    arm = -(sk.offsets[sk.index("LowerArm_R"), 1] + sk.offsets[sk.index("Hand_R"), 1])
    assert hand_height(m) == pytest.approx((shoulder + arm) / 100, abs=1e-12)
    with pytest.raises(ValueError, match="side"):
        hand_height(m, side="middle")


@pytest.mark.parametrize("heading_deg", [0.0, 35.0, -120.0])
def test_arm_swing_of_a_sinusoid_in_the_heading_frame(heading_deg):
    # 5 whole periods of 4000 samples (quantiles of a sampled sine converge as 1/samples), 20 cm
    T, fps, f, A = 20000, 2000.0, 0.5, 20.0
    m = _still(T, fps)
    sk = m.skeleton
    t = np.arange(T) / fps
    heading = Rotation.from_euler("y", heading_deg, degrees=True)
    m.rotations[:, 0] = heading.as_quat()
    m.translations[:, 0] = heading.apply(np.column_stack([np.zeros(T), np.full(T, 95.0), 130 * t]))
    # the straight right arm (upper arm + forearm) pitched so the hand moves A sin(2 pi f t) fore-aft
    arm = -(sk.offsets[sk.index("LowerArm_R"), 1] + sk.offsets[sk.index("Hand_R"), 1])
    pitch = np.arcsin(A * np.sin(2 * np.pi * f * t) / arm)
    m.rotations[:, sk.index("UpperArm_R")] = Rotation.from_rotvec(np.outer(-pitch, [1, 0, 0])).as_quat()
    # quantiles of A sin(phase), phase uniform: Q(p) = A sin(pi (p - 1/2))
    expected = A / 100 * np.cos(np.pi / 20)
    assert arm_swing(m) == pytest.approx(expected, rel=1e-3)
    assert arm_swing(m, side="left") == pytest.approx(0.0, abs=1e-12)
    assert walking_speed(m) == pytest.approx(1.3, rel=1e-9)


def _constructed_gait(S=1.1, P=1.0, fps=50.0, n_cycles=5, duty=0.6, lift=10.0):
    """Feet placed directly (via their translations) on footprints S m apart every P s."""
    T = int(round(n_cycles * P * fps)) + 1
    m = _still(T, fps)
    sk = m.skeleton
    t = np.arange(T) / fps
    v = 100 * S / P
    hips = np.column_stack([np.zeros(T), np.full(T, 95.0), v * t])
    m.translations[:, 0] = hips
    for side, shift, x in (("L", 0.0, 8.0), ("R", 0.5, -8.0)):
        c = t / P - shift
        k = np.floor(c)
        frac = c - k
        u = np.clip((frac - duty) / (1 - duty), 0, 1)
        z = 100 * S * (k + shift) + 100 * S * u * u * (3 - 2 * u)
        y = 8.0 + lift * np.sin(np.pi * u)
        target = np.column_stack([np.full(T, x), y, z])
        parent = hips + _chain_offset(sk, f"LowerLeg_{side}", "Hips")
        m.translations[:, sk.index(f"Foot_{side}")] = target - parent
    return m


def test_stride_and_cadence_of_a_constructed_gait():
    for S, P in ((1.1, 1.0), (0.7, 1.4), (1.6, 0.9)):
        m = _constructed_gait(S=S, P=P)
        ff = footfalls(m, "left")
        assert ff.interior(m.n_frames).sum() >= 3
        onsets = np.diff(ff.start) / m.fps
        assert np.allclose(onsets, P, atol=1.01 / m.fps)
        assert stride_length(m) == pytest.approx(S, rel=1e-9)
        assert cadence(m) == pytest.approx(120 / P, rel=0.01)
        assert walking_speed(m) == pytest.approx(S / P, rel=1e-9)


def test_short_clip_falls_back_to_steps_or_spectrum():
    long = _constructed_gait(S=1.2, P=1.0, n_cycles=6)
    short = long.slice(0, 76)      # 1.5 s: one complete footprint per foot at most
    assert all(footfalls(short, s).interior(short.n_frames).sum() < 2 for s in ("left", "right"))
    assert stride_length(short) == pytest.approx(1.2, rel=0.05)
    assert cadence(short) == pytest.approx(120.0, rel=0.05)


def test_errors_name_the_problem():
    with pytest.raises(ValueError, match="2 frames"):
        walking_speed(_still(1, 30.0))
    with pytest.raises(TypeError, match="Motion"):
        measure_styles(np.zeros((3, 19, 3)))


# -- walker ground truth --------------------------------------------------------------------------

@pytest.mark.parametrize("style", [{}, {"speed": 0.8, "stride_length": 1.0},
                                   {"speed": 1.7, "stride_length": 1.6, "arm_raise": 0.7}])
def test_measures_recover_the_walker_knobs(style):
    w = WalkStyle.coerce(style)
    m = generate_walk(w, n_frames=240, noise=1.5, seed=5)
    got = measure_styles(m)
    assert set(got) == KEYS
    assert got["speed"] == pytest.approx(w.speed, rel=1e-3)
    assert got["stride_length"] == pytest.approx(w.stride_length, rel=1e-3)
    assert got["cadence"] == pytest.approx(w.cadence, rel=0.01)
    # hand height and arm swing, from the documented definitions on the world positions (m)
    X = m.world_positions() / 100.0
    hips = X[:, m.joint_names.index("Hips")]
    travel = (hips[-1] - hips[0]) * [1.0, 0.0, 1.0]         # net horizontal hip travel: the heading
    heading = travel / np.linalg.norm(travel)
    assert heading[2] > 0.999                               # the walker walks along +Z
    for side, joint in (("right", "Hand_R"), ("left", "Hand_L")):
        rel = X[:, m.joint_names.index(joint)] - hips
        assert got[f"hand_height_{side}"] == pytest.approx(rel[:, 1].mean(), rel=1e-9)
        lo, hi = np.percentile(rel @ heading, [5, 95])
        assert got[f"arm_swing_{side}"] == pytest.approx((hi - lo) / 2, rel=1e-6)
    # the raised right arm: the walker lifts it only with arm_raise > 0
    if w.arm_raise > 0:
        assert got["hand_height_right"] - got["hand_height_left"] > 0.2
    else:
        assert got["hand_height_right"] == pytest.approx(got["hand_height_left"], abs=0.02)


def test_measures_are_invariant_to_units_and_to_turning_the_world():
    m = generate_walk({"arm_raise": 0.4}, n_frames=200, noise=1.0)
    base = measure_styles(m)
    for unit in ("m", "in"):
        other = measure_styles(m.to_unit(unit))
        for k in KEYS:
            assert other[k] == pytest.approx(base[k], rel=1e-9, abs=1e-12), (unit, k)
    # the same walk heading 70 degrees away from +Z, shifted on the floor
    turn = Rotation.from_euler("y", 70, degrees=True)
    turned = Motion(m.skeleton.copy(), m.frame_time, m.rotations.copy(), m.translations.copy(), m.unit)
    turned.rotations[:, 0] = (turn * Rotation.from_quat(m.rotations[:, 0])).as_quat()
    turned.translations[:, 0] = turn.apply(m.translations[:, 0]) + [300.0, 0.0, -50.0]
    other = measure_styles(turned)
    for k in KEYS:
        assert other[k] == pytest.approx(base[k], rel=1e-9, abs=1e-12), k


# -- real data: the Bandai manifest ----------------------------------------------------------------

@pytest.fixture(scope="module")
def bandai(mocap_dir, mocap_manifest, bandai_files):
    if not bandai_files:
        pytest.skip(f"no Bandai BVH files under {mocap_dir}")
    with open(mocap_manifest, newline="") as f:
        manifest = {row["file"].split("/")[-1]: row for row in csv.DictReader(f)}
    return [(p.name, read_bvh(p), manifest[p.name]) for p in bandai_files]


@pytest.mark.shared_data
def test_bandai_walking_speed_matches_manifest(bandai):
    for name, m, row in bandai:
        expected = float(row["root_speed_units_per_s"]) / 100       # cm/s -> m/s
        assert walking_speed(m) == pytest.approx(expected, rel=0.02), name


@pytest.mark.shared_data
def test_bandai_stride_cadence_and_speed_agree(bandai):
    """On a steady straight walk stride = speed / stride frequency = 120 speed / cadence.

    Takes start and end with a few slower frames, which lower the net speed but not the
    stride between complete footprints, so the identity holds to a few percent, not exactly.
    """
    identity, vs_manifest = [], []
    for name, m, row in bandai:
        if min(footfalls(m, s).interior(m.n_frames).sum() for s in ("left", "right")) < 3:
            continue
        s = measure_styles(m)
        identity.append(s["stride_length"] / (120 * s["speed"] / s["cadence"]) - 1)
        vs_manifest.append(s["cadence"] / float(row["approx_steps_per_min"]) - 1)
    identity, vs_manifest = np.abs(identity), np.abs(vs_manifest)
    assert len(identity) >= 25
    # measured: median 1.4%, 90th percentile 3.1%, worst 7.8% (a take that slows at its ends)
    assert np.median(identity) < 0.02 and np.percentile(identity, 90) < 0.035 and identity.max() < 0.085
    # the manifest's cadence is labelled approximate: ours agrees closely on most takes
    # (measured: median 0.7%, worst 6.7%)
    assert np.median(vs_manifest) < 0.01 and vs_manifest.max() < 0.075


@pytest.mark.shared_data
def test_bandai_measures_survive_joint_selection_and_resampling(bandai):
    name, m, _ = next(b for b in bandai if "normal_001" in b[0])
    base = measure_styles(m)
    small = measure_styles(select_joints(m))               # the paper's 19 joints
    for k in KEYS:
        assert small[k] == pytest.approx(base[k], rel=1e-9, abs=1e-9), k
    fast = measure_styles(resample(m, 60.0))
    assert fast["speed"] == pytest.approx(base["speed"], rel=0.01)
    assert fast["hand_height_right"] == pytest.approx(base["hand_height_right"], abs=0.005)
    assert fast["stride_length"] == pytest.approx(base["stride_length"], rel=0.05)
    assert fast["cadence"] == pytest.approx(base["cadence"], rel=0.05)
