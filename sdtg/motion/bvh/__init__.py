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

Modules: :mod:`~sdtg.motion.bvh.reader` (:func:`read_bvh`) over
:mod:`~sdtg.motion.bvh.hierarchy` and :mod:`~sdtg.motion.bvh.frames` (the two sections of
a file), :mod:`~sdtg.motion.bvh.writer` (:func:`write_bvh`), :mod:`~sdtg.motion.bvh.errors`
and :mod:`~sdtg.motion.bvh.limits` (what both accept); the Euler/quaternion conversions are
:mod:`sdtg.motion.rotations`.
"""
from sdtg.motion.bvh.errors import BVHError
from sdtg.motion.bvh.limits import FRAME_TIME_RANGE, MAX_LENGTH
from sdtg.motion.bvh.reader import read_bvh
from sdtg.motion.bvh.writer import write_bvh

__all__ = ["BVHError", "FRAME_TIME_RANGE", "MAX_LENGTH", "read_bvh", "write_bvh"]
