"""Rotation maths: Euler angles, quaternions and exponential maps, vectorised over frames and joints.

One home for the conversions the BVH reader and writer (:mod:`sdtg.motion.bvh`), the pose
encoder (:mod:`sdtg.motion.features`) and synthesis (:mod:`sdtg.synthesis.mlpg`) share.
Conventions, everywhere in sdtg:

* quaternions are scalar-last ``[x, y, z, w]``, as scipy's ``Rotation.as_quat``;
* a BVH channel list such as ``Zrotation Xrotation Yrotation`` is an *intrinsic* rotation
  ``R = Rz(z) @ Rx(x) @ Ry(y)``, angles in degrees (scipy's upper-case ``from_euler`` order);
* an exponential map (rotation vector) ``r = u theta`` is the rotation by ``theta = |r|``
  about the unit axis ``u``; the body-frame angular velocity of ``R_t`` is
  ``w = rotvec(R_t^-1 R_{t+1}) / dt``;
* Y is up, so a heading (yaw) is a rotation about Y.

scipy's ``Rotation`` products and ``as_rotvec`` cost ~2-3 us per rotation; the plain numpy
forms here of the same formulas are several times faster on (T, J) arrays.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "AXIS_INDEX",
    "body_angular_velocity",
    "cross_matrix",
    "euler_quaternion_components",
    "euler_to_quat",
    "exp_map_rate",
    "half_angle_cos_sin",
    "mean_rotations",
    "nearest_representative",
    "normalise_quaternions",
    "quat_conjugate",
    "quat_multiply",
    "quat_to_euler",
    "quat_to_rotvec",
    "right_jacobian",
    "unwrap_rotvec",
    "yaw_rotation",
]

#: Index of each coordinate axis by its upper-case name (BVH channel names start with it).
AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}
TWO_PI = 2.0 * np.pi
_Y_AXIS = np.array([0.0, 1.0, 0.0])  # Y is up everywhere in sdtg


# ----------------------------------------------------------------------------------------------
# Euler angles (BVH channels)
# ----------------------------------------------------------------------------------------------
def half_angle_cos_sin(angles_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``cos(a / 2)`` and ``sin(a / 2)`` of angles ``a`` in degrees, from one tangent.

    numpy's float64 ``tan`` is vectorised and its ``sin`` and ``cos`` are not (here
    ``tan`` costs about a tenth of ``sin`` plus ``cos``), so both come from ``u = tan(a/4)``:
    ``cos(a/2) = (1 - u^2) / (1 + u^2)`` and ``sin(a/2) = 2u / (1 + u^2)``, exact identities
    whose rounding stays at a few 1e-16 absolute, also where ``u`` is huge (``a`` near
    +-360). Angles beyond +-720 degrees are first reduced exactly (``fmod``; the half
    angle's period is 720), which keeps their rotation exact where converting a large
    angle to radians would not.

    Parameters
    ----------
    angles_deg : ndarray
        Angles in degrees, any shape.

    Returns
    -------
    cos_half, sin_half : ndarray, shape of ``angles_deg``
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


def _mul_or_zero(x, y):
    """Product where ``None`` stands for an exact zero (skips work on the zero terms)."""
    return None if x is None or y is None else x * y


def _add_or_zero(x, y, sign=1.0):
    """``x + sign * y`` where ``None`` stands for an exact zero (``sign`` is +1 or -1)."""
    if y is None:
        return x
    if x is None:
        return y if sign > 0 else -y
    return x + y if sign > 0 else x - y


def euler_quaternion_components(order: str, half_cos_sin: list) -> list:
    """Quaternion components ``[x, y, z, w]`` of intrinsic Euler angles.

    ``half_cos_sin[k]`` is ``(cos, sin)`` of half the angles about axis ``order[k]``
    (:func:`half_angle_cos_sin`). ``q = q_1 q_2 q_3``, each factor ``(s e_a, c)`` a
    rotation about one coordinate axis; terms known to be zero (``None``) are skipped,
    so three axes cost 16 products rather than 48.

    Parameters
    ----------
    order : str
        Upper-case axis sequence, e.g. ``"ZXY"`` (one to three axes).
    half_cos_sin : list of (ndarray, ndarray)
        One ``(cos, sin)`` pair of half angles per axis of ``order``, all of one shape.

    Returns
    -------
    list of 4 ndarray or None
        ``[x, y, z, w]``; ``None`` for a component that is exactly zero (for an empty
        ``order`` all four, the identity's ``w = 1`` left to the caller).
    """
    v: list = [None, None, None]
    w = None  # None here: the identity's w = 1, handled on the first axis
    for k, axis in enumerate(order):
        a = AXIS_INDEX[axis]
        c, s = half_cos_sin[k]
        if w is None:
            w, v = c, [None, None, None]
            v[a] = s
            continue
        b, d = (a + 1) % 3, (a + 2) % 3
        # (w, v) * (c, s e_a) = (w c - s v_a, c v + s w e_a + s v x e_a),
        # with v x e_a = v_d e_b - v_b e_d for the cyclic successors b, d of a
        new_w = _add_or_zero(w * c, _mul_or_zero(s, v[a]), -1.0)
        new_v = [None, None, None]
        new_v[a] = _add_or_zero(_mul_or_zero(v[a], c), s * w)
        new_v[b] = _add_or_zero(_mul_or_zero(v[b], c), _mul_or_zero(s, v[d]))
        new_v[d] = _add_or_zero(_mul_or_zero(v[d], c), _mul_or_zero(s, v[b]), -1.0)
        v, w = new_v, new_w
    if w is None:
        return [None, None, None, None]
    return v + [w]


def euler_to_quat(order: str, angles_deg: np.ndarray) -> np.ndarray:
    """Intrinsic Euler angles (degrees) to scalar-last quaternions.

    Same rotations as ``Rotation.from_euler(order, angles_deg, degrees=True)`` for an
    upper-case ``order`` (exactly so for angles beyond +-720 degrees, which are reduced
    before any rounding), several times faster than scipy 1.17 on large batches, which
    keeps :func:`~sdtg.motion.bvh.read_bvh` fast: ``q = q_1 q_2 q_3``, each factor a rotation about one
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
    comps = euler_quaternion_components(order, [half_angle_cos_sin(angles[..., k]) for k in range(len(order))])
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
    (3e-6 cm on a 1 m lever), too much for :func:`~sdtg.motion.bvh.write_bvh`'s accuracy promise. Here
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
    axes = [AXIS_INDEX[a] for a in order]
    if sorted(axes) != [0, 1, 2]:
        raise ValueError(f"order must name three distinct axes, e.g. 'ZXY'; got {order!r}")
    # Relabel coordinates so the order becomes XYZ: m[r, s] = R[order[r], order[s]].
    # An odd relabelling is improper and flips the sign of every angle.
    sign = 1.0 if order in ("XYZ", "YZX", "ZXY") else -1.0
    from scipy.spatial.transform import Rotation   # here: a BVH read needs no scipy.spatial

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


# ----------------------------------------------------------------------------------------------
# quaternions
# ----------------------------------------------------------------------------------------------
def normalise_quaternions(q: np.ndarray) -> np.ndarray:
    """Quaternions ``q`` (..., 4) scaled to unit length."""
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of scalar-last quaternions (rotation ``a`` after ``b``).

    Parameters
    ----------
    a, b : ndarray, shape (..., 4)
        Broadcast against each other.

    Returns
    -------
    ndarray, shape (..., 4)
    """
    av, aw, bv, bw = a[..., :3], a[..., 3:], b[..., :3], b[..., 3:]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv),
                           aw * bw - np.sum(av * bv, axis=-1, keepdims=True)], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugates ``(-v, w)`` of scalar-last quaternions (..., 4): the inverse rotations of unit ones."""
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Principal rotation vectors (angle in [0, pi]) of unit scalar-last quaternions.

    Parameters
    ----------
    q : ndarray, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 3)
        ``u * angle``; either sign of a quaternion gives the same vector.
    """
    q = np.where(q[..., 3:] < 0, -q, q)
    v, w = q[..., :3], q[..., 3]
    n = np.linalg.norm(v, axis=-1)
    small = n < 1e-6
    # angle / sin(angle / 2) via atan2, with its series at n -> 0 (then w ~ 1)
    scale = np.where(small, (2.0 / w) * (1.0 - n * n / (3.0 * w * w)),
                     2.0 * np.arctan2(n, w) / np.where(small, 1.0, n))
    return v * scale[..., None]


def body_angular_velocity(q: np.ndarray, dt: float) -> np.ndarray:
    """Body-frame angular velocity ``rotvec(R_t^-1 R_{t+1}) / dt`` of unit quaternions.

    A forward difference, the last frame repeating the previous value (a one-frame
    sequence has zero velocity), as the pose encoder's velocities.

    Parameters
    ----------
    q : ndarray, shape (T, ..., 4)
        Unit quaternions, frames along axis 0.
    dt : float
        Seconds per frame.

    Returns
    -------
    ndarray, shape (T, ..., 3)
        Radians per second, in each rotation's own (body) frame.
    """
    w = np.zeros(q.shape[:-1] + (3,))
    if len(q) > 1:
        w[:-1] = quat_to_rotvec(quat_multiply(quat_conjugate(q[:-1]), q[1:])) / dt
        w[-1] = w[-2]
    return w


def mean_rotations(quaternions: np.ndarray) -> np.ndarray:
    """Chordal L2 mean rotation of each column of unit quaternions (sign-invariant).

    The mean of ``q_1..q_T`` is the unit eigenvector of the largest eigenvalue of
    ``sum_t q_t q_t^T`` (Markley et al. 2007; ``scipy.spatial.transform.Rotation.mean``),
    so ``q`` and ``-q`` count as the same rotation.

    Parameters
    ----------
    quaternions : ndarray, shape (T, J, 4)
        Scalar-last unit quaternions, frames along axis 0.

    Returns
    -------
    ndarray, shape (J, 4)
        One unit quaternion per column, scalar part >= 0.
    """
    q = np.asarray(quaternions, dtype=float)
    if q.ndim != 3 or q.shape[-1] != 4 or len(q) == 0:
        raise ValueError(f"quaternions must have shape (T, J, 4) with T >= 1; got {q.shape}")
    _, vecs = np.linalg.eigh(np.einsum("tja,tjb->jab", q, q))
    mean = vecs[..., -1]
    return np.where(mean[:, 3:] < 0, -mean, mean)


def yaw_rotation(yaw: np.ndarray) -> Rotation:
    """Rotations about the vertical (Y) axis by ``yaw`` radians.

    Parameters
    ----------
    yaw : array-like
        Angles in radians, any shape (flattened).

    Returns
    -------
    scipy.spatial.transform.Rotation
        One rotation per angle.
    """
    yaw = np.asarray(yaw, dtype=float).reshape(-1)
    from scipy.spatial.transform import Rotation   # here: a BVH read needs no scipy.spatial

    return Rotation.from_rotvec(yaw[:, None] * _Y_AXIS)


# ----------------------------------------------------------------------------------------------
# exponential maps
# ----------------------------------------------------------------------------------------------
def unwrap_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Make a sequence of rotation vectors continuous along axis 0 (no 2*pi jumps).

    A rotation ``r = u * theta`` (``|u| = 1``) is also represented by every vector
    ``u * (theta + 2*pi*k)``, ``k`` integer (``k < 0`` flips the axis).  scipy's
    ``as_rotvec`` returns the one with ``theta`` in ``[0, pi]``, so a joint spinning through
    180 degrees jumps from ``u*pi`` to ``-u*pi``.  Frame by frame, this function picks the
    representative nearest (Euclidean) the previous *unwrapped* vector ``p``:
    ``|u*phi - p|^2`` is a parabola in ``phi`` with vertex ``u . p``, so the nearest grid
    point is ``k = round((u . p - theta) / (2*pi))``.  Frames at the identity (``theta = 0``)
    inherit the previous frame's axis, so a spin through exactly 360 degrees stays at
    ``2*pi`` instead of falling back to zero.

    Parameters
    ----------
    rotvec : ndarray, shape (T, ..., 3)
        Rotation vectors; axis 0 is time, any further leading axes (joints, ...) are
        independent sequences.

    Returns
    -------
    ndarray, shape (T, ..., 3)
        Rotation vectors of the same rotations, continuous along axis 0.  Frame 0 is
        returned unchanged.

    Notes
    -----
    Axes, angles and the products ``u_t . u_{t-1}`` are computed for all frames at once;
    only the scalar recursion on the unwrapped angle loops over time (it depends on the
    previous frame's choice), vectorised over all other axes.
    """
    r = np.asarray(rotvec, dtype=float)
    if r.ndim < 2 or r.shape[-1] != 3:
        raise ValueError(f"rotvec must have shape (T, ..., 3); got {r.shape}")
    T = r.shape[0]
    if T < 2:
        return r.copy()
    theta = np.linalg.norm(r, axis=-1)
    valid = theta > 0.0
    axis = np.where(valid[..., None], r / np.where(valid, theta, 1.0)[..., None], 0.0)
    # Identity frames carry the last defined axis forward (index forward-fill).
    t_index = np.arange(T).reshape((T,) + (1,) * (theta.ndim - 1))
    last_valid = np.maximum.accumulate(np.where(valid, t_index, 0), axis=0)
    axis = np.take_along_axis(axis, last_valid[..., None], axis=0)
    cos_step = np.sum(axis[1:] * axis[:-1], axis=-1)  # u_t . u_{t-1}
    phi = np.empty_like(theta)
    phi[0] = theta[0]
    for t in range(1, T):  # recursion: each choice depends on the previous one
        k = np.round((cos_step[t - 1] * phi[t - 1] - theta[t]) / TWO_PI)
        phi[t] = theta[t] + TWO_PI * k
    return axis * phi[..., None]


def nearest_representative(rotvec: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The exp map of the same rotation as ``rotvec`` nearest (Euclidean) ``reference``.

    ``u * (theta + 2*pi*k)`` are all the exp maps of one rotation; ``|u phi - p|^2`` is a
    parabola in ``phi`` with vertex ``u . p``, so ``k = round((u . p - theta) / (2*pi))``
    (the rule :func:`unwrap_rotvec` applies frame to frame).  Identity rotations stay zero.

    Parameters
    ----------
    rotvec, reference : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    r = np.asarray(rotvec, dtype=float)
    p = np.broadcast_to(np.asarray(reference, dtype=float), r.shape)
    theta = np.linalg.norm(r, axis=-1)
    u = np.where(theta[..., None] > 0, r / np.where(theta > 0, theta, 1.0)[..., None], 0.0)
    k = np.round((np.sum(u * p, axis=-1) - theta) / TWO_PI)
    return u * (theta + TWO_PI * k)[..., None]


def exp_map_rate(rotvec: np.ndarray, angvel: np.ndarray) -> np.ndarray:
    """Exact time derivative of an exponential map, given the body-frame angular velocity.

    With ``R = exp([r]x)`` and body-frame angular velocity ``w`` (``R^-1 dR/dt = [w]x``),
    ``w = J_r(r) dr/dt``, where ``J_r`` is the right Jacobian of SO(3).  Hence

    ``dr/dt = J_r(r)^-1 w = w + 1/2 r x w + (1/theta^2 - (1 + cos theta) / (2 theta sin theta)) r x (r x w)``

    with ``theta = |r|``.  :class:`~sdtg.motion.features.PoseEncoder` stores ``w`` (finite-difference estimate)
    as the derivative of ``r``; that is exact when the rotation axis is fixed (then
    ``r x w = 0``) and otherwise off by the two cross-product terms, ``O(theta |w|)``.

    Parameters
    ----------
    rotvec : ndarray, shape (..., 3)
        Exponential maps ``r`` (any length except nonzero multiples of 2*pi, where the
        map is singular).
    angvel : ndarray, shape (..., 3)
        Body-frame angular velocities ``w`` (rad per unit time).

    Returns
    -------
    ndarray, shape (..., 3)
        ``dr/dt`` in the same time unit as ``angvel``.
    """
    r = np.asarray(rotvec, dtype=float)
    w = np.asarray(angvel, dtype=float)
    if r.shape[-1:] != (3,) or w.shape[-1:] != (3,):
        raise ValueError(f"rotvec and angvel must end in a 3-axis; got {r.shape} and {w.shape}")
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    small = theta < 1e-4
    ts = np.where(small, 1.0, theta)
    coef = np.where(
        small,
        1.0 / 12.0 + theta**2 / 720.0,  # Taylor series of the coefficient at theta -> 0
        1.0 / ts**2 - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)),
    )
    rxw = np.cross(r, w)
    return w + 0.5 * rxw + coef * np.cross(r, rxw)


def cross_matrix(r):
    """Cross-product matrices ``[r]x`` (``[r]x v = r x v``).

    Parameters
    ----------
    r : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    Z = np.zeros(r.shape + (3,))
    Z[..., 0, 1], Z[..., 0, 2] = -r[..., 2], r[..., 1]
    Z[..., 1, 0], Z[..., 1, 2] = r[..., 2], -r[..., 0]
    Z[..., 2, 0], Z[..., 2, 1] = -r[..., 1], r[..., 0]
    return Z


def right_jacobian(rotvec: np.ndarray) -> np.ndarray:
    """Right Jacobian of SO(3) at exponential maps ``rotvec`` (..., 3) -> (..., 3, 3).

    exp(r + d) = exp(r) exp(J_r(r) d) + O(|d|^2), so the body-frame angular velocity is
    w = J_r(r) dr/dt (the inverse of :func:`exp_map_rate`):
    J_r = I - (1 - cos t)/t^2 [r]x + (t - sin t)/t^3 [r]x^2, t = |r| (series below t = 1e-4).

    Parameters
    ----------
    rotvec : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    r = np.asarray(rotvec, dtype=float)
    t = np.linalg.norm(r, axis=-1)[..., None, None]
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    a = np.where(small, 0.5 - t ** 2 / 24.0, (1.0 - np.cos(ts)) / ts ** 2)
    b = np.where(small, 1.0 / 6.0 - t ** 2 / 120.0, (ts - np.sin(ts)) / ts ** 3)
    H = cross_matrix(r)
    return np.eye(3) - a * H + b * (H @ H)
