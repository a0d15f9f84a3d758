"""Skeleton operations on a :class:`~sdtg.motion.motion.Motion`: joint selection,
resampling to a frame rate, floor height and length units (DESIGN section 3).

The default joint selection is the paper's 19 major joints, mapped per capture skeleton
by :func:`sdtg.motion.presets.paper19_joints` (Bandai 22 -> 19 drops ``joint_Root`` and
the toes; CMU 31 -> 19 drops ``LowerBack``, ``Neck``, hands/fingers and toes; the table
is in :mod:`sdtg.motion.presets`).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from sdtg.motion import presets
from sdtg.motion.motion import (
    POSITION_CHANNELS,
    UNIT_TO_METRES,
    Motion,
    Skeleton,
    metres_per_unit,
)

__all__ = [
    "select_joints",
    "resample",
    "quat_slerp",
    "estimate_floor_height",
    "body_height",
    "guess_unit",
    "to_metres",
]

#: A translation that changes by less than this over the frames (in the motion's unit)
#: is a constant bone offset, not a position channel.
CONSTANT_TOLERANCE = 1e-6


# ---------------------------------------------------------------------------
# joint selection
# ---------------------------------------------------------------------------
def _nearest_kept_ancestor(parents, j, kept):
    a = parents[j]
    while a >= 0 and a not in kept:
        a = parents[a]
    return int(a)


def _is_ancestor(parents, a, j):
    while j >= 0:
        if j == a:
            return True
        j = parents[j]
    return False


def select_joints(motion: Motion, joints: list[str] | None = None) -> Motion:
    """Keep a subset of joints, re-expressed so their world poses are unchanged.

    Forward kinematics runs on the full skeleton; then each kept joint's new parent is
    its nearest kept ancestor ``q`` and, per frame,

    ``R_local = R_q^T R_j``  and  ``t_local = R_q^T (p_j - p_q)``

    with world rotations ``R`` and positions ``p``. Where the parent is unchanged the
    original local rotation and translation are copied bit for bit.

    Parameters
    ----------
    motion : Motion
        At least one frame.
    joints : list of str, optional
        Names of the joints to keep, in the output order. The first is the new root and
        must be an ancestor of all the others; each joint must come after its nearest
        kept ancestor. Default: the paper's 19 major joints of this skeleton,
        :func:`sdtg.motion.presets.paper19_joints` (Bandai and CMU are known).

    Returns
    -------
    Motion
        The kept joints in the given order. Channels: each joint keeps its rotation
        order (a joint without rotation channels that now rotates gets the order of its
        nearest ancestor that has one, else ``ZXY``). The root keeps position channels
        if it had them or if its position varies; another joint gets position channels
        only if its translation varies over the frames by more than
        :data:`CONSTANT_TOLERANCE`, otherwise its OFFSET is that constant translation.
        End Sites: a kept joint whose children were all dropped gets an End Site at its
        first child's position when that is constant in its frame (so Bandai's feet
        keep their toes as End Sites); otherwise it keeps its own End Site, if any.

    Raises
    ------
    KeyError
        A name is not a joint (the message lists the joints).
    ValueError
        Empty or repeated names; a joint that is not a descendant of the first; a joint
        listed before its nearest kept ancestor; a motion without frames.
    """
    sk = motion.skeleton
    if joints is None:
        joints = presets.paper19_joints(sk.names)
    joints = list(joints)
    if not joints:
        raise ValueError("joints is empty; expected at least one joint name")
    idx = [sk.index(n) for n in joints]
    if len(set(idx)) != len(idx):
        seen = [n for k, n in enumerate(joints) if n in joints[:k]]
        raise ValueError(f"joints lists {seen[0]!r} more than once; expected distinct names")
    if motion.n_frames == 0:
        raise ValueError("motion has no frames; expected at least one to re-express joints")
    kept = set(idx)
    root = idx[0]
    position = {k: i for i, k in enumerate(idx)}
    new_parent_old = [-1]
    for k in idx[1:]:
        if not _is_ancestor(sk.parents, root, k):
            raise ValueError(
                f"joint {sk.names[k]!r} is not a descendant of {sk.names[root]!r}, the first "
                "joint listed; expected the first joint to be an ancestor of all the others"
            )
        q = _nearest_kept_ancestor(sk.parents, k, kept)
        if position[q] > position[k]:
            raise ValueError(
                f"joint {sk.names[k]!r} is listed before its nearest kept ancestor "
                f"{sk.names[q]!r}; expected parents before children"
            )
        new_parent_old.append(q)

    R, p = motion.global_transforms()
    T = motion.n_frames
    rotations = np.empty((T, len(idx), 4))
    translations = np.empty((T, len(idx), 3))
    for i, (k, q) in enumerate(zip(idx, new_parent_old)):
        if q == sk.parents[k]:
            rotations[:, i] = motion.rotations[:, k]
            translations[:, i] = motion.translations[:, k]
        elif q < 0:
            rotations[:, i] = Rotation.from_matrix(R[:, k]).as_quat()
            translations[:, i] = p[:, k]
        else:
            local = np.einsum("tba,tbc->tac", R[:, q], R[:, k])
            rotations[:, i] = Rotation.from_matrix(local).as_quat()
            translations[:, i] = np.einsum("tba,tb->ta", R[:, q], p[:, k] - p[:, q])

    new_parents = [-1] + [position[q] for q in new_parent_old[1:]]
    offsets, channels = [], []
    for i, k in enumerate(idx):
        varies = float(np.ptp(translations[:, i], axis=0).max()) > CONSTANT_TOLERANCE
        own = sk.channels[k]
        had_pos = any(c in POSITION_CHANNELS for c in own)
        keep_pos = varies or (i == 0 and had_pos)
        rot_order = sk.rotation_order(k)
        if len(rot_order) != 3:
            q = rotations[:, i]
            angle = 2 * np.arctan2(np.linalg.norm(q[:, :3], axis=-1), np.abs(q[:, 3]))
            rot_order = _ancestor_rotation_order(sk, k) if float(angle.max()) > 1e-12 else ""
        if keep_pos and had_pos and sk.rotation_order(k) == rot_order:
            chans = own
        else:
            pos = tuple(c for c in own if c in POSITION_CHANNELS) or POSITION_CHANNELS
            chans = (pos if keep_pos else ()) + tuple(a + "rotation" for a in rot_order)
        channels.append(chans)
        if keep_pos and new_parent_old[i] == sk.parents[k]:
            offsets.append(sk.offsets[k])
        else:
            offsets.append(translations[0, i])

    end_sites = {}
    for i, k in enumerate(idx):
        if i in new_parents:
            if k in sk.end_sites:
                end_sites[i] = sk.end_sites[k].copy()
            continue
        children = sk.children(k)
        if children:
            c = children[0]  # its position in k's frame is c's own local translation
            if float(np.ptp(motion.translations[:, c], axis=0).max()) <= CONSTANT_TOLERANCE:
                end_sites[i] = motion.translations[0, c].copy()
                continue
        if k in sk.end_sites:
            end_sites[i] = sk.end_sites[k].copy()

    skeleton = Skeleton([sk.names[k] for k in idx], new_parents, np.array(offsets), channels, end_sites)
    return Motion(skeleton, motion.frame_time, rotations, translations, motion.unit)


def _ancestor_rotation_order(sk: Skeleton, j: int) -> str:
    a = sk.parents[j]
    while a >= 0:
        order = sk.rotation_order(a)
        if len(order) == 3:
            return order
        a = sk.parents[a]
    return "ZXY"


# ---------------------------------------------------------------------------
# resampling
# ---------------------------------------------------------------------------
def quat_slerp(q0: np.ndarray, q1: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions along the shorter arc.

    Parameters
    ----------
    q0, q1 : ndarray, shape (..., 4)
        Unit quaternions (any scalar convention; both the same).
    frac : ndarray
        Interpolation fraction in [0, 1], broadcastable to ``q0.shape[:-1]``.

    Returns
    -------
    ndarray, shape (..., 4)
        ``(sin((1-f)W) q0 + sin(f W) q1) / sin W`` where ``W`` is the angle between
        ``q0`` and the sign of ``q1`` nearer to it. ``W`` comes from
        ``2 atan2(|q0 - q1|, |q0 + q1|)``, accurate for small angles where ``arccos`` of the
        dot product is not; below ``1e-9`` the normalised linear interpolation is used.
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    f = np.asarray(frac, dtype=float)[..., None]
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    w = 2 * np.arctan2(np.linalg.norm(q0 - q1, axis=-1, keepdims=True),
                       np.linalg.norm(q0 + q1, axis=-1, keepdims=True))
    small = w < 1e-9
    sw = np.where(small, 1.0, np.sin(w))
    a = np.where(small, 1 - f, np.sin((1 - f) * w) / sw)
    b = np.where(small, f, np.sin(f * w) / sw)
    out = a * q0 + b * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def resample(motion: Motion, fps: float) -> Motion:
    """Resample a motion to a frame rate.

    New frames sit at times ``0, 1/fps, 2/fps, ...`` up to the original duration
    ``(T - 1) * frame_time``. Rotations are slerped (:func:`quat_slerp`) between the two
    neighbouring original frames, translations linearly interpolated.

    Parameters
    ----------
    motion : Motion
    fps : float
        Target frame rate (frames per second), positive.

    Returns
    -------
    Motion
        A copy of ``motion`` when ``fps`` equals its frame rate to a relative 1e-5 (BVH
        files store frame times to 6-7 digits, e.g. 0.0333333 for 30 fps); otherwise
        the resampled motion with ``frame_time = 1 / fps``.

    Raises
    ------
    ValueError
        ``fps`` is not a positive finite number.
    """
    fps = float(fps)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number of frames per second; got {fps}")
    dt = motion.frame_time
    if abs(fps * dt - 1.0) <= 1e-5:
        return motion.slice()
    T = motion.n_frames
    sk = motion.skeleton.copy()
    if T < 2:
        return Motion(sk, 1.0 / fps, motion.rotations.copy(), motion.translations.copy(), motion.unit)
    n = int(np.floor((T - 1) * dt * fps + 1e-9)) + 1
    u = np.clip(np.arange(n) / (fps * dt), 0.0, T - 1)  # fractional source frame index
    i0 = np.minimum(np.floor(u).astype(int), T - 2)
    f = u - i0
    rot = quat_slerp(motion.rotations[i0], motion.rotations[i0 + 1], np.broadcast_to(f[:, None], (n, sk.n_joints)))
    tr = motion.translations
    trans = tr[i0] + f[:, None, None] * (tr[i0 + 1] - tr[i0])
    return Motion(sk, 1.0 / fps, rot, trans, motion.unit)


# ---------------------------------------------------------------------------
# floor and units
# ---------------------------------------------------------------------------
def _points(motion: Motion, joints: list[int] | None):
    """World positions (T, K, 3) of the given joints (all if None) and their End Sites."""
    R, p = motion.global_transforms()
    sel = range(motion.n_joints) if joints is None else joints
    pts = [p[:, j] for j in sel]
    pts += [p[:, j] + R[:, j] @ off for j, off in motion.skeleton.end_sites.items() if j in set(sel)]
    return np.stack(pts, axis=1)


def estimate_floor_height(motion: Motion, foot_joints: list[str] | None = None,
                          percentile: float = 5) -> float:
    """Height (Y) of the floor under a motion, from its lowest foot points.

    Estimator: in every frame take the lowest Y among the foot points (the foot and
    toe joints and their End Sites); the floor is the ``percentile``-th percentile of
    that per-frame minimum over the frames. On the ground at least one foot is in
    contact in almost every frame, so the per-frame minimum sits on the floor plus the
    height of the lowest tracked point above the sole; the low percentile (not the
    minimum) ignores a few frames of noise or of a foot through the floor, and (not the
    median) frames of flight or of a lifted heel. The estimate is therefore the height
    of the lowest *tracked* point, e.g. Bandai's toe joint, a few cm above the true
    floor.

    Parameters
    ----------
    motion : Motion
    foot_joints : list of str, optional
        Joints to use. Default: the ``l_foot``, ``r_foot``, ``l_toe`` and ``r_toe`` roles
        of :func:`sdtg.motion.presets.role_map`; when the skeleton is not a known one,
        all joints (the lowest of all joints and End Sites in each frame).
    percentile : float, default 5
        In [0, 100].

    Returns
    -------
    float
        Floor height in ``motion.unit``.
    """
    if not 0 <= percentile <= 100:
        raise ValueError(f"percentile must be in [0, 100]; got {percentile}")
    if motion.n_frames == 0:
        raise ValueError("motion has no frames; cannot estimate a floor")
    if foot_joints is None:
        try:
            roles = presets.role_map(motion.joint_names)
        except KeyError:
            roles = {}
        names = [roles[r] for r in ("l_foot", "r_foot", "l_toe", "r_toe") if r in roles]
        joints = [motion.skeleton.index(n) for n in names] or None
    else:
        joints = [motion.skeleton.index(n) for n in foot_joints]
        if not joints:
            raise ValueError("foot_joints is empty; expected at least one joint name")
    lowest = _points(motion, joints)[..., 1].min(axis=1)
    return float(np.percentile(lowest, percentile))


def body_height(motion: Motion, percentile: float = 95) -> float:
    """Vertical extent (Y) of the joints and End Sites, ``percentile``-th over frames.

    For a standing or walking human this is the height of the head joint above the
    lowest foot point: roughly 0.9 of the stature. The high percentile picks the
    upright frames of a motion that also crouches.

    Parameters
    ----------
    motion : Motion
        At least one frame; Y up.
    percentile : float, default 95

    Returns
    -------
    float
        In ``motion.unit``.
    """
    if motion.n_frames == 0:
        raise ValueError("motion has no frames; cannot measure a body height")
    y = _points(motion, None)[..., 1]
    return float(np.percentile(y.max(axis=1) - y.min(axis=1), percentile))


def guess_unit(motion: Motion) -> str:
    """Guess the length unit of a motion from its body height.

    A standing human is 1.4-2.1 m tall, so the vertical extent of the joints
    (:func:`body_height`, about 0.9 of the stature) is near 1.5 m. The guess is the unit
    of :data:`UNIT_TO_METRES` (``m``, ``cm``, ``mm``, ``in``) that makes that extent closest
    to 1.5 m on a log scale. The decision boundaries, as an extent in file units, are
    the geometric means of neighbouring candidates: about 9.4 (m below, in above), 94
    (in below, cm above) and 474 (cm below, mm above). An adult in any of these units
    is classified correctly; a child whose joints span less than 0.94 m, recorded in cm,
    would be taken for inches.

    Returns
    -------
    str
        ``"m"``, ``"cm"``, ``"mm"`` or ``"in"``.
    """
    h = body_height(motion)
    if not h > 0:
        raise ValueError("the motion has no vertical extent; cannot guess its unit")
    return min(UNIT_TO_METRES, key=lambda u: abs(np.log(h * UNIT_TO_METRES[u] / 1.5)))


def to_metres(positions, unit: str) -> np.ndarray:
    """Lengths ``positions`` (any shape) in ``unit`` converted to metres.

    Raises
    ------
    ValueError
        ``unit`` is not one of :data:`UNIT_TO_METRES`.
    """
    return np.asarray(positions, dtype=float) * metres_per_unit(unit)
