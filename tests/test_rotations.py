"""Tests of sdtg.motion.rotations: Euler angles, quaternions and exp maps against scipy and closed forms."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from sdtg.motion.rotations import (body_angular_velocity, euler_to_quat, exp_map_rate, quat_conjugate,
                                   quat_multiply, quat_to_euler, quat_to_rotvec, right_jacobian, unwrap_rotvec)

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def test_euler_helpers_match_scipy_and_survive_gimbal_lock():
    rng = np.random.default_rng(0)
    for order in ORDERS:
        angles = rng.uniform(-400, 400, (500, 3))
        angles[:100, 1] = 90.0
        angles[100:200, 1] = -90.0 + 3e-7  # where scipy's as_euler gives up accuracy
        q = euler_to_quat(order, angles)
        ref = Rotation.from_euler(order, angles, degrees=True)
        assert np.abs(Rotation.from_quat(q).as_matrix() - ref.as_matrix()).max() < 1e-14
        back = quat_to_euler(order, q)
        assert np.abs(Rotation.from_euler(order, back, degrees=True).as_matrix() - ref.as_matrix()).max() < 1e-14
        assert back[:, 1].min() >= -90 and back[:, 1].max() <= 90


def test_quaternion_helpers_match_scipy():
    rng = np.random.default_rng(4)
    a, b = Rotation.random(300, random_state=5), Rotation.random(300, random_state=6)
    qa, qb = a.as_quat(), b.as_quat()
    prod = quat_multiply(qa, qb)
    assert np.abs(Rotation.from_quat(prod).as_matrix() - (a * b).as_matrix()).max() < 1e-14
    assert np.abs(Rotation.from_quat(quat_conjugate(qa)).as_matrix() - a.inv().as_matrix()).max() < 1e-14
    # rotation vectors: either quaternion sign, angles up to pi and near zero (the series branch)
    small = Rotation.from_rotvec(1e-8 * rng.normal(size=(20, 3)))
    for rot in (a, small):
        q = rot.as_quat()
        np.testing.assert_allclose(quat_to_rotvec(q), rot.as_rotvec(), rtol=0, atol=1e-14)
        np.testing.assert_allclose(quat_to_rotvec(-q), rot.as_rotvec(), rtol=0, atol=1e-14)
    # body-frame angular velocity: rotvec(R_t^-1 R_{t+1}) / dt, the last frame repeating
    q = Rotation.from_rotvec(np.cumsum(0.05 * rng.normal(size=(40, 3)), axis=0)).as_quat()[:, None]   # (T, 1, 4)
    w = body_angular_velocity(q, 0.03)
    R = Rotation.from_quat(q[:, 0])
    np.testing.assert_allclose(w[:-1, 0], (R[:-1].inv() * R[1:]).as_rotvec() / 0.03, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(w[-1], w[-2])


def test_unwrap_rotvec_picks_nearest_equivalent_through_pi_and_identity():
    # about z, through pi, through exactly 2*pi (the identity) and on
    phi = np.linspace(0.0, 5 * np.pi, 41)  # step pi/8 hits pi, 2*pi, ... exactly
    raw = Rotation.from_rotvec(phi[:, None] * [0.0, 0.0, 1.0]).as_rotvec()
    assert np.abs(np.diff(raw, axis=0)).max() > 5.0  # scipy jumps
    np.testing.assert_allclose(unwrap_rotvec(raw)[:, 2], phi, atol=1e-9)
    # many independent sequences at once (axes 1, 2) and a precessing axis
    rng = np.random.default_rng(7)
    T = 200
    t = np.arange(T) * 0.05
    ang = rng.uniform(1, 3, size=(1, 4, 2)) * t[:, None, None] - 1.0
    tilt = 0.4 * np.sin(t)[:, None, None] + rng.uniform(0, 1, (1, 4, 2))
    axes = np.stack([np.sin(tilt) * np.cos(0.5 * t[:, None, None]), np.cos(tilt),
                     np.sin(tilt) * np.sin(0.5 * t[:, None, None])], axis=-1)
    true = ang[..., None] * axes
    raw = Rotation.from_rotvec(true.reshape(-1, 3)).as_rotvec().reshape(true.shape)
    un = unwrap_rotvec(raw)
    np.testing.assert_allclose(un, true, atol=1e-9)  # smooth truth starts within pi
    same = Rotation.from_rotvec(un.reshape(-1, 3)) * Rotation.from_rotvec(raw.reshape(-1, 3)).inv()
    assert same.magnitude().max() < 1e-10


def test_exp_map_rate_matches_derivative_of_analytic_curve():
    def r_of(t):
        return np.stack([1.5 * t, 0.8 * t**2 - 0.5, np.sin(2 * t) + 0.3 * t], axis=-1)

    t = np.linspace(0.1, 2.2, 25)  # |r| grows past pi (stays short of 2*pi)
    h = 1e-6
    R0, R1 = Rotation.from_rotvec(r_of(t)), Rotation.from_rotvec(r_of(t + h))
    w = (R0.inv() * R1).as_rotvec() / h                      # body-frame rate, numerically
    dr = (r_of(t + h) - r_of(t - h)) / (2 * h)               # exact derivative of the curve
    assert np.linalg.norm(r_of(t), axis=1).max() > np.pi
    np.testing.assert_allclose(exp_map_rate(r_of(t), w), dr, atol=1e-5)
    assert np.abs(w - dr).max() > 0.5  # the approximation d r/dt = w alone is off here
    # tiny angles: the series branch
    r = np.array([[1e-6, -2e-6, 3e-7]])
    np.testing.assert_allclose(exp_map_rate(r, [[0.2, 0.5, -1.0]]), [[0.2, 0.5, -1.0]], atol=1e-5)


def test_right_jacobian_maps_small_steps_to_body_angular_velocity():
    rng = np.random.default_rng(1)
    r = rng.normal(size=(50, 3))
    d = 1e-6 * rng.normal(size=(50, 3))
    w = (Rotation.from_rotvec(r).inv() * Rotation.from_rotvec(r + d)).as_rotvec()
    np.testing.assert_allclose(np.einsum("nab,nb->na", right_jacobian(r), d), w, rtol=0, atol=1e-11)
    np.testing.assert_allclose(right_jacobian(np.zeros((1, 3)))[0], np.eye(3), atol=1e-15)
