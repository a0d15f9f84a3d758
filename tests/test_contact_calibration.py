"""Contact thresholds calibrated on the captures (issue 21 item 6, docs/contacts.md).

The contact height is a quarter of the captures' lift and the skate speed the 99th percentile of
their planted feet's speed: checked on the shared takes (each take's own figures, the captures'
own skate share, a take made to glide), on the walker (whose planted feet never move: the floor
of the skate speed), and on a take resampled and rescaled (same physical thresholds).
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.metrics.skate import motion_foot_skate
from sdtg.motion.contact import (CONTACT_HEIGHT_FRACTION, MIN_SKATE_SPEED_M_S, SPEED_THRESHOLD_M_S,
                                 ContactThresholds, calibrate_contact_thresholds, contact_mean_speed,
                                 foot_joint_names)
from sdtg.motion.motion import Motion
from sdtg.motion.skeleton import resample
from sdtg.motion.walker import ANKLE_HEIGHT, FOOT_LIFT, generate_walk

NORMAL = "dataset-1_walk_normal_001.bvh"


def glided(motion, cm_s):
    """The take with its whole body moved forward at an extra ``cm_s`` (planted feet slide at it)."""
    t = motion.translations.copy()
    hips = motion.world_positions()[:, 1]
    d = hips[-1] - hips[0]
    d[1] = 0
    t[:, 0] += np.outer(np.arange(motion.n_frames) * motion.frame_time * cm_s, d / np.linalg.norm(d))
    return Motion(motion.skeleton, motion.frame_time, motion.rotations, t, motion.unit)


def test_the_walker_calibrates_to_a_quarter_of_its_lift_and_the_skate_floor():
    """The walker's ankles rest at ANKLE_HEIGHT and lift FOOT_LIFT: the contact height is a quarter
    of their 95th-percentile height above the floor (just under FOOT_LIFT); its planted feet never
    move, so the skate speed is the floor MIN_SKATE_SPEED_M_S."""
    walk = generate_walk(n_frames=300)
    t = calibrate_contact_thresholds(walk)
    y = walk.world_positions()[:, [walk.skeleton.index(n) for n in foot_joint_names(walk.joint_names)], 1]
    lift = np.median(np.percentile(y, 95, axis=0) - np.percentile(y, 5, axis=0)) / 100
    assert t.height_m == pytest.approx(CONTACT_HEIGHT_FRACTION * lift)
    assert 0.9 * FOOT_LIFT / 100 < lift <= FOOT_LIFT / 100 and np.percentile(y, 5) == pytest.approx(ANKLE_HEIGHT)
    assert t.skate_speed_m_s == MIN_SKATE_SPEED_M_S and t.speed_m_s == SPEED_THRESHOLD_M_S
    assert t.source == "calibrated" and t.n_frames == 300


@pytest.mark.shared_data
def test_each_shared_take_calibrates_to_what_its_feet_do(bandai):
    """Every shared take (but the 31-frame normal_002): a contact height of 2-4 cm (a quarter of a
    9-17 cm lift; the hand-calibrated default was 3 cm), a skate speed of 5-35 cm/s (the pivoting
    feet of happy and feminine_002 the fastest), and under its own thresholds the take skates in at
    most 2.5 % of its frame pairs (by construction: 1 % of each foot's contact pairs)."""
    for name, take in bandai.items():
        if take.n_frames < 60:
            continue
        t = calibrate_contact_thresholds(take)
        assert 0.019 < t.height_m < 0.042, (name, t)
        assert MIN_SKATE_SPEED_M_S <= t.skate_speed_m_s < 0.35, (name, t)
        assert motion_foot_skate(take, thresholds=t)["skate_ratio"] <= 0.025, name


@pytest.mark.shared_data
def test_a_take_gliding_at_30_cm_s_skates_under_its_thresholds_and_not_under_gmds(bandai):
    """normal_001 moved forward at an extra 30 cm/s: its planted feet slide at 30 cm/s, which the eye
    sees.  Under the capture's calibrated thresholds (skate speed about 12 cm/s) most contact pairs
    skate; under GMD's 0.5 m/s only the lift-offs that roll faster than that do (under a quarter)."""
    take = bandai[NORMAL]
    t = calibrate_contact_thresholds(take)
    assert t.skate_speed_m_s < 0.2
    slide = glided(take, 30.0)
    calibrated = motion_foot_skate(slide, thresholds=t)
    assert calibrated["median_contact_speed_cm_s"] == pytest.approx(30.0, abs=5.0)
    assert calibrated["skate_ratio"] > 0.5
    assert motion_foot_skate(slide, contact_height=t.height_m, speed_threshold=0.5)["skate_ratio"] < 0.25
    assert motion_foot_skate(take, thresholds=t)["skate_ratio"] < 0.03


@pytest.mark.shared_data
def test_another_unit_and_frame_rate_give_the_same_physical_thresholds(bandai):
    """normal_001 in metres or millimetres: the same thresholds to round-off; resampled from 30 to 60
    and 120 fps: the height within 2 %, the skate speed within 10 % (resampling smooths the feet)."""
    take = bandai[NORMAL]
    base = calibrate_contact_thresholds(take)
    for unit in ("m", "mm"):
        t = calibrate_contact_thresholds(take.to_unit(unit))
        assert (t.height_m, t.skate_speed_m_s) == pytest.approx((base.height_m, base.skate_speed_m_s), rel=1e-9)
    for fps in (60.0, 120.0):
        t = calibrate_contact_thresholds(resample(take, fps).to_unit("m"))
        assert t.height_m == pytest.approx(base.height_m, rel=0.02)
        assert t.skate_speed_m_s == pytest.approx(base.skate_speed_m_s, rel=0.10)


def test_thresholds_fixed_by_hand_say_so():
    t = ContactThresholds(0.03, 1.5, 0.12, "calibrated")
    assert t.replace(height_m=0.05).height_m == 0.05 and t.replace(height_m=0.05).source == "calibrated, height given"
    assert t.replace(0.01, 1.0, 0.2).source == "given"
    assert t.replace() is t
    assert t.detector_kwargs() == {"height_threshold": 0.03, "speed_threshold": 1.5}
    with pytest.raises(ValueError, match="skate_speed_m_s must be a positive"):
        ContactThresholds(0.03, 1.5, 0.0)


def test_the_contact_mean_leaves_the_swing_out():
    """Speeds 1 in contact and 9 in the swing after it: GMD's mean over 3 pairs at the contact's last
    pair is (1 + 1 + 9) / 3; the mean over contact pairs is 1."""
    v = np.array([[1.0], [1.0], [1.0], [9.0], [9.0]])
    c = np.array([[True], [True], [True], [False], [False]])
    out = contact_mean_speed(v, c, 3)
    assert out[2, 0] == pytest.approx(1.0)
    assert np.isnan(out[4, 0])
