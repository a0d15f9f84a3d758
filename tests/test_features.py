"""Tests of sdtg.motion.features: the pose-vector layout, its metadata and its exact inverse."""
from __future__ import annotations

import csv

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sdtg.motion import walker
from sdtg.motion.features import FeatureDim, NotFittedError, PoseEncoder
from sdtg.motion.rotations import exp_map_rate, unwrap_rotvec
from sdtg.motion.motion import Motion, Skeleton
from sdtg.motion.skeleton import resample
from sdtg.motion.presets import PAPER19_ROLES, paper19_joints

DT = 1.0 / 30.0
ROT3 = ("Zrotation", "Xrotation", "Yrotation")


# -- motion builders ------------------------------------------------------------------------
def chain_skeleton(n_joints: int, parents=None, seed: int = 0) -> Skeleton:
    rng = np.random.default_rng(seed)
    if parents is None:
        parents = [-1] + [int(rng.integers(0, j)) for j in range(1, n_joints)]
    offsets = rng.normal(scale=10.0, size=(n_joints, 3))
    offsets[0] = 0.0
    return Skeleton([f"j{j}" for j in range(n_joints)], parents, offsets, [ROT3] * n_joints)


def motion_from(sk: Skeleton, quats: np.ndarray, root_pos: np.ndarray, dt: float = DT) -> Motion:
    T, J = quats.shape[:2]
    trans = np.broadcast_to(sk.offsets, (T, J, 3)).copy()
    trans[:, 0] = root_pos
    return Motion(sk, dt, quats, trans, "cm")


def random_motion(seed: int, T: int, J: int, kind: str) -> Motion:
    """A random motion: i.i.d. random rotations per frame, or smooth large spins."""
    rng = np.random.default_rng(seed)
    sk = chain_skeleton(J, seed=seed)
    if kind == "random":
        q = Rotation.random(T * J, random_state=seed).as_quat().reshape(T, J, 4)
        root = rng.normal(scale=50.0, size=(T, 3))
    else:  # integrate random body rates of up to ~0.6 rad per frame: many turns
        w = rng.normal(scale=0.35, size=(T, J, 3))
        R = Rotation.random(J, random_state=seed)
        q = np.empty((T, J, 4))
        for t in range(T):
            q[t] = R.as_quat()
            R = R * Rotation.from_rotvec(w[t])
        root = np.cumsum(rng.normal(scale=3.0, size=(T, 3)), axis=0)
    return motion_from(sk, q, root)


def yaw_translate(m: Motion, yaw: float, shift) -> Motion:
    """The motion rotated about the vertical through the origin and shifted by ``shift``."""
    G = Rotation.from_rotvec([0.0, yaw, 0.0])
    q, tr = m.rotations.copy(), m.translations.copy()
    q[:, 0] = (G * Rotation.from_quat(q[:, 0])).as_quat()
    tr[:, 0] = G.apply(tr[:, 0]) + np.asarray(shift, dtype=float)
    return Motion(m.skeleton.copy(), m.frame_time, q, tr, m.unit)


@pytest.fixture(scope="module")
def walk() -> Motion:
    return walker.generate_walk(n_frames=120, fps=1000 / 30, noise=2.0, seed=3)


@pytest.fixture(scope="module")
def bandai(bandai_files):
    from sdtg.motion.bvh import read_bvh

    wanted = ["dataset-1_walk_normal_001.bvh", "dataset-1_walk_feminine_001.bvh"]
    paths = [p for p in bandai_files if p.name in wanted]
    if len(paths) < 2:
        pytest.skip(f"Bandai takes {wanted} not found")
    return [read_bvh(p) for p in sorted(paths)]


# -- layout ---------------------------------------------------------------------------------
def expected_names(joints, root_mode="global"):
    xyz = "xyz"
    r = joints[0]
    if root_mode == "global":
        head = [f"{r}.pos.{a}" for a in xyz] + [f"{r}.vel.{a}" for a in xyz]
    else:
        head = [f"{r}.height.y"] + [f"{r}.hvel.{a}" for a in xyz] + [f"{r}.yawrate.y"]
    return (head + [f"{j}.rot.{a}" for j in joints for a in xyz]
            + [f"{j}.angvel.{a}" for j in joints for a in xyz])


def test_walker_paper19_layout_is_the_papers_120_dims(walk):
    enc = PoseEncoder()  # joints="paper19", root="global"
    X = enc.fit_transform(walk)
    joints = paper19_joints(walk.joint_names)
    assert len(joints) == len(PAPER19_ROLES) == 19
    assert X.shape == (walk.n_frames, 120) == (walk.n_frames, enc.n_features_out_)
    names = enc.get_feature_names_out()
    assert names.dtype == object and list(names) == enc.feature_names_ == expected_names(joints)
    assert len(set(names)) == 120
    assert "UpperArm_R.rot.y" in names and "UpperArm_R.angvel.z" in names and "Hips.vel.x" in names
    assert enc.feature_spec_[0] == FeatureDim("Hips", "pos", "x")
    assert [f"{d.joint}.{d.quantity}.{d.axis}" for d in enc.feature_spec_] == list(names)


def test_heading_layout_has_5_root_dims(walk):
    enc = PoseEncoder(root="heading").fit(walk)
    assert enc.n_features_out_ == 5 + 6 * 19 == 119
    assert enc.feature_names_ == expected_names(enc.joints_, "heading")


def test_joints_none_keeps_all_and_named_subset_order():
    m = random_motion(0, 10, 4, "smooth")
    enc = PoseEncoder(joints=None).fit(m)
    assert enc.n_features_out_ == 6 + 6 * 4 and enc.joints_ == ["j0", "j1", "j2", "j3"]
    enc2 = PoseEncoder(joints=["j0", "j1", "j2", "j3"]).fit(m)
    np.testing.assert_array_equal(enc2.transform(m), enc.transform(m))


def test_root_velocity_is_forward_difference_of_fk_positions(walk):
    enc = PoseEncoder().fit(walk)
    X = enc.transform(walk)
    p = walk.world_positions()[:, 0]  # FK, independent of the encoder
    pos, vel = X[:, 0:3], X[:, 3:6]
    np.testing.assert_allclose(pos, p, atol=1e-12)
    np.testing.assert_allclose(vel[:-1], np.diff(p, axis=0) * walk.fps, atol=1e-9)
    np.testing.assert_array_equal(vel[-1], vel[-2])
    # walker ground truth: the hips advance exactly 100 * speed cm/s along +Z
    np.testing.assert_allclose(vel[:, 2], 100 * walker.WalkStyle().speed, atol=1e-9)


def test_constant_rate_spin_closed_form_beyond_180_degrees():
    """A joint spinning at a constant rate about a fixed axis: rot = a*w*t, angvel = a*w."""
    T, w = 90, 4.0  # 4 rad/s for 3 s: 12 rad, almost two full turns
    a = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    phi = -0.3 + w * DT * np.arange(T)
    sk = chain_skeleton(3, parents=[-1, 0, 1])
    B = Rotation.from_rotvec([0.3, -1.1, 2.0])
    q = np.empty((T, 3, 4))
    q[:, 0] = Rotation.from_rotvec(phi[:, None] * a).as_quat()          # root: fixed-axis spin
    q[:, 1] = (B * Rotation.from_rotvec(phi[:, None] * a)).as_quat()    # body-frame spin
    q[:, 2] = Rotation.from_rotvec([0.2, 0.1, -0.4]).as_quat()           # constant (parent spins)
    m = motion_from(sk, q, np.zeros((T, 3)))
    enc = PoseEncoder(joints=None, chart="absolute").fit(m)   # the closed form is of log R itself
    X = enc.transform(m)
    rot = X[:, 6:15].reshape(T, 3, 3)
    ang = X[:, 15:24].reshape(T, 3, 3)
    np.testing.assert_allclose(rot[:, 0], phi[:, None] * a, atol=1e-9)   # no 2*pi jumps
    np.testing.assert_allclose(ang[:, 0], np.tile(w * a, (T, 1)), atol=1e-9)
    # body frame: the rate is w*a in the joint's own frame, not the world's B a w
    np.testing.assert_allclose(ang[:, 1], np.tile(w * a, (T, 1)), atol=1e-9)
    assert np.abs(B.apply(w * a) - w * a).max() > 1.0
    np.testing.assert_allclose(ang[:, 2], 0.0, atol=1e-9)  # local: a parent's spin is not ours
    # the body-frame spin's exp map stays continuous and represents the same rotations
    raw = Rotation.from_quat(q[:, 1]).as_rotvec()
    assert np.linalg.norm(np.diff(raw, axis=0), axis=1).max() > 6.0  # scipy's principal value jumps
    step = np.diff(rot[:, 1], axis=0) / DT  # ...ours moves at the exp map's own rate
    np.testing.assert_allclose(step, exp_map_rate(0.5 * (rot[1:, 1] + rot[:-1, 1]), ang[:-1, 1]), atol=0.1)
    assert (Rotation.from_rotvec(rot[:, 1]) * Rotation.from_quat(q[:, 1]).inv()).magnitude().max() < 1e-12


def test_velocity_pairs_and_blocks(walk):
    for mode in ("global", "heading"):
        enc = PoseEncoder(root=mode).fit(walk)
        spec = enc.feature_spec_
        s, v = enc.velocity_pairs()
        assert s.dtype.kind == v.dtype.kind == "i" and len(s) == len(v) == (3 if mode == "global" else 1) + 57
        assert len(set(s) | set(v)) == 2 * len(s)
        for i, k in zip(s, v):
            assert spec[i].joint == spec[k].joint and spec[i].axis == spec[k].axis
            assert (spec[i].quantity, spec[k].quantity) in {("pos", "vel"), ("rot", "angvel"), ("height", "hvel")}
        blocks = enc.joint_blocks()
        np.testing.assert_array_equal(np.concatenate(blocks), np.arange(enc.n_features_out_))
        sizes = [len(b) for b in blocks]
        assert sizes == ([3, 3] if mode == "global" else [1, 3, 1]) + [3] * 38
        for b in blocks:
            assert len({spec[i][:2] for i in b}) == 1
    # the derivative relations hold on data (global mode)
    enc = PoseEncoder().fit(walk)
    X = enc.transform(walk)
    s, v = enc.velocity_pairs()
    fd = np.diff(X[:, s], axis=0) * walk.fps
    np.testing.assert_allclose(fd[:, :3], X[:-1, v[:3]], atol=1e-9)          # position: exact
    # exp maps: w approximates the forward difference; exp_map_rate (at the midpoint) is better
    rot, ang = X[:, s[3:]].reshape(-1, 19, 3), X[:, v[3:]].reshape(-1, 19, 3)
    mid = 0.5 * (rot[1:] + rot[:-1])
    err_w = np.abs(ang[:-1] - fd[:, 3:].reshape(-1, 19, 3)).max()
    err_exact = np.abs(exp_map_rate(mid, ang[:-1]) - fd[:, 3:].reshape(-1, 19, 3)).max()
    assert err_exact < 0.1 * err_w and err_exact < 1e-2


@pytest.mark.parametrize("chart", ["mean", "absolute"])
def test_rotations_and_angular_velocities_match_scipy(chart):
    m = random_motion(11, 30, 5, "random")
    enc = PoseEncoder(joints=None, chart=chart).fit(m)
    X = enc.transform(m)
    T = m.n_frames
    R = Rotation.from_quat(m.rotations.reshape(-1, 4))
    rot = X[:, 6:21].reshape(-1, 3)
    # mean chart: the exp map is of ref_j^-1 R (scipy's mean rotation of the joint's frames)
    ref = Rotation.from_quat(np.tile(enc.reference_rotations_, (T, 1))) if chart == "mean" \
        else Rotation.identity(T * 5)
    if chart == "mean":
        for j in range(5):
            scipy_mean = Rotation.from_quat(m.rotations[:, j]).mean()
            assert (scipy_mean * Rotation.from_quat(enc.reference_rotations_[j]).inv()).magnitude() < 1e-9
    assert (ref * Rotation.from_rotvec(rot) * R.inv()).magnitude().max() < 1e-12
    q = m.rotations
    ref = (Rotation.from_quat(q[:-1].reshape(-1, 4)).inv() * Rotation.from_quat(q[1:].reshape(-1, 4)))
    np.testing.assert_allclose(X[:-1, 21:36], ref.as_rotvec().reshape(T - 1, 15) * m.fps, atol=1e-9)
    np.testing.assert_array_equal(X[-1, 21:36], X[-2, 21:36])


def test_bone_vectors_that_vary_are_reported():
    m = random_motion(2, 10, 3, "smooth")
    m2 = Motion(m.skeleton, m.frame_time, m.rotations, m.translations.copy())
    m2.translations[:, 2] += [0.0, 0.5, 0.0]
    with pytest.warns(UserWarning, match=r"bone vectors vary .*j2 by up to 0.25 cm"):
        enc = PoseEncoder(joints=None).fit([m, m2])
    np.testing.assert_allclose(enc.bone_offsets_[2], m.translations[0, 2] + [0.0, 0.25, 0.0])


def test_bone_vector_warning_in_a_numeric_unit_gives_centimetres():
    """A skeleton in an arbitrary scale (unit = metres per file unit): the spread is shown in cm,
    with the file units beside it, never as two bare numbers."""
    import dataclasses

    m = dataclasses.replace(random_motion(2, 10, 3, "smooth"), unit=0.05)
    m2 = Motion(m.skeleton, m.frame_time, m.rotations, m.translations.copy(), unit=0.05)
    m2.translations[:, 2] += [0.0, 0.5, 0.0]          # mean +0.25, spread 0.25 file units = 1.25 cm
    with pytest.warns(UserWarning, match=r"bone vectors vary .*j2 by up to 1\.25 cm \(0\.25 file units of 0\.05 m\)"):
        PoseEncoder(joints=None).fit([m, m2])


# -- exact inverse ---------------------------------------------------------------------------
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), T=st.integers(1, 40), J=st.integers(1, 6),
       kind=st.sampled_from(["random", "smooth"]), mode=st.sampled_from(["global", "heading"]))
def test_encode_decode_encode_is_exact(seed, T, J, kind, mode):
    m = random_motion(seed, T, J, kind)
    enc = PoseEncoder(joints=None, root=mode).fit(m)
    X = enc.transform(m)
    assert X.shape == (T, 6 * J + (6 if mode == "global" else 5))
    back = enc.inverse_transform(X, **enc.initial_state(m))
    np.testing.assert_allclose(enc.transform(back), X, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.world_positions(), m.world_positions(), rtol=0, atol=1e-6)
    if mode == "heading":  # any placement re-encodes to the same vectors
        other = enc.inverse_transform(X, initial_position=[5.0, 0.0, -3.0], initial_heading=2.0)
        np.testing.assert_allclose(enc.transform(other), X, rtol=0, atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), yaw=st.floats(-10, 10), dx=st.floats(-500, 500), dz=st.floats(-500, 500))
def test_heading_encoding_is_invariant_to_yaw_and_floor_translation(seed, yaw, dx, dz):
    m = random_motion(seed, 25, 4, "smooth")
    enc = PoseEncoder(joints=None, root="heading").fit(m)
    X = enc.transform(m)
    moved = yaw_translate(m, yaw, [dx, 0.0, dz])
    np.testing.assert_allclose(enc.transform(moved), X, rtol=0, atol=1e-9)
    # ...but not to lifting it: the height is absolute, by exactly the lift
    lifted = enc.transform(yaw_translate(m, 0.0, [0.0, 7.0, 0.0]))
    np.testing.assert_allclose(lifted[:, 0] - X[:, 0], 7.0, atol=1e-9)
    # decoding at the moved motion's initial state reproduces the moved motion
    back = enc.inverse_transform(X, **enc.initial_state(moved))
    np.testing.assert_allclose(back.world_positions(), moved.world_positions(), atol=1e-6)


def test_heading_circle_closed_form():
    """Walking forward at speed v while turning at rate w: chord velocities, exact yaw rate."""
    T, v, w = 60, 150.0, 0.9
    h = 0.4 + w * DT * np.arange(T)
    pos = np.column_stack([(v / w) * (1 - np.cos(h)), np.full(T, 90.0), (v / w) * np.sin(h)])
    sk = chain_skeleton(2, parents=[-1, 0])
    q = np.empty((T, 2, 4))
    q[:, 0] = Rotation.from_rotvec(h[:, None] * [0.0, 1.0, 0.0]).as_quat()
    q[:, 1] = Rotation.identity(T).as_quat()
    m = motion_from(sk, q, pos)
    enc = PoseEncoder(joints=None, root="heading", forward=[0.0, 0.0, 1.0]).fit(m)
    X = enc.transform(m)
    dh = w * DT
    np.testing.assert_allclose(X[:, 0], 90.0, atol=1e-12)                                # height
    np.testing.assert_allclose(X[:, 1:4], np.tile([(v / w) * (1 - np.cos(dh)) / DT, 0.0,
                                                   (v / w) * np.sin(dh) / DT], (T, 1)), atol=1e-9)
    np.testing.assert_allclose(X[:, 4], w, atol=1e-9)                                   # yaw rate
    np.testing.assert_allclose(X[:, 5:8], 0.0, atol=1e-12)  # root upright: no rotation left
    assert enc.initial_state(m)["initial_heading"] == pytest.approx(0.4, abs=1e-12)


def test_walker_heading_ground_truth(walk):
    """The walker's pelvis is R_y(yaw) R_z(roll) facing +Z: heading = yaw, rest = roll."""
    enc = PoseEncoder(root="heading", chart="absolute").fit(walk)   # closed form of log R itself
    np.testing.assert_allclose(enc.forward_, [0.0, 0.0, 1.0], atol=1e-12)  # "auto": left x up
    X = enc.transform(walk)
    t = np.arange(walk.n_frames) * walk.frame_time
    style = walker.WalkStyle()
    cycles = t * style.speed / style.stride_length
    yaw = np.radians(-walker.PELVIS_YAW * np.cos(2 * np.pi * cycles))
    roll = np.radians(walker.PELVIS_LIST * np.cos(2 * np.pi * (cycles - walker.DUTY_FACTOR / 2)))
    h0 = enc.initial_state(walk)["initial_heading"]
    integrated = h0 + np.concatenate([[0.0], np.cumsum(X[:-1, 4]) * walk.frame_time])
    np.testing.assert_allclose(integrated, yaw, atol=1e-9)
    np.testing.assert_allclose(X[:, 5:8], np.column_stack([0 * roll, 0 * roll, roll]), atol=1e-9)


# -- options ---------------------------------------------------------------------------------
def test_unit_conversion_on_input():
    m = random_motion(4, 12, 3, "smooth")
    enc = PoseEncoder(joints=None).fit(m)  # cm
    np.testing.assert_allclose(enc.transform(m.to_unit("m")), enc.transform(m), atol=1e-9)
    enc_m = PoseEncoder(joints=None).fit(m.to_unit("m"))
    np.testing.assert_allclose(enc_m.transform(m)[:, :6], enc.transform(m)[:, :6] / 100, atol=1e-12)


def test_fps_resamples_before_encoding():
    m = walker.generate_walk(n_frames=90, fps=30.0)
    enc = PoseEncoder(fps=1000 / 30).fit(m)
    assert enc.frame_time_ == pytest.approx(0.03, abs=1e-15)
    ref = resample(m, 1000 / 30)
    np.testing.assert_allclose(enc.transform(m), PoseEncoder().fit(ref).transform(ref), atol=1e-12)
    assert enc.inverse_transform(enc.transform(m)).frame_time == pytest.approx(0.03)


def test_get_set_params_roundtrip():
    enc = PoseEncoder(joints=None, root="heading", fps=20.0)
    assert enc.get_params() == {"joints": None, "root": "heading", "fps": 20.0, "forward": "auto",
                                "chart": "mean", "heading_smoothing": 0.0}
    assert enc.set_params(root="global").root == "global"
    with pytest.raises(ValueError, match="invalid parameter 'depth'"):
        enc.set_params(depth=3)


# -- errors ----------------------------------------------------------------------------------
def test_errors():
    m = random_motion(1, 10, 4, "smooth")
    with pytest.raises(NotFittedError, match="not fitted yet"):
        PoseEncoder(joints=None).transform(m)
    with pytest.raises(NotFittedError):
        PoseEncoder().get_feature_names_out()
    enc = PoseEncoder(joints=["j0", "j1", "j2", "j3"]).fit(m)
    small = random_motion(1, 10, 2, "smooth")
    with pytest.raises(ValueError, match=r"lacks the fitted joints \['j2', 'j3'\]"):
        enc.transform(small)
    with pytest.raises(ValueError, match=r"expected D=30"):
        enc.inverse_transform(np.zeros((5, 29)))
    X = enc.transform(m)
    X[3, 7] = np.nan
    with pytest.raises(ValueError, match=r"NaN/inf .*row 3, column 7 'j0.rot.y'"):
        enc.inverse_transform(X)
    bad = random_motion(1, 10, 4, "smooth")
    bad.translations[2, 0, 1] = np.inf
    with pytest.raises(ValueError, match="translations contain NaN/inf.*frame 2"):
        enc.transform(bad)
    with pytest.raises(ValueError, match=r"only in motion 0: \['j2', 'j3'\]"):
        PoseEncoder(joints=None).fit([m, small])
    with pytest.raises(ValueError, match="not in the skeleton"):
        PoseEncoder(joints=["j0", "nope"]).fit(m)
    zero = Motion(m.skeleton, m.frame_time, m.rotations.copy(), m.translations)
    zero.rotations[4, 1] = 0.0
    with pytest.raises(ValueError, match=r"zero quaternion \(frame 4, joint 'j1'\)"):
        enc.transform(zero)
    with pytest.raises(ValueError, match="root must be one of"):
        PoseEncoder(root="local").fit(m)
    with pytest.raises(ValueError, match='root="heading" only'):
        enc.inverse_transform(enc.transform(m), initial_heading=1.0)
    slow = Motion(m.skeleton, 0.05, m.rotations, m.translations)
    with pytest.raises(ValueError, match="pass fps="):
        enc.transform(slow)
    # heading undefined when the forward axis points straight up
    up = Motion(m.skeleton, m.frame_time, m.rotations.copy(), m.translations)
    up.rotations[:, 0] = Rotation.from_rotvec([-np.pi / 2, 0, 0]).as_quat()
    with pytest.raises(ValueError, match="heading is undefined"):
        PoseEncoder(joints=None, root="heading", forward=[0, 0, 1]).fit_transform(up)


# -- real data --------------------------------------------------------------------------------
def test_bandai_paper19_is_120_dims_and_exact(bandai):
    enc = PoseEncoder(fps=1000 / 30).fit(bandai)
    assert enc.n_features_out_ == 120 and len(set(enc.feature_names_)) == 120
    assert enc.joints_ == paper19_joints(bandai[0].joint_names)
    Xs = enc.transform(bandai)
    for m, X in zip(bandai, Xs):
        ref = resample(m, 1000 / 30)
        assert X.shape == (ref.n_frames, 120)
        keep = [ref.joint_names.index(n) for n in enc.joints_]
        back = enc.inverse_transform(X)
        np.testing.assert_allclose(back.world_positions(), ref.world_positions()[:, keep], atol=1e-6)
        np.testing.assert_allclose(enc.transform(back), X, rtol=0, atol=1e-9)


def test_bandai_heading_exact_and_forward_speed(bandai, mocap_manifest):
    enc = PoseEncoder(root="heading").fit(bandai)
    with open(mocap_manifest, newline="") as f:
        speed = {r["file"].split("/")[-1]: float(r["root_speed_units_per_s"]) for r in csv.DictReader(f)}
    names = ["dataset-1_walk_feminine_001.bvh", "dataset-1_walk_normal_001.bvh"]
    for m, name in zip(bandai, names):
        X = enc.transform(m)
        keep = [m.joint_names.index(n) for n in enc.joints_]
        back = enc.inverse_transform(X, **enc.initial_state(m))
        np.testing.assert_allclose(back.world_positions(), m.world_positions()[:, keep], atol=1e-6)
        # a straight walk: forward (z) heading-frame speed ~ the manifest's net hip speed
        assert np.mean(X[:-1, 3]) == pytest.approx(speed[name], rel=0.05)
        assert abs(np.mean(X[:-1, 1])) < 0.1 * speed[name]  # facing ~ walking direction


# -- one chart for all takes (DESIGN section 3: no +pi/-pi representative flips) -------------------
def _angle(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Geodesic angle between unit quaternions (..., 4)."""
    return 2.0 * np.arccos(np.clip(np.abs(np.sum(qa * qb, axis=-1)), 0.0, 1.0))


@pytest.fixture(scope="module")
def all_takes(bandai_files):
    """Every shared Bandai take with at least 60 frames, at the paper's 33.3 fps, name -> Motion."""
    from sdtg.motion.bvh import read_bvh

    takes = {p.name: read_bvh(p) for p in bandai_files}
    return {k: resample(m, 1000 / 30) for k, m in takes.items() if m.n_frames >= 60}


def _per_take_mean_rotvec(enc, X):
    return X[:, enc._dims("rot")].mean(axis=0).reshape(-1, 3)


def _chart_excess(enc, motions, rotvec_of=None):
    """Per pair of takes and joint: distance of their mean exp maps minus the geodesic angle
    between their mean rotations.  ~0 when the chart is consistent; a +pi/-pi flip of one take
    makes it about 2*pi minus twice the rotation angle (> 2 rad near pi)."""
    from sdtg.motion.rotations import mean_rotations

    quats = [enc._local_quaternions(enc._prepare(m)) for m in motions]
    if rotvec_of is None:
        means = np.stack([_per_take_mean_rotvec(enc, X) for X in enc.transform(motions)])
    else:
        means = np.stack([rotvec_of(q).mean(axis=0) for q in quats])
    rot_means = np.stack([mean_rotations(q) for q in quats])
    chart = np.linalg.norm(means[:, None] - means[None], axis=-1)             # (K, K, J)
    geodesic = _angle(rot_means[:, None], rot_means[None])
    return chart - geodesic, chart, geodesic


@pytest.mark.shared_data
def test_encoded_rotations_agree_across_every_pair_of_shared_takes(all_takes):
    """Per joint, the distance between two takes' mean exp maps is the geodesic angle between
    their mean rotations (no representative flip adds ~2*pi), for one encoder fitted on all takes
    and for encoders fitted on a pair alone; where the takes' mean rotations are within pi/2 of
    each other (pi/3), their mean exp maps are within pi/2.  The old per-take principal exp map fails the same
    check on the same takes, so the check can fail."""
    names = sorted(all_takes)
    motions = [all_takes[n] for n in names]
    enc = PoseEncoder(root="heading").fit(motions)
    excess, chart, geodesic = _chart_excess(enc, motions)
    worst = np.unravel_index(np.argmax(excess), excess.shape)
    # the exp map is not an isometry far from its centre (0.23 rad of excess at 2.5 rad apart
    # on these takes); a flip adds more than 2 rad
    assert excess.max() < 0.5, (names[worst[0]], names[worst[1]], enc.joints_[worst[2]], excess.max())
    near = geodesic < np.pi / 3   # the pi/2 rule, where the postures themselves are close
    assert near.mean() > 0.9 and chart[near].max() < np.pi / 2
    rng = np.random.default_rng(0)
    pairs = [("dataset-1_walk_normal_001.bvh", "dataset-1_walk_musical_002.bvh")]
    pairs += [tuple(names[i] for i in rng.choice(len(names), 2, replace=False)) for _ in range(12)]
    for a, b in pairs:
        pair = [all_takes[a], all_takes[b]]
        assert _chart_excess(PoseEncoder(root="heading").fit(pair), pair)[0].max() < 0.5, (a, b)
    # the per-take principal exp map (the old encoding) flips on some pair of the same takes
    def principal(q):
        T, J = q.shape[:2]
        return unwrap_rotvec(Rotation.from_quat(q.reshape(-1, 4)).as_rotvec().reshape(T, J, 3))

    assert _chart_excess(enc, motions, principal)[0].max() > 2.0


@pytest.mark.shared_data
def test_decoded_average_of_two_takes_lies_between_them(all_takes):
    """Averaging two takes' mean poses in the encoder's space (what a state mean fed by both
    takes, or theta strictly between them, does) decodes, per joint, to a rotation no farther
    from either take than the two takes are from each other."""
    names = sorted(all_takes)
    rng = np.random.default_rng(1)
    pairs = [("dataset-1_walk_normal_001.bvh", "dataset-1_walk_musical_002.bvh")]
    pairs += [tuple(names[i] for i in rng.choice(len(names), 2, replace=False)) for _ in range(15)]
    for a, b in pairs:
        enc = PoseEncoder(root="heading").fit([all_takes[a], all_takes[b]])
        Xa, Xb = enc.transform([all_takes[a], all_takes[b]])
        mean_a, mean_b = Xa.mean(axis=0), Xb.mean(axis=0)
        qa, qb, qm = (enc.inverse_transform(x[None]).rotations[0] for x in (mean_a, mean_b, 0.5 * (mean_a + mean_b)))
        between = _angle(qa, qb)
        assert np.all(_angle(qm, qa) <= between + 1e-6), (a, b)
        assert np.all(_angle(qm, qb) <= between + 1e-6), (a, b)


def test_joints_none_leaves_out_a_static_root_above_the_moving_hips(bandai_files):
    """Bandai's floor-level joint_Root never moves; the walk's translation is on Hips.  With
    joints=None the encoder leaves that root out (else the pose vector, which encodes only the
    root's translation, would lose the walk), so decoding reproduces every kept joint's world
    position; a moving root (the walker's Hips) is kept."""
    import warnings

    from sdtg.motion import read_bvh

    m = read_bvh(next(p for p in bandai_files if p.name == "dataset-1_walk_happy_001.bvh"))
    assert m.joint_names[0] == "joint_Root" and np.ptp(m.translations[:, 1, 2]) > 500   # cm walked
    for root in ("global", "heading"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")          # no "bone vectors vary" warning any more
            enc = PoseEncoder(joints=None, root=root).fit(m)
        assert enc.root_joint_ == "Hips" and enc.joints_ == m.joint_names[1:]
        d = enc.inverse_transform(enc.transform(m), **enc.initial_state(m))
        idx = [m.joint_names.index(n) for n in enc.joints_]
        np.testing.assert_allclose(d.world_positions(), m.world_positions()[:, idx], atol=1e-8)
    w = walker.generate_walk({"arm_raise": 0.5}, n_frames=30)
    assert PoseEncoder(joints=None).fit(w).joints_ == w.joint_names
