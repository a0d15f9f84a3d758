"""BVH reading and writing: hand-computed poses, pybvh as an independent reference, the
shared Bandai takes (checked against their manifest), every malformed-input case with its
line number, and property tests of the write/read round trip."""
from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sdtg.motion import BVHError, Motion, Skeleton, read_bvh, write_bvh
from sdtg.motion import presets
from sdtg.motion.bvh import euler_to_quat, quat_to_euler
from sdtg.motion.motion import POSITION_CHANNELS
from sdtg.motion.skeleton import select_joints

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
POS = "Xposition Yposition Zposition"


def rot(order):
    return " ".join(a + "rotation" for a in order)


def write_text(tmp_path, text, name="t.bvh", newline="\n"):
    path = tmp_path / name
    path.write_bytes(text.replace("\n", newline).encode())
    return path


def by_name(motion, names):
    return [motion.skeleton.index(n) for n in names]


def read_pybvh(path):
    # Only the tests that compare with pybvh need it: they skip (fail under SDTG_REQUIRE_ALL)
    # without it, the rest of this module runs.
    pybvh = pytest.importorskip("pybvh")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its world-up and left/right inference warnings
        return pybvh.read_bvh_file(path, world_up="+y")


# ---------------------------------------------------------------------------
# forward kinematics against hand-computed poses
# ---------------------------------------------------------------------------
# Chain root -> a -> b, offsets a = b = (1, 2, 3), End Site (0, 0, 1) under b.
# Root at (10, 20, 30) with angles (90, 90, 0) in its channel order (first, second, third
# axis); joint a turns 90 degrees about the third axis; b does not turn.
# By hand, with X: (x,y,z)->(x,-z,y), Y: (x,y,z)->(z,y,-x), Z: (x,y,z)->(-y,x,z) for 90 degrees,
# and intrinsic R = R1 R2 R3 applied right to left:
#   a - root   = R1 R2 (1,2,3)
#   b - a      = R1 R2 R3 (1,2,3)
#   end - b    = R1 R2 R3 (0,0,1)
# e.g. XYZ: Y(1,2,3) = (3,2,-1), X(3,2,-1) = (3,1,2); Z(1,2,3) = (-2,1,3), Y -> (3,1,2),
# X -> (3,-2,1), so b = a + (3,-2,1) = (6,-1,3) relative to the root; Z(0,0,1) = (0,0,1),
# Y -> (1,0,0), X -> (1,0,0), end = (7,-1,3).
HAND_FK = {
    "XYZ": ((3, 1, 2), (6, -1, 3), (7, -1, 3)),
    "XZY": ((-2, -3, 1), (-4, -2, 4), (-4, -2, 5)),
    "YXZ": ((2, -3, -1), (3, -6, 1), (3, -7, 1)),
    "YZX": ((3, 1, 2), (5, 2, -1), (5, 2, -2)),
    "ZXY": ((3, 1, 2), (2, 4, 4), (2, 5, 4)),
    "ZYX": ((-2, 3, -1), (1, 5, -2), (2, 5, -2)),
}


def chain_text(order):
    return f"""HIERARCHY
ROOT root
{{
  OFFSET 0 0 0
  CHANNELS 6 {POS} {rot(order)}
  JOINT a
  {{
    OFFSET 1 2 3
    CHANNELS 3 {rot(order)}
    JOINT b
    {{
      OFFSET 1 2 3
      CHANNELS 3 {rot(order)}
      End Site
      {{
        OFFSET 0 0 1
      }}
    }}
  }}
}}
MOTION
Frames: 1
Frame Time: 0.01
10 20 30 90 90 0 0 0 90 0 0 0
"""


@pytest.mark.parametrize("order", ORDERS)
def test_fk_matches_hand_computed_90_degree_poses(tmp_path, order):
    m = read_bvh(write_text(tmp_path, chain_text(order)))
    p = m.world_positions()[0]
    a, b, end = (np.array(v, float) for v in HAND_FK[order])
    root = np.array([10.0, 20, 30])
    np.testing.assert_allclose(p, [root, root + a, root + b], atol=1e-12)
    np.testing.assert_allclose(m.end_site_positions()[2][0], root + end, atol=1e-12)
    assert m.skeleton.rotation_order(1) == order


def test_positions_interleaved_with_rotations_and_in_any_axis_order(tmp_path):
    # root channels Zrot Ypos Xrot Zpos Yrot Xpos: position (1, 2, 3), rotation Rz(90)
    text = """HIERARCHY
ROOT r
{
  OFFSET 100 100 100
  CHANNELS 6 Zrotation Yposition Xrotation Zposition Yrotation Xposition
  JOINT c
  {
    OFFSET 1 0 0
    CHANNELS 0
  }
}
MOTION
Frames: 1
Frame Time: 0.5
90 2 0 3 0 1
"""
    m = read_bvh(write_text(tmp_path, text))
    # position channels replace the OFFSET; Rz(90) maps the child's +X offset to +Y
    np.testing.assert_allclose(m.world_positions()[0], [[1, 2, 3], [1, 3, 3]], atol=1e-12)
    assert m.skeleton.rotation_order(0) == "ZXY"
    assert m.frame_time == 0.5


def test_non_root_position_channels_replace_offset_and_zero_rotation_channels(tmp_path):
    text = f"""HIERARCHY
ROOT r
{{
  OFFSET 0 0 0
  CHANNELS 3 {rot('ZXY')}
  JOINT slider
  {{
    OFFSET 50 50 50
    CHANNELS 3 {POS}
    JOINT tip
    {{
      OFFSET 0 0 2
      CHANNELS 6 Zposition Xposition Yposition {rot('XYZ')}
      End Site
      {{
        OFFSET 1 0 0
      }}
    }}
  }}
}}
MOTION
Frames: 2
Frame Time: 0.1
0 0 0   0 1 0   5 0 0   0 0 0
0 0 90  0 2 0   0 0 0   0 0 90
"""
    m = read_bvh(write_text(tmp_path, text))
    p = m.world_positions()
    # frame 0: nothing turns; slider at (0,1,0); tip's channels give (x,y,z) = (0,0,5)
    np.testing.assert_allclose(p[0], [[0, 0, 0], [0, 1, 0], [0, 1, 5]], atol=1e-12)
    np.testing.assert_allclose(m.end_site_positions()[2][0], [1, 1, 5], atol=1e-12)
    # frame 1: root Ry(90) maps (0,2,0) to itself; slider has no rotation channels, so the
    # tip (translation 0) sits on it; its End Site (1,0,0) under Ry(90) then Rz(90) (its own
    # XYZ channels, Rx(0) Ry(0) Rz(90)): Rz(90)(1,0,0) = (0,1,0), Ry(90)(0,1,0) = (0,1,0)
    np.testing.assert_allclose(p[1], [[0, 0, 0], [0, 2, 0], [0, 2, 0]], atol=1e-12)
    np.testing.assert_allclose(m.end_site_positions()[2][1], [0, 3, 0], atol=1e-12)
    np.testing.assert_allclose(m.rotations[:, 1], [[0, 0, 0, 1]] * 2)
    assert m.skeleton.offsets[1].tolist() == [50, 50, 50]


def test_crlf_tabs_spaces_case_and_inline_braces_parse_identically(tmp_path):
    clean = read_bvh(write_text(tmp_path, chain_text("ZXY"), "clean.bvh"))
    messy_text = (chain_text("ZXY")
                  .replace("  ", "\t \t")
                  .replace("JOINT b\n    {", "joint   b {")
                  .replace("HIERARCHY", "hierarchy")
                  .replace("Zrotation", "ZROTATION")
                  .replace("10 20 30 90", "10\t\t20   30 \t 90")
                  + "\n\n")
    messy = read_bvh(write_text(tmp_path, messy_text, "messy.bvh", newline="\r\n"))
    assert messy.joint_names == ["root", "a", "b"]
    assert messy.skeleton.channels == clean.skeleton.channels
    np.testing.assert_array_equal(messy.world_positions(), clean.world_positions())


def test_angles_wrapped_into_0_360_give_the_same_pose(tmp_path):
    rng = np.random.default_rng(3)
    angles = rng.uniform(-180, 180, (20, 3, 3))
    rows_plain, rows_wrapped = [], []
    for t in range(20):
        root = [1.0, 2.0, 3.0]
        rows_plain.append(" ".join(f"{v:.6f}" for v in root + list(angles[t].ravel())))
        wrapped = np.mod(angles[t].ravel(), 360.0)
        wrapped[::2] -= 720.0  # and some far outside any range
        rows_wrapped.append(" ".join(f"{v:.6f}" for v in root + list(wrapped)))
    head = chain_text("ZXY").split("Frames:")[0]
    plain = read_bvh(write_text(tmp_path, head + "Frames: 20\nFrame Time: 0.01\n" + "\n".join(rows_plain), "a.bvh"))
    wrapped = read_bvh(write_text(tmp_path, head + "Frames: 20\nFrame Time: 0.01\n" + "\n".join(rows_wrapped), "b.bvh"))
    assert np.abs(np.mod(angles, 360.0)).max() > 180  # the wrapped file really differs
    np.testing.assert_allclose(wrapped.world_positions(), plain.world_positions(), atol=1e-9)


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


# ---------------------------------------------------------------------------
# pybvh as the independent reference
# ---------------------------------------------------------------------------
def random_rotation_only_bvh(rng, n_joints=12, n_frames=40, root_rot_first=False):
    """BVH text of a random tree: 6-channel root, 3-channel joints, random orders, End Sites."""
    parents = [-1]
    for j in range(1, n_joints):
        parents.append(int(rng.integers(0, j)))
    children = {j: [c for c in range(n_joints) if parents[c] == j] for j in range(n_joints)}
    orders = [ORDERS[int(rng.integers(6))] for _ in range(n_joints)]
    lines, cols = ["HIERARCHY"], []

    def emit(j, depth):
        ind = "  " * depth
        lines.append(f"{ind}{'ROOT' if j == 0 else 'JOINT'} j{j}")
        lines.append(ind + "{")
        off = rng.normal(0, 10, 3)
        lines.append(f"{ind}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        if j == 0:
            chans = f"{rot(orders[0])} {POS}" if root_rot_first else f"{POS} {rot(orders[0])}"
            lines.append(f"{ind}  CHANNELS 6 {chans}")
        else:
            lines.append(f"{ind}  CHANNELS 3 {rot(orders[j])}")
        cols.append(j)
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            e = rng.normal(0, 5, 3)
            lines.extend([f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}",
                          f"{ind}  }}"])
        lines.append(ind + "}")

    emit(0, 0)
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.0083333"]
    values = rng.uniform(-180, 180, (n_frames, 3 + 3 * n_joints))
    values[:, :3] = rng.normal(0, 100, (n_frames, 3))
    if root_rot_first:
        values[:, :6] = values[:, [3, 4, 5, 0, 1, 2]]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("root_rot_first", [False, True])
def test_world_positions_match_pybvh_on_random_skeletons(tmp_path, root_rot_first):
    rng = np.random.default_rng(11 + root_rot_first)
    path = write_text(tmp_path, random_rotation_only_bvh(rng, root_rot_first=root_rot_first))
    ours = read_bvh(path)
    ref = read_pybvh(path)
    assert ref.joint_names == ours.joint_names
    np.testing.assert_allclose(ours.world_positions(), ref.joint_positions(), atol=1e-9, rtol=0)
    nodes = ref.node_positions()
    for j, pos in ours.end_site_positions().items():
        np.testing.assert_allclose(pos, nodes[:, ref.joint_tips[ours.joint_names[j]]], atol=1e-9, rtol=0)


def test_written_file_matches_pybvh_and_ours(tmp_path):
    # our writer (random rotations, forced order) read by pybvh equals our original FK
    rng = np.random.default_rng(5)
    path = write_text(tmp_path, random_rotation_only_bvh(rng, n_joints=9, n_frames=15))
    m = read_bvh(path)
    m.rotations[:] = Rotation.random(m.n_frames * m.n_joints, rng=6).as_quat().reshape(m.rotations.shape)
    out = tmp_path / "out.bvh"
    write_bvh(m, out, order="YXZ")
    ref = read_pybvh(out)
    assert ref.euler_orders == ["YXZ"] * m.n_joints
    np.testing.assert_allclose(ref.joint_positions(), m.world_positions(), atol=1e-6, rtol=0)


# ---------------------------------------------------------------------------
# the shared Bandai takes
# ---------------------------------------------------------------------------
@pytest.mark.shared_data
def test_every_bandai_take_loads_and_matches_its_manifest(bandai, mocap_dir):
    manifest = pd.read_csv(mocap_dir / "manifest.csv").set_index("file")
    assert len(bandai) == 30
    for name, m in bandai.items():
        row = manifest.loc[f"bandai_dataset1_walk/{name}"]
        assert m.n_joints == row.joints == 22
        assert m.n_frames == row.frames
        assert m.fps == pytest.approx(row.fps, rel=1e-5)
        assert all(len(c) == 6 for c in m.skeleton.channels)
        # manifest root speed: net horizontal hip displacement over (T - 1) frame times
        hips = m.world_positions()[:, m.skeleton.index("Hips")]
        net = np.hypot(*(hips[-1] - hips[0])[[0, 2]])
        assert net / ((m.n_frames - 1) * m.frame_time) == pytest.approx(row.root_speed_units_per_s, abs=0.051)
        path_len = np.hypot(*np.diff(hips[:, [0, 2]], axis=0).T).sum()
        assert net / path_len == pytest.approx(row.straightness, abs=5.1e-4)


@pytest.mark.shared_data
def test_bandai_head_above_hips_above_feet(bandai):
    for name, m in bandai.items():
        y = m.world_positions()[..., 1].mean(axis=0)
        head, hips = y[m.skeleton.index("Head")], y[m.skeleton.index("Hips")]
        feet = max(y[m.skeleton.index("Foot_L")], y[m.skeleton.index("Foot_R")])
        assert head > hips + 30 > feet + 30 + 30, name  # cm: torso and legs are longer than 30 cm


@pytest.mark.shared_data
def test_bandai_round_trips_to_a_micron(bandai, tmp_path):
    for name, m in bandai.items():
        out = tmp_path / name
        write_bvh(m, out)
        back = read_bvh(out)
        assert back.joint_names == m.joint_names
        assert back.skeleton.channels == m.skeleton.channels
        assert back.frame_time == m.frame_time
        assert np.abs(back.world_positions() - m.world_positions()).max() < 1e-6, name
        for j, pos in m.end_site_positions().items():
            assert np.abs(back.end_site_positions()[j] - pos).max() < 1e-6


@pytest.mark.shared_data
def test_bandai_forced_order_round_trip(bandai, tmp_path):
    m = bandai["dataset-1_walk_normal_001.bvh"]
    write_bvh(m, tmp_path / "xyz.bvh", order="XYZ")
    back = read_bvh(tmp_path / "xyz.bvh")
    assert {back.skeleton.rotation_order(j) for j in range(back.n_joints)} == {"XYZ"}
    assert back.skeleton.channels[3][:3] == POSITION_CHANNELS
    assert np.abs(back.world_positions() - m.world_positions()).max() < 1e-6


@pytest.mark.shared_data
def test_bandai_paper19_through_pybvh(bandai, tmp_path):
    # select_joints leaves a 6-channel root and 3-channel joints, which pybvh reads
    for name in ("dataset-1_walk_normal_001.bvh", "dataset-1_walk_proud_002.bvh"):
        m = bandai[name]
        small = select_joints(m, presets.paper19_joints(m.joint_names))
        assert [len(c) for c in small.skeleton.channels] == [6] + [3] * 18
        out = tmp_path / f"p19_{name}"
        write_bvh(small, out)
        ref = read_pybvh(out)
        assert ref.joint_names == small.joint_names
        original = m.world_positions()[:, by_name(m, small.joint_names)]
        assert np.abs(ref.joint_positions() - original).max() < 1e-6
        np.testing.assert_allclose(read_bvh(out).world_positions(), ref.joint_positions(), atol=1e-9, rtol=0)
        # the feet's new End Sites (their dropped toes) agree too
        nodes = ref.node_positions()
        toes = m.world_positions()[:, m.skeleton.index("Toes_L")]
        assert np.abs(nodes[:, ref.joint_tips["Foot_L"]] - toes).max() < 1e-6


# ---------------------------------------------------------------------------
# bad input: file, line and expectation
# ---------------------------------------------------------------------------
BASE = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.033333
0 0 0 90 0 0 10 0 0
1 0 0 90 0 0 20 0 0
2 0 0 90 0 0 30 0 0
"""


def lines_of(text=BASE):
    return text.split("\n")


def edit(replace=None, delete=(), keep=None, insert=None):
    """BASE with 1-based line ``n`` replaced/deleted, truncated to ``keep`` lines, or a
    line inserted before line ``n``."""
    ls = lines_of()
    if keep is not None:
        ls = ls[:keep]
    for n, new in (replace or {}).items():
        ls[n - 1] = new
    for n in sorted(delete, reverse=True):
        del ls[n - 1]
    if insert:
        n, new = insert
        ls.insert(n - 1, new)
    return "\n".join(ls)


BAD_CASES = {
    "empty file": ("", 1, "HIERARCHY"),
    "blank file": ("\n \n\t\n", 1, "HIERARCHY"),
    "no HIERARCHY": (edit(delete=[1]), 1, "HIERARCHY"),
    "hierarchy cut off": (edit(keep=9), 9, "'}'"),
    "cut inside End Site": (edit(keep=12), 12, "'}'"),
    "missing MOTION, end of file": (edit(keep=15), 15, "'MOTION'"),
    "missing MOTION, data follows": (edit(delete=[16]), 16, "'MOTION'"),
    "cut after MOTION": (edit(keep=16), 16, "Frames"),
    "missing Frames": (edit(delete=[17]), 17, "Frames"),
    "missing Frame Time": (edit(delete=[18]), 18, "Frame Time"),
    "frame count not an integer": (edit(replace={17: "Frames: three"}), 17, "integer"),
    "frame time zero": (edit(replace={18: "Frame Time: 0"}), 18, "positive"),
    "too few values": (edit(replace={20: "1 90 0 0 0 0 20 0"}), 20, "9 values"),
    "too many values": (edit(replace={21: "2 90 0 0 0 0 30 0 0 0"}), 21, "9 values"),
    "nan": (edit(replace={20: "1 90 0 0 nan 0 20 0 0"}), 20, "finite"),
    "inf": (edit(replace={21: "2 90 0 0 0 0 30 -inf 0"}), 21, "finite"),
    "non-numeric value": (edit(replace={20: "1 90 0 0 zero 0 20 0 0"}), 20, "a number"),
    "unknown channel": (edit(replace={9: "\t\tCHANNELS 3 Zrotation Wrotation Yrotation"}), 9, "Xrotation"),
    "CHANNELS count disagrees": (edit(replace={9: "\t\tCHANNELS 2 Zrotation Xrotation Yrotation"}), 9, "2 channel names"),
    "one rotation channel": (edit(replace={9: "\t\tCHANNELS 1 Zrotation"}), 9, "0 or 3"),
    "more frame lines than Frames": (edit(replace={17: "Frames: 2"}), 21, "2 frame lines"),
    "fewer frame lines than Frames": (edit(replace={17: "Frames: 5"}), 21, "5 frame lines"),
    "truncated mid-line": (BASE[: BASE.rindex(" 30")], 21, "9 values"),
    "extra closing brace": (edit(insert=(16, "}")), 16, "'MOTION'"),
    "missing closing brace": (edit(delete=[14]), 15, "'}'"),
    "missing opening brace": (edit(delete=[7]), 7, "'{'"),
    "bad OFFSET": (edit(replace={8: "\t\tOFFSET 0 ten 0"}), 8, "three finite numbers"),
    "OFFSET with two numbers": (edit(replace={8: "\t\tOFFSET 0 10"}), 8, "three finite numbers"),
    "no CHANNELS": (edit(delete=[9]), 9, "CHANNELS"),
    "End Site without OFFSET": (edit(delete=[12]), 12, "OFFSET"),
    "unknown keyword": (edit(replace={8: "\t\tOFSET 0 10 0"}), 8, "OFFSET, CHANNELS"),
    "duplicate joint": (edit(replace={6: "\tJOINT Hips"}), 6, "unique"),
    "second ROOT": (edit(insert=(16, "ROOT Other")), 16, "'MOTION'"),
}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_input_names_file_line_and_expectation(tmp_path, case):
    text, line, expected = BAD_CASES[case]
    path = write_text(tmp_path, text)
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    err = info.value
    assert err.path == str(path)
    assert err.line == line
    assert str(err).startswith(f"{path}:{line}: ")
    assert expected in err.expected
    assert "; expected " in str(err)


def test_line_numbers_hold_with_crlf(tmp_path):
    path = write_text(tmp_path, BAD_CASES["nan"][0], newline="\r\n")
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    assert info.value.line == 20


def test_base_file_itself_is_fine(tmp_path):
    m = read_bvh(write_text(tmp_path, BASE))
    # Rz(90) maps Spine's offset (0,10,0) to (-10,0,0); root x runs 0, 1, 2
    np.testing.assert_allclose(m.world_positions()[:, 1], [[-10, 0, 0], [-9, 0, 0], [-8, 0, 0]], atol=1e-12)
    # Spine adds Rz(10), Rz(20), Rz(30): its End Site (0,5,0), at 90 degrees in the XY plane,
    # is turned by 100, 110, 120 degrees to 190, 200, 210
    ang = np.radians([190, 200, 210])
    np.testing.assert_allclose(m.end_site_positions()[1] - m.world_positions()[:, 1],
                               np.stack([5 * np.cos(ang), 5 * np.sin(ang), 0 * ang], axis=1), atol=1e-12)


def test_bvh_error_is_a_value_error_and_pickles(tmp_path):
    import pickle

    err = BVHError("f.bvh", 3, "found x", "y")
    assert isinstance(err, ValueError)
    again = pickle.loads(pickle.dumps(err))
    assert (again.path, again.line, str(again)) == ("f.bvh", 3, "f.bvh:3: found x; expected y")


def test_unit_argument(tmp_path):
    path = write_text(tmp_path, BASE)
    assert read_bvh(path, unit="m").unit == "m"
    assert read_bvh(path).unit == "cm"
    with pytest.raises(ValueError, match="unit"):
        read_bvh(path, unit="furlong")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, len(BASE)), drop=st.sets(st.integers(1, 21), max_size=3))
def test_damaged_files_raise_only_bvh_error(tmp_path, cut, drop):
    ls = lines_of(BASE[:cut])
    text = "\n".join(l for n, l in enumerate(ls, 1) if n not in drop)
    path = write_text(tmp_path, text)
    try:
        m = read_bvh(path)
    except BVHError as err:
        assert err.line is not None and 1 <= err.line <= max(1, len(ls))
    else:  # only a cut after the last value (or dropping nothing that matters) can pass
        assert m.n_frames == 3 and m.n_joints == 2


# ---------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------
def test_write_refuses_to_lose_data(tmp_path):
    m = read_bvh(write_text(tmp_path, BASE))
    moved = Motion(m.skeleton, m.frame_time, m.rotations, m.translations.copy(), m.unit)
    moved.translations[1, 1, 0] += 0.5  # Spine has no position channels
    with pytest.raises(ValueError, match="Spine"):
        write_bvh(moved, tmp_path / "x.bvh")
    with pytest.raises(ValueError, match="order"):
        write_bvh(m, tmp_path / "x.bvh", order="zxy")


@st.composite
def random_motions(draw):
    n_joints = draw(st.integers(1, 6))
    parents = [-1] + [draw(st.integers(0, j - 1)) for j in range(1, n_joints)]
    n_frames = draw(st.integers(1, 4))
    coord = st.floats(-200, 200, allow_nan=False)
    angle = st.one_of(st.floats(-720, 720, allow_nan=False), st.sampled_from([90.0, -90.0, 180.0, 89.9999999]))
    channels, rotations, translations, offsets = [], [], [], []
    for j in range(n_joints):
        order = draw(st.sampled_from(ORDERS + ("",)))
        has_pos = draw(st.booleans()) or j == 0
        chans = (list(POSITION_CHANNELS) if has_pos else []) + [a + "rotation" for a in order]
        chans = draw(st.permutations(chans))
        offset = np.array([draw(coord) for _ in range(3)])
        if order:
            ang = np.array([[draw(angle) for _ in range(3)] for _ in range(n_frames)])
            rotations.append(euler_to_quat(draw(st.sampled_from(ORDERS)), ang))
        else:
            rotations.append(np.tile([0.0, 0.0, 0.0, 1.0], (n_frames, 1)))
        if has_pos:
            translations.append(np.array([[draw(coord) for _ in range(3)] for _ in range(n_frames)]))
        else:
            translations.append(np.tile(offset, (n_frames, 1)))
        channels.append(tuple(chans))
        offsets.append(offset)
    end_sites = {j: np.array([draw(coord) for _ in range(3)]) for j in range(n_joints) if draw(st.booleans())}
    sk = Skeleton([f"j{j}" for j in range(n_joints)], parents, offsets, channels, end_sites)
    motion = Motion(sk, draw(st.sampled_from([1 / 30, 1 / 120, 0.0333333])),
                    np.stack(rotations, axis=1), np.stack(translations, axis=1))
    return motion, draw(st.sampled_from([4, 6, 9]))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=random_motions())
def test_round_trip_property(tmp_path, case):
    motion, precision = case
    path = tmp_path / "rt.bvh"
    write_bvh(motion, path, precision=precision)
    back = read_bvh(path)
    idx = by_name(back, motion.joint_names)  # the file is depth-first
    assert [back.skeleton.channels[i] for i in idx] == motion.skeleton.channels
    assert back.frame_time == motion.frame_time
    err = np.abs(back.world_positions()[:, idx] - motion.world_positions()).max()
    assert err <= 10.0 ** -precision
    ends = back.end_site_positions()
    for j, pos in motion.end_site_positions().items():
        assert np.abs(ends[idx[j]] - pos).max() <= 10.0 ** -precision
