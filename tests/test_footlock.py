"""Tests of sdtg.motion.footlock: two-bone IK against closed forms, foot_lock on the walker
(already planted: nothing changes) and on a real take whose planted feet were made to slide."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdtg.metrics import motion_foot_skate
from sdtg.motion import read_bvh, write_bvh
from sdtg.motion.contact import foot_contacts
from sdtg.motion.footlock import foot_lock, two_bone_ik


# --------------------------------------------------------------------------- two-bone IK


def test_two_bone_ik_right_angle_closed_form():
    """Unit bones, knee bent forward (+Z); a target sqrt(2) below the hip puts the knee at 90
    degrees: knee (0, -1/sqrt2, 1/sqrt2).  Out of reach (3 below): the leg points straight at it."""
    hip = np.zeros((1, 3))
    knee = np.array([[0.0, -0.8, 0.6]])
    ankle = np.array([[0.0, -1.6, 0.0]])
    k, a, dq1, dq2 = two_bone_ik(hip, knee, ankle, np.array([[0.0, -np.sqrt(2), 0.0]]))
    np.testing.assert_allclose(k, [[0.0, -np.sqrt(0.5), np.sqrt(0.5)]], atol=1e-15)
    np.testing.assert_allclose(a, [[0.0, -np.sqrt(2), 0.0]], atol=1e-15)
    k, a, _, _ = two_bone_ik(hip, knee, ankle, np.array([[0.0, -3.0, 0.0]]))
    np.testing.assert_allclose(a, [[0.0, -2.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(k, [[0.0, -1.0, 0.0]], atol=1e-7)


def _random_legs(rng, n):
    hip = rng.normal(size=(n, 3)) * 10
    l1, l2 = rng.uniform(35, 50, n), rng.uniform(35, 50, n)
    d1 = Rotation.random(n, random_state=rng).apply([0.0, -1.0, 0.0])
    knee = hip + l1[:, None] * d1
    bend = Rotation.from_rotvec(rng.uniform(0.1, 1.5, n)[:, None] * np.cross(d1, rng.normal(size=(n, 3))) /
                                np.linalg.norm(np.cross(d1, rng.normal(size=(n, 3))), axis=1, keepdims=True))
    ankle = knee + l2[:, None] * bend.apply(d1)
    return hip, knee, ankle, l1, l2


def test_two_bone_ik_reaches_reachable_targets_and_keeps_the_leg():
    rng = np.random.default_rng(0)
    n = 200
    hip, knee, ankle, l1, l2 = _random_legs(rng, n)
    d = rng.uniform(np.abs(l1 - l2) + 1, l1 + l2 - 1)
    target = hip + d[:, None] * Rotation.random(n, random_state=rng).apply([0.0, -1.0, 0.0])
    k, a, dq1, dq2 = two_bone_ik(hip, knee, ankle, target)
    np.testing.assert_allclose(a, target, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(k - hip, axis=1), l1, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(a - k, axis=1), l2, rtol=1e-12)
    # knee angle by the law of cosines
    cos_knee = np.sum((hip - k) * (a - k), axis=1) / (l1 * l2)
    np.testing.assert_allclose(cos_knee, (l1 ** 2 + l2 ** 2 - d ** 2) / (2 * l1 * l2), atol=1e-12)
    # the deltas are rotations that carry the input bones onto the output bones
    for R in (dq1, dq2):
        np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nab,nb->na", dq1, knee - hip), k - hip, atol=1e-9)
    np.testing.assert_allclose(np.einsum("nab,nb->na", dq2, ankle - knee), a - k, atol=1e-9)
    # the new leg plane's normal is the old one projected off the hip-target line
    z_old = np.cross(knee - hip, ankle - hip)
    z_old /= np.linalg.norm(z_old, axis=1, keepdims=True)
    z_new = np.cross(k - hip, a - hip)
    z_new /= np.linalg.norm(z_new, axis=1, keepdims=True)
    u = (target - hip) / d[:, None]
    proj = z_old - np.sum(z_old * u, axis=1, keepdims=True) * u
    np.testing.assert_allclose(z_new, proj / np.linalg.norm(proj, axis=1, keepdims=True), atol=1e-9)


def test_two_bone_ik_target_in_the_leg_plane_keeps_the_plane_and_the_knee_side():
    rng = np.random.default_rng(1)
    n = 100
    hip, knee, ankle, l1, l2 = _random_legs(rng, n)
    e1 = (ankle - hip) / np.linalg.norm(ankle - hip, axis=1, keepdims=True)
    z = np.cross(knee - hip, ankle - hip)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    e2 = np.cross(z, e1)                                   # in-plane, perpendicular to hip-ankle
    ang = rng.uniform(-0.6, 0.6, n)
    d = rng.uniform(np.abs(l1 - l2) + 1, l1 + l2 - 1)
    target = hip + d[:, None] * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)
    k, a, _, _ = two_bone_ik(hip, knee, ankle, target)
    np.testing.assert_allclose(np.sum((k - hip) * z, axis=1), 0.0, atol=1e-9)      # knee in the old plane
    side_old = np.sign(np.sum(np.cross(ankle - hip, knee - hip) * z, axis=1))
    side_new = np.sign(np.sum(np.cross(a - hip, k - hip) * z, axis=1))
    np.testing.assert_array_equal(side_new, side_old)                            # bent the same way


# --------------------------------------------------------------------------- foot_lock


def _bone_lengths(m):
    P = m.world_positions()
    par = m.skeleton.parents
    return np.linalg.norm(P[:, 1:] - P[:, par[1:]], axis=-1)


def test_foot_lock_leaves_the_planted_walker_unchanged():
    from sdtg.motion.walker import generate_walk

    w = generate_walk({"stride_length": 0.8}, n_frames=200, noise=2.0)
    out = foot_lock(w, foot_contacts(w))
    np.testing.assert_allclose(out.world_positions(), w.world_positions(), atol=1e-9)
    np.testing.assert_array_equal(out.translations, w.translations)
    dots = np.abs(np.sum(out.rotations * w.rotations, axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-12)




def test_foot_lock_stops_injected_slide_on_a_real_take(slid_take):
    slid, contacts = slid_take
    before = motion_foot_skate(slid, contacts=contacts)
    locked = foot_lock(slid, contacts, blend_frames=4)
    after = motion_foot_skate(locked, contacts=contacts)
    assert before["median_contact_speed_cm_s"] > 25.0        # the slide is there ...
    assert after["median_contact_speed_cm_s"] < 1e-6         # ... and gone
    assert after["slide_speed_cm_s"] < 1e-6
    # the pinned ankles sit where each contact began
    P = locked.world_positions()
    from sdtg.motion.contact import contact_runs
    for name, mask in contacts.items():
        j = locked.skeleton.index(name)
        for a, b in zip(*contact_runs(mask)):
            np.testing.assert_allclose(P[a:b, j][:, [0, 2]], np.broadcast_to(P[a, j][[0, 2]], (b - a, 2)),
                                       atol=1e-9)


def test_mean_anchor_pins_each_run_at_its_mean_and_leaves_the_walker(slid_take):
    from sdtg.motion.contact import contact_runs
    from sdtg.motion.walker import generate_walk

    w = generate_walk(n_frames=200)
    np.testing.assert_allclose(foot_lock(w, foot_contacts(w), anchor="mean").world_positions(),
                               w.world_positions(), atol=1e-9)
    slid, contacts = slid_take
    locked = foot_lock(slid, contacts, anchor="mean")
    P0, P = slid.world_positions(), locked.world_positions()
    for name, mask in contacts.items():
        j = slid.skeleton.index(name)
        for a, b in zip(*contact_runs(mask)):
            pin = P0[a:b, j][:, [0, 2]].mean(axis=0)
            np.testing.assert_allclose(P[a:b, j][:, [0, 2]], np.broadcast_to(pin, (b - a, 2)), atol=1e-9)
    drop_mean = np.max(slid.translations[:, 0, 1] - locked.translations[:, 0, 1])
    drop_start = np.max(slid.translations[:, 0, 1] - foot_lock(slid, contacts).translations[:, 0, 1])
    assert drop_mean < drop_start                            # half the lag of a steady glide


def test_foot_lock_changes_only_pinned_and_blended_frames(slid_take):
    slid, contacts = slid_take
    blend = 4
    locked = foot_lock(slid, contacts, blend_frames=blend)
    sk = slid.skeleton
    leg_joints = set()
    for name, mask in contacts.items():
        a = sk.index(name)
        leg = [sk.parents[sk.parents[a]], sk.parents[a], a]
        leg_joints.update(leg)
        near = np.zeros(slid.n_frames, bool)
        idx = np.flatnonzero(mask)
        for d in range(-blend, blend + 1):
            near[np.clip(idx + d, 0, slid.n_frames - 1)] = True
        assert 0 < (~near).sum() < slid.n_frames
        # far from this leg's contacts its rotations are the input's, bit for bit
        np.testing.assert_array_equal(locked.rotations[~near][:, leg], slid.rotations[~near][:, leg])
        assert not np.array_equal(locked.rotations[near][:, leg], slid.rotations[near][:, leg])
    others = [j for j in range(sk.n_joints) if j not in leg_joints]
    np.testing.assert_array_equal(locked.rotations[:, others], slid.rotations[:, others])
    # only the root's height may change, and only downwards
    np.testing.assert_array_equal(locked.translations[:, 1:], slid.translations[:, 1:])
    np.testing.assert_array_equal(locked.translations[:, 0, [0, 2]], slid.translations[:, 0, [0, 2]])
    assert np.all(locked.translations[:, 0, 1] <= slid.translations[:, 0, 1])
    np.testing.assert_allclose(_bone_lengths(locked), _bone_lengths(slid), rtol=1e-12)
    # every unchanged joint's world rotation (arms, spine) is unchanged wherever the root kept its height
    Rs, _ = slid.global_transforms()
    Rl, _ = locked.global_transforms()
    arm = slid.skeleton.index("Hand_L")
    np.testing.assert_allclose(Rl[:, arm], Rs[:, arm], atol=1e-12)


def test_foot_lock_lowers_the_root_only_as_far_as_needed(slid_take):
    """Without blending (blend_frames=0, so no smoothing of the drop either), wherever the root
    was lowered some pinned leg is at exactly its allowed extension.  With blending, the drop is
    the smoothed envelope: never below the unsmoothed need of the same targets."""
    slid, contacts = slid_take
    ext = 0.999
    locked = foot_lock(slid, contacts, max_extension=ext, blend_frames=0)
    drop = slid.translations[:, 0, 1] - locked.translations[:, 0, 1]
    lowered = np.flatnonzero(drop > 1e-9)
    assert lowered.size > 0                                 # this glide needs it
    P = locked.world_positions()
    P0 = slid.world_positions()
    sk = locked.skeleton
    stretched = np.zeros(lowered.size, bool)
    for name in contacts:
        a = sk.index(name)
        k = sk.parents[a]
        h = sk.parents[k]
        full = (np.linalg.norm(P0[lowered, k] - P0[lowered, h], axis=1)
                + np.linalg.norm(P0[lowered, a] - P0[lowered, k], axis=1))
        reach = np.linalg.norm(P[lowered, a] - P[lowered, h], axis=1)
        stretched |= np.abs(reach - ext * full) < 1e-6
    assert stretched.all()
    # smoothing: with blend_frames=1 the targets inside the runs are the same as with 0, so there
    # the smoothed drop is at least the minimal one
    smooth = foot_lock(slid, contacts, max_extension=ext, blend_frames=1)
    drop1 = slid.translations[:, 0, 1] - smooth.translations[:, 0, 1]
    inside = np.zeros(slid.n_frames, bool)
    for mask in contacts.values():
        inside |= mask
    assert np.all(drop1[inside] >= drop[inside] - 1e-9)
    assert np.abs(np.diff(drop1, 2)).max() < np.abs(np.diff(drop, 2)).max()


def test_root_drop_cap_is_honoured(slid_take):
    slid, contacts = slid_take
    free = foot_lock(slid, contacts)
    capped = foot_lock(slid, contacts, max_root_drop=2.0)
    drop_free = slid.translations[:, 0, 1] - free.translations[:, 0, 1]
    drop = slid.translations[:, 0, 1] - capped.translations[:, 0, 1]
    assert drop_free.max() > 2.0
    np.testing.assert_allclose(drop, np.minimum(drop_free, 2.0), atol=1e-12)


def test_foot_locked_motion_round_trips_through_bvh(slid_take, tmp_path):
    slid, contacts = slid_take
    locked = foot_lock(slid, contacts)
    write_bvh(locked, tmp_path / "locked.bvh")
    back = read_bvh(tmp_path / "locked.bvh")
    np.testing.assert_allclose(back.world_positions(), locked.world_positions(), atol=1e-3)


def test_foot_lock_rejects_bad_input(slid_take):
    slid, contacts = slid_take
    with pytest.raises(ValueError, match="shape"):
        foot_lock(slid, {"Foot_L": np.ones(3, bool)})
    with pytest.raises(ValueError, match="no ankle joint"):
        foot_lock(slid, {"Hand_L": np.ones(slid.n_frames, bool)})
    with pytest.raises(ValueError, match="blend_frames"):
        foot_lock(slid, contacts, blend_frames=-1)
    with pytest.raises(ValueError, match="anchor"):
        foot_lock(slid, contacts, anchor="middle")
    with pytest.raises(ValueError, match="max_root_drop"):
        foot_lock(slid, contacts, max_root_drop=-1.0)
