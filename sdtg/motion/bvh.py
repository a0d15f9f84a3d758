"""Reading and writing BVH (Biovision Hierarchy) motion capture files.

The reader accepts the variations met in practice (DESIGN section 3): any Euler channel
order per joint, 0, 3 or 6 channels on any joint, position channels anywhere in the
channel list (they replace that joint's OFFSET, frame by frame), ``End Site`` blocks,
CRLF or CR line endings, tabs and runs of spaces, keywords in any letter case, and angles
in any range (``[0, 360)`` included): angles go straight to rotations, never averaged.

A BVH rotation channel list such as ``Zrotation Xrotation Yrotation`` is an *intrinsic*
rotation ``R = Rz(z) @ Rx(x) @ Ry(y)``, i.e. scipy's ``Rotation.from_euler("ZXY", [z, x, y],
degrees=True)``; a child's world position is ``p_parent + R_parent_world @ t_child``.

Bad input raises :class:`BVHError`, which names the file, the 1-based line and what was
found and expected. The MOTION block is parsed by numpy in one call; only when that fails
does a line-by-line pass run to find and name the offending line.
"""
from __future__ import annotations

import math
import os
import re

import numpy as np
from scipy.spatial.transform import Rotation

from sdtg.motion.motion import (
    POSITION_CHANNELS,
    ROTATION_CHANNELS,
    Motion,
    Skeleton,
    metres_per_unit,
)

__all__ = ["BVHError", "FRAME_TIME_RANGE", "MAX_LENGTH", "read_bvh", "write_bvh"]

#: Channel names accepted in any letter case, mapped to their canonical spelling.
_CANONICAL_CHANNEL = {c.lower(): c for c in POSITION_CHANNELS + ROTATION_CHANNELS}
_AXIS = {"X": 0, "Y": 1, "Z": 2}
_FRAMES_RE = re.compile(r"^\s*frames\s*:\s*(\S*)\s*$", re.IGNORECASE)
_FRAME_TIME_RE = re.compile(r"^\s*frame\s+time\s*:\s*(\S*)\s*$", re.IGNORECASE)

#: Largest magnitude accepted for a length (OFFSET, End Site, position channel). Far beyond
#: any physical length in any unit, and small enough that world positions (a sum over at
#: most a few million bones), their squares and their frame differences stay finite.
MAX_LENGTH = 1e100
#: Accepted ``Frame Time`` range in seconds: 1 ns to ~32 years per frame, so that the frame
#: rate, durations and velocities are finite numbers.
FRAME_TIME_RANGE = (1e-9, 1e9)
#: A :class:`Motion` stores 7 float64 per joint and frame (quaternion + translation).
_BYTES_PER_JOINT_FRAME = 56
#: Default memory cap of a read motion's arrays: this many bytes per byte of the file,
#: but never below ``_MEMORY_FLOOR`` (joints without channels cost memory per frame with
#: no data behind them; see :func:`read_bvh`'s ``max_bytes``).
_MEMORY_PER_FILE_BYTE = 32
_MEMORY_FLOOR = 64 * 2**20
_BOM = b"\xef\xbb\xbf"


class BVHError(ValueError):
    """A BVH file that cannot be read.

    The message reads ``"<path>:<line>: <what was found>; expected <what>"``.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    line : int or None
        1-based line number of the problem (``None`` when no line applies).
    found : str
        What the reader found.
    expected : str
        What it expected there.

    Attributes
    ----------
    path : str
    line : int or None
    found : str
    expected : str
    """

    def __init__(self, path, line, found, expected):
        self.path = os.fspath(path)
        self.line = None if line is None else int(line)
        self.found = found
        self.expected = expected
        where = self.path if self.line is None else f"{self.path}:{self.line}"
        super().__init__(f"{where}: {found}; expected {expected}")

    def __reduce__(self):  # keep the attributes across pickling (multiprocessing)
        return type(self), (self.path, self.line, self.found, self.expected)


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------
class _Joint:
    """A joint while the hierarchy is being parsed."""

    __slots__ = ("name", "parent", "line", "index", "offset", "channels", "end_site", "closed")

    def __init__(self, name, parent, line):
        self.name = name
        self.parent = parent
        self.line = line
        self.index = -1  # position in file order, set when its block opens
        self.offset = None
        self.channels = None
        self.end_site = None
        self.closed = False


def _show(text: str, limit: int = 60) -> str:
    """A line's content, quoted and shortened, for an error message."""
    text = " ".join(text.split())
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


class _HierarchyParser:
    """Line-driven parser of the HIERARCHY section (small: a Python loop is fine)."""

    def __init__(self, path, lines):
        self.path = path
        self.lines = lines
        self.joints: list[_Joint] = []
        self.names: set[str] = set()  # for the unique-name check in O(1) (a scan made parsing quadratic)
        # open blocks, innermost last: ("joint", joint) or ("end", owning joint)
        self.stack: list[tuple[str, _Joint]] = []
        # a ROOT/JOINT/End Site line seen, its '{' not yet: (kind, joint, line)
        self.pending: tuple[str, _Joint, int] | None = None
        self.end_offset_seen = False

    def error(self, line, found, expected):
        return BVHError(self.path, line, found, expected)

    def last_line(self) -> int:
        """Number of the last non-blank line (1 for an empty file)."""
        for i in range(len(self.lines) - 1, -1, -1):
            if self.lines[i].strip():
                return i + 1
        return 1

    def _open_description(self) -> str:
        kind, joint = self.stack[-1]
        if kind == "end":
            return f"the End Site of joint {joint.name!r}"
        return f"joint {joint.name!r} (opened on line {joint.line})"

    def parse(self) -> tuple[list[_Joint], int]:
        """Parse up to the MOTION line; return the joints and MOTION's 0-based line index."""
        seen_header = False
        for i, raw in enumerate(self.lines):
            toks = raw.split()
            if not toks:
                continue
            ln = i + 1
            key = toks[0].upper()
            if not seen_header:
                if key != "HIERARCHY" or len(toks) != 1:
                    raise self.error(ln, f"found {_show(raw)}", "'HIERARCHY' as the first line")
                seen_header = True
                continue
            if key == "MOTION":
                self._check_complete(ln, "found 'MOTION'")
                return self.joints, i
            self._line(ln, raw, toks, key)
        if not seen_header:
            raise self.error(1, "found an empty file", "'HIERARCHY' as the first line")
        self._check_complete(self.last_line(), "found the end of the file")
        raise self.error(self.last_line(), "found the end of the file after the hierarchy",
                         "'MOTION' followed by 'Frames:' and 'Frame Time:'")

    def _check_complete(self, ln, found):
        if self.pending is not None:
            kind, joint, pline = self.pending
            what = "End Site" if kind == "end" else f"joint {joint.name!r}"
            raise self.error(ln, f"{found} while the {what} declared on line {pline} has no block",
                             "'{'")
        if self.stack:
            raise self.error(ln, f"{found} while {self._open_description()} is still open "
                             "(unbalanced braces)", "'}'")
        if not self.joints:
            raise self.error(ln, found, "'ROOT <name>'")

    def _name(self, ln, raw, toks):
        parts = toks[1:-1] if toks[-1] == "{" else toks[1:]
        if not parts:
            raise self.error(ln, f"found {_show(raw)} without a name", f"'{toks[0]} <name>'")
        return " ".join(parts)

    def _line(self, ln, raw, toks, key):
        if self.pending is not None:
            if toks == ["{"]:
                self._open()
                return
            kind, joint, pline = self.pending
            what = "End Site" if kind == "end" else f"{joint.name!r}"
            raise self.error(ln, f"found {_show(raw)}", f"'{{' opening the {what} block declared on line {pline}")
        if not self.stack:
            if key == "ROOT" and not self.joints:
                self.pending = ("joint", _Joint(self._name(ln, raw, toks), -1, ln), ln)
                if toks[-1] == "{" and len(toks) > 2:
                    self._open()
                return
            if key == "}":
                raise self.error(ln, "found '}' with no open block (unbalanced braces)",
                                 "'MOTION'" if self.joints else "'ROOT <name>'")
            if self.joints:
                raise self.error(ln, f"found {_show(raw)} after the ROOT block closed", "'MOTION'")
            raise self.error(ln, f"found {_show(raw)}", "'ROOT <name>'")

        kind, joint = self.stack[-1]
        if kind == "end":
            if key == "OFFSET":
                if self.end_offset_seen:
                    raise self.error(ln, "found a second OFFSET in an End Site", "'}'")
                joint.end_site = self._offset(ln, raw, toks)
                self.end_offset_seen = True
            elif key == "}":
                if not self.end_offset_seen:
                    raise self.error(ln, "found '}' closing an End Site without OFFSET", "'OFFSET x y z'")
                self.stack.pop()
            else:
                raise self.error(ln, f"found {_show(raw)} in the End Site of {joint.name!r}",
                                 "'OFFSET x y z' or '}'")
            return

        if key == "OFFSET":
            if joint.offset is not None:
                raise self.error(ln, f"found a second OFFSET for joint {joint.name!r}", "one OFFSET per joint")
            joint.offset = self._offset(ln, raw, toks)
        elif key == "CHANNELS":
            if joint.channels is not None:
                raise self.error(ln, f"found a second CHANNELS line for joint {joint.name!r}",
                                 "one CHANNELS line per joint")
            joint.channels = self._channels(ln, toks)
        elif key in ("JOINT", "END", "}"):
            missing = [w for w, v in (("OFFSET", joint.offset), ("CHANNELS", joint.channels)) if v is None]
            if missing:
                raise self.error(ln, f"found {_show(raw)} before joint {joint.name!r} has "
                                 f"{' and '.join(missing)}", f"'{missing[0]} ...' first")
            if key == "}":
                joint.closed = True
                self.stack.pop()
            elif key == "JOINT":
                parent = joint.index
                self.pending = ("joint", _Joint(self._name(ln, raw, toks), parent, ln), ln)
                if toks[-1] == "{" and len(toks) > 2:
                    self._open()
            else:
                if len(toks) < 2 or toks[1].upper() != "SITE":
                    raise self.error(ln, f"found {_show(raw)}", "'End Site'")
                if joint.end_site is not None:
                    raise self.error(ln, f"found a second End Site under joint {joint.name!r}",
                                     "at most one End Site per joint")
                self.pending = ("end", joint, ln)
                if toks[-1] == "{":
                    self._open()
        else:
            raise self.error(ln, f"found {_show(raw)} in joint {joint.name!r}",
                             "OFFSET, CHANNELS, JOINT, End Site or '}'")

    def _open(self):
        kind, joint, _ = self.pending
        self.pending = None
        if kind == "end":
            self.end_offset_seen = False
            self.stack.append(("end", joint))
            return
        if joint.name in self.names:
            raise self.error(joint.line, f"found a second joint named {joint.name!r}", "unique joint names")
        self.names.add(joint.name)
        joint.index = len(self.joints)
        self.joints.append(joint)
        self.stack.append(("joint", joint))

    def _offset(self, ln, raw, toks):
        try:
            values = [float(t) for t in toks[1:]]
        except ValueError:
            values = None
        if values is None or len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise self.error(ln, f"found {_show(raw)}", "'OFFSET x y z' with three finite numbers")
        if max(abs(v) for v in values) > MAX_LENGTH:
            raise self.error(ln, f"found {_show(raw)}",
                             f"'OFFSET x y z' with three finite numbers of magnitude at most {MAX_LENGTH:g}")
        return np.array(values)

    def _channels(self, ln, toks):
        try:
            count = int(toks[1])
        except (IndexError, ValueError):
            raise self.error(ln, f"found {_show(' '.join(toks))}",
                             "'CHANNELS <count> <names...>' with an integer count") from None
        names = toks[2:]
        if count != len(names):
            raise self.error(ln, f"found CHANNELS declaring {count} channels but naming {len(names)}",
                             f"{count} channel names")
        canonical = []
        for name in names:
            c = _CANONICAL_CHANNEL.get(name.lower())
            if c is None:
                raise self.error(ln, f"found unknown channel name {name!r}",
                                 f"one of {', '.join(POSITION_CHANNELS + ROTATION_CHANNELS)}")
            if c in canonical:
                raise self.error(ln, f"found channel {c} twice", "each channel at most once")
            canonical.append(c)
        n_pos = sum(c in POSITION_CHANNELS for c in canonical)
        n_rot = len(canonical) - n_pos
        if n_pos not in (0, 3) or n_rot not in (0, 3):
            raise self.error(ln, f"found {n_pos} position and {n_rot} rotation channels",
                             "0 or 3 position channels and 0 or 3 rotation channels")
        return tuple(canonical)


def _parse_header(path, lines, start, last_line):
    """Parse 'Frames:' and 'Frame Time:' after MOTION; return (frames, frame_time, data start)."""
    found = []
    i = start
    for label, pattern in (("'Frames: <count>'", _FRAMES_RE), ("'Frame Time: <seconds>'", _FRAME_TIME_RE)):
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i == len(lines):
            raise BVHError(path, last_line, "found the end of the file", label)
        m = pattern.match(lines[i])
        if m is None:
            raise BVHError(path, i + 1, f"found {_show(lines[i])}", label)
        found.append((m.group(1), i + 1))
        i += 1
    (frames_text, frames_line), (time_text, time_line) = found
    try:
        n_frames = int(frames_text)
    except ValueError:
        n_frames = -1
    if n_frames < 0:
        raise BVHError(path, frames_line, f"found frame count {frames_text!r}",
                       "a non-negative integer")
    try:
        frame_time = float(time_text)
    except ValueError:
        frame_time = float("nan")
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise BVHError(path, time_line, f"found frame time {time_text!r}", "a positive number of seconds")
    lo, hi = FRAME_TIME_RANGE
    if not lo <= frame_time <= hi:
        raise BVHError(path, time_line, f"found frame time {time_text!r}",
                       f"a positive number of seconds between {lo:g} and {hi:g}")
    return n_frames, frame_time, frames_line, i


def _diagnose_rows(path, data, first_line, n_cols, describe):
    """Slow line-by-line parse of the frame lines; raise at the first bad one.

    Returns the values when every line is fine (numpy may reject spellings that
    Python's ``float`` accepts, such as ``1_0``).
    """
    rows = []
    for k, raw in enumerate(data):
        toks = raw.split()
        if not toks:
            continue
        ln = first_line + k
        if len(toks) != n_cols:
            raise BVHError(path, ln, f"found {len(toks)} values on frame line {len(rows) + 1}",
                           f"{n_cols} values, one per channel ({describe})")
        try:
            rows.append([float(t) for t in toks])
        except ValueError:
            bad = next(c for c, t in enumerate(toks) if not _is_float(t))
            raise BVHError(path, ln, f"found non-numeric value {toks[bad]!r} in column {bad + 1}",
                           "a number") from None
    return np.array(rows, dtype=float).reshape(len(rows), n_cols)


def _is_float(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def _nonblank_line_numbers(data, first_line):
    return [first_line + k for k, raw in enumerate(data) if raw.strip()]


def _blank_frames(path, data, first_line, n_frames, frames_line):
    """Frames of a skeleton without channels: one blank line per frame (as :func:`write_bvh`
    writes them), counted against ``Frames:`` like any other frame lines."""
    # the newline that ends the last line starts no line of its own
    n = len(data) - (1 if data and data[-1] == "" else 0)
    bad = next((k for k in range(n) if data[k].strip()), None)
    if bad is not None:
        raise BVHError(path, first_line + bad, f"found {_show(data[bad])} on frame line {bad + 1} of a "
                       "skeleton without channels", "a blank line per frame (there are no values)")
    if n > n_frames:
        raise BVHError(path, first_line + n_frames, f"found frame line {n_frames + 1} but 'Frames:' on line "
                       f"{frames_line} declares {n_frames} frames",
                       f"{n_frames} frame lines (blank: the skeleton has no channels)")
    if n < n_frames:
        raise BVHError(path, first_line + n - 1, f"found the end of the file after {n} frame lines",
                       f"{n_frames} frame lines, as 'Frames:' on line {frames_line} declares "
                       "(blank: the skeleton has no channels)")
    return np.zeros((n, 0))


def _parse_frames(path, data, first_line, joints, n_frames, frames_line, last_line):
    """The frame lines as an array (n_frames, n_channels), validated.

    numpy parses the whole block in one call; only if that fails (or gives the wrong
    width) does :func:`_diagnose_rows` walk the lines to name the bad one. Nothing is
    allocated from ``Frames:`` itself: the array holds what the file holds, and the
    declared count is checked against it.
    """
    col_joint = [j for j, joint in enumerate(joints) for _ in joint.channels]
    col_channel = [c for joint in joints for c in joint.channels]
    n_cols = len(col_channel)
    if n_cols == 0:
        return _blank_frames(path, data, first_line, n_frames, frames_line)
    values = None
    if any(raw.strip() for raw in data):
        try:
            values = np.loadtxt(data, dtype=float, comments=None, ndmin=2)
        except ValueError:
            pass
        if values is None or values.shape[1] != n_cols:
            describe = f"{len(joints)} joints, {n_cols} channels"
            values = _diagnose_rows(path, data, first_line, n_cols, describe)
    else:
        values = np.zeros((0, n_cols))

    finite = np.isfinite(values)
    if not finite.all():
        row, col = np.argwhere(~finite)[0]
        ln = _nonblank_line_numbers(data, first_line)[row]
        raise BVHError(path, ln, f"found {float(values[row, col])!r} for joint "
                       f"{joints[col_joint[col]].name!r} channel {col_channel[col]}", "a finite number")
    pos_cols = [k for k, c in enumerate(col_channel) if c in POSITION_CHANNELS]
    if pos_cols:
        big = np.abs(values[:, pos_cols]) > MAX_LENGTH
        if big.any():
            row, k = np.argwhere(big)[0]
            col = pos_cols[k]
            ln = _nonblank_line_numbers(data, first_line)[row]
            raise BVHError(path, ln, f"found {float(values[row, col])!r} for joint "
                           f"{joints[col_joint[col]].name!r} channel {col_channel[col]}",
                           f"a length of magnitude at most {MAX_LENGTH:g}")
    if len(values) > n_frames:
        ln = _nonblank_line_numbers(data, first_line)[n_frames]
        raise BVHError(path, ln, f"found frame line {n_frames + 1} but 'Frames:' on line "
                       f"{frames_line} declares {n_frames} frames", f"{n_frames} frame lines")
    if len(values) < n_frames:
        raise BVHError(path, last_line, f"found the end of the file after {len(values)} frame lines",
                       f"{n_frames} frame lines, as 'Frames:' on line {frames_line} declares")
    return values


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

    parser = _HierarchyParser(path, lines)
    joints, motion_index = parser.parse()
    last_line = parser.last_line()
    n_frames, frame_time, frames_line, data_start = _parse_header(path, lines, motion_index + 1, last_line)

    values = _parse_frames(path, lines[data_start:], data_start + 1, joints, n_frames, frames_line, last_line)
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


def _half_angle_cos_sin(angles_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``cos(a / 2)`` and ``sin(a / 2)`` of angles ``a`` in degrees, from one tangent.

    numpy's float64 ``tan`` is vectorised and its ``sin`` and ``cos`` are not (here
    ``tan`` costs about a tenth of ``sin`` plus ``cos``), so both come from ``u = tan(a/4)``:
    ``cos(a/2) = (1 - u^2) / (1 + u^2)`` and ``sin(a/2) = 2u / (1 + u^2)``, exact identities
    whose rounding stays at a few 1e-16 absolute, also where ``u`` is huge (``a`` near
    +-360). Angles beyond +-720 degrees are first reduced exactly (``fmod``; the half
    angle's period is 720), which keeps their rotation exact where converting a large
    angle to radians would not.
    """
    a = angles_deg
    if a.size and (a.max() > 720.0 or a.min() < -720.0):
        a = np.fmod(a, 720.0)
    u = np.tan(a * (np.pi / 720.0))
    r = u * u
    r += 1.0
    np.divide(2.0, r, out=r)  # 2 / (1 + u^2)
    u *= r  # sin = 2u / (1 + u^2)
    r -= 1.0  # cos = (1 - u^2) / (1 + u^2) = 2 / (1 + u^2) - 1
    return r, u


def _mul(x, y):
    """Product where ``None`` stands for an exact zero (skips work on the zero terms)."""
    return None if x is None or y is None else x * y


def _add(x, y, sign=1.0):
    if y is None:
        return x
    if x is None:
        return y if sign > 0 else -y
    return x + y if sign > 0 else x - y


def _euler_components(order: str, half_cos_sin: list) -> list:
    """Quaternion components ``[x, y, z, w]`` of intrinsic Euler angles.

    ``half_cos_sin[k]`` is ``(cos, sin)`` of half the angles about axis ``order[k]``
    (:func:`_half_angle_cos_sin`). ``q = q_1 q_2 q_3``, each factor ``(s e_a, c)`` a
    rotation about one coordinate axis; terms known to be zero (``None``) are skipped,
    so three axes cost 16 products rather than 48.
    """
    v: list = [None, None, None]
    w = None  # None here: the identity's w = 1, handled on the first axis
    for k, axis in enumerate(order):
        a = _AXIS[axis]
        c, s = half_cos_sin[k]
        if w is None:
            w, v = c, [None, None, None]
            v[a] = s
            continue
        b, d = (a + 1) % 3, (a + 2) % 3
        # (w, v) * (c, s e_a) = (w c - s v_a, c v + s w e_a + s v x e_a),
        # with v x e_a = v_d e_b - v_b e_d for the cyclic successors b, d of a
        new_w = _add(w * c, _mul(s, v[a]), -1.0)
        new_v = [None, None, None]
        new_v[a] = _add(_mul(v[a], c), s * w)
        new_v[b] = _add(_mul(v[b], c), _mul(s, v[d]))
        new_v[d] = _add(_mul(v[d], c), _mul(s, v[b]), -1.0)
        v, w = new_v, new_w
    if w is None:
        return [None, None, None, None]
    return v + [w]


def euler_to_quat(order: str, angles_deg: np.ndarray) -> np.ndarray:
    """Intrinsic Euler angles (degrees) to scalar-last quaternions.

    Same rotations as ``Rotation.from_euler(order, angles_deg, degrees=True)`` for an
    upper-case ``order`` (exactly so for angles beyond +-720 degrees, which are reduced
    before any rounding), several times faster than scipy 1.17 on large batches, which
    keeps :func:`read_bvh` fast: ``q = q_1 q_2 q_3``, each factor a rotation about one
    coordinate axis, multiplied in on contiguous component arrays.

    Parameters
    ----------
    order : str
        Upper-case axis sequence, e.g. ``"ZXY"`` (one to three axes).
    angles_deg : ndarray, shape (..., len(order))

    Returns
    -------
    ndarray, shape (..., 4)
    """
    angles = np.asarray(angles_deg, dtype=float)
    out = np.zeros(angles.shape[:-1] + (4,))
    comps = _euler_components(order, [_half_angle_cos_sin(angles[..., k]) for k in range(len(order))])
    for k, comp in enumerate(comps):
        if comp is not None:
            out[..., k] = comp
    if comps[3] is None:
        out[..., 3] = 1.0
    return out


def quat_to_euler(order: str, q: np.ndarray) -> np.ndarray:
    """Scalar-last quaternions to intrinsic Euler angles in degrees, exact near gimbal lock.

    scipy's ``as_euler`` treats a middle angle within about 1e-6 degrees of +-90 as gimbal
    lock and zeroes the third angle, leaving a residual rotation of up to ~3e-8 rad
    (3e-6 cm on a 1 m lever), too much for :func:`write_bvh`'s accuracy promise. Here
    the angles are taken one after another from the rotation matrix ``R = R_i(a) R_j(b)
    R_k(c)``: the middle angle ``b`` by ``atan2`` against a ``hypot`` (accurate even near
    +-90), the first angle ``a`` from the last column, and the third angle ``c`` from the
    remaining rotation ``R_j(b)^T R_i(a)^T R``, so that whatever error ``a`` has near the
    lock ``c`` absorbs. The rotation is reproduced to ~1e-15 everywhere.

    Parameters
    ----------
    order : str
        Upper-case order of three distinct axes, e.g. ``"ZXY"``.
    q : ndarray, shape (N, 4)

    Returns
    -------
    ndarray, shape (N, 3)
        Angles in degrees in the order of ``order``: the middle one in [-90, 90], the
        others in (-180, 180].
    """
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    axes = [_AXIS[a] for a in order]
    if sorted(axes) != [0, 1, 2]:
        raise ValueError(f"order must name three distinct axes, e.g. 'ZXY'; got {order!r}")
    # Relabel coordinates so the order becomes XYZ: m[r, s] = R[order[r], order[s]].
    # An odd relabelling is improper and flips the sign of every angle.
    sign = 1.0 if order in ("XYZ", "YZX", "ZXY") else -1.0
    big = Rotation.from_quat(q).as_matrix()
    m = big[:, axes][:, :, axes]  # = Rx(s a) Ry(s b) Rz(s c)
    a = np.arctan2(-m[:, 1, 2], m[:, 2, 2])
    b = np.arctan2(m[:, 0, 2], np.hypot(m[:, 1, 2], m[:, 2, 2]))
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    # first column of Ry(b)^T Rx(a)^T m = Rz(c): (cos c, sin c, 0)
    cos_c = cb * m[:, 0, 0] - sb * (ca * m[:, 2, 0] - sa * m[:, 1, 0])
    sin_c = ca * m[:, 1, 0] + sa * m[:, 2, 0]
    c = np.arctan2(sin_c, cos_c)
    return np.degrees(np.stack([a, b, c], axis=-1) * sign)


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
                pos_axis.append(_AXIS[c[0]])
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
            halves = [_half_angle_cos_sin(v[:, sel]) for sel in selectors]
            for k, comp in enumerate(_euler_components(order, halves)):
                rotations[t0:t1, where, k] = comp
    return rotations, translations


# ---------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------
def _check_order(order):
    if order is None:
        return None
    if not isinstance(order, str) or sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(
            f"order must be a permutation of 'XYZ' in upper case (BVH rotations are intrinsic); got {order!r}"
        )
    return order


def _check_layout(name, chans):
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
    :func:`quat_to_euler`, which stays exact at gimbal lock. A joint without position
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
                columns.append(motion.translations[:, j, _AXIS[c[0]]])
                fmts.append(f"%.{len_dec}f")
            else:
                columns.append(euler[j][:, rot_order.index(c[0])])
                fmts.append(f"%.{ang_dec}f")
    values = np.column_stack(columns) if columns else np.zeros((T, 0))
    return values, " ".join(fmts)


def _fmt_vec(v, decimals):
    return " ".join(f"{float(x):.{decimals}f}" for x in v)
