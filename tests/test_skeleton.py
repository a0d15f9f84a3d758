"""Joint selection, resampling, floor height and units, against closed forms, scipy and the
shared Bandai takes."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from sdtg.motion import Motion, Skeleton, presets, read_bvh, write_bvh
from sdtg.motion.motion import POSITION_CHANNELS, UNIT_TO_METRES
from sdtg.motion.skeleton import (
    body_height,
    estimate_floor_height,
    guess_unit,
    quat_slerp,
    resample,
    select_joints,
    to_metres,
)

ZXY = ("Zrotation", "Xrotation", "Yrotation")
SIX = POSITION_CHANNELS + ZXY


def random_motion(rng, n_joints=10, n_frames=25):
    """Random tree, random rotations, moving root."""
    parents = [-1] + [int(rng.integers(0, j)) for j in range(1, n_joints)]
    offsets = rng.normal(0, 10, (n_joints, 3))
    channels = [SIX] + [ZXY] * (n_joints - 1)
    end_sites = {j: rng.normal(0, 3, 3) for j in range(n_joints) if j not in parents}
    sk = Skeleton([f"j{j}" for j in range(n_joints)], parents, offsets, channels, end_sites)
    q = Rotation.random(n_frames * n_joints, rng=rng.integers(1 << 30)).as_quat().reshape(n_frames, n_joints, 4)
    tr = np.broadcast_to(offsets, (n_frames, n_joints, 3)).copy()
    tr[:, 0] = rng.normal(0, 50, (n_frames, 3))
    return Motion(sk, 1 / 30, q, tr)


# ---------------------------------------------------------------------------
# select_joints
# ---------------------------------------------------------------------------
@pytest.mark.shared_data
def test_bandai_to_paper19_keeps_world_positions_exactly(bandai):
    for name, m in bandai.items():
        names = presets.paper19_joints(m.joint_names)
        small = select_joints(m, names)
        assert small.joint_names == names and small.n_joints == 19
        original = m.world_positions()
        err = np.abs(small.world_positions() - original[:, [m.skeleton.index(n) for n in names]]).max()
        assert err < 1e-9, name
        # the Hips became the root and keep 6 channels; Bandai's other position channels are
        # constant bone vectors, so they become OFFSETs
        assert small.skeleton.channels == [SIX] + [ZXY] * 18
        np.testing.assert_array_equal(small.skeleton.offsets[2], m.translations[0, m.skeleton.index("Chest")])
        # feet carry their dropped toes as End Sites, the head/hands their own
        ends = small.end_site_positions()
        for foot, toe in (("Foot_L", "Toes_L"), ("Foot_R", "Toes_R")):
            assert np.abs(ends[small.skeleton.index(foot)] - original[:, m.skeleton.index(toe)]).max() < 1e-9
        assert sorted(small.joint_names[j] for j in ends) == ["Foot_L", "Foot_R", "Hand_L", "Hand_R", "Head"]


@pytest.mark.shared_data
def test_default_selection_is_paper19(bandai):
    m = bandai["dataset-1_walk_normal_001.bvh"]
    assert select_joints(m).joint_names == presets.paper19_joints(m.joint_names)
    assert "joint_Root" not in select_joints(m).joint_names


def test_random_skeleton_selection_is_exact_and_round_trips(tmp_path):
    rng = np.random.default_rng(7)
    m = random_motion(rng, n_joints=14)
    keep = [0] + sorted(rng.choice(np.arange(1, 14), 7, replace=False).tolist())
    names = [m.joint_names[k] for k in keep]
    small = select_joints(m, names)
    np.testing.assert_allclose(small.world_positions(), m.world_positions()[:, keep], atol=1e-9, rtol=0)
    R_small, _ = small.global_transforms()
    R_full, _ = m.global_transforms()
    np.testing.assert_allclose(R_small, R_full[:, keep], atol=1e-12)
    # a kept joint whose parent was dropped moves in its new parent's frame as the dropped
    # parent turns: it needs position channels
    for i, k in enumerate(keep[1:], 1):
        direct = m.skeleton.parents[k] in keep
        assert small.skeleton.has_position_channels(i) == (not direct)
    write_bvh(small, tmp_path / "small.bvh")
    back = read_bvh(tmp_path / "small.bvh")
    assert np.abs(back.world_positions() - m.world_positions()[:, keep]).max() < 1e-6


def test_dropping_a_still_joint_adds_offsets():
    # chain 0 -> 1 -> 2 with joint 1 never turning: 2's new OFFSET is the sum of the two
    rng = np.random.default_rng(2)
    sk = Skeleton(["a", "b", "c"], [-1, 0, 1], [[0, 0, 0], [1.5, 2, -3], [0.25, 4, 1]], [SIX, ZXY, ZXY],
                  {2: np.array([0, 1.0, 0])})
    q = Rotation.random(6 * 3, rng=3).as_quat().reshape(6, 3, 4)
    q[:, 1] = [0, 0, 0, 1]
    tr = np.broadcast_to(sk.offsets, (6, 3, 3)).copy()
    tr[:, 0] = rng.normal(size=(6, 3))
    m = Motion(sk, 0.01, q, tr)
    small = select_joints(m, ["a", "c"])
    np.testing.assert_allclose(small.skeleton.offsets[1], [1.75, 6, -2], atol=1e-12)
    assert small.skeleton.channels == [SIX, ZXY]
    np.testing.assert_allclose(small.end_site_positions()[1], m.end_site_positions()[2], atol=1e-12)


def test_leaf_gets_end_site_of_dropped_child_only_if_rigid():
    rng = np.random.default_rng(4)
    m = random_motion(rng, n_joints=3, n_frames=5)
    m.skeleton.parents[:] = [-1, 0, 1]
    m.skeleton.end_sites = {2: np.array([1.0, 0, 0])}
    rigid = select_joints(m, ["j0", "j1"])
    np.testing.assert_allclose(rigid.end_site_positions()[1], m.world_positions()[:, 2], atol=1e-9)
    # make j2's translation vary: j1 can no longer carry it, and had no End Site of its own
    m.translations[:, 2] += rng.normal(size=(5, 3))
    m.skeleton.channels[2] = SIX
    assert 1 not in select_joints(m, ["j0", "j1"]).skeleton.end_sites


def test_selection_errors():
    m = random_motion(np.random.default_rng(0), n_joints=5)
    m.skeleton.parents[:] = [-1, 0, 1, 0, 3]  # j0 -> j1 -> j2, j0 -> j3 -> j4
    with pytest.raises(KeyError, match="j4"):  # the message lists the joints
        select_joints(m, ["j0", "nope"])
    with pytest.raises(ValueError, match="'j3' is not a descendant of 'j1'"):
        select_joints(m, ["j1", "j2", "j3"])
    with pytest.raises(ValueError, match="'j2' is listed before its nearest kept ancestor 'j1'"):
        select_joints(m, ["j0", "j2", "j1"])
    with pytest.raises(ValueError, match="more than once"):
        select_joints(m, ["j0", "j1", "j1"])


# ---------------------------------------------------------------------------
# resample
# ---------------------------------------------------------------------------
def spinning_motion(fps, seconds=2.0, omega_deg=200.0, flip_signs=False):
    """Root moving at constant velocity, joint 1 turning about Y at a constant rate."""
    T = int(round(seconds * fps)) + 1
    t = np.arange(T) / fps
    sk = Skeleton(["root", "arm"], [-1, 0], [[0, 0, 0], [10, 0, 0]], [SIX, ZXY], {1: np.array([10.0, 0, 0])})
    q = np.zeros((T, 2, 4))
    q[:, 0] = [0, 0, 0, 1]
    half = np.radians(omega_deg) * t / 2
    q[:, 1, 1] = np.sin(half)
    q[:, 1, 3] = np.cos(half)
    if flip_signs:  # the same rotations, alternating quaternion hemispheres
        q[1::2] *= -1
    tr = np.broadcast_to(sk.offsets, (T, 2, 3)).copy()
    tr[:, 0] = np.array([1.0, 90.0, -3.0]) + np.outer(t, [120.0, 0.0, 45.0])
    return Motion(sk, 1 / fps, q, tr)


@pytest.mark.parametrize("source_fps", [30, 100, 120])
@pytest.mark.parametrize("flip_signs", [False, True])
def test_resample_matches_constant_velocity_closed_form(source_fps, flip_signs):
    m = spinning_motion(source_fps, flip_signs=flip_signs)
    r = resample(m, 33.3)
    assert r.frame_time == 1 / 33.3
    assert r.n_frames == int(np.floor(2.0 * 33.3)) + 1 == 67
    t = np.arange(r.n_frames) / 33.3
    # arm angle about +Y is exactly 200 deg/s * t (all below 400 deg: compare rotation vectors
    # of the relative rotation to the analytic one)
    expected = Rotation.from_rotvec(np.outer(np.radians(200.0) * t, [0, 1, 0]))
    got = Rotation.from_quat(r.rotations[:, 1])
    assert np.abs((expected.inv() * got).magnitude()).max() < 1e-12
    np.testing.assert_allclose(r.root_translation, np.array([1.0, 90.0, -3.0]) + np.outer(t, [120.0, 0.0, 45.0]),
                               atol=1e-9)
    # the arm's End Site (10,0,0) turned by Ry(200 t): 10 (cos, 0, -sin)
    np.testing.assert_allclose(r.end_site_positions()[1] - r.world_positions()[:, 1],
                               10 * np.stack([np.cos(np.radians(200 * t)), 0 * t, -np.sin(np.radians(200 * t))], 1),
                               atol=1e-9)


def test_resample_identity_at_the_same_rate():
    m = spinning_motion(30)
    r = resample(m, 30.0)
    np.testing.assert_array_equal(r.rotations, m.rotations)
    np.testing.assert_array_equal(r.translations, m.translations)
    assert r.frame_time == m.frame_time
    with pytest.raises(ValueError, match="fps"):
        resample(m, 0)


@pytest.mark.shared_data
def test_resample_bandai_agrees_with_scipy_slerp(bandai):
    m = bandai["dataset-1_walk_normal_001.bvh"]
    assert resample(m, 30.0).n_frames == m.n_frames  # frame time 0.0333333 counts as 30 fps
    r = resample(m, 33.3)
    duration = (m.n_frames - 1) * m.frame_time
    assert r.n_frames == int(np.floor(duration * 33.3)) + 1
    times_src = np.arange(m.n_frames) * m.frame_time
    times_new = np.arange(r.n_frames) / 33.3
    for j in range(m.n_joints):
        ref = Slerp(times_src, Rotation.from_quat(m.rotations[:, j]))(times_new)
        assert (ref.inv() * Rotation.from_quat(r.rotations[:, j])).magnitude().max() < 1e-9
    np.testing.assert_allclose(r.root_translation[:, 0], np.interp(times_new, times_src, m.root_translation[:, 0]),
                               atol=1e-9)


def test_quat_slerp_small_angles_and_midpoint():
    q0 = Rotation.from_rotvec([0, 0, 1e-10]).as_quat()
    q1 = Rotation.from_rotvec([0, 0, 3e-10]).as_quat()
    mid = quat_slerp(q0, q1, 0.5)
    assert Rotation.from_quat(mid).as_rotvec()[2] == pytest.approx(2e-10, rel=1e-6)
    a = Rotation.from_rotvec([0, 2.0, 0]).as_quat()
    b = -Rotation.from_rotvec([0, 3.0, 0]).as_quat()  # opposite hemisphere, same rotation
    assert Rotation.from_quat(quat_slerp(a, b, 0.25)).as_rotvec() == pytest.approx([0, 2.25, 0], abs=1e-12)


# ---------------------------------------------------------------------------
# floor and units
# ---------------------------------------------------------------------------
def walking_feet(floor=12.5, n_frames=400, dips=()):
    """Two feet alternating on a floor at ``floor``; optional frames where a foot dips 3 below."""
    t = np.arange(n_frames) / 100
    s = np.sin(2 * np.pi * t)
    sk = Skeleton(["pelvis", "foot_a", "foot_b"], [-1, 0, 0], np.zeros((3, 3)), [SIX, SIX, SIX])
    tr = np.zeros((n_frames, 3, 3))
    tr[:, 0] = np.stack([50 * t, floor + 90 + 2 * s, 0 * t], 1)
    lift_a, lift_b = 10 * np.maximum(0, s), 10 * np.maximum(0, -s)
    tr[:, 1] = np.stack([0 * t + 5, floor + lift_a - tr[:, 0, 1], 0 * t], 1)
    tr[:, 2] = np.stack([0 * t - 5, floor + lift_b - tr[:, 0, 1], 0 * t], 1)
    for f in dips:
        tr[f, 1, 1] -= 3
    q = np.tile([0, 0, 0, 1.0], (n_frames, 3, 1))
    return Motion(sk, 0.01, q, tr)


def test_floor_of_constructed_walk():
    m = walking_feet(dips=range(0, 400, 50))  # 8 of 400 frames (2 %) dip below the floor
    assert estimate_floor_height(m, ["foot_a", "foot_b"]) == pytest.approx(12.5, abs=1e-9)
    assert estimate_floor_height(m) == pytest.approx(12.5, abs=1e-9)  # unknown skeleton: lowest joints
    assert estimate_floor_height(m, ["foot_a", "foot_b"], percentile=0) == pytest.approx(9.5, abs=1e-9)
    # the per-frame minimum is on the floor in every frame without a dip, so even a high
    # percentile finds it (pooling both feet's heights would not: each is up half the time)
    assert estimate_floor_height(m, ["foot_a", "foot_b"], percentile=90) == pytest.approx(12.5, abs=1e-9)


@pytest.mark.shared_data
def test_floor_of_bandai(bandai):
    """The floor estimate (a low percentile of the lowest foot point) against a different
    estimator: the median height of the toe joints in frames where they are planted (moving
    horizontally under 5 cm/s).  The two agree to 0.17 cm on every take with enough planted
    frames (40); normal_002, whose toes are planted in only 16 frames, is left out by that count."""
    agree = 0
    for name, m in bandai.items():
        X = m.world_positions()
        planted = []
        for toe in ("Toes_L", "Toes_R"):
            x = X[:, m.skeleton.index(toe)]
            speed = np.linalg.norm(np.diff(x[:, [0, 2]], axis=0), axis=1) / m.frame_time
            planted.append(x[1:, 1][speed < 5.0])
        planted = np.concatenate(planted)
        if len(planted) < 40:
            continue
        assert estimate_floor_height(m) == pytest.approx(np.median(planted), abs=0.25), name
        agree += 1
    assert agree == len(bandai) - 1
    # the lowest tracked points are the toe joints, about 4.25 cm above the capture floor at 0
    assert np.median([estimate_floor_height(m) for m in bandai.values()]) == pytest.approx(4.25, abs=0.1)


@pytest.mark.shared_data
def test_guess_unit_on_bandai(bandai):
    m = bandai["dataset-1_walk_normal_001.bvh"]
    assert 1.3 < to_metres(body_height(m), m.unit) < 1.7
    assert guess_unit(m) == "cm"
    for unit in UNIT_TO_METRES:
        assert guess_unit(m.to_unit(unit)) == unit
    for name, take in bandai.items():
        assert guess_unit(take) == "cm", name


def test_to_metres():
    np.testing.assert_allclose(to_metres([[100.0, 254.0]], "cm"), [[1.0, 2.54]])
    assert to_metres(10.0, "in") == pytest.approx(0.254)
    assert to_metres(3.0, "mm") == pytest.approx(0.003)
    with pytest.raises(ValueError, match="unit"):
        to_metres(1.0, "ft")


# -- forward kinematics: the compiled kernel against the numpy block code it replaced ----------------------

#: Frames per block of forward kinematics: a block's per-joint component vectors stay in
#: cache, and its working memory (~250 bytes per joint and frame) is bounded.
_FK_BLOCK_ELEMENTS = 2**16


def _local_matrices_numpy(q: np.ndarray, out: np.ndarray) -> None:
    """Rotation matrices of quaternions ``q`` (m, 4, n), scalar last, into ``out`` (m, 3, 3, n).

    Component-wise on contiguous length-n vectors (``R = I + 2 / |q|^2 (w [v]_x + [v]_x^2)``,
    scipy's ``as_matrix`` for any non-zero norm), some 40 vector operations in all.
    """
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    s = x * x
    s += y * y
    s += z * z
    s += w * w
    if (s == 0).any():
        raise ValueError("rotations contain a zero quaternion; expected non-zero (x, y, z, w)")
    np.divide(2.0, s, out=s)
    xs, ys, zs = x * s, y * s, z * s
    a, b = np.empty_like(s), np.empty_like(s)  # two scratch vectors, reused: few live temporaries
    # diagonal: 1 - 2(y^2 + z^2) / |q|^2 and its cyclic shifts
    xx, yy, zz = x * xs, y * ys, z * zs
    np.add(yy, zz, out=a)
    np.subtract(1.0, a, out=out[:, 0, 0])
    np.add(xx, zz, out=a)
    np.subtract(1.0, a, out=out[:, 1, 1])
    np.add(xx, yy, out=a)
    np.subtract(1.0, a, out=out[:, 2, 2])
    for (r, c), u, v, wu in (((0, 1), x, ys, zs), ((0, 2), x, zs, ys), ((1, 2), y, zs, xs)):
        # off-diagonal pair: (uv -+ w * third) for (r, c) and (c, r)
        np.multiply(u, v, out=a)
        np.multiply(w, wu, out=b)
        sign = 1.0 if (r, c) == (0, 2) else -1.0
        if sign < 0:
            np.subtract(a, b, out=out[:, r, c])
            np.add(a, b, out=out[:, c, r])
        else:
            np.add(a, b, out=out[:, r, c])
            np.subtract(a, b, out=out[:, c, r])


def _component_major_numpy(block: np.ndarray, joints) -> np.ndarray:
    """``block[:, joints].transpose(1, 2, 0)`` as a C-contiguous (len(joints), k, n) array."""
    src = block.transpose(1, 2, 0)
    out = np.empty((len(joints),) + src.shape[1:])
    for k, j in enumerate(joints):
        out[k] = src[j]
    return out


def _forward_kinematics_numpy(parents, rotations, translations, rotations_of=None):
    """The vector-operation forward kinematics that sdtg.motion.motion used before it was compiled."""
    parents = np.asarray(parents, dtype=int)
    rotations = np.asarray(rotations, dtype=float)
    translations = np.asarray(translations, dtype=float)
    T, J = rotations.shape[:2]
    need = np.zeros(J, dtype=bool)
    need[parents[parents >= 0]] = True
    wanted = None
    if rotations_of is not None:
        wanted = np.asarray(rotations_of, dtype=int).reshape(-1)
        need[wanted] = True
    idx = np.flatnonzero(need)
    slot = np.full(J, -1)
    slot[idx] = np.arange(len(idx))

    positions = np.empty((T, J, 3))
    world = None if wanted is None else np.empty((T, len(wanted), 3, 3))
    block = max(1, min(T, _FK_BLOCK_ELEMENTS // max(J, 1)))
    for t0 in range(0, T, block):
        t1 = min(T, t0 + block)
        # component-major copies: every (joint, component) a contiguous vector of frames,
        # copied joint by joint (numpy's one-call transposed copies and gathers of these
        # shapes run several times slower than a row at a time)
        t = _component_major_numpy(translations[t0:t1], range(J))  # (J, 3, n)
        R = np.empty((len(idx), 3, 3, t1 - t0))
        if len(idx):
            _local_matrices_numpy(_component_major_numpy(rotations[t0:t1], idx), R)
        p = np.empty_like(t)
        n = t1 - t0
        # scratch for the products (the same operations in the same order, no temporaries)
        v3, m33, acc = np.empty((3, n)), np.empty((3, 3, n)), np.empty((3, 3, n))
        for j in range(J):
            pj = parents[j]
            if pj < 0:
                p[j] = t[j]
                continue
            Rp, tj, out = R[slot[pj]], t[j], p[j]
            np.multiply(Rp[:, 0], tj[0], out=out)
            out += np.multiply(Rp[:, 1], tj[1], out=v3)
            out += np.multiply(Rp[:, 2], tj[2], out=v3)
            out += p[pj]
            if need[j]:
                L = R[slot[j]]
                np.multiply(Rp[:, 0, None], L[None, 0], out=acc)
                acc += np.multiply(Rp[:, 1, None], L[None, 1], out=m33)
                acc += np.multiply(Rp[:, 2, None], L[None, 2], out=m33)
                L[...] = acc
        positions[t0:t1] = p.transpose(2, 0, 1)
        if world is not None:
            world[t0:t1] = R[slot[wanted]].transpose(3, 0, 1, 2)
    return positions, world


@pytest.mark.parametrize("seed", range(6))
def test_compiled_forward_kinematics_equals_the_numpy_block_code(seed):
    from sdtg.motion.motion import forward_kinematics

    rng = np.random.default_rng(seed)
    J, T = [1, 2, 7, 31, 60, 12][seed], [0, 1, 5000, 300, 40, 2500][seed]
    # parents before children; some extra roots; quaternions of any norm
    parents = np.array([-1] + [int(rng.integers(0, j)) if rng.random() > 0.1 else -1 for j in range(1, J)])
    q = rng.standard_normal((T, J, 4)) * rng.uniform(0.1, 10.0)
    t = rng.standard_normal((T, J, 3)) * 30.0
    wanted = rng.integers(-J, J, size=3)
    for rotations_of in (None, wanted):
        got = forward_kinematics(parents, q, t, rotations_of=rotations_of)
        ref = _forward_kinematics_numpy(parents, q, t, rotations_of=rotations_of)
        np.testing.assert_array_equal(got[0], ref[0])
        if rotations_of is None:
            assert got[1] is None and ref[1] is None
        else:
            np.testing.assert_array_equal(got[1], ref[1])
    if T and J > 1 and (parents[1:] >= 0).any():
        j = int(parents[np.flatnonzero(parents >= 0)[0]])      # a joint with a child: its rotation is used
        q[T // 2, j] = 0.0
        with pytest.raises(ValueError, match="zero quaternion"):
            forward_kinematics(parents, q, t)
        with pytest.raises(ValueError, match="zero quaternion"):
            _forward_kinematics_numpy(parents, q, t)
