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
from sdtg.motion.rotations import euler_to_quat
from sdtg.motion.motion import POSITION_CHANNELS
from sdtg.motion.skeleton import select_joints



@pytest.fixture(scope="module")
def pybvh():
    """The peer library; only the tests that compare with it need it (the rest never skip)."""
    return pytest.importorskip("pybvh")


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


def read_pybvh(pybvh, path):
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
def test_world_positions_match_pybvh_on_random_skeletons(tmp_path, root_rot_first, pybvh):
    rng = np.random.default_rng(11 + root_rot_first)
    path = write_text(tmp_path, random_rotation_only_bvh(rng, root_rot_first=root_rot_first))
    ours = read_bvh(path)
    ref = read_pybvh(pybvh, path)
    assert ref.joint_names == ours.joint_names
    np.testing.assert_allclose(ours.world_positions(), ref.joint_positions(), atol=1e-9, rtol=0)
    nodes = ref.node_positions()
    for j, pos in ours.end_site_positions().items():
        np.testing.assert_allclose(pos, nodes[:, ref.joint_tips[ours.joint_names[j]]], atol=1e-9, rtol=0)


def test_written_file_matches_pybvh_and_ours(tmp_path, pybvh):
    # our writer (random rotations, forced order) read by pybvh equals our original FK
    rng = np.random.default_rng(5)
    path = write_text(tmp_path, random_rotation_only_bvh(rng, n_joints=9, n_frames=15))
    m = read_bvh(path)
    m.rotations[:] = Rotation.random(m.n_frames * m.n_joints, rng=6).as_quat().reshape(m.rotations.shape)
    out = tmp_path / "out.bvh"
    write_bvh(m, out, order="YXZ")
    ref = read_pybvh(pybvh, out)
    assert ref.euler_orders == ["YXZ"] * m.n_joints
    np.testing.assert_allclose(ref.joint_positions(), m.world_positions(), atol=1e-6, rtol=0)


# ---------------------------------------------------------------------------
# the shared Bandai takes
# ---------------------------------------------------------------------------
@pytest.mark.shared_data
def test_every_bandai_take_loads_and_matches_its_manifest(bandai, mocap_manifest):
    manifest = pd.read_csv(mocap_manifest).set_index("file")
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
def test_bandai_paper19_through_pybvh(bandai, tmp_path, pybvh):
    # select_joints leaves a 6-channel root and 3-channel joints, which pybvh reads
    for name in ("dataset-1_walk_normal_001.bvh", "dataset-1_walk_proud_002.bvh"):
        m = bandai[name]
        small = select_joints(m, presets.paper19_joints(m.joint_names))
        assert [len(c) for c in small.skeleton.channels] == [6] + [3] * 18
        out = tmp_path / f"p19_{name}"
        write_bvh(small, out)
        ref = read_pybvh(pybvh, out)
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


# ---------------------------------------------------------------------------
# bounded input: nothing is allocated from what the file only declares
# ---------------------------------------------------------------------------
def zero_channel_text(frames, body="", n_children=0):
    kids = "".join(f"JOINT c{k}\n{{\nOFFSET {k + 1} 0 0\nCHANNELS 0\n}}\n" for k in range(n_children))
    return (f"HIERARCHY\nROOT a\n{{\nOFFSET 1 2 3\nCHANNELS 0\n{kids}}}\nMOTION\nFrames: {frames}\n"
            f"Frame Time: 0.01\n{body}")


def peak_bytes(fn):
    """Peak memory numpy and Python allocate while ``fn`` runs (tracemalloc sees both)."""
    import tracemalloc

    tracemalloc.start()
    try:
        try:
            fn()
        except BVHError:
            pass
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("frames", ["100000000", "100000000000000000000"])
def test_zero_channel_frames_count_checked_before_any_allocation(tmp_path, frames):
    # 85 bytes that used to ask for 4.3 GB (1e8 frames) or escape as a bare ValueError (1e20)
    path = write_text(tmp_path, zero_channel_text(frames))
    assert path.stat().st_size < 100
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    assert info.value.line == 9  # the last line: the Frame Time line, no frame line follows
    assert f"{frames} frame lines" in info.value.expected
    assert "0 frame lines" in info.value.found
    assert peak_bytes(lambda: read_bvh(path)) < 2**20


def test_frame_count_in_float_notation_is_a_bvh_error(tmp_path):
    with pytest.raises(BVHError) as info:
        read_bvh(write_text(tmp_path, zero_channel_text("1e20")))
    assert info.value.line == 8 and "non-negative integer" in info.value.expected


def test_zero_channel_file_has_one_blank_line_per_frame(tmp_path):
    m = read_bvh(write_text(tmp_path, zero_channel_text(3, "\n\n\n", n_children=1)))
    assert m.n_frames == 3 and m.n_joints == 2
    # no channels: the pose is the rest pose in every frame
    np.testing.assert_array_equal(m.world_positions(), [[[1, 2, 3], [2, 2, 3]]] * 3)
    with pytest.raises(BVHError) as info:  # a fourth blank line is a fourth frame
        read_bvh(write_text(tmp_path, zero_channel_text(3, "\n\n\n\n", n_children=1)))
    assert info.value.line == 18 and "3 frame lines" in info.value.expected  # frames on 15-17
    with pytest.raises(BVHError) as info:  # too few
        read_bvh(write_text(tmp_path, zero_channel_text(3, "\n\n", n_children=1)))
    assert info.value.line == 16 and "3 frame lines" in info.value.expected


def test_zero_channel_garbage_frame_line_is_refused(tmp_path):
    with pytest.raises(BVHError) as info:
        read_bvh(write_text(tmp_path, zero_channel_text(3, "\n1 2 3\n\n")))
    assert info.value.line == 11
    assert "'1 2 3'" in info.value.found and "blank line" in info.value.expected


def test_zero_channel_motion_round_trips(tmp_path):
    sk = Skeleton(["a", "b"], [-1, 0], [[0, 0, 0], [0, 5, 0]], [(), ()], {1: np.array([1.0, 0, 0])})
    m = Motion(sk, 0.04, np.tile([0.0, 0, 0, 1], (4, 2, 1)), np.tile(sk.offsets, (4, 1, 1)))
    write_bvh(m, tmp_path / "z.bvh")
    back = read_bvh(tmp_path / "z.bvh")
    assert back.n_frames == 4
    np.testing.assert_array_equal(back.world_positions(), m.world_positions())


def test_joints_without_channels_cannot_ask_for_gigabytes(tmp_path):
    # 250 channel-less joints x 5000 blank frame lines: ~12 kB of file, 70 MB of motion
    path = write_text(tmp_path, zero_channel_text(5000, "\n" * 5000, n_children=249))
    need = 56 * 250 * 5000
    assert need > 64 * 2**20 > 32 * path.stat().st_size
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    assert info.value.line == 8 + 5 * 249  # the Frames: line
    assert "max_bytes" in info.value.expected and f"{need / 2**20:.1f} MiB" in info.value.found
    m = read_bvh(path, max_bytes=need)  # the cap is documented and can be raised
    assert m.n_frames == 5000 and m.n_joints == 250
    with pytest.raises(ValueError, match="max_bytes"):
        read_bvh(path, max_bytes=-1)


# ---------------------------------------------------------------------------
# parsing is linear in the joint count
# ---------------------------------------------------------------------------
def chain_bvh(n_joints, angle, n_frames=2):
    """A chain of ``n_joints`` joints, each offset (0, 1, 0) from its parent and turned by
    ``angle`` degrees about Z in every frame; the root moves to (t, 0, 0) in frame t."""
    ls = ["HIERARCHY"]
    for j in range(n_joints):
        ls += [("ROOT" if j == 0 else "JOINT") + f" j{j}", "{", "OFFSET 0 1 0",
               f"CHANNELS 6 {POS} {rot('ZXY')}" if j == 0 else f"CHANNELS 3 {rot('ZXY')}"]
    ls += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * n_joints
    ls += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.01"]
    tail = " ".join([f"{angle} 0 0"] * n_joints)
    ls += [f"{t} 0 0 {tail}" for t in range(n_frames)]
    return "\n".join(ls) + "\n"


def star_bvh(n_joints):
    ls = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", f"CHANNELS 6 {POS} {rot('ZXY')}"]
    for j in range(1, n_joints):
        ls += [f"JOINT j{j}", "{", f"OFFSET {j} 0 0", f"CHANNELS 3 {rot('ZXY')}", "}"]
    ls += ["}", "MOTION", "Frames: 1", "Frame Time: 0.01", " ".join(["0"] * (3 * n_joints + 3))]
    return "\n".join(ls) + "\n"


def test_16000_joint_chain_parses_with_exact_forward_kinematics(tmp_path):
    n, alpha = 16_000, 0.01
    m = read_bvh(write_text(tmp_path, chain_bvh(n, alpha)))
    assert m.n_joints == n and m.joint_names[-1] == f"j{n - 1}"
    np.testing.assert_array_equal(m.skeleton.parents, np.arange(n) - 1)
    # joint k's world rotation is Rz((k + 1) alpha); joint j sits at
    # sum_{k=1..j} Rz(k alpha) (0, 1, 0) = sum (-sin k alpha, cos k alpha, 0) from the root
    phi = np.radians(alpha) * np.arange(1, n)
    expected = np.zeros((n, 3))
    expected[1:, 0] = np.cumsum(-np.sin(phi))
    expected[1:, 1] = np.cumsum(np.cos(phi))
    p = m.world_positions()
    # 16,000 chained rotations each round at ~1e-16: positions of up to 16,000 agree to 1e-7
    np.testing.assert_allclose(p[0], expected, atol=1e-7, rtol=0)
    np.testing.assert_allclose(p[1], expected + [1, 0, 0], atol=1e-7, rtol=0)
    tip = expected[-1] + [-np.sin(n * np.radians(alpha)), np.cos(n * np.radians(alpha)), 0]
    np.testing.assert_allclose(m.end_site_positions()[n - 1][0], tip, atol=1e-7, rtol=0)


def test_16000_joint_star_parses(tmp_path):
    n = 16_000
    m = read_bvh(write_text(tmp_path, star_bvh(n)))
    assert m.n_joints == n
    assert m.skeleton.parents[0] == -1 and (m.skeleton.parents[1:] == 0).all()
    np.testing.assert_array_equal(m.world_positions()[0, :, 0], np.arange(n))


def python_calls(fn):
    """Python function calls (generator steps included) made while ``fn`` runs."""
    import sys

    count = [0]

    def prof(frame, event, arg):
        if event == "call":
            count[0] += 1

    sys.setprofile(prof)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return count[0]


@pytest.mark.parametrize("make", [lambda n: chain_bvh(n, 1.0), star_bvh], ids=["chain", "star"])
def test_parse_work_is_linear_in_the_joint_count(tmp_path, make):
    # the name check scanned every earlier joint: quadratic (16,000 joints took 22 s)
    small, large = write_text(tmp_path, make(1000), "s.bvh"), write_text(tmp_path, make(4000), "l.bvh")
    calls_small = python_calls(lambda: read_bvh(small))
    calls_large = python_calls(lambda: read_bvh(large))
    assert 3.8 < calls_large / calls_small < 4.2


# ---------------------------------------------------------------------------
# accepted files stay usable: finite numbers, real frame rates, exact text
# ---------------------------------------------------------------------------
HUGE_CASES = {
    "position channel near 1e308": (edit(replace={20: "1e308 0 0 90 0 0 20 0 0"}), 20, "at most 1e+100"),
    "position channel just above the cap": (edit(replace={21: "2 0 -1.1e100 90 0 0 30 0 0"}), 21, "at most 1e+100"),
    "OFFSET near 1e308": (edit(replace={8: "\t\tOFFSET 0 1e308 0"}), 8, "at most 1e+100"),
    "End Site OFFSET 1e200": (edit(replace={12: "\t\t\tOFFSET 0 -1e200 0"}), 12, "at most 1e+100"),
    "frame time 5e-324": (edit(replace={18: "Frame Time: 5e-324"}), 18, "between 1e-09 and 1e+09"),
    "negative frame time": (edit(replace={18: "Frame Time: -0.033"}), 18, "positive"),
    "frame time 1e300": (edit(replace={18: "Frame Time: 1e300"}), 18, "between 1e-09 and 1e+09"),
}


@pytest.mark.parametrize("case", list(HUGE_CASES))
def test_values_that_would_break_later_are_refused_at_their_line(tmp_path, case):
    text, line, expected = HUGE_CASES[case]
    path = write_text(tmp_path, text)
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    assert info.value.line == line and str(info.value).startswith(f"{path}:{line}: ")
    assert expected in info.value.expected


def test_largest_lengths_and_shortest_frame_time_accepted_stay_finite(tmp_path):
    text = edit(replace={8: "\t\tOFFSET 0 1e100 0", 18: "Frame Time: 1e-9", 20: "-1e100 0 0 90 0 0 20 0 0"})
    m = read_bvh(write_text(tmp_path, text))
    p = m.world_positions()
    assert np.isfinite(p).all() and np.isfinite(m.fps) and m.fps == pytest.approx(1e9)
    # Rz(90) turns Spine's (0, 1e100, 0) to (-1e100, 0, 0); the root is at -1e100 in frame 1
    np.testing.assert_allclose(p[1, 1], [-2e100, 0, 0], rtol=1e-15)
    assert np.isfinite(np.diff(p, axis=0) / m.frame_time).all()


def test_huge_angles_are_exact_rotations(tmp_path):
    import mpmath

    # 1e308 degrees is an exact binary number; its rotation is that number mod 360
    text = edit(replace={20: "1 0 0 1e308 0 0 20 0 0", 21: "2 0 0 -3.0000000000000004e17 0 0 30 0 0"})
    m = read_bvh(write_text(tmp_path, text))
    spine = m.world_positions()[:, 1] - m.world_positions()[:, 0]
    with mpmath.workdps(400):
        for t, a in ((1, 1e308), (2, -3.0000000000000004e17)):
            r = mpmath.radians(mpmath.fmod(mpmath.mpf(a), 360))
            # Rz(r) (0, 10, 0) = (-10 sin r, 10 cos r, 0)
            want = [float(-10 * mpmath.sin(r)), float(10 * mpmath.cos(r)), 0.0]
            np.testing.assert_allclose(spine[t], want, atol=1e-13)


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_utf8_byte_order_mark_is_accepted(tmp_path, newline):
    plain = read_bvh(write_text(tmp_path, BASE, "plain.bvh"))
    path = tmp_path / "bom.bvh"
    path.write_bytes(b"\xef\xbb\xbf" + BASE.replace("\n", newline).encode())
    m = read_bvh(path)
    assert m.joint_names == plain.joint_names
    np.testing.assert_array_equal(m.world_positions(), plain.world_positions())
    # and line numbers are not shifted by it
    path.write_bytes(b"\xef\xbb\xbf" + BAD_CASES["nan"][0].replace("\n", newline).encode())
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    assert info.value.line == 20


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
@pytest.mark.parametrize("line,old,new", [(6, b"Spine", b"Sp\xffine"), (2, b"Hips", b"H\xc3ips"),
                                          (20, b"1 0 0", b"1 \xe9 0")])
def test_invalid_utf8_is_refused_at_its_line(tmp_path, newline, line, old, new):
    data = bytearray(BASE.replace("\n", newline).encode())
    lines_b = bytes(data).split(newline.encode())
    lines_b[line - 1] = lines_b[line - 1].replace(old, new, 1)
    path = tmp_path / "bad.bvh"
    path.write_bytes(newline.encode().join(lines_b))
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    assert info.value.line == line
    assert "not UTF-8" in info.value.found and "UTF-8" in info.value.expected


def test_non_ascii_names_read_and_round_trip(tmp_path):
    m = read_bvh(write_text(tmp_path, BASE.replace("Spine", "Wirbelsäule_脊椎")))
    assert m.joint_names == ["Hips", "Wirbelsäule_脊椎"]
    write_bvh(m, tmp_path / "out.bvh")
    assert read_bvh(tmp_path / "out.bvh").joint_names == m.joint_names


def test_write_refuses_what_read_would_refuse(tmp_path):
    m = read_bvh(write_text(tmp_path, BASE))
    fast = Motion(m.skeleton, 1e-12, m.rotations, m.translations, m.unit)
    with pytest.raises(ValueError, match="frame_time"):
        write_bvh(fast, tmp_path / "x.bvh")
    far = Motion(m.skeleton, m.frame_time, m.rotations, m.translations * 1e100, m.unit)
    with pytest.raises(ValueError, match="at most 1e\\+100"):
        write_bvh(far, tmp_path / "x.bvh")
    sk = m.skeleton.copy()
    sk.names[1] = "bad\udcff"
    with pytest.raises(ValueError, match="UTF-8"):
        write_bvh(Motion(sk, m.frame_time, m.rotations, m.translations, m.unit), tmp_path / "x.bvh")


def test_forward_kinematics_matches_scipy_matrix_products_and_handles_unnormalised_quaternions():
    from sdtg.motion.motion import forward_kinematics

    rng = np.random.default_rng(7)
    T, J = 300, 9
    parents = np.array([-1, 0, 1, 1, 0, 4, -1, 6, 2])  # two roots, branching
    q = Rotation.random(T * J, rng=8).as_quat().reshape(T, J, 4) * rng.uniform(0.2, 5, (T, J, 1))
    t = rng.normal(0, 10, (T, J, 3))
    local = Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(T, J, 3, 3)
    R, p = np.empty_like(local), np.empty((T, J, 3))
    for j, par in enumerate(parents):  # the textbook recursion, with scipy's matrices
        if par < 0:
            R[:, j], p[:, j] = local[:, j], t[:, j]
        else:
            R[:, j] = R[:, par] @ local[:, j]
            p[:, j] = p[:, par] + np.einsum("tab,tb->ta", R[:, par], t[:, j])
    pos, world = forward_kinematics(parents, q, t, rotations_of=[8, 0, 3])
    np.testing.assert_allclose(pos, p, atol=1e-12, rtol=0)
    np.testing.assert_allclose(world, R[:, [8, 0, 3]], atol=1e-14, rtol=0)
    assert forward_kinematics(parents, q, t)[1] is None
    q[5, 1] = 0  # joint 1 has a child, so its rotation is used
    with pytest.raises(ValueError, match="zero quaternion"):
        forward_kinematics(parents, q, t)
