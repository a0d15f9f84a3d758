"""Skeleton operations on a :class:`~sdtg.motion.motion.Motion`: joint selection,
resampling to a frame rate, floor height and length units (DESIGN section 3).

The default joint selection is the paper's 19 major joints, mapped per capture skeleton
by :func:`sdtg.motion.presets.paper19_joints` (Bandai 22 -> 19 drops ``joint_Root`` and
the toes; CMU 31 -> 19 drops ``LowerBack``, ``Neck``, hands/fingers and toes; the table
is in :mod:`sdtg.motion.presets`).
"""
from __future__ import annotations

import numpy as np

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
    "standing_height",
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

    from scipy.spatial.transform import Rotation   # here: a BVH read needs no scipy.spatial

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


#: Reference length of :func:`standing_height` for an adult, in metres: the head joint above
#: the ankles along the skeleton, about 0.83 of a 1.7 m stature. The two skeletons of the project
#: span it: the shared Bandai takes 1.345 m (actors ~1.6 m), the procedural walker 1.503 m.
REFERENCE_STANDING_HEIGHT_M = 1.42
#: Reference of :func:`body_height` (the motion's vertical extent) when the skeleton's joint
#: roles are unknown: about 0.9 of the stature.
REFERENCE_BODY_HEIGHT_M = 1.5
#: A guessed scale within this factor of a named unit is reported as that name: human stature
#: varies by about +-15% around the reference, far less than the factor 2.54 between cm and in.
NAMED_UNIT_FACTOR = 1.5


def _chain_length(bones: np.ndarray, parents, a: int, b: int) -> float:
    """Length of the skeleton path between joints ``a`` and ``b`` (sum of bone lengths)."""
    def up(j):
        path = [j]
        while parents[path[-1]] >= 0:
            path.append(int(parents[path[-1]]))
        return path

    pa, pb = up(a), up(b)
    common = next(j for j in pa if j in set(pb))
    # a joint's bone is its vector from its parent, so the path's bones are those of every
    # joint on it except the common ancestor
    on_path = pa[:pa.index(common)] + pb[:pb.index(common)]
    return float(sum(bones[j] for j in on_path))


def standing_height(motion: Motion) -> float | None:
    """Length of the skeleton from the head joint down to the ankles, in ``motion.unit``.

    The sum of the bone lengths on the path head -> hips -> foot joint (the mean of the two
    legs), i.e. the head joint's height above the ankles when standing straight. It depends on
    the skeleton only, not on the pose: neither raised arms nor a stooped walk change it, and a
    rest pose with legs flipped (Bandai's thighs) does not matter. Bone lengths are the median
    over frames of each joint's translation (position channels replace OFFSETs).

    Returns
    -------
    float or None
        None when the skeleton is not one of :mod:`sdtg.motion.presets` (no known head, hips
        and feet).
    """
    try:
        roles = presets.role_map(motion.joint_names)
    except KeyError:
        return None
    if not all(r in roles for r in ("head", "hips", "l_foot", "r_foot")) or motion.n_frames == 0:
        return None
    bones = np.linalg.norm(np.median(motion.translations, axis=0), axis=-1)
    idx = {r: motion.skeleton.index(roles[r]) for r in ("head", "hips", "l_foot", "r_foot")}
    parents = motion.skeleton.parents
    torso = _chain_length(bones, parents, idx["head"], idx["hips"])
    legs = [_chain_length(bones, parents, idx["hips"], idx[f]) for f in ("l_foot", "r_foot")]
    return torso + float(np.mean(legs))


def guess_unit(motion: Motion) -> str | float:
    """Guess the length unit of a motion: metres per file unit, from the body's size.

    The scale is ``REFERENCE_STANDING_HEIGHT_M / standing_height(motion)`` (an adult's head
    joint stands about 1.42 m above the ankles); for a skeleton without known joint roles,
    ``REFERENCE_BODY_HEIGHT_M / body_height(motion)`` (the vertical extent of the joints in the
    upright frames). Any scale comes out -- e.g. about 0.056 m per unit for the common CMU
    conversions, whose body is about 24 units tall; it is only as exact as the actor is of
    reference size (human stature varies by about 15%, and so does the guess). When the
    guess is within a factor :data:`NAMED_UNIT_FACTOR` of a unit of :data:`UNIT_TO_METRES`
    (``m``, ``cm``, ``mm``, ``in``), that unit is returned instead: an adult in any of them is
    named exactly (a child of 1.1 m in cm is still ``cm``). Override it when the actor is
    not an adult (``read_bvh(path, unit=...)``, ``data.unit``).

    Returns
    -------
    str or float
        A unit name, or the guessed metres per file unit.

    Raises
    ------
    ValueError
        The motion has no extent to measure.
    """
    h = standing_height(motion)
    if h is not None and h > 0:
        scale = REFERENCE_STANDING_HEIGHT_M / h
    else:
        extent = body_height(motion)
        if not extent > 0:
            raise ValueError("the motion has no vertical extent; cannot guess its unit")
        scale = REFERENCE_BODY_HEIGHT_M / extent
    name = min(UNIT_TO_METRES, key=lambda u: abs(np.log(scale / UNIT_TO_METRES[u])))
    if abs(np.log(scale / UNIT_TO_METRES[name])) <= np.log(NAMED_UNIT_FACTOR):
        return name
    return float(scale)


def to_metres(positions, unit: str | float) -> np.ndarray:
    """Lengths ``positions`` (any shape) in ``unit`` (a name or metres per unit) converted to metres.

    Raises
    ------
    ValueError
        ``unit`` is neither a name of :data:`UNIT_TO_METRES` nor a positive number.
    """
    return np.asarray(positions, dtype=float) * metres_per_unit(unit)
