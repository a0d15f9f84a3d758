"""Tests of sdtg.motion.contact and of the skate metric built on it (sdtg.metrics.skate).

Expected numbers are closed forms of the detector's definition, the walker's ground truth
(its planted feet never move), or bounds from the calibration on the shared Bandai walks
(docs/contacts.md).
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.metrics import foot_skate, motion_foot_skate, root_jumps
from sdtg.motion.contact import (
    contact_runs,
    detect_contacts,
    foot_contacts,
    foot_joint_names,
    state_contact_probabilities,
)


def _step_track(fps, v=4.0, move=(29, 44), T=75, floor_m=0.12, lift_m=0.0):
    """One foot (metres): still, then moving at ``v`` m/s between frames move[0]..move[1], then still."""
    t = np.arange(T)
    x = v / fps * np.clip(t - move[0], 0, move[1] - move[0])
    P = np.zeros((T, 1, 3))
    P[:, 0, 0] = x
    P[:, 0, 1] = floor_m + lift_m
    return P


# --------------------------------------------------------------------------- detector


def test_detect_contacts_closed_form():
    """Still at frames 0..29 and 44..74, 4 m/s between.  Central-difference speed is 2 m/s at
    frames 29 and 44 (> 1.5 m/s), so contact is 0..28 and 45..74; trimming one frame (1/30 s)
    leaves 0..27 and 46..74 (the clip's edges are not trimmed)."""
    P = _step_track(30.0)
    c = detect_contacts(P, 30.0, "m")[:, 0]
    expected = np.zeros(75, bool)
    expected[:29] = True
    expected[45:] = True
    np.testing.assert_array_equal(c, expected)
    trimmed = detect_contacts(P, 30.0, "m", trim=1 / 30)[:, 0]
    expected[28] = expected[45] = False
    np.testing.assert_array_equal(trimmed, expected)


def _lift_off(first_steps, then=0.1, T=40, still=20):
    x = np.zeros(T)
    x[still:still + len(first_steps)] = np.cumsum(first_steps)
    k = still + len(first_steps)
    x[k:] = x[k - 1] + then * np.arange(1, T - k + 1)
    P = np.zeros((T, 1, 3))
    P[:, 0, 0] = x
    return P


def test_lift_off_frames_are_peeled_but_a_glide_is_kept():
    """Lift-off: x = 0 up to frame 19, then 0.002, 0.006, 0.016, 0.046 m and +0.1 m per frame
    (3 m/s).  Speeds 15 (x[t+1] - x[t-1]) at frames 19..23: 0.03, 0.09, 0.21, 0.6, 1.95 m/s, so
    frames 0..22 are slow (< 1.5); the run's median speed is 0, the end bound max(0.2, 3 x 0) =
    0.2 m/s peels frames 22 and 21.  A foot gliding at 1 m/s through its whole run keeps its
    ends (bound 3 x 1 m/s)."""
    P = _lift_off([0.002, 0.004, 0.010, 0.030])
    c = detect_contacts(P, 30.0, "m")[:, 0]
    assert np.flatnonzero(c).tolist() == list(range(21))
    kept = detect_contacts(P, 30.0, "m", edge_speed_factor=np.inf)[:, 0]
    assert np.flatnonzero(kept).tolist() == list(range(23))
    T = 40
    glide = np.zeros((T, 1, 3))
    glide[:30, 0, 0] = np.arange(30) / 30.0                 # 1 m/s for frames 0..29
    glide[30:, 0, 0] = glide[29, 0, 0] + 0.1 * np.arange(1, T - 29)   # then 3 m/s
    c = detect_contacts(glide, 30.0, "m")[:, 0]
    assert np.flatnonzero(c).tolist() == list(range(29))    # frame 29: 15 (0.1 + 1/30) = 2 m/s


def test_fast_skimming_foot_and_short_stops_are_not_contacts():
    fps = 30.0
    T = 60
    P = np.zeros((T, 1, 3))
    # a toe skimming 1 cm above its floor at 3 m/s (a real swing), with a 2-frame stop in the middle
    steps = np.full(T - 1, 3.0 / fps)
    steps[29:31] = 0.0
    P[1:, 0, 0] = np.cumsum(steps)
    P[:, 0, 1] = 0.01
    P[:5, 0, 1] = 0.0                                       # floor estimate: 5th percentile = 0
    P[:5, 0, 0] = 0.0
    c = detect_contacts(P, fps, "m")[:, 0]
    # frames 0..3 are still and low (a 4-frame run >= 3 frames): contact, trimmed at its end
    assert not c[4:].any()
    # the 2-frame stop is low and slow, but shorter than min_duration = 0.1 s = 3 frames
    raw = detect_contacts(P, fps, "m", min_duration=0.0, trim=0.0)[:, 0]
    assert raw[30] and not c[30]


def test_height_is_relative_to_each_foots_own_floor():
    """An ankle planted 12 cm up and a toe at 4 cm: each is on its own floor.  One shared
    floor (the toe's) would never see the ankle within 3 cm."""
    ankle = _step_track(30.0, floor_m=0.12)
    toe = _step_track(30.0, floor_m=0.04)
    P = np.concatenate([ankle, toe], axis=1)
    c = detect_contacts(P, 30.0, "m")
    np.testing.assert_array_equal(c[:, 0], c[:, 1])
    assert c[:, 0].sum() == 29 + 30
    shared = detect_contacts(P, 30.0, "m", floor=0.04)
    assert not shared[:, 0].any() and shared[:, 1].sum() == 29 + 30


def test_lifted_still_foot_is_not_in_contact():
    P = _step_track(30.0)
    P[50:60, 0, 1] += 0.031                                 # held 3.1 cm up: above the 3 cm bound
    c = detect_contacts(P, 30.0, "m")[:, 0]
    assert not c[50:60].any() and c[47:49].all() and c[61:].all()


def test_detection_keeps_its_duration_across_frame_rates():
    """The same physical track at 30 and 120 fps: contact intervals agree within one 30 fps frame."""
    times = {}
    for fps in (30.0, 120.0):
        k = fps / 30.0
        P = _step_track(fps, move=(int(29 * k), int(44 * k)), T=int(75 * k))
        c = detect_contacts(P, fps, "m")[:, 0]
        s, e = contact_runs(c)
        times[fps] = (s / fps, e / fps)
    for a, b in zip(times[30.0], times[120.0]):
        np.testing.assert_allclose(a, b, atol=1 / 30 + 1e-9)


def test_detect_contacts_rejects_bad_input():
    with pytest.raises(ValueError, match="shape"):
        detect_contacts(np.zeros((10, 3)), 30, "m")
    with pytest.raises(ValueError, match="fps"):
        detect_contacts(np.zeros((10, 1, 3)), -1, "m")
    with pytest.raises(ValueError, match="unit"):
        detect_contacts(np.zeros((10, 1, 3)), 30, "furlong")
    with pytest.raises(ValueError, match="speed_threshold"):
        detect_contacts(np.zeros((10, 1, 3)), 30, "m", speed_threshold=-1)
    with pytest.raises(ValueError, match="floor"):
        detect_contacts(np.zeros((10, 2, 3)), 30, "m", floor=[0, 0, 0])


def test_foot_joint_names_on_known_and_unknown_skeletons():
    from sdtg.motion.walker import walker_skeleton

    assert foot_joint_names(walker_skeleton().names) == ["Foot_L", "Foot_R"]
    cmu_like = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightLeg",
                "RightFoot", "RightToeBase", "Spine"]
    assert foot_joint_names(cmu_like) == ["LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"]
    assert foot_joint_names(["pelvis", "l_ankle", "r_ankle", "l_toes", "r_toes"], use_toes=False) == \
        ["l_ankle", "r_ankle"]
    with pytest.raises(KeyError, match="right foot"):
        foot_joint_names(["pelvis", "l_ankle"])


def test_walker_contacts_are_exactly_still():
    """The walker's ground truth: a foot within 5 cm of the floor never moves horizontally.  Every
    detected contact pair has zero horizontal displacement, and the contact fraction is near the
    walker's duty factor 0.52."""
    from sdtg.motion.walker import DUTY_FACTOR, generate_walk

    w = generate_walk(n_frames=300)
    c = foot_contacts(w)
    P = w.world_positions()
    for name, mask in c.items():
        j = w.skeleton.index(name)
        step = np.linalg.norm(np.diff(P[:, j][:, [0, 2]], axis=0), axis=1)
        pair = mask[:-1] & mask[1:]
        assert pair.sum() > 100
        assert step[pair].max() < 1e-9
        assert abs(mask.mean() - DUTY_FACTOR) < 0.1
    r = motion_foot_skate(w)
    assert r["skate_ratio"] == 0.0 and r["median_contact_speed_cm_s"] < 1e-7 and r["n_excluded_frames"] == 0


# --------------------------------------------------------------------------- skate on real takes


@pytest.fixture(scope="module")
def real_skate(bandai):
    return {name: motion_foot_skate(m) for name, m in bandai.items()}


def test_real_captures_score_near_their_true_slide(real_skate, bandai):
    """Calibration bound (docs/contacts.md): real walks barely slide.  GMD's 5 cm height-only
    contact called 0.25-0.60 of their frames skating; the calibrated detector keeps the median
    take under 0.01, the worst under 0.05 and the median contact-foot speed under 3 cm/s."""
    assert len(real_skate) == 30
    ratios = np.array([r["skate_ratio"] for r in real_skate.values()])
    med_speed = np.array([r["median_contact_speed_cm_s"] for r in real_skate.values()])
    contact = np.array([r["contact_ratio"] for r in real_skate.values()])
    assert np.median(ratios) < 0.01 and ratios.max() < 0.05
    assert np.median(med_speed) < 3.0
    assert np.all((contact > 0.25) & (contact < 0.8))
    name = sorted(bandai)[0]
    m = bandai[name]
    feet = [m.skeleton.index(n) for n in real_skate[name]["feet"]]
    gmd = foot_skate(m.world_positions(), m.fps, m.unit, feet)
    assert gmd["skate_ratio"] > 0.3                         # the defect the detector fixes


def _glide(m, speed_cm_s):
    """The take with its whole body gliding forward at an extra ``speed_cm_s``: planted feet slide."""
    out = m.slice()
    P = m.world_positions()
    hips = m.skeleton.index("Hips")
    fwd = P[-1, hips, [0, 2]] - P[0, hips, [0, 2]]
    fwd /= np.linalg.norm(fwd)
    t = np.arange(m.n_frames) / m.fps
    out.translations[:, 0, 0] += fwd[0] * speed_cm_s * t
    out.translations[:, 0, 2] += fwd[1] * speed_cm_s * t
    return out


@pytest.mark.parametrize("glide", [50.0, 100.0])
def test_skate_metric_sees_slides_below_the_contact_speed_bound(bandai, glide):
    """A real take whose planted feet glide at 50 or 100 cm/s: the stance feet are still found
    (1.5 m/s bound) and their median contact speed is the glide, within the take's own slide."""
    m = bandai["dataset-1_walk_normal_001.bvh"]
    base = motion_foot_skate(m)
    r = motion_foot_skate(_glide(m, glide))
    assert r["contact_ratio"] > 0.6 * base["contact_ratio"]
    assert abs(r["median_contact_speed_cm_s"] - glide) < 10.0
    if glide >= 100.0:
        assert r["skate_ratio"] > 0.5                       # GMD: contact and > 0.5 m/s


# --------------------------------------------------------------------------- root jumps


def test_root_jumps_closed_form():
    fps = 30.0
    T = 60
    root = np.zeros((T, 3))
    root[:, 2] = np.arange(T) * 1.2 / fps                   # 1.2 m/s walk
    root[40:, 2] -= 3.0                                     # snaps back 3 m between frames 39 and 40
    jumps = root_jumps(root, fps, "m")
    assert np.flatnonzero(jumps).tolist() == [39]
    # below 5 m/s but 10x the median step is a jump too; a slow shuffle of a still root is not
    still = np.zeros((T, 3))
    still[30:, 0] = 0.05                                    # 1.5 m/s for one pair, median 0
    assert np.flatnonzero(root_jumps(still, fps, "m")).tolist() == [29]
    still[30:, 0] = 0.003                                   # 0.09 m/s < 10 x 0.1 m/s floor
    assert not root_jumps(still, fps, "m").any()


def test_excluded_pairs_leave_every_figure():
    """A planted foot carried by a root that jumps 1 m at pair 39: GMD counts that pair as
    skating (30 m/s); excluding it gives 0 skate, and the normalised moving average of a
    foot sliding at 0.8 m/s is still 0.8 beside the excluded pair."""
    fps, T = 30.0, 80
    P = np.zeros((T, 2, 3))
    P[40:, 0, 2] = 1.0                                      # foot 0 jumps with the root
    P[:, 1, 0] = np.arange(T) * 0.8 / fps                   # foot 1 slides at 0.8 m/s throughout
    ex = np.zeros(T - 1, bool)
    ex[39] = True
    contact = np.ones((T, 2), bool)
    a = foot_skate(P, fps, "m", [0, 1], contact=contact)
    b = foot_skate(P, fps, "m", [0, 1], contact=contact, exclude=ex)
    assert a["skate_ratio_per_foot"][0] == pytest.approx(1 / (T - 1))
    assert b["skate_ratio_per_foot"][0] == 0.0 and b["n_excluded_frames"] == 1
    # foot 1 skates on every kept pair away from the zero-padded ends (window 7 at 30 fps)
    expected = np.ones(T - 1, bool)
    expected[[0, -1]] = False                               # 0.8 * 4/7 = 0.457 < 0.5 at the ends
    expected[39] = False
    np.testing.assert_array_equal(b["skating"], expected)
    assert b["skate_ratio"] == pytest.approx(expected.sum() / (T - 2))
    np.testing.assert_allclose(b["median_contact_speed_cm_s"], 80.0 / 2, atol=1e-9)   # half the entries are 0


# --------------------------------------------------------------------------- state contact probabilities


def test_state_contact_probabilities_closed_form_and_reference():
    paths = [np.array([0, 0, 1, 1, 1, 2]), np.array([2, 2, 0])]
    contacts = [np.array([[1, 0], [1, 1], [0, 0], [1, 0], [0, 0], [1, 1]], bool),
                np.array([[0, 1], [1, 1], [1, 0]], bool)]
    P = state_contact_probabilities(paths, contacts, n_states=4)
    expected = np.array([[3 / 3, 1 / 3], [1 / 3, 0 / 3], [2 / 3, 3 / 3], [np.nan, np.nan]])
    np.testing.assert_allclose(P, expected)
    rng = np.random.default_rng(0)
    paths = [rng.integers(0, 5, size=n) for n in (40, 70)]
    contacts = [rng.random((n, 3)) < 0.4 for n in (40, 70)]
    P = state_contact_probabilities(paths, contacts, 5)
    s = np.concatenate(paths)
    c = np.concatenate(contacts)
    for k in range(5):
        np.testing.assert_allclose(P[k], c[s == k].mean(axis=0))


def test_state_contact_probabilities_rejects_bad_input():
    with pytest.raises(ValueError, match="same T"):
        state_contact_probabilities([np.zeros(5, int)], [np.zeros(4, bool)], 2)
    with pytest.raises(ValueError, match=r"integers in \[0, 1\]"):
        state_contact_probabilities([np.array([0, 2])], [np.zeros(2, bool)], 2)
    with pytest.raises(ValueError, match="one contact mask per state path"):
        state_contact_probabilities([np.zeros(5, int)], [], 2)


def test_motion_skate_leaves_out_a_root_that_snaps_back():
    """The walker with its root (and so the whole body) snapped back 1 m from frame 100 on, as a
    cyclic synthesis does at a seam: exactly that pair is left out, and nothing skates."""
    from sdtg.motion.walker import generate_walk

    w = generate_walk(n_frames=200)
    w.translations[100:, 0, 2] -= 100.0
    r = motion_foot_skate(w)
    assert r["n_excluded_frames"] == 1 and np.flatnonzero(r["excluded"]).tolist() == [99]
    assert r["skate_ratio"] == 0.0
    raw = motion_foot_skate(w, exclude_root_jumps=False)
    assert raw["n_excluded_frames"] == 0


def test_contacts_on_a_skeleton_without_preset_match_the_named_one():
    """The walker with its joints renamed (no preset knows them): feet are found by name and the
    contacts and skate figures are the walker's own."""
    from sdtg.motion.walker import generate_walk

    w = generate_walk(n_frames=150)
    renamed = w.slice()
    renamed.skeleton.names = [n.replace("Foot_L", "l_ankle").replace("Foot_R", "r_ankle").replace("Hips", "pelvis")
                              for n in w.skeleton.names]
    a, b = foot_contacts(w), foot_contacts(renamed)
    assert list(b) == ["l_ankle", "r_ankle"]
    np.testing.assert_array_equal(a["Foot_L"], b["l_ankle"])
    np.testing.assert_array_equal(a["Foot_R"], b["r_ankle"])
    ra, rb = motion_foot_skate(w), motion_foot_skate(renamed)
    for key in ("skate_ratio", "contact_ratio", "median_contact_speed_cm_s"):
        assert ra[key] == rb[key]


def test_contacts_from_states_closed_form():
    from sdtg.motion.contact import contacts_from_states

    probs = np.array([[0.9, 0.1], [0.5, 0.49], [np.nan, np.nan]])
    c = contacts_from_states(np.array([0, 1, 2, 1, 0]), probs, ["Foot_L", "Foot_R"])
    np.testing.assert_array_equal(c["Foot_L"], [True, True, False, True, True])
    np.testing.assert_array_equal(c["Foot_R"], [False, False, False, False, False])
    with pytest.raises(ValueError, match="shape"):
        contacts_from_states(np.array([0]), probs, ["Foot_L"])
    with pytest.raises(ValueError, match="integers"):
        contacts_from_states(np.array([3]), probs, ["Foot_L", "Foot_R"])
