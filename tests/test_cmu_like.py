"""tools.cmu_like: takes re-expressed on the CMU 31-joint skeleton keep their mapped joints' world
positions, at 120 fps, in CMU's unit."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.motion.bvh import read_bvh, write_bvh
from sdtg.motion.motion import metres_per_unit
from sdtg.motion.presets import PAPER19_ROLES, SKELETON_ROLE_MAPS, detect_skeleton, role_map
from sdtg.motion.skeleton import resample
from sdtg.motion.walker import generate_walk
from tools.cmu_like import CMU_HIERARCHY, CMU_UNIT_M, cmu_like, convert_folder, main

#: The 31 joints of a CMU BVH conversion (cgspeed's), depth first: name -> parent.
CMU_PARENTS = {
    "Hips": None, "LHipJoint": "Hips", "LeftUpLeg": "LHipJoint", "LeftLeg": "LeftUpLeg", "LeftFoot": "LeftLeg",
    "LeftToeBase": "LeftFoot", "RHipJoint": "Hips", "RightUpLeg": "RHipJoint", "RightLeg": "RightUpLeg",
    "RightFoot": "RightLeg", "RightToeBase": "RightFoot", "LowerBack": "Hips", "Spine": "LowerBack",
    "Spine1": "Spine", "Neck": "Spine1", "Neck1": "Neck", "Head": "Neck1", "LeftShoulder": "Spine1",
    "LeftArm": "LeftShoulder", "LeftForeArm": "LeftArm", "LeftHand": "LeftForeArm", "LeftFingerBase": "LeftHand",
    "LeftHandIndex1": "LeftFingerBase", "LThumb": "LeftHand", "RightShoulder": "Spine1", "RightArm": "RightShoulder",
    "RightForeArm": "RightArm", "RightHand": "RightForeArm", "RightFingerBase": "RightHand",
    "RightHandIndex1": "RightFingerBase", "RThumb": "RightHand",
}


@pytest.fixture(scope="module")
def walk():
    """The walker at exactly 30 fps (frame time 1/30), so every 4th frame at 120 fps is a source frame."""
    m = generate_walk(n_frames=61, fps=30.0, seed=3)
    assert abs(m.frame_time - 1 / 30) < 1e-15
    return m


def _mapped_positions_m(motion, roles=PAPER19_ROLES):
    names = role_map(motion.joint_names)
    p = motion.world_positions() * metres_per_unit(motion.unit)
    return np.stack([p[:, motion.joint_names.index(names[r])] for r in roles], axis=1)


def test_hierarchy_names_unit_and_rate_are_cmu(walk):
    c = cmu_like(walk)
    assert c.joint_names == list(CMU_PARENTS)
    assert [None if p < 0 else c.joint_names[p] for p in c.skeleton.parents] == list(CMU_PARENTS.values())
    assert detect_skeleton(c.joint_names) == "cmu"
    assert c.unit == pytest.approx(0.0254 / 0.45, rel=1e-15) and c.fps == pytest.approx(120.0, rel=1e-12)
    assert c.n_frames == 4 * (walk.n_frames - 1) + 1
    assert c.skeleton.channels[0] == ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
    assert all(ch == ("Zrotation", "Yrotation", "Xrotation") for ch in c.skeleton.channels[1:])


@pytest.mark.parametrize("rest", ["tpose", "source"])
def test_mapped_joints_keep_their_world_positions_at_the_source_frames(walk, rest):
    c = cmu_like(walk, rest=rest)
    got = _mapped_positions_m(c)[::4]
    want = _mapped_positions_m(walk)
    assert got.shape == want.shape
    assert np.abs(got - want).max() < 1e-12            # metres: round-off only


def test_frames_between_are_the_source_slerped_and_the_root_interpolated(walk):
    c = cmu_like(walk)
    # every frame, against the source resampled on its own hierarchy
    assert np.abs(_mapped_positions_m(c) - _mapped_positions_m(resample(walk, 120.0))).max() < 1e-12
    # the root halfway between two source frames is the midpoint of its positions there (closed form)
    root = c.world_positions()[:, 0] * CMU_UNIT_M
    src = walk.world_positions()[:, 0] * metres_per_unit(walk.unit)
    assert np.abs(root[2::4][:-1] - 0.5 * (src[:-1] + src[1:])[:len(root[2::4]) - 1]).max() < 1e-12


def test_joints_the_source_has_not_never_rotate(walk):
    c = cmu_like(walk)
    mapped = {n for n, _, r in CMU_HIERARCHY if r is not None and r in role_map(walk.joint_names)}
    extra = [j for j, n in enumerate(c.joint_names) if n not in mapped]
    # CMU's joints no Bandai skeleton has, and the walker has no toes
    assert {c.joint_names[j] for j in extra} == {"LHipJoint", "RHipJoint", "LowerBack", "Neck", "LeftFingerBase",
                                                 "LeftHandIndex1", "LThumb", "RightFingerBase", "RightHandIndex1",
                                                 "RThumb", "LeftToeBase", "RightToeBase"}
    assert np.array_equal(c.rotations[:, extra], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (c.n_frames, len(extra), 4)))
    # CMU's hip joints sit at the hips: zero OFFSET
    for name in ("LHipJoint", "RHipJoint"):
        assert np.array_equal(c.skeleton.offsets[c.joint_names.index(name)], [0.0, 0.0, 0.0])


def _bone_cm(walk, child, parent):
    p = walk.world_positions()[0]
    return float(np.linalg.norm(p[walk.joint_names.index(child)] - p[walk.joint_names.index(parent)]))


def test_tpose_rest_puts_every_mapped_bone_along_cmus_axes(walk):
    c = cmu_like(walk, rest="tpose")
    to_cmu = 0.01 / CMU_UNIT_M                          # the walker is in cm
    off = {n: c.skeleton.offsets[j] for j, n in enumerate(c.joint_names)}
    # (CMU joint, its Bandai joint and that joint's parent, direction at rest): legs down, spine up,
    # left arm along +X, right arm along -X (CMU's T-pose, facing +Z)
    for cmu, child, parent, direction in (("LeftLeg", "LowerLeg_L", "UpperLeg_L", (0, -1, 0)),
                                          ("RightFoot", "Foot_R", "LowerLeg_R", (0, -1, 0)),
                                          ("Spine1", "Chest", "Spine", (0, 1, 0)),
                                          ("Head", "Head", "Neck", (0, 1, 0)),
                                          ("LeftForeArm", "LowerArm_L", "UpperArm_L", (1, 0, 0)),
                                          ("RightHand", "Hand_R", "LowerArm_R", (-1, 0, 0))):
        want = _bone_cm(walk, child, parent) * to_cmu * np.asarray(direction, dtype=float)
        assert np.abs(off[cmu] - want).max() < 1e-9, cmu
    # the hips' bone to the spine is split between LowerBack and Spine, both straight up
    spine = _bone_cm(walk, "Spine", "Hips") * to_cmu
    assert np.abs(off["LowerBack"] - [0, 0.5 * spine, 0]).max() < 1e-9
    assert np.abs(off["Spine"] - [0, 0.5 * spine, 0]).max() < 1e-9


def test_takes_of_one_source_skeleton_get_one_cmu_skeleton(walk):
    # another take of the walker's skeleton, in other poses: the CMU skeleton (OFFSETs below the
    # root) must not depend on the pose, or a model fitted on both takes decodes on neither's bones
    other = generate_walk(n_frames=31, fps=30.0, seed=11, style={"arm_raise": 0.8})
    a, b = cmu_like(walk), cmu_like(other)
    assert np.abs(walk.rotations[0] - other.rotations[0]).max() > 1e-3      # the poses differ
    assert np.abs(a.skeleton.offsets[1:] - b.skeleton.offsets[1:]).max() < 1e-12


def test_source_rest_keeps_the_source_local_rotations(walk):
    c = cmu_like(walk, rest="source")
    src = resample(walk, 120.0)
    for role in ("l_leg", "r_forearm", "head"):
        a = src.rotations[:, src.joint_names.index(SKELETON_ROLE_MAPS["bandai"][role])]
        b = c.rotations[:, c.joint_names.index(SKELETON_ROLE_MAPS["cmu"][role])]
        assert np.abs(np.abs(np.sum(a * b, axis=1)) - 1.0).max() < 1e-12     # the same rotation (q or -q)


def test_bvh_round_trip_and_folder_cli(walk, tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    write_bvh(walk, src / "walk_a.bvh")
    assert main([str(src), str(dst)]) == 0
    back = read_bvh(dst / "walk_a.bvh", unit=CMU_UNIT_M)
    assert back.joint_names == list(CMU_PARENTS) and back.fps == pytest.approx(120.0, rel=1e-6)
    # the written file's mapped joints where the source's are (the writer's precision: 1e-6 of a unit)
    assert np.abs(_mapped_positions_m(back)[::4] - _mapped_positions_m(read_bvh(src / "walk_a.bvh"))).max() < 1e-5


def test_bad_input_is_refused_with_its_name(walk, tmp_path):
    with pytest.raises(ValueError, match="rest must be one of"):
        cmu_like(walk, rest="first_frame")
    with pytest.raises(ValueError, match="is the source folder"):
        convert_folder(tmp_path, tmp_path)
    with pytest.raises(FileNotFoundError, match="no such BVH"):
        convert_folder(tmp_path, tmp_path / "out", files=["missing.bvh"])
    stretched = walk.slice()
    k = stretched.joint_names.index("LowerLeg_L")
    stretched.translations[:, k] *= np.linspace(1.0, 1.1, stretched.n_frames)[:, None]   # a bone that grows
    with pytest.raises(ValueError, match="'LowerLeg_L' moves against its parent 'UpperLeg_L'"):
        cmu_like(stretched)


def test_a_shared_take_keeps_its_positions(mocap_dir):
    take = read_bvh(mocap_dir / "bandai_dataset1_walk" / "dataset-1_walk_tired_001.bvh")
    c = cmu_like(take)
    got, want = _mapped_positions_m(c)[::4], _mapped_positions_m(take)
    n = min(len(got), len(want))
    # the file's frame time is 0.0333333 s, not 1/30: the 120 fps grid drifts 1e-6 of a frame per
    # frame from the source's, i.e. at most ~0.03 mm over this take at walking speed
    assert np.abs(got[:n] - want[:n]).max() < 1e-4
    assert len(got) >= len(want) - 1
    # another actor's take of the same skeleton, wrists and all in other poses: the same CMU bones
    other = cmu_like(read_bvh(mocap_dir / "bandai_dataset1_walk" / "dataset-1_walk_sad_001.bvh"))
    assert np.abs(other.skeleton.offsets[1:] - c.skeleton.offsets[1:]).max() < 1e-9
    assert all(np.abs(other.skeleton.end_sites[j] - v).max() < 1e-9 for j, v in c.skeleton.end_sites.items())


def test_a_model_of_two_subjects_takes_decodes_onto_their_mean_bones_and_writes(walk, tmp_path):
    from sdtg.motion.features import PoseEncoder

    a = cmu_like(walk)
    b = cmu_like(generate_walk(n_frames=31, fps=30.0, seed=5))
    k = b.joint_names.index("LeftLeg")
    b.skeleton.offsets[k] *= 1.05                        # a second subject: a longer thigh
    b.translations[:, k] *= 1.05
    enc = PoseEncoder(joints="paper19", root="heading", fps=30.0)
    with pytest.warns(UserWarning, match="bone vectors vary"):
        enc.fit([a, b])
    decoded = enc.inverse_transform(enc.transform(a), **enc.initial_state(a))
    j = decoded.joint_names.index("LeftLeg")
    n_a, n_b = len(resample(a, 30.0)), len(resample(b, 30.0))
    want = (n_a * a.skeleton.offsets[k] + n_b * b.skeleton.offsets[k]) / (n_a + n_b)   # frame-weighted mean
    assert np.abs(decoded.skeleton.offsets[j] - want).max() < 1e-9
    write_bvh(decoded, tmp_path / "decoded.bvh")         # OFFSETs agree with the bones: it writes
    assert read_bvh(tmp_path / "decoded.bvh", unit=CMU_UNIT_M).n_frames == decoded.n_frames
