"""Reading a BVH file into a :class:`~sdtg.motion.motion.Motion`.

The text (strict UTF-8, any line ending), its HIERARCHY (:mod:`~sdtg.motion.bvh.hierarchy`)
and MOTION (:mod:`~sdtg.motion.bvh.frames`) sections, then the frame values turned into
local rotations and translations (:func:`_channels_to_local`, the Euler maths in
:mod:`sdtg.motion.rotations`).
"""
from __future__ import annotations

import numpy as np

from sdtg.motion.bvh.errors import BVHError
from sdtg.motion.bvh.frames import parse_frames, parse_motion_header
from sdtg.motion.bvh.hierarchy import HierarchyParser
from sdtg.motion.motion import POSITION_CHANNELS, Motion, Skeleton, metres_per_unit
from sdtg.motion.rotations import AXIS_INDEX, euler_quaternion_components, half_angle_cos_sin

#: A :class:`Motion` stores 7 float64 per joint and frame (quaternion + translation).
_BYTES_PER_JOINT_FRAME = 56
#: Default memory cap of a read motion's arrays: this many bytes per byte of the file,
#: but never below ``_MEMORY_FLOOR`` (joints without channels cost memory per frame with
#: no data behind them; see :func:`read_bvh`'s ``max_bytes``).
_MEMORY_PER_FILE_BYTE = 32
_MEMORY_FLOOR = 64 * 2**20
_BOM = b"\xef\xbb\xbf"


def _read_text(path) -> tuple[str, int]:
    """The file as text with '\n' line ends, and its size in bytes.

    UTF-8 strictly (a byte-order mark is skipped): a name with bytes that are not UTF-8
    is an error at its line, not a name silently changed. CRLF and CR become '\n', as
    universal newlines would make them.
    """
    with open(path, "rb") as f:
        raw = f.read()
    size = len(raw)
    if raw.startswith(_BOM):
        raw = raw[len(_BOM):]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        prefix = raw[: err.start].decode("utf-8")
        line = prefix.count("\n") + prefix.count("\r") - prefix.count("\r\n") + 1
        raise BVHError(path, line, f"found bytes {raw[err.start:err.start + 4]!r} that are not UTF-8 "
                       f"({err.reason})", "UTF-8 text") from None
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text, size


def _memory_limit(max_bytes, file_size: int) -> int:
    """``max_bytes``, or the default cap for a file of ``file_size`` bytes."""
    if max_bytes is None:
        return max(_MEMORY_FLOOR, _MEMORY_PER_FILE_BYTE * file_size)
    return max_bytes


def read_bvh(path, *, unit: str | float = "cm", max_bytes: int | None = None) -> Motion:
    """Read a BVH file into a :class:`~sdtg.motion.motion.Motion`.

    Parameters
    ----------
    path : str or os.PathLike
        The BVH file.
    unit : str or float, default "cm"
        Length unit of the file's OFFSETs and position channels (BVH does not record it):
        one of ``"m"``, ``"cm"``, ``"mm"``, ``"in"``, or metres per file unit (a number).
        :func:`sdtg.motion.skeleton.guess_unit` can infer it from the skeleton's size.
    max_bytes : int, optional
        Cap on the memory of the returned motion's arrays (56 bytes per joint and frame).
        By default 32 bytes per byte of the file, and at least 64 MiB: a file whose
        joints all have channels always fits (each joint and frame needs at least 6
        bytes of text), but joints without channels cost memory in every frame with no
        data behind them, so a small hostile file could otherwise ask for gigabytes.

    Returns
    -------
    Motion
        Joints in file (depth-first) order. ``rotations[t, j]`` is the joint's local
        rotation from its Euler channels (identity for a joint without rotation
        channels); ``translations[t, j]`` is its position channels where it has them,
        else its OFFSET, in every frame. ``skeleton.channels`` keeps each joint's channel
        list in file order, so :func:`write_bvh` can write the same layout back.

    Raises
    ------
    BVHError
        The file is empty, truncated, malformed or not UTF-8: the error names the file,
        the 1-based line and what was found and expected there. A too-short MOTION block
        (fewer frame lines than ``Frames:`` declares) is reported at the file's last
        non-blank line; a surplus at the first frame line beyond the declared count. A
        skeleton without any channels has one blank line per frame, counted the same way.
        Lengths (OFFSET, End Site, position channels) must be finite and of magnitude at
        most :data:`MAX_LENGTH`, angles finite, ``Frame Time`` within
        :data:`FRAME_TIME_RANGE`, and the motion within ``max_bytes`` (reported at the
        ``Frames:`` line).
    ValueError
        ``unit`` is not a known unit, or ``max_bytes`` is not a non-negative integer.

    Notes
    -----
    A UTF-8 byte-order mark at the start is skipped. Parsing is linear in the size of
    the file (the joint count included).
    """
    metres_per_unit(unit)           # a known name or a positive number, else ValueError
    if max_bytes is not None and (isinstance(max_bytes, bool) or not isinstance(max_bytes, (int, np.integer))
                                  or max_bytes < 0):
        raise ValueError(f"max_bytes must be None or a non-negative integer; got {max_bytes!r}")
    text, file_size = _read_text(path)
    lines = text.split("\n")

    parser = HierarchyParser(path, lines)
    joints, motion_index = parser.parse()
    last_line = parser.last_line()
    n_frames, frame_time, frames_line, data_start = parse_motion_header(path, lines, motion_index + 1, last_line)

    values = parse_frames(path, lines[data_start:], data_start + 1, joints, n_frames, frames_line, last_line)
    need = _BYTES_PER_JOINT_FRAME * len(values) * len(joints)
    limit = _memory_limit(max_bytes, file_size)
    if need > limit:
        raise BVHError(path, frames_line, f"found {len(values)} frames of {len(joints)} joints, which need "
                       f"{need / 2**20:.1f} MiB in memory",
                       f"at most {limit / 2**20:.1f} MiB (by default {_MEMORY_PER_FILE_BYTE} bytes per byte "
                       f"of the file, at least {_MEMORY_FLOOR // 2**20} MiB; read_bvh(..., max_bytes=) "
                       "allows more)")
    skeleton = Skeleton(
        names=[j.name for j in joints],
        parents=[j.parent for j in joints],
        offsets=np.array([j.offset for j in joints]).reshape(-1, 3),
        channels=[j.channels for j in joints],
        end_sites={k: j.end_site for k, j in enumerate(joints) if j.end_site is not None},
    )
    rotations, translations = _channels_to_local(skeleton, values)
    return Motion(skeleton, frame_time, rotations, translations, unit)


def _channel_columns(channels_per_joint):
    """For each joint, a dict channel name -> column index in a frame line."""
    cols, k = [], 0
    for chans in channels_per_joint:
        cols.append({c: k + i for i, c in enumerate(chans)})
        k += len(chans)
    return cols


#: Frames x joints per block of the Euler conversion: a block's arrays stay in cache.
_BLOCK_ELEMENTS = 2**16


def _column_selector(columns: list[int]):
    """A slice when the columns are evenly spaced (a view, no gather), else the list."""
    if len(columns) > 1:
        step = columns[1] - columns[0]
        if step > 0 and all(b - a == step for a, b in zip(columns, columns[1:])):
            return slice(columns[0], columns[-1] + 1, step)
    return columns


def _channels_to_local(skeleton: Skeleton, values: np.ndarray):
    """Frame values (T, C) -> local quaternions (T, J, 4) and translations (T, J, 3)."""
    T, J = values.shape[0], skeleton.n_joints
    cols = _channel_columns(skeleton.channels)

    translations = np.broadcast_to(skeleton.offsets, (T, J, 3)).copy()
    pos_joint, pos_axis, pos_col = [], [], []
    for j, jc in enumerate(cols):
        for c, k in jc.items():
            if c in POSITION_CHANNELS:
                pos_joint.append(j)
                pos_axis.append(AXIS_INDEX[c[0]])
                pos_col.append(k)
    if pos_col:
        translations[:, pos_joint, pos_axis] = values[:, pos_col]

    rotations = np.zeros((T, J, 4))
    by_order: dict[str, list[int]] = {}
    for j in range(J):
        order = skeleton.rotation_order(j)
        if order:
            by_order.setdefault(order, []).append(j)
    rotations[:, [j for j in range(J) if not skeleton.rotation_order(j)], 3] = 1.0
    groups = []
    for order, js in by_order.items():
        where = slice(None) if len(js) == J else _column_selector(js)
        # each axis's angle columns of these joints, in the joints' order
        groups.append((order, where, [_column_selector([cols[j][a + "rotation"] for j in js]) for a in order]))
    if not groups:
        return rotations, translations
    # in blocks of frames that stay in cache; each axis's half-angle cosines and sines
    # come out contiguous, on which the products run fastest
    block = max(1, _BLOCK_ELEMENTS // max(J, 1))
    for t0 in range(0, T, block):
        t1 = min(T, t0 + block)
        v = values[t0:t1]
        for order, where, selectors in groups:
            halves = [half_angle_cos_sin(v[:, sel]) for sel in selectors]
            for k, comp in enumerate(euler_quaternion_components(order, halves)):
                rotations[t0:t1, where, k] = comp
    return rotations, translations
