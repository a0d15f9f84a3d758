"""Motions that really have a gait defect, made from real takes or the walker (issue 21).

Each edit's effect is known in closed form, so a measure can be checked against it:

* :func:`curved`: the walk's heading integrates a constant bias, ``deg_per_m`` degrees per metre
  walked (every frame's body turned about the vertical; the hips' steps keep their lengths);
* :func:`dropped_swings`: each swing of one foot holds its highest pose and then lands in one
  frame, a drop of the apex height;
* :func:`sunk`: the whole body lowered smoothly by ``depth`` in a window of frames;
* :func:`glide`: one mid-stride pose, frozen, translated forward at a constant speed;
* :func:`crossed_walker`: the procedural walker with its footprints on the wrong sides.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from sdtg.motion.contact import detect_contacts
from sdtg.motion.motion import Motion, metres_per_unit
from sdtg.motion.presets import role_map


def joint_positions(motion: Motion, role: str) -> np.ndarray:
    """World positions (T, 3) of the joint playing ``role``."""
    return motion.world_positions()[:, motion.joint_names.index(role_map(motion.joint_names)[role])]


def _rigid(motion: Motion, yaw: np.ndarray, shift: np.ndarray) -> Motion:
    """Every frame's body turned by ``yaw[t]`` (rad, about +Y through the origin), then moved by
    ``shift[t]`` (motion unit): joint 0's world rotation and translation change, nothing else."""
    R = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0]))
    q = motion.rotations.copy()
    t = motion.translations.copy()
    q[:, 0] = (R * Rotation.from_quat(q[:, 0])).as_quat()
    t[:, 0] = R.apply(t[:, 0]) + shift
    return Motion(motion.skeleton.copy(), motion.frame_time, q, t, motion.unit)


def curved(motion: Motion, deg_per_m: float) -> Motion:
    """The walk with its heading turning by ``deg_per_m`` per metre the hips walk (counter-clockwise
    seen from above for a positive bias): frame t's body is turned by the bias times the floor
    distance walked before it, and placed so that every step of the hips keeps its length."""
    hips = joint_positions(motion, "hips")
    step = np.diff(hips[:, [0, 2]], axis=0)
    walked = np.concatenate([[0.0], np.cumsum(np.linalg.norm(step, axis=1))]) * metres_per_unit(motion.unit)
    yaw = np.radians(deg_per_m) * walked
    R = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0]))
    d = np.diff(hips, axis=0)
    turned = np.vstack([hips[:1], hips[:1] + np.cumsum(R[:-1].apply(d), axis=0)])      # hips'(t)
    return _rigid(motion, yaw, turned - R.apply(hips))


def _swings(motion: Motion, role: str) -> list[tuple[int, int]]:
    """(first, one past last) frame of each complete swing of a foot (its ankle's contacts)."""
    ankle = joint_positions(motion, role)
    c = detect_contacts(ankle[:, None], motion.fps, motion.unit)[:, 0]
    edges = np.diff(np.concatenate([[1], c.astype(np.int8), [1]]))
    starts, stops = np.flatnonzero(edges == -1), np.flatnonzero(edges == 1)
    return [(a, b) for a, b in zip(starts, stops) if a > 0 and b < motion.n_frames]


def dropped_swings(motion: Motion, role: str = "l_foot") -> tuple[Motion, float]:
    """Each complete swing of ``role`` holds the pose of its highest frame until the frame before
    it lands, then lands: the ankle drops the apex height in one frame.

    Returns
    -------
    motion : Motion
    drop : float
        The largest one-frame drop of the ankle, metres (apex minus landing height).
    """
    ankle_y = joint_positions(motion, role)[:, 1]
    q, t = motion.rotations.copy(), motion.translations.copy()
    drops = []
    for a, b in _swings(motion, role):
        apex = a + int(np.argmax(ankle_y[a:b]))
        q[apex:b] = q[apex]
        t[apex:b] = t[apex]
        drops.append(ankle_y[apex] - ankle_y[b])
    out = Motion(motion.skeleton.copy(), motion.frame_time, q, t, motion.unit)
    return out, float(max(drops)) * metres_per_unit(motion.unit)


def sunk(motion: Motion, depth: float, start: int, stop: int, ramp: int = 10) -> Motion:
    """The whole body ``depth`` (motion unit) lower in frames ``start:stop``, sinking and rising over
    ``ramp`` frames inside them (a smoothstep: no stomp, the peak acceleration is 6 depth / ramp time^2)."""
    k = np.arange(motion.n_frames)
    u = np.clip(np.minimum(k - start, stop - 1 - k) / ramp, 0.0, 1.0)
    shift = np.zeros((motion.n_frames, 3))
    shift[:, 1] = -depth * u * u * (3 - 2 * u)
    return _rigid(motion, np.zeros(motion.n_frames), shift)


def glide(motion: Motion, frame: int, speed_m_s: float, n_frames: int | None = None) -> Motion:
    """Pose ``frame`` frozen for ``n_frames`` (default: as many as the take) and translated along the
    take's net walking direction at ``speed_m_s``: a walk without steps."""
    n = motion.n_frames if n_frames is None else int(n_frames)
    hips = joint_positions(motion, "hips")
    direction = hips[-1] - hips[0]
    direction[1] = 0.0
    direction /= np.linalg.norm(direction)
    q = np.repeat(motion.rotations[frame:frame + 1], n, axis=0)
    t = np.repeat(motion.translations[frame:frame + 1], n, axis=0)
    t[:, 0] += np.outer(np.arange(n) * motion.frame_time * speed_m_s / metres_per_unit(motion.unit), direction)
    return Motion(motion.skeleton.copy(), motion.frame_time, q, t, motion.unit)


def crossed_walker(monkeypatch, n_frames: int = 240, **style) -> Motion:
    """The walker with each footprint on the other foot's side (``FOOT_TRACK_HALF`` negated): its
    left ankle is right of its right ankle in every frame."""
    from sdtg.motion import walker

    monkeypatch.setattr(walker, "FOOT_TRACK_HALF", -walker.FOOT_TRACK_HALF)
    return walker.generate_walk(style or None, n_frames=n_frames)
