"""Tests of the smoothed heading (sdtg.motion.heading.smoothed_heading, PoseEncoder(heading_smoothing=...)).

The heading root's yaw rate should be the walk's turning, not the pelvis' swing within each stride
(issue 21): a synthetic walk with a known swing and a known turn rate checks the closed form of the
Gaussian filter, real takes check that the encoding stays exact.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdtg.motion.features import PoseEncoder
from sdtg.motion.heading import heading_angles, smoothed_heading
from sdtg.motion.motion import Motion, Skeleton

FPS = 30.0
ROT3 = ("Zrotation", "Xrotation", "Yrotation")


def swinging_turn(turn_rate: float, swing_deg: float, stride_hz: float, seconds: float = 12.0,
                  speed: float = 120.0, h0: float = 0.3) -> Motion:
    """A 2-joint walk along a circle (turn rate ``turn_rate`` rad/s, ``speed`` cm/s) whose pelvis yaw
    also swings by ``swing_deg`` at ``stride_hz`` about the direction of travel."""
    t = np.arange(int(seconds * FPS)) / FPS
    travel = h0 + turn_rate * t
    yaw = travel + np.radians(swing_deg) * np.sin(2 * np.pi * stride_hz * t)
    r = speed / turn_rate
    pos = np.column_stack([r * (1 - np.cos(travel)), np.full(t.size, 90.0), r * np.sin(travel)])
    sk = Skeleton(["hips", "leg"], [-1, 0], np.array([[0.0, 0.0, 0.0], [10.0, -40.0, 0.0]]), [ROT3] * 2)
    q = np.empty((t.size, 2, 4))
    q[:, 0] = Rotation.from_rotvec(yaw[:, None] * [0.0, 1.0, 0.0]).as_quat()
    q[:, 1] = Rotation.from_rotvec(np.column_stack([0.4 * np.sin(2 * np.pi * stride_hz * t), 0 * t, 0 * t])).as_quat()
    trans = np.broadcast_to(sk.offsets, (t.size, 2, 3)).copy()
    trans[:, 0] = pos
    return Motion(sk, 1.0 / FPS, q, trans, "cm")


@pytest.mark.parametrize("turn_rate", [0.05, -0.2])
def test_a_swinging_pelvis_on_a_turning_walk_gives_the_turn_rate(turn_rate):
    """Gaussian smoothing keeps a linear heading and damps a sinusoid by exp(-(2 pi f sigma)^2 / 2)."""
    swing, f, sigma = 12.0, 0.9, 0.5
    m = swinging_turn(turn_rate, swing, f)
    enc = PoseEncoder(joints=None, root="heading", forward=[0.0, 0.0, 1.0], heading_smoothing=sigma).fit(m)
    rate = enc.transform(m)[:, enc._dims("yawrate")[0]]
    inner = slice(int(5 * sigma * FPS), -int(5 * sigma * FPS))     # the filter's ends see a constant
    # the swing's rate amplitude A 2 pi f, damped by the filter's transfer function at f
    residual = np.radians(swing) * 2 * np.pi * f * np.exp(-0.5 * (2 * np.pi * f * sigma) ** 2)
    dev = np.abs(rate[inner] - turn_rate)
    assert dev.max() <= 1.05 * residual + 1e-9
    assert dev.max() >= 0.8 * residual            # the closed form, not merely "small"
    # the instantaneous heading swings by the full amplitude
    raw = PoseEncoder(joints=None, root="heading", forward=[0.0, 0.0, 1.0]).fit(m)
    raw_rate = raw.transform(m)[:, raw._dims("yawrate")[0]]
    assert np.abs(raw_rate[inner] - turn_rate).max() == pytest.approx(np.radians(swing) * 2 * np.pi * f, rel=0.03)


def test_smoothed_heading_is_exact_and_places_the_walk(swing=12.0):
    m = swinging_turn(0.1, swing, 1.1, seconds=6.0)
    enc = PoseEncoder(joints=None, root="heading", forward=[0.0, 0.0, 1.0], heading_smoothing=0.5).fit(m)
    X = enc.transform(m)
    back = enc.inverse_transform(X, **enc.initial_state(m))
    np.testing.assert_allclose(back.world_positions(), m.world_positions(), atol=1e-6)
    np.testing.assert_allclose(enc.transform(back), X, atol=1e-9)
    # the initial heading is the smoothed one at frame 0, not the pelvis' own
    h = heading_angles(Rotation.from_quat(m.rotations[:, 0]), np.array([0.0, 0.0, 1.0]))
    assert enc.initial_state(m)["initial_heading"] == pytest.approx(smoothed_heading(h, 0.5 * FPS)[0], abs=1e-12)
    assert abs(enc.initial_state(m)["initial_heading"] - h[0]) > 1e-3


def test_smoothed_heading_unwraps_across_pi():
    h = np.angle(np.exp(1j * (np.pi - 0.5 + 0.02 * np.arange(100))))   # crosses +pi -> -pi at 25
    s = smoothed_heading(h, 5.0)
    assert np.abs(np.diff(s)).max() < 0.021
    np.testing.assert_allclose(s[20:80], np.pi - 0.5 + 0.02 * np.arange(20, 80), atol=1e-9)
    np.testing.assert_array_equal(smoothed_heading(h, 0.0), h)
    with pytest.raises(ValueError, match="sigma_frames"):
        smoothed_heading(h, -1.0)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), "0.5", True])
def test_heading_smoothing_is_validated(bad):
    m = swinging_turn(0.1, 5.0, 1.0, seconds=1.0)
    with pytest.raises(ValueError, match="heading_smoothing"):
        PoseEncoder(joints=None, root="heading", heading_smoothing=bad).fit(m)


@pytest.fixture(scope="module")
def real_takes(bandai_files):
    from sdtg.motion.bvh import read_bvh

    wanted = ["dataset-1_walk_normal_001.bvh", "dataset-1_walk_tired_001.bvh", "dataset-1_walk_sad_001.bvh"]
    paths = [p for p in bandai_files if p.name in wanted]
    if len(paths) < 3:
        pytest.skip(f"Bandai takes {wanted} not found")
    return [read_bvh(p) for p in paths]


def test_real_takes_round_trip_exactly_with_a_smoothed_heading(real_takes):
    enc = PoseEncoder(joints="paper19", root="heading", fps=1000 / 30, heading_smoothing=0.5).fit(real_takes)
    raw = PoseEncoder(joints="paper19", root="heading", fps=1000 / 30).fit(real_takes)
    yi = enc._dims("yawrate")[0]
    for m in real_takes:
        X = enc.transform(m)
        back = enc.inverse_transform(X, **enc.initial_state(m))
        ref = raw.inverse_transform(raw.transform(m), **raw.initial_state(m))   # the same take, resampled
        np.testing.assert_allclose(back.world_positions(), ref.world_positions(), atol=1e-6)
        np.testing.assert_allclose(enc.transform(back), X, atol=1e-8)
        # the net turn is the same (up to the filter's ends); the stride's swing is gone from the rate
        Xr = raw.transform(m)
        assert np.std(X[:, yi]) < 0.3 * np.std(Xr[:, yi])
