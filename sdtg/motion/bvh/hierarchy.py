"""The HIERARCHY section of a BVH file: joints, offsets, channels and End Sites, line by line.

A small state machine (a Python loop over lines is fine: hierarchies are small): each line is
read by where the parser stands -- awaiting a block's ``{``, outside the ROOT block, inside an
End Site, or inside a joint -- and anything out of place raises a :class:`BVHError` naming the
line and what was expected there.
"""
from __future__ import annotations

import math

import numpy as np

from sdtg.motion.bvh.errors import BVHError, quoted
from sdtg.motion.bvh.limits import MAX_LENGTH
from sdtg.motion.motion import POSITION_CHANNELS, ROTATION_CHANNELS

#: Channel names accepted in any letter case, mapped to their canonical spelling.
CANONICAL_CHANNEL = {c.lower(): c for c in POSITION_CHANNELS + ROTATION_CHANNELS}


class ParsedJoint:
    """A joint while the hierarchy is being parsed.

    Attributes
    ----------
    name : str
    parent : int
        Index of the parent joint, -1 for the root.
    line : int
        1-based line of its ROOT/JOINT declaration.
    index : int
        Position in file order, -1 until its block opens.
    offset, channels, end_site
        None until their lines are read.
    closed : bool
        Its closing brace has been read.
    """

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


class HierarchyParser:
    """Line-driven parser of the HIERARCHY section (small: a Python loop is fine).

    Parameters
    ----------
    path : str or os.PathLike
        The file, for error messages.
    lines : list of str
        The file's lines, without their line ends.
    """

    def __init__(self, path, lines):
        self.path = path
        self.lines = lines
        self.joints: list[ParsedJoint] = []
        self.names: set[str] = set()  # for the unique-name check in O(1) (a scan made parsing quadratic)
        # open blocks, innermost last: ("joint", joint) or ("end", owning joint)
        self.stack: list[tuple[str, ParsedJoint]] = []
        # a ROOT/JOINT/End Site line seen, its '{' not yet: (kind, joint, line)
        self.pending: tuple[str, ParsedJoint, int] | None = None
        self.end_offset_seen = False

    def error(self, line, found, expected):
        """A :class:`BVHError` at ``line`` of this file."""
        return BVHError(self.path, line, found, expected)

    def last_line(self) -> int:
        """Number of the last non-blank line (1 for an empty file)."""
        for i in range(len(self.lines) - 1, -1, -1):
            if self.lines[i].strip():
                return i + 1
        return 1

    def _open_description(self) -> str:
        """The innermost open block, in words."""
        kind, joint = self.stack[-1]
        if kind == "end":
            return f"the End Site of joint {joint.name!r}"
        return f"joint {joint.name!r} (opened on line {joint.line})"

    def parse(self) -> tuple[list[ParsedJoint], int]:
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
                    raise self.error(ln, f"found {quoted(raw)}", "'HIERARCHY' as the first line")
                seen_header = True
                continue
            if key == "MOTION":
                self._check_complete(ln, "found 'MOTION'")
                return self.joints, i
            self._parse_line(ln, raw, toks, key)
        if not seen_header:
            raise self.error(1, "found an empty file", "'HIERARCHY' as the first line")
        self._check_complete(self.last_line(), "found the end of the file")
        raise self.error(self.last_line(), "found the end of the file after the hierarchy",
                         "'MOTION' followed by 'Frames:' and 'Frame Time:'")

    def _check_complete(self, ln, found):
        """At MOTION or the end of the file: every block declared, opened and closed, a ROOT read."""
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
        """The joint name of a ROOT/JOINT line (several words allowed, a trailing '{' not part of it)."""
        parts = toks[1:-1] if toks[-1] == "{" else toks[1:]
        if not parts:
            raise self.error(ln, f"found {quoted(raw)} without a name", f"'{toks[0]} <name>'")
        return " ".join(parts)

    def _parse_line(self, ln, raw, toks, key):
        """One hierarchy line, read by where the parser stands: a block's '{' awaited, outside
        the ROOT block, inside an End Site, or inside a joint."""
        if self.pending is not None:
            self._expect_open_brace(ln, raw, toks)
        elif not self.stack:
            self._outside_root(ln, raw, toks, key)
        elif self.stack[-1][0] == "end":
            self._in_end_site(ln, raw, toks, key, self.stack[-1][1])
        else:
            self._in_joint(ln, raw, toks, key, self.stack[-1][1])

    def _declare(self, ln, toks, kind, joint):
        """A ROOT, JOINT or End Site line: its block opens at '{', at the end of this line or on the next."""
        self.pending = (kind, joint, ln)
        if toks[-1] == "{" and len(toks) > 2:
            self._open()

    def _expect_open_brace(self, ln, raw, toks):
        """After a declaration without '{': this line must be the '{' that opens its block."""
        if toks == ["{"]:
            self._open()
            return
        kind, joint, pline = self.pending
        what = "End Site" if kind == "end" else f"{joint.name!r}"
        raise self.error(ln, f"found {quoted(raw)}", f"'{{' opening the {what} block declared on line {pline}")

    def _outside_root(self, ln, raw, toks, key):
        """No block open: only the one ROOT declaration may come (MOTION is handled by :meth:`parse`)."""
        if key == "ROOT" and not self.joints:
            self._declare(ln, toks, "joint", ParsedJoint(self._name(ln, raw, toks), -1, ln))
            return
        if key == "}":
            raise self.error(ln, "found '}' with no open block (unbalanced braces)",
                             "'MOTION'" if self.joints else "'ROOT <name>'")
        if self.joints:
            raise self.error(ln, f"found {quoted(raw)} after the ROOT block closed", "'MOTION'")
        raise self.error(ln, f"found {quoted(raw)}", "'ROOT <name>'")

    def _in_end_site(self, ln, raw, toks, key, joint):
        """Inside ``joint``'s End Site: one OFFSET, then '}'."""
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
            raise self.error(ln, f"found {quoted(raw)} in the End Site of {joint.name!r}",
                             "'OFFSET x y z' or '}'")

    def _in_joint(self, ln, raw, toks, key, joint):
        """Inside ``joint``'s block: its OFFSET and CHANNELS, then child joints, an End Site, '}'."""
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
            self._require_offset_and_channels(ln, raw, joint)
            if key == "}":
                joint.closed = True
                self.stack.pop()
            elif key == "JOINT":
                self._declare(ln, toks, "joint", ParsedJoint(self._name(ln, raw, toks), joint.index, ln))
            else:
                self._declare_end_site(ln, raw, toks, joint)
        else:
            raise self.error(ln, f"found {quoted(raw)} in joint {joint.name!r}",
                             "OFFSET, CHANNELS, JOINT, End Site or '}'")

    def _require_offset_and_channels(self, ln, raw, joint):
        """A joint's OFFSET and CHANNELS come before its children and its closing brace."""
        missing = [w for w, v in (("OFFSET", joint.offset), ("CHANNELS", joint.channels)) if v is None]
        if missing:
            raise self.error(ln, f"found {quoted(raw)} before joint {joint.name!r} has "
                             f"{' and '.join(missing)}", f"'{missing[0]} ...' first")

    def _declare_end_site(self, ln, raw, toks, joint):
        """An 'End Site' line under ``joint`` (at most one)."""
        if len(toks) < 2 or toks[1].upper() != "SITE":
            raise self.error(ln, f"found {quoted(raw)}", "'End Site'")
        if joint.end_site is not None:
            raise self.error(ln, f"found a second End Site under joint {joint.name!r}",
                             "at most one End Site per joint")
        self._declare(ln, toks, "end", joint)

    def _open(self):
        """The pending declaration's '{': push its block (a joint gets its index and a unique name)."""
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
        """The three finite numbers of an OFFSET line, of magnitude at most :data:`MAX_LENGTH`."""
        try:
            values = [float(t) for t in toks[1:]]
        except ValueError:
            values = None
        if values is None or len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise self.error(ln, f"found {quoted(raw)}", "'OFFSET x y z' with three finite numbers")
        if max(abs(v) for v in values) > MAX_LENGTH:
            raise self.error(ln, f"found {quoted(raw)}",
                             f"'OFFSET x y z' with three finite numbers of magnitude at most {MAX_LENGTH:g}")
        return np.array(values)

    def _channels(self, ln, toks):
        """The canonical channel names of a CHANNELS line: 0 or 3 position and 0 or 3 rotation channels."""
        try:
            count = int(toks[1])
        except (IndexError, ValueError):
            raise self.error(ln, f"found {quoted(' '.join(toks))}",
                             "'CHANNELS <count> <names...>' with an integer count") from None
        names = toks[2:]
        if count != len(names):
            raise self.error(ln, f"found CHANNELS declaring {count} channels but naming {len(names)}",
                             f"{count} channel names")
        canonical = []
        for name in names:
            c = CANONICAL_CHANNEL.get(name.lower())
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
