"""The MOTION section of a BVH file: the frame count, the frame time and the frame lines.

numpy parses the whole block of frame lines in one call; only when that fails does a
line-by-line pass (:func:`_diagnose_rows`) run to find and name the offending line.
"""
from __future__ import annotations

import math
import re

import numpy as np

from sdtg.motion.bvh.errors import BVHError, quoted
from sdtg.motion.bvh.limits import FRAME_TIME_RANGE, MAX_LENGTH
from sdtg.motion.motion import POSITION_CHANNELS

_FRAMES_RE = re.compile(r"^\s*frames\s*:\s*(\S*)\s*$", re.IGNORECASE)
_FRAME_TIME_RE = re.compile(r"^\s*frame\s+time\s*:\s*(\S*)\s*$", re.IGNORECASE)


def parse_motion_header(path, lines, start, last_line):
    """Parse 'Frames:' and 'Frame Time:' after MOTION.

    Returns
    -------
    n_frames : int
    frame_time : float
    frames_line : int
        1-based line of 'Frames:' (errors about the frame count name it).
    data_start : int
        0-based index of the first frame line.
    """
    found = []
    i = start
    for label, pattern in (("'Frames: <count>'", _FRAMES_RE), ("'Frame Time: <seconds>'", _FRAME_TIME_RE)):
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i == len(lines):
            raise BVHError(path, last_line, "found the end of the file", label)
        m = pattern.match(lines[i])
        if m is None:
            raise BVHError(path, i + 1, f"found {quoted(lines[i])}", label)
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
    """Whether Python's ``float`` reads ``text``."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def _nonblank_line_numbers(data, first_line):
    """1-based file line of each non-blank frame line (the rows of the parsed array)."""
    return [first_line + k for k, raw in enumerate(data) if raw.strip()]


def _blank_frames(path, data, first_line, n_frames, frames_line):
    """Frames of a skeleton without channels: one blank line per frame (as :func:`~sdtg.motion.bvh.write_bvh`
    writes them), counted against ``Frames:`` like any other frame lines."""
    # the newline that ends the last line starts no line of its own
    n = len(data) - (1 if data and data[-1] == "" else 0)
    bad = next((k for k in range(n) if data[k].strip()), None)
    if bad is not None:
        raise BVHError(path, first_line + bad, f"found {quoted(data[bad])} on frame line {bad + 1} of a "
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


def parse_frames(path, data, first_line, joints, n_frames, frames_line, last_line):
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
