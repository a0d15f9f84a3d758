"""Writing a :class:`~sdtg.motion.motion.Motion` as a BVH file that reads back to it.

Each joint keeps its channel list (or one forced Euler order); lengths and angles get the
decimal places a worst-case error bound needs (:func:`write_bvh`'s Notes), so reading the
file back reproduces every world position to the requested precision.
"""
from __future__ import annotations

import math

import numpy as np

from sdtg.motion.bvh.limits import FRAME_TIME_RANGE, MAX_LENGTH
from sdtg.motion.motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton
from sdtg.motion.rotations import AXIS_INDEX, quat_to_euler


def _check_order(order):
    """``order`` (None, or a permutation of "XYZ") checked."""
    if order is None:
        return None
    if not isinstance(order, str) or sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(
            f"order must be a permutation of 'XYZ' in upper case (BVH rotations are intrinsic); got {order!r}"
        )
    return order


def _check_layout(name, chans):
    """A joint's channel list: known names, 0 or 3 distinct position and rotation channels."""
    for c in chans:
        if c not in POSITION_CHANNELS + ROTATION_CHANNELS:
            raise ValueError(f"joint {name!r} has unknown channel {c!r}; expected one of "
                             f"{POSITION_CHANNELS + ROTATION_CHANNELS}")
    n_pos = sum(c in POSITION_CHANNELS for c in chans)
    n_rot = sum(c in ROTATION_CHANNELS for c in chans)
    if n_pos not in (0, 3) or n_rot not in (0, 3) or len(set(chans)) != len(chans):
        raise ValueError(f"joint {name!r} has channels {chans}; expected 0 or 3 distinct position "
                         "channels and 0 or 3 distinct rotation channels")


def _depth_first(parents: np.ndarray) -> list[int]:
    """Joint indices in depth-first order from the one root, children in index order."""
    roots = np.flatnonzero(parents == -1)
    if len(roots) != 1:
        raise ValueError(f"a BVH file has exactly one ROOT; this skeleton has {len(roots)} root joints")
    children = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    order, stack = [], [int(roots[0])]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    return order


def _decimals(motion: Motion, precision: int) -> tuple[int, int]:
    """Decimal places (lengths, angles) that keep every world position within
    ``10**-precision`` of the motion's; the bound is derived in :func:`write_bvh`'s Notes."""
    sk = motion.skeleton
    depth = np.ones(sk.n_joints, dtype=int)
    for j, p in enumerate(sk.parents):
        if p >= 0:
            depth[j] = depth[p] + 1
    max_depth = int(depth.max(initial=1)) + (1 if sk.end_sites else 0)
    tr = motion.translations[:, 1:] if motion.n_frames else sk.offsets[None, 1:]
    lever = float(np.linalg.norm(tr, axis=-1).max(axis=0, initial=0.0).sum())
    lever += float(sum(np.linalg.norm(v) for v in sk.end_sites.values()))
    lengths = precision + math.ceil(math.log10(math.sqrt(3) * max_depth))
    angles = precision + max(0, math.ceil(math.log10(max(3 * max_depth * lever * math.pi / 180, 1.0))))
    return min(lengths, 15), min(angles, 15)


def write_bvh(motion: Motion, path, *, order: str | None = None, precision: int = 6) -> None:
    """Write a motion as a BVH file.

    Parameters
    ----------
    motion : Motion
        The motion. It must have exactly one root joint.
    path : str or os.PathLike
        Destination (overwritten).
    order : str, optional
        Intrinsic Euler order such as ``"ZXY"`` forced on every joint: each joint then
        gets three rotation channels in that order, after its position channels (if it
        has any). By default each joint keeps its own channel list from
        ``motion.skeleton.channels``, in its order.
    precision : int, default 6
        Reading the file back reproduces every world joint and End Site position to
        within ``10**-precision`` of the motion's unit. Lengths and angles get the
        decimal places a worst-case error bound needs for this skeleton (Notes): about
        ``precision + 2`` for lengths and ``precision + 3`` for angles in degrees on a
        human skeleton in cm.

    Raises
    ------
    ValueError
        ``order`` is not a permutation of ``"XYZ"``; a joint without rotation channels
        has a non-identity rotation; a joint without position channels has a
        translation that departs from its OFFSET by more than ``10**-precision``
        (writing would lose it: give that joint position channels); the skeleton has
        more than one root; anything :func:`read_bvh` would refuse: a frame time outside
        :data:`FRAME_TIME_RANGE`, a length beyond :data:`MAX_LENGTH`, a name UTF-8
        cannot encode.

    Notes
    -----
    The error bound: half of ``10**-precision`` goes to lengths, half to angles. A world
    position sums at most ``depth`` rotated translations (``depth`` = joints on the longest
    root-to-End-Site chain), each component rounded by at most ``0.5 * 10**-l``, so
    ``l = precision + ceil(log10(sqrt(3) * depth))``. A joint's three rounded angles turn
    it by at most ``1.5 * 10**-a`` degrees, which moves a descendant by at most that
    angle (in radians) times the lever arm, itself at most the summed bone lengths ``L``:
    ``a = precision + ceil(log10(3 * depth * L * pi / 180))``. Euler angles come from
    :func:`~sdtg.motion.rotations.quat_to_euler`, which stays exact at gimbal lock. A joint without position
    channels is written with its OFFSET, and any departure of its translation from that
    (allowed up to ``10**-precision``) adds to the error; motions read from BVH have none.

    Joints are written depth-first (children in index order), which is their order in
    ``motion`` whenever that order is already depth-first (always true for a motion
    read from a BVH file). ``Frame Time`` is written with ``repr`` so it reads back
    exactly.
    """
    order = _check_order(order)
    if int(precision) != precision or precision < 0:
        raise ValueError(f"precision must be a non-negative integer; got {precision!r}")
    precision = int(precision)
    sk = motion.skeleton
    T = motion.n_frames
    dfs = _depth_first(sk.parents)

    layout = []
    for j, name in enumerate(sk.names):
        if not name or " ".join(name.split()) != name or name.endswith("{"):
            raise ValueError(f"joint name {name!r} cannot be written to BVH: expected a non-empty "
                             "name without leading, trailing or repeated whitespace")
        try:
            name.encode("utf-8")
        except UnicodeEncodeError:
            raise ValueError(f"joint name {name!r} cannot be written to BVH: expected text that "
                             "UTF-8 can encode") from None
        chans = tuple(sk.channels[j])
        _check_layout(name, chans)
        if order is not None:
            pos = POSITION_CHANNELS if any(c in POSITION_CHANNELS for c in chans) else ()
            chans = pos + tuple(a + "rotation" for a in order)
        layout.append(chans)

    lo, hi = FRAME_TIME_RANGE
    if not lo <= float(motion.frame_time) <= hi:
        raise ValueError(f"frame_time {motion.frame_time!r} cannot be written to BVH: expected "
                         f"between {lo:g} and {hi:g} seconds (what read_bvh accepts)")
    for what, arr in (("offsets", sk.offsets), ("translations", motion.translations),
                      ("End Site offsets", np.array(list(sk.end_sites.values())).reshape(-1, 3))):
        if arr.size and not np.abs(arr).max() <= MAX_LENGTH:
            raise ValueError(f"{what} reach {np.abs(arr).max():g} {motion.unit}: expected finite lengths of "
                             f"magnitude at most {MAX_LENGTH:g} (what read_bvh accepts)")

    tol = 10.0 ** -precision
    for j, chans in enumerate(layout):
        if not any(c in POSITION_CHANNELS for c in chans) and T:
            dev = float(np.abs(motion.translations[:, j] - sk.offsets[j]).max())
            if dev > tol:
                raise ValueError(
                    f"joint {sk.names[j]!r} has no position channels but its translation departs "
                    f"from its OFFSET by up to {dev:.3g} {motion.unit} (> {tol:g}); give it position "
                    "channels in skeleton.channels"
                )
        if not any(c in ROTATION_CHANNELS for c in chans) and T:
            q = motion.rotations[:, j]
            angle = 2 * np.arctan2(np.linalg.norm(q[:, :3], axis=-1), np.abs(q[:, 3]))
            if float(angle.max()) > 1e-9:
                raise ValueError(
                    f"joint {sk.names[j]!r} has no rotation channels but rotates by up to "
                    f"{np.degrees(angle.max()):.3g} degrees; pass order= or give it rotation channels"
                )

    len_dec, ang_dec = _decimals(motion, precision)
    header = _hierarchy_lines(sk, dfs, layout, len_dec)
    header += ["MOTION", f"Frames: {T}", f"Frame Time: {float(motion.frame_time)!r}"]
    values, row_format = _frame_table(motion, dfs, layout, len_dec, ang_dec)
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write("\n".join(header) + "\n")
        if T and values.shape[1]:
            f.write("\n".join(row_format % tuple(r) for r in values.tolist()))
            f.write("\n")
        elif T:
            f.write("\n" * T)  # no channels at all: one empty line per frame


def _hierarchy_lines(sk: Skeleton, dfs: list[int], layout, len_dec: int) -> list[str]:
    """The HIERARCHY section, joints in depth-first order ``dfs``, tab-indented."""
    out = ["HIERARCHY"]
    depth_of: dict[int, int] = {}
    open_joints: list[int] = []  # the chain from the root to the current joint

    def close_until(depth):
        while len(open_joints) > depth:
            j = open_joints.pop()
            ind = "\t" * len(open_joints)
            if j in sk.end_sites:
                out.extend([f"{ind}\tEnd Site", f"{ind}\t{{",
                            f"{ind}\t\tOFFSET {_fmt_vec(sk.end_sites[j], len_dec)}", f"{ind}\t}}"])
            out.append(f"{ind}}}")

    for j in dfs:
        p = sk.parents[j]
        d = depth_of[j] = 0 if p < 0 else depth_of[p] + 1
        close_until(d)
        ind = "\t" * d
        out.append(f"{ind}{'ROOT' if d == 0 else 'JOINT'} {sk.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {_fmt_vec(sk.offsets[j], len_dec)}")
        out.append(f"{ind}\tCHANNELS {len(layout[j])}" + "".join(" " + c for c in layout[j]))
        open_joints.append(j)
    close_until(0)
    return out


def _frame_table(motion: Motion, dfs: list[int], layout, len_dec: int, ang_dec: int):
    """Frame values (T, C) in file column order, and a printf row format for them."""
    T = motion.n_frames
    by_order: dict[str, list[int]] = {}
    for j in dfs:
        rot_order = "".join(c[0] for c in layout[j] if c in ROTATION_CHANNELS)
        if rot_order:
            by_order.setdefault(rot_order, []).append(j)
    euler: dict[int, np.ndarray] = {}
    for rot_order, js in by_order.items():  # one conversion per distinct order
        e = quat_to_euler(rot_order, motion.rotations[:, js].reshape(-1, 4)) if T else np.zeros((0, 3))
        e = e.reshape(T, len(js), 3)
        for k, j in enumerate(js):
            euler[j] = e[:, k]
    columns, fmts = [], []
    for j in dfs:
        rot_order = "".join(c[0] for c in layout[j] if c in ROTATION_CHANNELS)
        for c in layout[j]:
            if c in POSITION_CHANNELS:
                columns.append(motion.translations[:, j, AXIS_INDEX[c[0]]])
                fmts.append(f"%.{len_dec}f")
            else:
                columns.append(euler[j][:, rot_order.index(c[0])])
                fmts.append(f"%.{ang_dec}f")
    values = np.column_stack(columns) if columns else np.zeros((T, 0))
    return values, " ".join(fmts)


def _fmt_vec(v, decimals):
    """A vector's components, space-separated, with ``decimals`` places."""
    return " ".join(f"{float(x):.{decimals}f}" for x in v)
