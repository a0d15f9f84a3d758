"""Foot lock: planted feet pinned where they touched down, by two-bone IK of the legs.

A synthesis cleanup (issue 12, item 2; ``synthesis.foot_lock``).  For every contact run of
an ankle (:func:`sdtg.motion.contact.foot_contacts`), the ankle is pinned (horizontally, by
default: the input keeps its heights) to its world position at the run's first frame, or to
its mean position over the run.  The correction fades out over ``blend_frames`` frames after
the run (smoothstep) and in before it; pinned at the first frame it is zero there by
construction, so a foot that does not slide is left exactly as it was.  Each leg reaches its
target by analytic two-bone IK (:func:`two_bone_ik`: hip, knee, ankle), keeping the plane of
the input leg as far as the target allows; the foot keeps its world orientation.  Where a
target is beyond the leg's reach, the whole body is lowered by the least amount that brings
it within reach (smoothed in time, never below that amount).  Only rotations change (plus
the root's height where lowering was needed), so bone lengths are exact and the result
writes to BVH.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d
from scipy.spatial.transform import Rotation

from sdtg.motion.motion import Motion

UP = np.array([0.0, 1.0, 0.0])
_TINY = 1e-12


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0), n[..., 0]


def _frame(x, z):
    """Rotation matrices with columns (x, z cross x, z) for unit x perpendicular to unit z."""
    return np.stack([x, np.cross(z, x), z], axis=-1)


def two_bone_ik(hip, knee, ankle, target, fallback_normal=None):
    """Analytic two-bone IK: move the ankle to ``target``, bone lengths and leg plane kept.

    The leg plane is the plane of hip, knee and ankle; its normal ``z = (k - h) x (a - h)``
    (normalised) is kept as far as the target allows: the new normal is ``z`` projected
    perpendicular to the hip-target direction ``u``, and the knee goes to the closed form

    ``k' = h + |k - h| (cos(alpha) u + sin(alpha) (u x z'))``,
    ``cos(alpha) = (l1^2 + d^2 - l2^2) / (2 l1 d)``  (law of cosines),

    with ``l1 = |k - h|``, ``l2 = |a - k|`` and ``d = |target - h|`` clipped to
    ``[|l1 - l2|, l1 + l2]`` (an unreachable target is approached along ``u``).  The knee
    therefore stays on the side it was bent to.  A target in the input leg's plane leaves
    the plane unchanged.

    Parameters
    ----------
    hip, knee, ankle, target : array_like, shape (N, 3)
        World positions per frame.
    fallback_normal : array_like, shape (N, 3), optional
        Plane normal used where the input leg is straight (its plane undefined), e.g. the
        pelvis' lateral axis; default the world X axis.

    Returns
    -------
    knee_new, ankle_new : ndarray, shape (N, 3)
        ``ankle_new == target`` where the target is reachable.
    thigh_delta, shin_delta : ndarray, shape (N, 3, 3)
        World rotations to left-multiply onto the thigh's and the shin's world rotations:
        ``thigh_delta @ (k - h) = k' - h`` and ``shin_delta @ (a - k) = a' - k'``.
    """
    h, k, a, t = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (hip, knee, ankle, target))
    l1 = np.linalg.norm(k - h, axis=-1)
    l2 = np.linalg.norm(a - k, axis=-1)
    x_thigh, _ = _unit(k - h)
    x_shin, _ = _unit(a - k)
    z_old, zn = _unit(np.cross(k - h, a - h))
    straight = zn <= 1e-9 * np.maximum(l1 * (l1 + l2), _TINY)
    if np.any(straight):
        fb = np.tile([1.0, 0.0, 0.0], (len(h), 1)) if fallback_normal is None else np.asarray(fallback_normal, float)
        fb = fb - np.sum(fb * x_thigh, axis=-1, keepdims=True) * x_thigh
        z_old = np.where(straight[:, None], _unit(fb)[0], z_old)

    u, d = _unit(t - h)
    z_new, zn_new = _unit(z_old - np.sum(z_old * u, axis=-1, keepdims=True) * u)
    if np.any(zn_new <= 1e-9):
        raise ValueError("two_bone_ik: a target lies along the leg plane's normal; the knee plane is undefined")
    dc = np.clip(d, np.abs(l1 - l2), l1 + l2)
    cos_a = np.clip((l1 ** 2 + dc ** 2 - l2 ** 2) / np.maximum(2 * l1 * dc, _TINY), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a ** 2)
    n = np.cross(u, z_new)
    knee_new = h + l1[:, None] * (cos_a[:, None] * u + sin_a[:, None] * n)
    ankle_new = h + dc[:, None] * u
    x_thigh_new, _ = _unit(knee_new - h)
    x_shin_new, _ = _unit(ankle_new - knee_new)
    thigh_delta = _frame(x_thigh_new, z_new) @ np.swapaxes(_frame(x_thigh, z_old), -1, -2)
    shin_delta = _frame(x_shin_new, z_new) @ np.swapaxes(_frame(x_shin, z_old), -1, -2)
    return knee_new, ankle_new, thigh_delta, shin_delta


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


ANCHORS = ("start", "mean")


def pin_corrections(ankle, mask, blend_frames, pin_height, anchor, height=None):
    """Correction (T, 3) added to an ankle's positions ``ankle`` (T, 3) to pin its contact runs, and its
    weight (T,) in [0, 1].

    Each run of ``mask`` is pinned at the ankle's position at the run's first frame (``anchor="start"``)
    or its mean over the run (``"mean"``); vertically at ``height`` where given, else at that anchor's
    height with ``pin_height``, else not at all.  The run's boundary corrections fade out over
    ``blend_frames`` frames after it and in before it (smoothstep); where two fades meet the larger
    weight wins.
    """
    T = len(ankle)
    corr = np.zeros((T, 3))
    weight = np.zeros(T)
    from sdtg.motion.contact import contact_runs

    starts, stops = contact_runs(mask)
    for a, b in zip(starts, stops):                          # pinned frames first ...
        pin = ankle[a] if anchor == "start" else ankle[a:b].mean(axis=0)
        corr[a:b] = pin - ankle[a:b]
        if height is not None:
            corr[a:b, 1] = height - ankle[a:b, 1]
        weight[a:b] = 1.0
    if not pin_height and height is None:
        corr[:, 1] = 0.0                                     # the input's own heel rise and settle
    for a, b in zip(starts, stops):                          # ... then the fades around them
        for step in range(1, blend_frames + 1):
            s = _smoothstep(1.0 - step / (blend_frames + 1))
            for t, delta in ((b - 1 + step, corr[b - 1]), (a - step, corr[a])):
                if 0 <= t < T and s > weight[t]:
                    weight[t], corr[t] = s, s * delta
    return corr, weight


def _legs(motion: Motion, contacts):
    """(hip, knee, ankle) joint indices of each leg whose ankle has a contact mask."""
    from sdtg.motion.contact import foot_joint_names

    sk = motion.skeleton
    legs = []
    for name in foot_joint_names(motion.joint_names, use_toes=False):
        if name not in contacts:
            continue
        ankle = sk.index(name)
        knee = int(sk.parents[ankle])
        hip = int(sk.parents[knee]) if knee >= 0 else -1
        if hip < 0:
            raise ValueError(f"foot joint {name!r} needs a knee and a hip above it; its parent chain is too short")
        legs.append((name, hip, knee, ankle))
    if not legs:
        raise ValueError(f"contacts name no ankle joint of this skeleton; got keys {sorted(contacts)}, ankles are "
                         f"{foot_joint_names(motion.joint_names, use_toes=False)}")
    return legs


def foot_lock(motion: Motion, contacts, *, blend_frames: int = 4, max_extension: float = 0.999,
              pin_height: bool = False, max_root_drop: float | None = None, anchor: str = "start") -> Motion:
    """Pin planted feet by two-bone IK of the legs; lower the root only where it must.

    Parameters
    ----------
    motion : Motion
        Y up; the root's translation is its world position (as in BVH).
    contacts : dict
        Foot joint name -> bool (T,) contact mask (:func:`sdtg.motion.contact.foot_contacts`).
        Ankle joints (roles ``l_foot``, ``r_foot``) are pinned; other keys (toes) are
        ignored, since pinning a toe during heel-off would need a foot IK.
    blend_frames : int
        Frames over which a pin's correction fades out after its run (and in before it).
    max_extension : float
        Fraction of the leg's full length (thigh + shin) a pinned leg may reach; beyond
        it the root is lowered (vertically) by the least amount that brings every pinned
        ankle within reach, smoothed over ``2 * blend_frames + 1`` frames (a moving maximum,
        then a moving mean: the smooth drop is never less than the need).  A target too far
        horizontally is approached, not reached.
    pin_height : bool
        False (default): pin the ankle's horizontal position only and keep its height from
        the input, so the settling and the first lift of a contact (a foot still within the
        contact height) stay as they were; skate is horizontal slide.  True: pin all three
        coordinates.
    max_root_drop : float, optional
        Cap on the root's lowering, in ``motion.unit``; beyond it a target is approached, not
        reached.  None: as far as needed.
    anchor : {"start", "mean"}
        Where a run is pinned: the ankle's position at the run's first frame (no fade-in
        needed), or its mean position over the run (half the largest correction of a steady
        slide, so less reach and less root drop; the correction then fades in too).

    Returns
    -------
    Motion
        A new motion: local rotations of hips, knees and ankles changed on pinned and fading
        frames (ankles keep their world orientation), the root's height lowered where
        needed; every other value is copied unchanged.
    """
    if int(blend_frames) != blend_frames or blend_frames < 0:
        raise ValueError(f"blend_frames must be a non-negative integer; got {blend_frames!r}")
    if not 0 < max_extension <= 1:
        raise ValueError(f"max_extension must be in (0, 1]; got {max_extension!r}")
    if anchor not in ANCHORS:
        raise ValueError(f"anchor must be one of {ANCHORS}; got {anchor!r}")
    if max_root_drop is not None and not (np.isfinite(max_root_drop) and max_root_drop >= 0):
        raise ValueError(f"max_root_drop must be None or a non-negative length in {motion.unit}; got {max_root_drop!r}")
    T = motion.n_frames
    for name, m in contacts.items():
        if np.shape(m) != (T,):
            raise ValueError(f"contact mask of {name!r} must have shape ({T},); got {np.shape(m)}")
    legs = _legs(motion, contacts)
    _, p = motion.global_transforms()
    targets = {}
    for name, hip, knee, ankle in legs:
        corr, w = pin_corrections(p[:, ankle], np.asarray(contacts[name], dtype=bool), int(blend_frames),
                               pin_height, anchor)
        targets[name] = (p[:, ankle] + corr, w > 0)
    return reach_ankle_targets(motion, targets, blend_frames=blend_frames, max_extension=max_extension,
                               max_root_drop=max_root_drop)


def reach_ankle_targets(motion: Motion, targets, *, blend_frames: int = 4, max_extension: float = 0.999,
                        max_root_drop: float | None = None) -> Motion:
    """Move each ankle to its target world position by two-bone IK of its leg, lowering the root where needed.

    :func:`foot_lock`'s second half, for callers that choose the targets themselves (e.g. the keypose
    synthesis' planted feet, :mod:`sdtg.synthesis.keypose_planting`).

    Parameters
    ----------
    motion : Motion
        Y up; the root's translation is its world position.
    targets : dict
        Ankle joint name -> (target (T, 3) world positions in ``motion.unit``, active (T,) bool): the
        frames where the ankle is moved to its target; elsewhere the leg is left as it is.
    blend_frames : int
        Half-width of the smoothing of the root's lowering (``2 * blend_frames + 1`` frames).
    max_extension, max_root_drop
        As :func:`foot_lock`.

    Returns
    -------
    Motion
        Local rotations of the hips, knees and ankles changed on active frames (ankles keep their world
        orientation), the root's height lowered where needed; bone lengths unchanged.
    """
    if int(blend_frames) != blend_frames or blend_frames < 0:
        raise ValueError(f"blend_frames must be a non-negative integer; got {blend_frames!r}")
    if not 0 < max_extension <= 1:
        raise ValueError(f"max_extension must be in (0, 1]; got {max_extension!r}")
    if max_root_drop is not None and not (np.isfinite(max_root_drop) and max_root_drop >= 0):
        raise ValueError(f"max_root_drop must be None or a non-negative length in {motion.unit}; got {max_root_drop!r}")
    T = motion.n_frames
    for name, (target, active) in targets.items():
        if np.shape(target) != (T, 3) or np.shape(active) != (T,):
            raise ValueError(f"target of {name!r} must be ({T}, 3) and its active mask ({T},); got "
                             f"{np.shape(target)}, {np.shape(active)}")
    legs = _legs(motion, targets)
    R, p = motion.global_transforms()
    sk = motion.skeleton

    # lower the root where a pinned ankle is out of reach: |rel + dy * UP| <= L for the least dy >= 0
    drop = np.zeros(T)
    for name, hip, knee, ankle in legs:
        target, active = targets[name]
        active = np.asarray(active, dtype=bool)
        reach = max_extension * (np.linalg.norm(p[:, knee] - p[:, hip], axis=1)
                                 + np.linalg.norm(p[:, ankle] - p[:, knee], axis=1))
        rel = target - p[:, hip]
        r_h2 = rel[:, 0] ** 2 + rel[:, 2] ** 2
        q = np.sqrt(np.maximum(reach ** 2 - r_h2, 0.0))
        need = np.where((r_h2 < reach ** 2) & active, np.maximum(-rel[:, 1] - q, 0.0), 0.0)
        drop = np.maximum(drop, need)
    if blend_frames > 0 and drop.any():
        # a moving max then a moving mean over the same window: smooth, and never below the need
        w = 2 * int(blend_frames) + 1
        drop = uniform_filter1d(maximum_filter1d(drop, size=w, mode="nearest"), size=w, mode="nearest")
    if max_root_drop is not None:
        drop = np.minimum(drop, max_root_drop)
    shift = -drop[:, None] * UP

    rotations = motion.rotations.copy()
    translations = motion.translations.copy()
    translations[:, 0] += shift
    for name, hip, knee, ankle in legs:
        target, active = targets[name]
        active = np.asarray(active, dtype=bool)
        f = np.flatnonzero(active)
        if f.size == 0:
            continue
        other = [h for _, h, _, _ in legs if h != hip]
        lateral = (p[f, hip] - p[f, other[0]]) if other else None
        _, _, dq1, dq2 = two_bone_ik(p[f, hip] + shift[f], p[f, knee] + shift[f], p[f, ankle] + shift[f],
                                     target[f], fallback_normal=lateral)
        thigh = dq1 @ R[f, hip]
        shin = dq2 @ R[f, knee]
        parent = sk.parents[hip]
        parent_R = R[f, parent] if parent >= 0 else np.eye(3)
        local = {hip: np.swapaxes(parent_R, -1, -2) @ thigh,
                 knee: np.swapaxes(thigh, -1, -2) @ shin,
                 ankle: np.swapaxes(shin, -1, -2) @ R[f, ankle]}
        for j, m in local.items():
            q = Rotation.from_matrix(m).as_quat()
            q *= np.where(np.sum(q * rotations[f, j], axis=1) < 0, -1.0, 1.0)[:, None]   # keep the hemisphere
            rotations[f, j] = q
    return Motion(sk.copy(), motion.frame_time, rotations, translations, motion.unit)
