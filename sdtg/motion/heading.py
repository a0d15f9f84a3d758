"""The heading frame of a walk: the yaw of the root's forward axis, and the root encoded in it.

DESIGN section 3's alternative to the paper's global root: the heading ``h`` is the yaw of the
root's forward axis projected on the floor (XZ), ``h = atan2(f_x, f_z)`` with
``f = R_root forward``, and ``H = R_y(h)``.  The root's velocity in that frame and the yaw rate
do not depend on where on the floor, or facing where, a walk is; decoding integrates them back
from an initial position and heading.  Used by :class:`~sdtg.motion.features.PoseEncoder`
with ``root="heading"``; its ``heading_smoothing`` averages the heading over about a gait
cycle (:func:`smoothed_heading`), so the yaw rate is the path's turning, not the pelvis' swing.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from sdtg.motion import presets
from sdtg.motion.rotations import yaw_rotation

UP = np.array([0.0, 1.0, 0.0])  # Y is up everywhere in sdtg
#: Local forward axis of a skeleton without hip roles to estimate it from.
DEFAULT_FORWARD = (0.0, 0.0, 1.0)
_MIN_HEADING_NORM = 1e-6  # |horizontal part of the forward axis| below which yaw is undefined


def estimate_forward_axis(motions, names: list[str]) -> np.ndarray:
    """The root's forward axis in its own frame, ``left x up``, from motions on one skeleton.

    ``left`` is the mean left-minus-right hip vector (roles ``l_upleg``/``r_upleg`` of
    :mod:`sdtg.motion.presets`) and ``up`` the mean world vertical, both in the root's frame.

    Parameters
    ----------
    motions : list of Motion
        On the skeleton whose joint names are ``names`` (root first).
    names : list of str

    Returns
    -------
    ndarray (3,)
        Unit vector; :data:`DEFAULT_FORWARD` (local +Z) for a skeleton without those roles,
        or when the hips are parallel to the vertical.
    """
    try:
        roles = presets.role_map(names)
    except KeyError:
        roles = {}
    if "l_upleg" not in roles or "r_upleg" not in roles:
        return np.array(DEFAULT_FORWARD)
    li, ri = names.index(roles["l_upleg"]), names.index(roles["r_upleg"])
    left, up = np.zeros(3), np.zeros(3)
    for m in motions:
        R, p = m.global_transforms()
        Rt = np.swapaxes(R[:, 0], -1, -2)  # world -> root frame
        left += np.einsum("tab,tb->a", Rt, p[:, li] - p[:, ri])
        up += np.einsum("tab,b->a", Rt, UP)
    f = np.cross(left, up)
    n = np.linalg.norm(f)
    if n < 1e-9 * max(np.linalg.norm(left) * np.linalg.norm(up), 1e-300):
        return np.array(DEFAULT_FORWARD)
    return f / n


def heading_angles(root_rot: Rotation, forward: np.ndarray) -> np.ndarray:
    """Heading (yaw, radians) of each root rotation: ``atan2(f_x, f_z)``, ``f = R forward``.

    Parameters
    ----------
    root_rot : scipy.spatial.transform.Rotation
        The root's world rotations, one per frame.
    forward : ndarray (3,)
        Unit forward axis in the root's frame.

    Returns
    -------
    ndarray (T,)

    Raises
    ------
    ValueError
        The forward axis is vertical in some frame (the heading is undefined there).
    """
    f = root_rot.apply(forward)
    horiz = np.hypot(f[:, 0], f[:, 2])
    bad = np.flatnonzero(horiz < _MIN_HEADING_NORM)
    if bad.size:
        raise ValueError(
            f"the root's forward axis {forward.round(4).tolist()} is vertical at frames "
            f"{bad[:10].tolist()}{'...' if bad.size > 10 else ''}: the heading is undefined; "
            'use root="global" or another forward axis'
        )
    return np.arctan2(f[:, 0], f[:, 2])


def smoothed_heading(heading: np.ndarray, sigma_frames: float) -> np.ndarray:
    """The heading averaged over about a gait cycle: a Gaussian filter on the unwrapped yaw.

    The pelvis' own yaw swings with every stride (by 5-15 degrees on the shared Bandai walks),
    so its instantaneous rate oscillates within a cycle, and an HMM's state means of that rate
    need not sum to the walk's net turn over a cycle: a long synthesis then curves (issue 21).
    Averaged over about a cycle, the heading is the direction of travel, its rate the path's
    curvature; the stride's swing moves into the root's rotation relative to the heading, a
    periodic static dimension.  Any heading signal decodes exactly
    (:func:`integrate_heading_root` and the root's relative rotation undo each other), so the
    encoding stays exact.

    Parameters
    ----------
    heading : ndarray (T,)
        Radians (:func:`heading_angles`), wrapped or not.
    sigma_frames : float
        The Gaussian's standard deviation in frames; 0 returns ``heading`` unchanged.  The
        ends are extended by their own value (``mode="nearest"``).

    Returns
    -------
    ndarray (T,)
        Unwrapped (continuous) when smoothed.
    """
    sigma = float(sigma_frames)
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma_frames must be a finite number >= 0; got {sigma_frames!r}")
    h = np.asarray(heading, dtype=float)
    if sigma == 0 or h.size < 2:
        return h
    return gaussian_filter1d(np.unwrap(h), sigma, mode="nearest")


def heading_root_features(pos: np.ndarray, heading: np.ndarray, dt: float) -> list[np.ndarray]:
    """The root's height, heading-frame velocity and yaw rate (forward differences).

    Parameters
    ----------
    pos : ndarray (T, 3)
        World root positions.
    heading : ndarray (T,)
        :func:`heading_angles`.
    dt : float
        Seconds per frame.

    Returns
    -------
    [height (T, 1), hvel (T, 3), yawrate (T, 1)]
        ``hvel_t = H_t^-1 (p_{t+1} - p_t) / dt`` and ``yawrate_t = wrap(h_{t+1} - h_t) / dt``,
        the last frame repeating the previous value.
    """
    T, h = len(pos), heading
    hvel = np.zeros((T, 3))
    dh = np.zeros(T)
    if T > 1:  # forward differences, the last frame repeating the previous value
        hvel[:-1] = yaw_rotation(-h[:-1]).apply(pos[1:] - pos[:-1]) / dt
        hvel[-1] = hvel[-2]
        dh[:-1] = np.angle(np.exp(1j * (h[1:] - h[:-1])))  # wrap to (-pi, pi]
        dh[-1] = dh[-2]
    return [pos[:, 1:2], hvel, (dh / dt)[:, None]]


def integrate_heading_root(hvel: np.ndarray, yawrate: np.ndarray, initial_position: np.ndarray,
                           initial_heading: float, dt: float) -> tuple[Rotation, np.ndarray]:
    """The headings and planar root positions a heading-frame velocity and yaw rate integrate to.

    Parameters
    ----------
    hvel : ndarray (T, 3)
        Root velocity in the heading frame.
    yawrate : ndarray (T,)
        Radians per second.
    initial_position : ndarray (3,)
        World root position at frame 0.
    initial_heading : float
        Heading at frame 0 (radians).
    dt : float

    Returns
    -------
    H : Rotation
        ``R_y(h_t)`` per frame.
    planar : ndarray (T, 3)
        Root positions (use x and z: the height is encoded, not integrated).
    """
    h = initial_heading + np.concatenate([[0.0], np.cumsum(yawrate[:-1] * dt)])
    H = yaw_rotation(h)
    step = H.apply(hvel) * dt
    planar = initial_position + np.concatenate([np.zeros((1, 3)), np.cumsum(step[:-1], axis=0)])
    return H, planar
