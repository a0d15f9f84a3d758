"""Planted feet for the keypose method (sdtg.synthesis.keypose_planting): the states' contacts pinned by IK.

Checked against hold boundaries worked out by hand, masks cleaned by hand, pin targets in closed form
(landing position, contact height, the smoothstep across a swing), the IK on a real take made to slide
(contact speed ~0, bone lengths exact, frames away from a contact untouched bit for bit), and a walker
synthesis whose planted ankles stand still at the captures' contact height.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.motion.contact import contact_runs
from sdtg.motion.footlock import reach_ankle_targets
from sdtg.motion.motion import metres_per_unit
from sdtg.synthesis import FloorLevels, StateContacts, SynthesisResult, synthesize
from sdtg.synthesis.keypose_planting import (clean_contact_runs, keypose_frame_states, plant_keypose_feet,
                                             planted_targets)


def _smoothstep(u):
    return u * u * (3 - 2 * u)


def _result(path, held, dt, T, stretch=1.0):
    held = np.asarray(held, dtype=float)
    centres = np.concatenate([[0.0], np.cumsum(0.5 * (held[:-1] + held[1:]))]) * dt * stretch
    return SynthesisResult(np.zeros((T, 1)), None, np.asarray(path), centres, held, dt, np.zeros(1))


def test_frame_states_follow_each_keys_stretched_hold():
    """Holds of 3, 5, 4 frames, key 0 at frame 0: hold 0 ends at frame 1.5, hold 1 at 6.5; stretched by
    1.2 at 1.8 and 7.8."""
    np.testing.assert_array_equal(keypose_frame_states(_result([2, 0, 1], [3, 5, 4], 0.1, 11)),
                                  [2, 2, 0, 0, 0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_array_equal(keypose_frame_states(_result([2, 0, 1], [3, 5, 4], 0.1, 12, stretch=1.2)),
                                  [2, 2, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1])
    with pytest.raises(ValueError, match="one state, key time and hold per key"):
        keypose_frame_states(SynthesisResult(np.zeros((3, 1)), None, np.array([0, 1]), np.zeros(3), np.ones(2),
                                             0.1, np.zeros(1)))


def test_clean_contact_runs_fills_short_lifts_and_drops_short_touches():
    m = np.array([1, 1, 1, 0, 1, 1, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 1, 1, 1], dtype=bool)
    # the 1-frame lift at 3 is filled (< 2), the 4-frame lifts kept; the 1-frame touch at 11 dropped (< 2)
    want = np.array([1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1], dtype=bool)
    np.testing.assert_array_equal(clean_contact_runs(m, 2, 2), want)
    np.testing.assert_array_equal(clean_contact_runs(m, 0, 0), m)
    # a lead-in lift before the first contact is not a gap between two contacts: kept
    np.testing.assert_array_equal(clean_contact_runs(np.r_[False, m], 2, 2), np.r_[False, want])


def _sliding_ankle(T=40, v=0.5):
    """An ankle sliding forward v per frame at heights 2 + sin, down on frames 5-14 and 25-34."""
    t = np.arange(T, dtype=float)
    ankle = np.column_stack([v * t, 2.0 + np.sin(t), 0.1 * t])
    mask = np.zeros(T, bool)
    mask[5:15] = mask[25:35] = True
    return ankle, mask


def test_planted_targets_pin_where_the_foot_lands_at_the_contact_height():
    ankle, mask = _sliding_ankle()
    for blend in ("swing", "fade"):
        target, active = planted_targets(ankle, mask, blend=blend, blend_frames=3, height=1.5)
        for a, b in ((5, 15), (25, 35)):
            np.testing.assert_allclose(target[a:b, [0, 2]], np.broadcast_to(ankle[a, [0, 2]], (b - a, 2)), atol=1e-12)
            np.testing.assert_allclose(target[a:b, 1], 1.5, atol=1e-12)
        assert active[mask].all()
    # the mean anchor: each run at its mean horizontal position (a steady slide: its middle)
    target, _ = planted_targets(ankle, mask, anchor="mean")
    np.testing.assert_allclose(target[5:15, 0], ankle[5:15, 0].mean(), atol=1e-12)
    # without a height the curve's own heights are kept
    target, _ = planted_targets(ankle, mask)
    np.testing.assert_array_equal(target[:, 1], ankle[:, 1])


def test_fade_leaves_the_swing_untouched_and_swing_carries_the_catch_up_across_it():
    ankle, mask = _sliding_ankle()
    target, active = planted_targets(ankle, mask, blend="fade", blend_frames=3, height=1.5)
    far = np.r_[0:2, 18:22, 38:40]                          # more than 3 frames from either run
    np.testing.assert_array_equal(target[far], ankle[far])
    assert not active[far].any() and active[15:18].all() and active[22:25].all()
    # fading out: frame 14 + k carries smoothstep(1 - k / 4) of frame 14's correction
    c14 = target[14] - ankle[14]
    for k in (1, 2, 3):
        np.testing.assert_allclose(target[14 + k] - ankle[14 + k], _smoothstep(1 - k / 4) * c14, atol=1e-12)

    target, active = planted_targets(ankle, mask, blend="swing", height=1.5)
    c_lift, c_land = target[14] - ankle[14], target[25] - ankle[25]
    for t in range(15, 25):                                 # lift-off at 14, landing at 25
        np.testing.assert_allclose(target[t] - ankle[t],
                                   (1 - _smoothstep((t - 14) / 11)) * c_lift + _smoothstep((t - 14) / 11) * c_land,
                                   atol=1e-12)
    # the slide caught up: 9 frames of 0.5 behind at lift-off, nothing at the landing (pinned where it lands)
    np.testing.assert_allclose(c_lift[0], -4.5, atol=1e-12)
    np.testing.assert_allclose(c_land[[0, 2]], 0.0, atol=1e-12)
    # before the first run the correction rises from 0 at a virtual frame -1; after the last falls to 0 at T
    np.testing.assert_allclose(target[0] - ankle[0], _smoothstep(1 / 6) * (target[5] - ankle[5]), atol=1e-12)
    np.testing.assert_allclose(target[39] - ankle[39], (1 - _smoothstep(5 / 6)) * (target[34] - ankle[34]),
                               atol=1e-12)
    assert active.all()


def test_planted_targets_are_validated():
    ankle, mask = _sliding_ankle()
    with pytest.raises(ValueError, match="anchor must be one of"):
        planted_targets(ankle, mask, anchor="start")
    with pytest.raises(ValueError, match="blend must be one of"):
        planted_targets(ankle, mask, blend="linear")
    with pytest.raises(ValueError, match="blend_frames must be an integer >= 0"):
        planted_targets(ankle, mask, blend="fade", blend_frames=-1)


def _bone_lengths(m):
    P = m.world_positions()
    par = m.skeleton.parents
    return np.linalg.norm(P[:, 1:] - P[:, par[1:]], axis=-1)


@pytest.mark.parametrize("blend", ["swing", "fade"])
def test_the_ik_stops_the_slide_keeps_the_bones_and_reaches_every_target(slid_take, blend):
    slid, contacts = slid_take
    P0 = slid.world_positions()
    cm = 100 * metres_per_unit(slid.unit)
    targets = {}
    for name, mask in contacts.items():
        j = slid.skeleton.index(name)
        height = float(np.median(P0[mask, j, 1]))
        targets[name] = planted_targets(P0[:, j], mask, blend=blend, blend_frames=4, height=height)
    out = reach_ankle_targets(slid, targets, blend_frames=4)
    P = out.world_positions()
    np.testing.assert_allclose(_bone_lengths(out), _bone_lengths(slid), rtol=1e-12)
    for name, mask in contacts.items():
        j = slid.skeleton.index(name)
        target, active = targets[name]
        # the slide is there before (30 cm/s) and gone after: every contact frame at its run's landing point
        speed = np.linalg.norm(np.diff(P0[:, j, [0, 2]], axis=0), axis=1) * slid.fps * cm
        assert np.median(speed[mask[:-1] & mask[1:]]) > 25.0
        for a, b in zip(*contact_runs(mask)):
            np.testing.assert_allclose(P[a:b, j], target[a:b], atol=1e-9)
            np.testing.assert_allclose(P[a:b, j][:, [0, 2]], np.broadcast_to(P0[a, j, [0, 2]], (b - a, 2)), atol=1e-9)
        # every blended frame reaches its target too (the blends ask for no more than the leg's reach)
        np.testing.assert_allclose(P[active, j], target[active], atol=1e-6)
        if blend == "fade":
            leg = [slid.skeleton.parents[slid.skeleton.parents[j]], slid.skeleton.parents[j], j]
            np.testing.assert_array_equal(out.rotations[~active][:, leg], slid.rotations[~active][:, leg])


@pytest.fixture(scope="module")
def walker_fit(arm_raise_walks, arm_raise_dtg):
    walks, enc, _ = arm_raise_walks
    contacts = StateContacts.learn(arm_raise_dtg, enc, walks, [0.0, 1.0])
    return arm_raise_dtg, enc, walks, contacts, FloorLevels.learn(enc, walks)


def test_keypose_with_planted_feet_stands_still_at_the_contact_height(walker_fit):
    model, enc, walks, contacts, floor = walker_fit
    dur = np.full(model.n_states, 9.0)
    kw = dict(n_cycles=3, durations=dur, cycle="jump")
    free = synthesize(model, [0.5], enc, **kw)
    res = synthesize(model, [0.5], enc, contacts=contacts, floor=floor, **kw)
    assert res.motion.n_frames == free.motion.n_frames
    down = contacts.frame_contacts(keypose_frame_states(res), style=[0.5])
    P, P0 = res.motion.world_positions(), free.motion.world_positions()
    cm = 100 * metres_per_unit(res.motion.unit)
    pinned = 0
    for k, name in enumerate(contacts.feet):
        if name not in floor.feet or "Toe" in name:
            continue
        j = res.motion.skeleton.index(name)
        dt = res.frame_time                                  # the cleaning's 0.2 s and 0.1 s in frames
        mask = clean_contact_runs(down[:, k], int(np.ceil(0.2 / dt - 1e-9)), int(np.ceil(0.1 / dt - 1e-9)))
        both = mask[:-1] & mask[1:]
        step = np.linalg.norm(np.diff(P[:, j, [0, 2]], axis=0), axis=1) * cm
        step0 = np.linalg.norm(np.diff(P0[:, j, [0, 2]], axis=0), axis=1) * cm
        assert both.sum() > 10 and step0[both].max() > 0.05      # the curve's foot moves on contact frames ...
        np.testing.assert_allclose(step[both], 0.0, atol=1e-6)   # ... the pinned one does not
        np.testing.assert_allclose(P[mask, j, 1], floor.contact[floor.feet.index(name)], atol=1e-6)
        pinned += 1
    assert pinned == 2
    # the poses are the pinned motion's encoding: they decode to it
    np.testing.assert_allclose(enc.inverse_transform(res.poses).world_positions(), P, atol=1e-6)
    # the Hermite curve's other joints are the paper's
    arm = res.motion.skeleton.index("Hand_L") if "Hand_L" in res.motion.joint_names else None
    if arm is not None:
        R, _ = res.motion.global_transforms()
        R0, _ = free.motion.global_transforms()
        np.testing.assert_allclose(R[:, arm], R0[:, arm], atol=1e-9)


def test_keypose_planting_is_refused_where_it_does_not_apply(walker_fit):
    model, enc, walks, contacts, floor = walker_fit
    with pytest.raises(ValueError, match="constrains the ML trajectory, and the keypose method's planted feet"):
        synthesize(model, [0.5], enc, floor=floor)
    other = StateContacts(contacts.probabilities[:1], contacts.feet)
    with pytest.raises(ValueError, match="contacts has 1 states"):
        synthesize(model, [0.5], enc, contacts=other)
    res = synthesize(model, [0.5], enc, n_cycles=1)
    with pytest.raises(ValueError, match="min_swing_s must be a duration"):
        plant_keypose_feet(res, enc, contacts, min_swing_s=-1.0)
