"""Tests of sdtg.metrics: foot skate, capsule penetration, DTW, interpolation accuracy, fit outcomes.

Every expected number is a closed form, a brute-force reference written here from the
definition, or a known property of the procedural walker / captured walks.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import uniform_filter1d

from sdtg.exceptions import (
    FitFailure,
    LikelihoodDecreaseError,
    NonFiniteLikelihoodError,
    SingularCovarianceError,
)
from sdtg.metrics import (
    OUTCOME_CODES,
    band_mask,
    classify_fit,
    default_capsules,
    dtw,
    dtw_mpjpe,
    estimate_floor,
    foot_skate,
    interpolation_accuracy,
    motion_foot_skate,
    motion_penetration,
    penetration,
    root_relative,
    segment_distance,
    walker_style_error,
    window_frames,
)

# --------------------------------------------------------------------------- foot skate


def _feet_track(fps, duration, speed_m_s, contact_interval, lifted_cm=20.0, contact_cm=2.0):
    """Two feet in cm: foot 0 slides along X at ``speed`` throughout and is low (contact_cm)
    only for t in ``contact_interval``; foot 1 stays planted at height 0."""
    T = int(round(duration * fps)) + 1
    t = np.arange(T) / fps
    P = np.zeros((T, 2, 3))
    P[:, 0, 0] = 100.0 * speed_m_s * t
    lo, hi = contact_interval
    inside = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    P[:, 0, 1] = np.where(inside, contact_cm, lifted_cm)
    P[:, 1, 2] = 30.0
    return P, inside


def test_sliding_foot_closed_form_speed_and_ratio():
    fps = 30.0
    P, inside = _feet_track(fps, 2.0, 0.8, (0.5, 1.5))
    r = foot_skate(P, fps, "cm", [0, 1], floor=0.0)
    n_pairs = len(P) - 1
    contact_pairs = int(np.sum(inside[:-1] & inside[1:]))     # frames 15..45 -> 30 pairs
    assert contact_pairs == 30
    np.testing.assert_allclose(r["slide_speed_cm_s_per_foot"], [80.0, 0.0], atol=1e-9)
    # Overall: contact pairs of both feet pooled (foot 1 is in contact in every pair).
    np.testing.assert_allclose(r["slide_speed_cm_s"], 80.0 * 30 / (30 + n_pairs), rtol=1e-12)
    # The foot skates in exactly its contact pairs (far from the zero-padded ends).
    assert r["skating"].sum() == contact_pairs
    np.testing.assert_array_equal(r["skating"], r["contact"][:, 0])
    assert r["skate_ratio"] == pytest.approx(contact_pairs / n_pairs)
    np.testing.assert_allclose(r["skate_ratio_per_foot"], [contact_pairs / n_pairs, 0.0])


def test_estimated_floor_per_foot_matches_given_floor():
    """An ankle that rests 11.7 cm up is 'on its floor' there: the estimate finds it."""
    fps = 30.0
    P, _ = _feet_track(fps, 2.0, 0.8, (0.5, 1.5))
    P[:, 1, 1] = 11.7
    given = foot_skate(P, fps, "cm", [0, 1], floor=[2.0, 11.7])
    est = foot_skate(P, fps, "cm", [0, 1])
    np.testing.assert_allclose(est["floor"], [2.0, 11.7])
    for key in ("slide_speed_cm_s", "skate_ratio", "contact_ratio"):
        assert est[key] == pytest.approx(given[key])
    np.testing.assert_allclose(estimate_floor(P[:, :, 1], per_foot=False), [2.0, 2.0])


def test_planted_feet_do_not_skate():
    T, fps = 50, 30.0
    P = np.zeros((T, 2, 3))
    P[:, 1, 0] = 25.0
    r = foot_skate(P, fps, "cm", [0, 1], floor=0.0)
    assert r["slide_speed_cm_s"] == 0.0
    assert r["skate_ratio"] == 0.0
    assert r["contact_ratio"] == 1.0


def test_foot_above_contact_height_is_never_in_contact():
    T, fps = 40, 30.0
    P = np.zeros((T, 1, 3))
    P[:, 0, 0] = np.arange(T) * 100.0 / fps                # sliding at 1 m/s
    P[:, 0, 1] = 5.01                                       # just above 0.05 m
    r = foot_skate(P, fps, "cm", [0], floor=0.0)
    assert r["contact_ratio"] == 0.0 and r["skate_ratio"] == 0.0
    assert np.isnan(r["slide_speed_cm_s"])
    P[:, 0, 1] = 4.99                                       # just below: always in contact
    # Even the end pairs skate: their zero-padded 7-frame average is 4/7 m/s > 0.5.
    assert foot_skate(P, fps, "cm", [0], floor=0.0)["skate_ratio"] == 1.0


def test_zero_padded_window_edges_follow_gmd():
    """GMD's zero-padded 5-frame average at 20 fps: sliding at 0.7 m/s from frame 0, the first
    pair averages 0.7*3/5 = 0.42 < 0.5 (no skate), the second 0.7*4/5 = 0.56 (skate)."""
    T, fps = 31, 20.0
    P = np.zeros((T, 1, 3))
    P[:, 0, 2] = np.arange(T) * 0.7 / fps                   # metres
    r = foot_skate(P, fps, "m", [0], floor=0.0)
    assert r["window_frames"] == 5
    expected = np.ones(T - 1, dtype=bool)
    expected[[0, -1]] = False
    np.testing.assert_array_equal(r["skating"], expected)
    assert r["skate_ratio"] == pytest.approx((T - 3) / (T - 1))


def _skating_reference(feet_m, fps, floor, h, v, w):
    """Loop-by-loop reference of the skating definition (feet (T, F, 3) in metres)."""
    T, F = feet_m.shape[:2]
    speed = np.zeros((T - 1, F))
    for t in range(T - 1):
        for f in range(F):
            d = feet_m[t + 1, f] - feet_m[t, f]
            speed[t, f] = np.hypot(d[0], d[2]) * fps
    skating = np.zeros(T - 1, dtype=bool)
    half = w // 2
    for t in range(T - 1):
        for f in range(F):
            window = [speed[k, f] if 0 <= k < T - 1 else 0.0 for k in range(t - half, t + half + 1)]
            contact = feet_m[t, f, 1] - floor < h and feet_m[t + 1, f, 1] - floor < h
            if contact and speed[t, f] > v and np.mean(window) > v:
                skating[t] = True
    return skating


def test_skating_matches_loop_reference_on_random_feet():
    rng = np.random.default_rng(3)
    T, fps = 80, 20.0
    feet = np.cumsum(rng.normal(0, 0.03, size=(T, 2, 3)), axis=0)
    feet[..., 1] = np.abs(rng.normal(0, 0.05, size=(T, 2)))
    r = foot_skate(feet, fps, "m", [0, 1], floor=0.0)
    ref = _skating_reference(feet, fps, 0.0, 0.05, 0.5, 5)
    assert 0 < ref.sum() < T - 1                            # the case is not trivial
    np.testing.assert_array_equal(r["skating"], ref)


def test_window_frames_keep_their_duration():
    assert window_frames(5, 20.0) == 5
    assert window_frames(5, 30.0) == 7                      # 7.5 -> nearest odd
    assert window_frames(5, 120.0) == 31                    # 30 -> nearest odd (tie up)
    assert window_frames(5, 30.0, reference_fps=30.0) == 5


def test_same_physical_motion_at_30_and_120_fps():
    out = {}
    for fps in (30.0, 120.0):
        P, _ = _feet_track(fps, 2.0, 0.8, (0.5, 1.5))
        out[fps] = foot_skate(P, fps, "cm", [0, 1], floor=0.0)
    for key in ("slide_speed_cm_s", "skate_ratio", "contact_ratio"):
        assert out[30.0][key] == pytest.approx(out[120.0][key], rel=1e-12)
    np.testing.assert_allclose(out[30.0]["slide_speed_cm_s_per_foot"], out[120.0]["slide_speed_cm_s_per_foot"])


def test_short_slide_burst_window_is_frame_rate_aware():
    """A 0.1 s slip at 1 m/s averages to 0.1/0.25*1 = 0.4 m/s over GMD's 0.25 s window: not
    skating at 20 fps nor at 120 fps.  A literal 5-frame window at 120 fps (1/24 s) sees at
    least 3 of 5 slipping pairs (0.6 m/s) at every slipping pair and calls them all."""
    for fps in (20.0, 120.0):
        T = int(2 * fps) + 1
        P = np.zeros((T, 1, 3))
        n_slip = int(round(0.1 * fps))
        start = T // 2
        steps = np.zeros(T - 1)
        steps[start:start + n_slip] = 1.0 / fps             # metres per frame at 1 m/s
        P[1:, 0, 0] = np.cumsum(steps)
        assert foot_skate(P, fps, "m", [0], floor=0.0)["skate_ratio"] == 0.0
        literal = foot_skate(P, fps, "m", [0], floor=0.0, reference_fps=fps)["skate_ratio"]
        assert literal == (0.0 if fps == 20.0 else pytest.approx(n_slip / (T - 1)))


def test_units_are_honoured():
    fps = 30.0
    P_cm, _ = _feet_track(fps, 2.0, 0.8, (0.5, 1.5))
    a = foot_skate(P_cm, fps, "cm", [0, 1], floor=0.0)
    b = foot_skate(P_cm / 100.0, fps, "m", [0, 1], floor=0.0)
    assert a["slide_speed_cm_s"] == pytest.approx(b["slide_speed_cm_s"])
    assert a["skate_ratio"] == b["skate_ratio"]


def test_foot_skate_rejects_bad_input():
    with pytest.raises(ValueError, match="shape"):
        foot_skate(np.zeros((10, 3)), 30, "cm", [0])
    with pytest.raises(ValueError, match="unit"):
        foot_skate(np.zeros((10, 2, 3)), 30, "furlong", [0])
    with pytest.raises(ValueError, match="fps"):
        foot_skate(np.zeros((10, 2, 3)), 0, "cm", [0])
    with pytest.raises(ValueError, match="foot_indices"):
        foot_skate(np.zeros((10, 2, 3)), 30, "cm", [5])
    with pytest.raises(ValueError, match="at least 2 frames"):
        foot_skate(np.zeros((1, 2, 3)), 30, "cm", [0])


@pytest.fixture(scope="module")
def walker():
    import sdtg.motion.walker as mod
    return mod


def test_walker_feet_do_not_skate(walker):
    r = motion_foot_skate(walker.generate_walk(n_frames=200))
    assert r["feet"] == ["Foot_L", "Foot_R"]
    assert 0.4 < r["contact_ratio"] < 0.9                   # the feet do touch down
    assert r["slide_speed_cm_s"] < 1.0
    assert r["skate_ratio"] == 0.0


# --------------------------------------------------------------------------- penetration


def _brute_segment_distance(p1, q1, p2, q2, n=301):
    s = np.linspace(0.0, 1.0, n)
    A = p1 + s[:, None] * (q1 - p1)
    B = p2 + s[:, None] * (q2 - p2)
    return np.sqrt(((A[:, None] - B[None]) ** 2).sum(-1)).min()


@pytest.mark.parametrize(
    "p1, q1, p2, q2, expected",
    [
        ((0, 0, 0), (10, 0, 0), (0, 3, 0), (10, 3, 0), 3.0),              # parallel, overlapping
        ((0, 0, 0), (10, 0, 0), (13, 4, 0), (20, 4, 0), 5.0),             # parallel, end to end (3-4-5)
        ((0, 0, 0), (10, 0, 0), (14, 0, 0), (20, 0, 0), 4.0),             # collinear, disjoint
        ((-5, 0, 0), (5, 0, 0), (0, -5, 2), (0, 5, 2), 2.0),              # crossing, skew
        ((0, 0, 0), (10, 0, 0), (5, 3, 0), (5, 9, 0), 3.0),               # T: end point to interior
        ((0, 0, 0), (10, 0, 0), (12, 0, 5), (12, 0, 9), np.hypot(2, 5)),  # end point to end point
        ((0, 0, 0), (0, 0, 0), (3, -1, 4), (3, 1, 4), 5.0),               # point to segment
        ((1, 1, 1), (1, 1, 1), (1, 4, 5), (1, 4, 5), 5.0),                # point to point
    ],
)
def test_segment_distance_known_cases(p1, q1, p2, q2, expected):
    args = [np.array(x, dtype=float) for x in (p1, q1, p2, q2)]
    assert segment_distance(*args) == pytest.approx(expected, abs=1e-12)
    assert segment_distance(args[2], args[3], args[0], args[1]) == pytest.approx(expected, abs=1e-12)


def test_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(7)
    n = 60
    P = rng.normal(size=(n, 4, 3))
    P[:10, 3] = P[:10, 2] + (P[:10, 1] - P[:10, 0]) * rng.uniform(0.2, 2, size=(10, 1))  # exactly parallel
    P[10:15, 1] = P[10:15, 0]                                                         # degenerate A
    P[15:20, 3] = P[15:20, 2] + 1e-9 * rng.normal(size=(5, 3))                        # nearly a point
    d = segment_distance(P[:, 0], P[:, 1], P[:, 2], P[:, 3])
    grid = 301
    for k in range(n):
        brute = _brute_segment_distance(*P[k], n=grid)
        bound = (np.linalg.norm(P[k, 1] - P[k, 0]) + np.linalg.norm(P[k, 3] - P[k, 2])) / (2 * (grid - 1))
        # Never above any sampled pair (a 1e-9-long segment is taken as its start point, so
        # it may be above by up to its length).
        shortest = min(np.linalg.norm(P[k, 1] - P[k, 0]), np.linalg.norm(P[k, 3] - P[k, 2]))
        assert d[k] <= brute + 1e-12 + (shortest if shortest < 1e-6 else 0.0)
        assert brute - d[k] <= bound + 1e-12                # and within the grid's resolution


def test_penetration_depth_of_parallel_capsules():
    # Joints 0-1 and 2-3: parallel segments 3 cm apart, radii 2 + 2 cm -> 1 cm deep.
    X = np.array([[[0, 0, 0], [10, 0, 0], [0, 3, 0], [10, 3, 0]]], dtype=float)
    X = np.repeat(X, 4, axis=0)
    X[2:, 2:, 1] = 7.0                                      # frames 2, 3: 7 cm apart, no contact
    r = penetration(X, [(0, 1), (2, 3)], [0.02, 0.02], [(0, 1)], "cm")
    np.testing.assert_allclose(r["depth_cm"][:, 0], [1.0, 1.0, 0.0, 0.0], atol=1e-12)
    assert r["max_depth_cm"] == pytest.approx(1.0)
    assert r["mean_depth_cm"] == pytest.approx(0.5)
    assert r["penetration_ratio"] == 0.5
    # Same scene in metres gives the same centimetres.
    assert penetration(X / 100, [(0, 1), (2, 3)], [0.02, 0.02], [(0, 1)], "m")["max_depth_cm"] == pytest.approx(1.0)


def test_penetration_rejects_bad_pairs():
    X = np.zeros((2, 4, 3))
    with pytest.raises(ValueError, match="pairs"):
        penetration(X, [(0, 1), (2, 3)], [0.02, 0.02], [(0, 2)], "cm")
    with pytest.raises(ValueError, match="radii"):
        penetration(X, [(0, 1), (2, 3)], [0.02], [(0, 1)], "cm")


def _standing_pose(names):
    """A hand-built standing pose (cm, Y up, facing +Z) of a Bandai-named skeleton."""
    pose = {
        "Hips": (0, 95, 0), "Spine": (0, 110, 0), "Chest": (0, 125, 0), "Neck": (0, 150, 0), "Head": (0, 165, 0),
        "Shoulder_L": (5, 145, 0), "UpperArm_L": (18, 145, 0), "LowerArm_L": (24, 118, 0), "Hand_L": (26, 95, 0),
        "Shoulder_R": (-5, 145, 0), "UpperArm_R": (-18, 145, 0), "LowerArm_R": (-24, 118, 0), "Hand_R": (-26, 95, 0),
        "UpperLeg_L": (9, 92, 0), "LowerLeg_L": (9, 50, 0), "Foot_L": (9, 8, 0),
        "UpperLeg_R": (-9, 92, 0), "LowerLeg_R": (-9, 50, 0), "Foot_R": (-9, 8, 0),
    }
    return np.array([pose[n] for n in names], dtype=float)[None]


def test_default_capsules_forearm_through_thigh():
    names = ["Hips", "Spine", "Chest", "Neck", "Head",
             "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
             "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R",
             "UpperLeg_L", "LowerLeg_L", "Foot_L", "UpperLeg_R", "LowerLeg_R", "Foot_R"]
    X = np.concatenate([_standing_pose(names)] * 2)
    caps = default_capsules(names, X[:1], "cm")             # radii from the standing pose's bones
    # arms x legs (16), forearms and upper-arm distal halves x torso parts (8), leg-leg (3),
    # thigh distal halves and shins x torso parts (8)
    assert len(caps.pairs) == 16 + 8 + 3 + 8
    assert "l_upperarm-lower_torso" not in caps.pair_names()
    assert "l_shin-r_shin" not in caps.pair_names()
    r0 = penetration(X[:1], caps.segments, caps.radii, caps.pairs, "cm", caps.spans)
    assert r0["max_depth_cm"] == 0.0
    # Frame 1: the left forearm crosses the left thigh's axis at right angles, 1 cm off it.
    X[1, names.index("LowerArm_L")] = (9 - 10, 70, 1)
    X[1, names.index("Hand_L")] = (9 + 10, 70, 1)
    r = penetration(X, caps.segments, caps.radii, caps.pairs, "cm", caps.spans)
    k = caps.pair_names().index("l_forearm-l_thigh")
    forearm = np.hypot(26 - 24, 95 - 118)                   # the standing pose's bones, cm
    thigh = np.hypot(9 - 9, 92 - 50)
    assert r["depth_cm"][1, k] == pytest.approx(0.05 * forearm + 0.05 * thigh - 1.0)
    assert r["penetration_ratio"] == 0.5


def test_walker_arms_clear_legs_and_torso(walker):
    for style in (None, {"arm_swing": 60.0}, {"arm_raise": 1.0}):
        r = motion_penetration(walker.generate_walk(style, n_frames=120))
        assert r["max_depth_cm"] == 0.0, style
        assert r["distance_cm"].min() > 8.0                 # > the largest forearm+thigh sum


@pytest.mark.shared_data
def test_captured_normal_walk_has_no_penetration(mocap_dir):
    import sdtg.motion.bvh as bvh
    m = bvh.read_bvh(mocap_dir / "bandai_dataset1_walk" / "dataset-1_walk_normal_001.bvh")
    r = motion_penetration(m)
    assert r["penetration_ratio"] == 0.0


# --------------------------------------------------------------------------- DTW


def _dtw_reference(A, B, mask=None):
    n, m = len(A), len(B)
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(n):
        for j in range(m):
            if mask is not None and not mask[i, j]:
                continue
            c = np.linalg.norm(A[i] - B[j])
            D[i + 1, j + 1] = c + min(D[i, j], D[i, j + 1], D[i + 1, j])
    return D[n, m]


def _check_path(path, n, m):
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
    steps = np.diff(path, axis=0)
    assert np.all((steps >= 0) & (steps <= 1)) and np.all(steps.sum(axis=1) >= 1)


def test_dtw_hand_computed_example():
    # |a - b|: [[0, 4], [1, 3], [4, 0]] -> D = [[0, 4], [1, 3], [5, 1]]; unique path.
    cost, path = dtw([0.0, 1.0, 4.0], [0.0, 4.0])
    assert cost == pytest.approx(1.0)
    np.testing.assert_array_equal(path, [[0, 0], [1, 0], [2, 1]])


@pytest.mark.parametrize("seed", range(6))
def test_dtw_matches_double_loop_reference(seed):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(1, 13, size=2)
    A = rng.normal(size=(n, 3))
    B = rng.normal(size=(m, 3))
    cost, path = dtw(A, B)
    assert cost == pytest.approx(_dtw_reference(A, B), rel=1e-12)
    _check_path(path, n, m)
    assert cost == pytest.approx(np.linalg.norm(A[path[:, 0]] - B[path[:, 1]], axis=1).sum(), rel=1e-12)
    if min(n, m) > 1:
        mask = band_mask(n, m, 1.0)
        banded, bpath = dtw(A, B, band=1.0)
        assert banded == pytest.approx(_dtw_reference(A, B, mask), rel=1e-12)
        assert banded >= cost - 1e-12
        assert np.all(mask[bpath[:, 0], bpath[:, 1]])


def test_dtw_zero_band_is_the_diagonal():
    rng = np.random.default_rng(11)
    A, B = rng.normal(size=(9, 2)), rng.normal(size=(9, 2))
    cost, path = dtw(A, B, band=0.0)
    np.testing.assert_array_equal(path, np.c_[np.arange(9), np.arange(9)])
    assert cost == pytest.approx(np.linalg.norm(A - B, axis=1).sum())


def _smooth_motion(T, J=5, seed=0, fps=30.0):
    """A smooth walking-like motion in cm: joints on sinusoids plus forward drift."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / fps
    amp = rng.uniform(5, 20, size=(J, 3))
    freq = rng.uniform(0.5, 1.5, size=(J, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(J, 3))
    X = amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)
    X[:, :, 2] += 120.0 * t[:, None]                        # walking forward at 1.2 m/s
    return X, t


def test_dtw_mpjpe_zero_for_repeated_frames():
    X, _ = _smooth_motion(60)
    rng = np.random.default_rng(1)
    idx = np.sort(np.r_[np.arange(60), rng.integers(0, 60, size=25)])
    assert dtw_mpjpe(X, X[idx], "cm") < 1e-9
    assert dtw_mpjpe(X[idx], X, "cm") < 1e-9


def test_dtw_mpjpe_small_for_resampled_copy():
    X, t = _smooth_motion(90)
    warp = t[-1] * (np.linspace(0, 1, 70) ** 1.3)           # slower start, faster end
    Y = np.stack([[np.interp(warp, t, X[:, j, c]) for c in range(3)] for j in range(X.shape[1])]).transpose(2, 0, 1)
    err = dtw_mpjpe(X, Y, "cm")
    linear = dtw_mpjpe(X, Y, "cm", band=0.5)                # linear time normalisation, no warping
    # What is left is sampling: a frame of Y falls between two of X.  Half the mean
    # per-frame joint displacement bounds that on average.
    steps = np.linalg.norm(np.diff(root_relative(Y), axis=0), axis=-1).mean()
    assert err < 0.5 * steps
    assert err < 0.1 * linear


def test_dtw_mpjpe_removes_horizontal_root_only():
    X, _ = _smooth_motion(40)
    moved = X + np.array([35.0, 0.0, -80.0])                 # walked elsewhere on the floor
    assert dtw_mpjpe(X, moved, "cm") < 1e-9
    raised = X + np.array([0.0, 5.0, 0.0])                   # 5 cm higher: kept
    assert dtw_mpjpe(X, raised, "cm") == pytest.approx(5.0)
    assert dtw_mpjpe(X / 100, raised / 100, "m") == pytest.approx(5.0)


def test_dtw_rejects_mismatched_features():
    with pytest.raises(ValueError, match="features"):
        dtw(np.zeros((4, 2)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="joints"):
        dtw_mpjpe(np.zeros((4, 2, 3)), np.zeros((4, 3, 3)), "cm")


# --------------------------------------------------------------------------- interpolation


THETAS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])


def test_linear_measures_are_exact():
    r = interpolation_accuracy(THETAS, 10 + 20 * THETAS, measured_train=(10.0, 30.0))
    assert r["mean_abs_error"] == pytest.approx(0.0, abs=1e-12)
    assert r["r2"] == pytest.approx(1.0)
    assert r["monotone"] is True
    assert r["spearman_rho"] == pytest.approx(1.0)


def test_quadratic_bend_known_errors():
    # measured = theta + theta (1 - theta): bends [0, 3/16, 1/4, 3/16, 0].
    r = interpolation_accuracy(THETAS, THETAS + THETAS * (1 - THETAS), measured_train=(0.0, 1.0))
    np.testing.assert_allclose(r["abs_error"], [0, 3 / 16, 1 / 4, 3 / 16, 0], atol=1e-15)
    assert r["mean_abs_error"] == pytest.approx(1 / 8)
    assert r["max_abs_error"] == pytest.approx(1 / 4)
    assert r["relative_error"] == pytest.approx(1 / 8)
    # R^2 = 1 - (2 (3/16)^2 + (1/4)^2) / (2 (1/2)^2 + 2 (1/4)^2) = 1 - (34/256) / (5/8).
    assert r["r2"] == pytest.approx(1 - (34 / 256) / (5 / 8))
    assert r["monotone"] is True and r["spearman_rho"] == pytest.approx(1.0)


def test_non_monotone_bend_spearman():
    # measured = 3 theta^2 - 2 theta = [0, -5/16, -1/4, 3/16, 1]; ranks [3, 1, 2, 4, 5]:
    # rho = 1 - 6 * (4 + 1 + 1) / (5 * 24) = 0.7.
    r = interpolation_accuracy(THETAS, 3 * THETAS**2 - 2 * THETAS, measured_train=(0.0, 1.0))
    assert r["monotone"] is False
    assert r["spearman_rho"] == pytest.approx(0.7)


def test_decreasing_training_direction_and_several_features():
    measured = np.c_[1 - THETAS, 2 + 4 * THETAS + 0.5]
    r = interpolation_accuracy(THETAS, measured, measured_train=([1.0, 2.0], [0.0, 6.0]))
    np.testing.assert_array_equal(r["monotone"], [True, True])
    np.testing.assert_allclose(r["spearman_rho"], [1.0, 1.0])
    np.testing.assert_allclose(r["mean_abs_error"], [0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(r["relative_error"], [0.0, 0.5 / 4])
    # A constant offset of 0.5 against targets spread over [2, 6]: R^2 = 1 - 5*0.25 / 10.
    np.testing.assert_allclose(r["r2"], [1.0, 1 - 1.25 / 10])


def test_walker_style_error_dicts_and_arrays():
    measured = [{"speed": 1.1, "hand": 50.0}, {"speed": 1.5, "hand": 70.0, "extra": 1.0}]
    truth = [{"speed": 1.0, "hand": 52.0}, {"speed": 1.6, "hand": 70.0}]
    r = walker_style_error(measured, truth)
    assert r["mean_abs_error"]["speed"] == pytest.approx(0.1)
    assert r["mean_abs_error"]["hand"] == pytest.approx(1.0)
    assert r["relative_error"]["speed"] == pytest.approx(0.1 / 0.6)
    assert "extra" not in r["mean_abs_error"]
    a = walker_style_error(np.array([[1.1, 50.0], [1.5, 70.0]]), np.array([[1.0, 52.0], [1.6, 70.0]]))
    np.testing.assert_allclose(a["max_abs_error"], [0.1, 2.0])


# --------------------------------------------------------------------------- fit outcomes


def test_singular_error_maps_with_numbers():
    exc = SingularCovarianceError("dtg", (0, 4, 7), -2.5e-4, float("inf"), context="state 1")
    out = classify_fit(exc)
    assert out.status == "singular" and out.failed
    assert out.min_eigenvalue == -2.5e-4 and out.condition_number == float("inf")
    assert out.structure == "dtg" and "state 1" in out.detail
    assert out.code == OUTCOME_CODES["singular"]


def test_non_finite_and_decrease_errors_map():
    nan = classify_fit(NonFiniteLikelihoodError(7, float("nan")))
    assert (nan.status, nan.iteration) == ("nan", 7)
    dec = classify_fit(LikelihoodDecreaseError(3, -100.0, -101.0, 1e-6))
    assert (dec.status, dec.iteration) == ("non-monotone", 3)
    assert "-101" in dec.detail
    generic = classify_fit(FitFailure("something else"))
    assert generic.status == "failed" and generic.failed


def test_other_exceptions_are_not_outcomes():
    with pytest.raises(TypeError, match="FitFailure"):
        classify_fit(ZeroDivisionError("bug"))


def test_history_checks():
    assert classify_fit(history=[-100.0, -90.0, -90.0 - 1e-9, -85.0]).status == "ok"
    fall = classify_fit(history=[-100.0, -90.0, -95.0, -80.0])
    assert (fall.status, fall.iteration) == ("non-monotone", 2)
    nan = classify_fit(history=[-100.0, -90.0, float("nan")])
    assert (nan.status, nan.iteration) == ("nan", 2)
    inf = classify_fit(history=[-100.0, float("-inf")])
    assert (inf.status, inf.iteration) == ("nan", 1)
    # An exception takes precedence over the history it came with.
    assert classify_fit(NonFiniteLikelihoodError(1, float("nan")), history=[-100.0, -120.0]).status == "nan"


def test_empty_component_is_informational():
    out = classify_fit(history=[-10.0, -5.0], n_empty_reseeds=2)
    assert out.status == "empty-component" and not out.failed
    assert out.n_empty_reseeds == 2
    metrics = out.as_metrics()
    assert metrics["outcome_code"] == OUTCOME_CODES["empty-component"] and metrics["fit_failed"] == 0.0
    assert np.isnan(metrics["min_eigenvalue"])
    assert len(set(OUTCOME_CODES.values())) == len(OUTCOME_CODES)


def test_spearman_equals_scipys_with_ties():
    """The numpy Spearman (so that runs need not import scipy.stats) against scipy.stats.spearmanr,
    with ties and negative correlation."""
    from scipy.stats import rankdata, spearmanr

    from sdtg.metrics.interpolation import average_ranks, spearman

    rng = np.random.default_rng(5)
    for _ in range(30):
        n = int(rng.integers(3, 12))
        x = rng.integers(0, 4, size=n).astype(float)       # many ties
        y = rng.normal(size=n) if rng.random() < 0.5 else -x + rng.integers(0, 2, size=n)
        np.testing.assert_allclose(average_ranks(x), rankdata(x))
        if np.ptp(x) > 0 and np.ptp(y) > 0:
            assert spearman(x, y) == pytest.approx(spearmanr(x, y).statistic, rel=1e-12, abs=1e-12)
    assert np.isnan(spearman([1, 1, 1], [1, 2, 3]))
