"""Pose vectors: the paper's 120-D pose space and its exact inverse.

:class:`PoseEncoder` turns a :class:`~sdtg.motion.motion.Motion` into one pose vector per
frame and back.  The paper (section III) describes the space as "the global position,
global velocity, joint rotations and angular velocities of joints together form a 120D
pose space" for 19 joints parameterised by exponential maps; DESIGN section 3 adds a
heading-relative alternative for the root, because a global position does not stay
stationary on a straight walk.

Two module-level helpers are public because synthesis needs them too:
:func:`unwrap_rotvec` (continuous exponential maps along a sequence) and
:func:`exp_map_rate` (the exact time derivative of an exponential map given a body-frame
angular velocity, i.e. the correction to the approximation "d rot / dt = angvel").
"""
from __future__ import annotations

import warnings
from collections import namedtuple
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from sdtg.motion import presets
from sdtg.motion.motion import Motion, canonical_quaternions
from sdtg.motion.skeleton import resample, select_joints

__all__ = [
    "FeatureDim",
    "NotFittedError",
    "PoseEncoder",
    "exp_map_rate",
    "mean_rotations",
    "nearest_representative",
    "unwrap_rotvec",
]

TWO_PI = 2.0 * np.pi
UP = np.array([0.0, 1.0, 0.0])  # Y is up everywhere in sdtg

#: One dimension of the pose vector: which joint, which quantity, which axis.
#: ``quantity`` is one of ``"pos"``, ``"vel"``, ``"rot"``, ``"angvel"`` (paper layout) or,
#: for the root in heading mode, ``"height"``, ``"hvel"``, ``"yawrate"``.
FeatureDim = namedtuple("FeatureDim", ["joint", "quantity", "axis"])

#: Quantities whose dimensions are time derivatives (per second) of other quantities.
VELOCITY_OF = {"vel": "pos", "angvel": "rot"}

_ROOT_MODES = ("global", "heading")
_CHARTS = ("mean", "absolute")
_MIN_HEADING_NORM = 1e-6  # |horizontal part of the forward axis| below which yaw is undefined
_BONE_TOLERANCE = 1e-6    # (motion unit) variation of a bone vector that the pose vector drops


class NotFittedError(ValueError, AttributeError):
    """Raised when a :class:`PoseEncoder` is used before :meth:`PoseEncoder.fit`.

    Mirrors ``sklearn.exceptions.NotFittedError`` (also a ValueError and an
    AttributeError) without depending on scikit-learn.
    """


# ----------------------------------------------------------------------------------------
# exponential-map helpers
# ----------------------------------------------------------------------------------------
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


def exp_map_rate(rotvec: np.ndarray, angvel: np.ndarray) -> np.ndarray:
    """Exact time derivative of an exponential map, given the body-frame angular velocity.

    With ``R = exp([r]x)`` and body-frame angular velocity ``w`` (``R^-1 dR/dt = [w]x``),
    ``w = J_r(r) dr/dt``, where ``J_r`` is the right Jacobian of SO(3).  Hence

    ``dr/dt = J_r(r)^-1 w = w + 1/2 r x w + (1/theta^2 - (1 + cos theta) / (2 theta sin theta)) r x (r x w)``

    with ``theta = |r|``.  :class:`PoseEncoder` stores ``w`` (finite-difference estimate)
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


def _yaw_rotation(yaw: np.ndarray) -> Rotation:
    """Rotations about the vertical (Y) axis by ``yaw`` radians."""
    yaw = np.asarray(yaw, dtype=float).reshape(-1)
    return Rotation.from_rotvec(yaw[:, None] * UP)


def _forward_difference(x: np.ndarray, dt: float) -> np.ndarray:
    """``(x[t+1] - x[t]) / dt`` along axis 0; the last frame repeats the previous value."""
    v = np.zeros_like(x)
    if len(x) > 1:
        v[:-1] = (x[1:] - x[:-1]) / dt
        v[-1] = v[-2]
    return v


# scipy's Rotation products and as_rotvec cost ~2-3 us per rotation here; these plain
# numpy forms of the same formulas are several times faster on (T, J) arrays.
def _normalise(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of scalar-last quaternions (rotation ``a`` after ``b``)."""
    av, aw, bv, bw = a[..., :3], a[..., 3:], b[..., :3], b[..., 3:]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv),
                           aw * bw - np.sum(av * bv, axis=-1, keepdims=True)], axis=-1)


def _quat_conj(q: np.ndarray) -> np.ndarray:
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def _quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Principal rotation vectors (angle in [0, pi]) of unit scalar-last quaternions."""
    q = np.where(q[..., 3:] < 0, -q, q)
    v, w = q[..., :3], q[..., 3]
    n = np.linalg.norm(v, axis=-1)
    small = n < 1e-6
    # angle / sin(angle / 2) via atan2, with its series at n -> 0 (then w ~ 1)
    scale = np.where(small, (2.0 / w) * (1.0 - n * n / (3.0 * w * w)),
                     2.0 * np.arctan2(n, w) / np.where(small, 1.0, n))
    return v * scale[..., None]


def _angular_velocity(q: np.ndarray, dt: float) -> np.ndarray:
    """Body-frame angular velocity ``rotvec(R_t^-1 R_{t+1}) / dt`` of unit quaternions (T, J, 4)."""
    w = np.zeros(q.shape[:-1] + (3,))
    if len(q) > 1:
        w[:-1] = _quat_to_rotvec(_quat_mul(_quat_conj(q[:-1]), q[1:])) / dt
        w[-1] = w[-2]
    return w


# ----------------------------------------------------------------------------------------
# the encoder
# ----------------------------------------------------------------------------------------
class PoseEncoder:
    """Encode motions as pose vectors (paper section III, DESIGN section 3) and back.

    Parameters
    ----------
    joints : "paper19", list of str or None, default "paper19"
        Joints to keep.  ``"paper19"`` resolves the paper's 19 major joints on the
        fitted skeleton (:func:`sdtg.motion.presets.paper19_joints`); ``None`` keeps
        every joint but static roots: a root that never moves in any fitted motion and has a
        single child (e.g. Bandai's floor-level ``joint_Root`` above the moving ``Hips``) is
        left out, since the pose vector encodes only the root's translation and the child's
        would be lost.  Dropped joints are folded into the kept ones by
        :func:`sdtg.motion.skeleton.select_joints` (world transforms are preserved).
    root : {"global", "heading"}, default "global"
        How the root's position and orientation enter the vector (layouts below).
    fps : float or None, default None
        If given, every motion is first resampled to this rate
        (:func:`sdtg.motion.skeleton.resample`, slerp); the paper used ``1000/30``
        (33.3 fps).  If None, all motions must share one frame time.
    forward : "auto" or array-like of 3 floats, default "auto"
        The root's forward axis in its local frame, used only by ``root="heading"``.
        ``"auto"`` estimates it at fit time as ``left x up``, with ``left`` the mean
        left-minus-right hip vector (roles ``l_upleg``/``r_upleg`` of
        :mod:`sdtg.motion.presets`) and ``up`` the mean world vertical, both in the
        root's frame; skeletons without those roles fall back to local +Z.

    Attributes
    ----------
    skeleton_ : Skeleton
        The selected skeleton (kept joints only); decoded motions use it.
    joints_ : list of str
        Kept joint names, in skeleton order (the order of the per-joint blocks).
    root_joint_ : str
        Name of the kept root joint.
    frame_time_ : float
        Seconds per frame of encoded motions (``1 / fps`` when ``fps`` is given).
    unit_ : str
        Length unit of positions and velocities; motions in another unit are
        converted on the way in.
    bone_offsets_ : ndarray, shape (J, 3)
        Local translation of every non-root kept joint (row 0, the root, is unused),
        averaged over the fitted frames.  The pose vector does not carry bone vectors;
        decoding uses these.
    forward_ : ndarray, shape (3,) or None
        Unit forward axis in the root's frame (heading mode), else None.
    feature_spec_ : list of FeatureDim
        ``FeatureDim(joint, quantity, axis)`` for every dimension, in order.
    feature_names_ : list of str
        ``"{joint}.{quantity}.{axis}"`` for every dimension, e.g. ``"Hips.pos.x"``,
        ``"UpperArm_R.angvel.z"``; all distinct.
    n_features_out_ : int
        D, the pose-vector length: ``6 + 6 J`` (global) or ``5 + 6 J`` (heading).
    n_joints_ : int
        J, the number of kept joints.

    Notes
    -----
    In the tables ``root`` stands for the root joint's name (``"Hips.pos.x"``) and
    ``<j>`` for each kept joint's, in skeleton order.

    **Layout, root="global"** (paper-literal; 19 joints give D = 6 + 6*19 = 120):

    ========================  =====  ==================================================
    dims                      count  content
    ========================  =====  ==================================================
    ``root.pos.{x,y,z}``      3      root position, world frame (``motion.unit``)
    ``root.vel.{x,y,z}``      3      root velocity, world frame, unit per second
    ``<j>.rot.{x,y,z}``       3 J    exp map of each joint's local rotation (root: its
                                     world rotation), joints in skeleton order
    ``<j>.angvel.{x,y,z}``    3 J    body-frame angular velocity, rad per second
    ========================  =====  ==================================================

    **Layout, root="heading"** (D = 5 + 6 J; 19 joints give 119).  The heading ``h`` is
    the yaw of the root's forward axis projected on the floor (XZ):
    ``h = atan2(f_x, f_z)`` with ``f = R_root forward_``, and ``H = R_y(h)``.

    ==========================  =====  ================================================
    dims                        count  content
    ==========================  =====  ================================================
    ``root.height.y``           1      root height (world Y)
    ``root.hvel.{x,y,z}``       3      root velocity in the heading frame,
                                       ``H_t^-1 (p_{t+1} - p_t) / dt``: x lateral
                                       (to the left), y vertical, z forward
    ``root.yawrate.y``          1      ``wrap(h_{t+1} - h_t) / dt``, rad per second
    ``<j>.rot.{x,y,z}``         3 J    as above, except the root's rotation is
                                       relative to the heading, ``H_t^-1 R_root``
    ``<j>.angvel.{x,y,z}``      3 J    as above (the root's from ``H^-1 R_root``)
    ==========================  =====  ================================================

    The heading encoding is invariant to a rotation about the vertical axis and a
    translation on the floor of the input motion; decoding integrates the planar
    position and the yaw from ``initial_position`` / ``initial_heading``.

    **Time derivatives.**  Velocities are forward differences,
    ``v_t = (x_{t+1} - x_t) / dt``; the last frame repeats the previous value (a one-frame
    motion has zero velocities).  Angular velocity is ``rotvec(R_t^-1 R_{t+1}) / dt``,
    in the joint's own (body) frame.

    **Exponential maps** are scipy rotation vectors, unwrapped along each sequence with
    :func:`unwrap_rotvec` so they never jump by 2*pi; the first frame of every encoded
    sequence has angle at most pi.  Encoding is exact: ``transform(inverse_transform(X))``
    reproduces ``X = transform(m)`` to round-off, and ``inverse_transform(transform(m))``
    reproduces the world positions of the kept joints (heading mode: given
    ``**initial_state(m)``).

    Examples
    --------
    >>> enc = PoseEncoder(joints="paper19", root="global").fit(motions)   # doctest: +SKIP
    >>> X = enc.transform(motions[0])            # (T, 120)                # doctest: +SKIP
    >>> m = enc.inverse_transform(X)             # Motion on enc.skeleton_ # doctest: +SKIP
    """

    def __init__(self, joints="paper19", root="global", fps=None, forward="auto", chart="mean"):
        self.joints = joints
        self.root = root
        self.fps = fps
        self.forward = forward
        self.chart = chart

    # -- scikit-learn plumbing ----------------------------------------------------------
    _PARAMS = ("joints", "root", "fps", "forward", "chart")

    def get_params(self, deep: bool = True) -> dict:
        """Constructor parameters as a dict (scikit-learn protocol)."""
        return {k: getattr(self, k) for k in self._PARAMS}

    def set_params(self, **params) -> "PoseEncoder":
        """Set constructor parameters (scikit-learn protocol); refit afterwards."""
        for k, v in params.items():
            if k not in self._PARAMS:
                raise ValueError(f"invalid parameter {k!r} for PoseEncoder; valid: {self._PARAMS}")
            setattr(self, k, v)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={getattr(self, k)!r}" for k in self._PARAMS)
        return f"PoseEncoder({args})"

    def _check_fitted(self):
        if not hasattr(self, "n_features_out_"):
            raise NotFittedError(
                "This PoseEncoder instance is not fitted yet. Call 'fit' with appropriate "
                "arguments before using this estimator."
            )

    # -- fitting ------------------------------------------------------------------------
    def fit(self, motions, y=None) -> "PoseEncoder":
        """Record the selected skeleton, frame time, unit and bone vectors.

        Parameters
        ----------
        motions : Motion or sequence of Motion
            Training motions, all on one skeleton (same joint names in the same order).
        y : ignored

        Returns
        -------
        self
        """
        motions = _as_motion_list(motions, "motions")
        self._validate_params()
        first = motions[0]
        for i, m in enumerate(motions[1:], start=1):
            if m.joint_names != first.joint_names:
                a, b = set(first.joint_names), set(m.joint_names)
                raise ValueError(
                    f"fit needs motions on one skeleton: motion 0 has joints {first.joint_names} "
                    f"but motion {i} has {m.joint_names} (only in motion 0: {sorted(a - b)}; "
                    f"only in motion {i}: {sorted(b - a)}"
                    + ("; same joints, different order" if a == b else "") + ")"
                )
        joints = self._resolve_joints(first.joint_names)
        if self.joints is None:
            joints = _without_static_roots(joints, motions)
        if self.fps is None:
            ft = {m.frame_time for m in motions}
            if not np.allclose(list(ft), first.frame_time, rtol=1e-5, atol=0):
                raise ValueError(
                    f"fit motions have different frame times {sorted(ft)} s; pass fps= to "
                    "resample them to one rate"
                )
        self.unit_ = first.unit
        self.joints_ = joints
        self.frame_time_ = 1.0 / float(self.fps) if self.fps is not None else float(first.frame_time)

        selected = [self._prepare(m, check_skeleton=False) for m in motions]
        self.skeleton_ = selected[0].skeleton.copy()
        self.joints_ = list(self.skeleton_.names)
        self.root_joint_ = self.skeleton_.names[0]
        self.n_joints_ = self.skeleton_.n_joints

        trans = np.concatenate([s.translations for s in selected], axis=0)
        self.bone_offsets_ = trans.mean(axis=0)
        self.bone_offsets_[0] = self.skeleton_.offsets[0]
        spread = np.abs(trans[:, 1:] - self.bone_offsets_[1:]).max(axis=(0, 2), initial=0.0)
        varying = np.flatnonzero(spread > _BONE_TOLERANCE)
        if varying.size:
            shown = ", ".join(f"{self.joints_[j + 1]} by {spread[j]:.3g} {self.unit_}" for j in varying[:5])
            warnings.warn(
                f"bone vectors vary over the fitted frames ({shown}"
                f"{', ...' if varying.size > 5 else ''}); pose vectors carry only rotations and "
                "the root position, so decoded motions use the mean bone vectors (bone_offsets_)",
                stacklevel=2,
            )
        self.forward_ = self._fit_forward(selected) if self.root == "heading" else None
        # One reference rotation per joint for the whole training set, so that every take
        # (training or held-out) is charted alike (DESIGN section 3: no +pi/-pi flips).
        self.reference_rotations_ = mean_rotations(np.concatenate(
            [self._local_quaternions(m) for m in selected], axis=0))
        self.feature_spec_ = self._build_spec()
        self.feature_names_ = [f"{d.joint}.{d.quantity}.{d.axis}" for d in self.feature_spec_]
        self.n_features_out_ = len(self.feature_spec_)
        return self

    def _validate_params(self):
        if self.root not in _ROOT_MODES:
            raise ValueError(f"root must be one of {_ROOT_MODES}; got {self.root!r}")
        if self.chart not in _CHARTS:
            raise ValueError(f"chart must be one of {_CHARTS}; got {self.chart!r}")
        if self.fps is not None and not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps must be a positive number or None; got {self.fps!r}")
        j = self.joints
        if not (j is None or j == "paper19" or (not isinstance(j, str) and all(isinstance(n, str) for n in j))):
            raise ValueError(f'joints must be "paper19", a list of joint names or None; got {j!r}')
        if isinstance(self.forward, str):
            if self.forward != "auto":
                raise ValueError(f'forward must be "auto" or a 3-vector; got {self.forward!r}')
        else:
            f = np.asarray(self.forward, dtype=float)
            if f.shape != (3,) or not np.all(np.isfinite(f)) or np.linalg.norm(f) == 0:
                raise ValueError(f'forward must be "auto" or a nonzero 3-vector; got {self.forward!r}')

    def _resolve_joints(self, names: list[str]) -> list[str]:
        if self.joints is None:
            return list(names)
        if isinstance(self.joints, str):  # "paper19" (validated)
            try:
                return presets.paper19_joints(names)
            except KeyError as e:
                raise ValueError(f'joints="paper19" cannot be resolved: {e.args[0]}') from None
        joints = list(self.joints)
        dup = sorted({n for n in joints if joints.count(n) > 1})
        if dup:
            raise ValueError(f"joints lists {dup} more than once")
        missing = [n for n in joints if n not in names]
        if missing:
            raise ValueError(f"joints {missing} are not in the skeleton; its joints are {names}")
        return joints

    def _fit_forward(self, selected: list[Motion]) -> np.ndarray:
        if not isinstance(self.forward, str):
            f = np.asarray(self.forward, dtype=float)
            return f / np.linalg.norm(f)
        names = self.skeleton_.names
        try:
            roles = presets.role_map(names)
        except KeyError:
            roles = {}
        if "l_upleg" not in roles or "r_upleg" not in roles:
            return np.array([0.0, 0.0, 1.0])
        li, ri = names.index(roles["l_upleg"]), names.index(roles["r_upleg"])
        left, up = np.zeros(3), np.zeros(3)
        for m in selected:
            R, p = m.global_transforms()
            Rt = np.swapaxes(R[:, 0], -1, -2)  # world -> root frame
            left += np.einsum("tab,tb->a", Rt, p[:, li] - p[:, ri])
            up += np.einsum("tab,b->a", Rt, UP)
        f = np.cross(left, up)
        n = np.linalg.norm(f)
        if n < 1e-9 * max(np.linalg.norm(left) * np.linalg.norm(up), 1e-300):
            return np.array([0.0, 0.0, 1.0])
        return f / n

    def _build_spec(self) -> list:
        root, xyz = self.root_joint_, ("x", "y", "z")
        if self.root == "global":
            spec = [FeatureDim(root, "pos", a) for a in xyz] + [FeatureDim(root, "vel", a) for a in xyz]
        else:
            spec = ([FeatureDim(root, "height", "y")] + [FeatureDim(root, "hvel", a) for a in xyz]
                    + [FeatureDim(root, "yawrate", "y")])
        spec += [FeatureDim(j, "rot", a) for j in self.joints_ for a in xyz]
        spec += [FeatureDim(j, "angvel", a) for j in self.joints_ for a in xyz]
        return spec

    # -- structure metadata ---------------------------------------------------------------
    def get_feature_names_out(self, input_features=None) -> np.ndarray:
        """Names of the D output dimensions (``"{joint}.{quantity}.{axis}"``), dtype object."""
        self._check_fitted()
        return np.asarray(self.feature_names_, dtype=object)

    def _dims(self, quantity: str, joint: str | None = None) -> np.ndarray:
        return np.array([i for i, d in enumerate(self.feature_spec_)
                         if d.quantity == quantity and (joint is None or d.joint == joint)], dtype=int)

    def velocity_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Static dimensions and the dimensions holding their time derivatives.

        Returns
        -------
        static_idx, velocity_idx : ndarray of int, equal length
            ``X[:, velocity_idx[i]]`` is the time derivative, per second, of
            ``X[:, static_idx[i]]`` (synthesis uses them as Hermite derivatives):

            * global mode: ``root.pos.a`` <-> ``root.vel.a`` (exact forward difference);
            * heading mode: ``root.height.y`` <-> ``root.hvel.y`` (the heading rotation is
              about Y, so this is the world vertical velocity, exact forward difference);
            * every joint: ``<j>.rot.a`` <-> ``<j>.angvel.a``.  This pair is approximate:
              the body-frame angular velocity ``w`` equals ``d rot/dt`` only when the
              rotation axis is fixed; in general ``d rot/dt = J_r(rot)^-1 w``
              (:func:`exp_map_rate`), which differs from ``w`` by ``O(|rot| |w|)``.

            Dimensions in neither array (heading mode: ``root.hvel.x``, ``root.hvel.z``,
            ``root.yawrate.y``) are rates without a static counterpart in the vector; they
            are interpolated as values and integrated at decoding.
        """
        self._check_fitted()
        if self.root == "global":
            static, vel = [self._dims("pos")], [self._dims("vel")]
        else:
            static = [self._dims("height")]
            vel = [np.array([i for i, d in enumerate(self.feature_spec_)
                             if d.quantity == "hvel" and d.axis == "y"], dtype=int)]
        static.append(self._dims("rot"))
        vel.append(self._dims("angvel"))
        return np.concatenate(static), np.concatenate(vel)

    def drifting_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Static dimensions that drift over a take, and their velocity dimensions.

        Returns
        -------
        static_idx, velocity_idx : ndarray of int
            Global mode: ``root.pos.x``, ``root.pos.z`` and ``root.vel.x``, ``root.vel.z``.
            A walk's absolute floor position does not return to a mean, so a state mean of
            it is an average over the whole walk (a position the hips pass once): synthesis
            integrates the velocity instead (the paper's "global velocity constrains the
            derivatives").  Heading mode: empty (the planar position is not in the vector).
        """
        self._check_fitted()
        if self.root != "global":
            return np.array([], dtype=int), np.array([], dtype=int)
        pos = [i for i, d in enumerate(self.feature_spec_) if d.quantity == "pos" and d.axis in "xz"]
        vel = [i for i, d in enumerate(self.feature_spec_) if d.quantity == "vel" and d.axis in "xz"]
        return np.array(pos, dtype=int), np.array(vel, dtype=int)

    def joint_blocks(self) -> list[np.ndarray]:
        """Groups of dimensions that describe one physical 3-vector (one graph vertex each).

        Returns
        -------
        list of ndarray of int
            A partition of ``range(D)`` in order: the root position (3) and velocity (3)
            in global mode, or the root height (1), heading-frame velocity (3) and yaw
            rate (1) in heading mode; then each joint's exp map (3), then each joint's
            angular velocity (3).  Used by the model's ``block="joint"`` option.
        """
        self._check_fitted()
        blocks, start = [], 0
        spec = self.feature_spec_
        for i in range(1, len(spec) + 1):
            if i == len(spec) or spec[i][:2] != spec[start][:2]:
                blocks.append(np.arange(start, i))
                start = i
        return blocks

    # -- encoding -------------------------------------------------------------------------
    def _prepare(self, motion: Motion, check_skeleton: bool = True) -> Motion:
        """Unit conversion, resampling and joint selection of one input motion."""
        if not isinstance(motion, Motion):
            raise TypeError(f"expected a Motion; got {type(motion).__name__}")
        missing = [n for n in self.joints_ if n not in motion.joint_names]
        if missing:
            raise ValueError(
                f"motion lacks the fitted joints {missing}; encoder was fitted on {self.joints_}"
            )
        if motion.n_frames == 0:
            raise ValueError("motion has no frames")
        for name, arr in (("rotations", motion.rotations), ("translations", motion.translations)):
            bad = ~np.isfinite(arr)
            if bad.any():
                t, j = np.argwhere(bad)[0][:2]
                raise ValueError(
                    f"motion {name} contain NaN/inf ({int(bad.sum())} values; first at frame {t}, "
                    f"joint {motion.joint_names[j]!r})"
                )
        qnorm = np.linalg.norm(motion.rotations, axis=-1)
        if np.any(qnorm < 1e-12):
            t, j = np.argwhere(qnorm < 1e-12)[0]
            raise ValueError(
                f"motion rotations contain a zero quaternion (frame {t}, joint "
                f"{motion.joint_names[j]!r}); expected unit quaternions"
            )
        if motion.unit != self.unit_:
            motion = motion.to_unit(self.unit_)
        if self.fps is not None:
            if not np.isclose(motion.fps, self.fps, rtol=1e-9, atol=0):
                motion = resample(motion, self.fps)
        elif not np.isclose(motion.frame_time, self.frame_time_, rtol=1e-5, atol=0):
            raise ValueError(
                f"motion frame time {motion.frame_time} s ({motion.fps:.4g} fps) differs from the "
                f"fitted {self.frame_time_} s; pass fps= to the encoder to resample"
            )
        if self.joints_ != motion.joint_names:
            motion = select_joints(motion, self.joints_)
        if check_skeleton and (motion.joint_names != self.skeleton_.names
                               or not np.array_equal(motion.skeleton.parents, self.skeleton_.parents)):
            raise ValueError(
                f"motion's selected joints {motion.joint_names} (parents "
                f"{motion.skeleton.parents.tolist()}) differ from the fitted skeleton "
                f"{self.skeleton_.names} (parents {self.skeleton_.parents.tolist()})"
            )
        return motion

    def _heading(self, root_rot: Rotation) -> np.ndarray:
        f = root_rot.apply(self.forward_)
        horiz = np.hypot(f[:, 0], f[:, 2])
        bad = np.flatnonzero(horiz < _MIN_HEADING_NORM)
        if bad.size:
            raise ValueError(
                f"the root's forward axis {self.forward_.round(4).tolist()} is vertical at frames "
                f"{bad[:10].tolist()}{'...' if bad.size > 10 else ''}: the heading is undefined; "
                'use root="global" or another forward axis'
            )
        return np.arctan2(f[:, 0], f[:, 2])

    def _local_quaternions(self, m: Motion, heading: np.ndarray | None = None) -> np.ndarray:
        """Unit local quaternions (T, J, 4) as the pose vector sees them (heading mode: the
        root's relative to its heading)."""
        q = m.rotations.copy()
        if self.root == "heading":
            root_rot = Rotation.from_quat(q[:, 0])
            h = self._heading(root_rot) if heading is None else heading
            q[:, 0] = (_yaw_rotation(h).inv() * root_rot).as_quat()
        return _normalise(q)

    def _chart_quaternions(self, q: np.ndarray) -> np.ndarray:
        """The rotations the exp maps encode: relative to the reference (chart="mean")."""
        if self.chart == "mean":
            return _quat_mul(_quat_conj(self.reference_rotations_), q)
        return q

    def _rotation_vectors(self, q: np.ndarray) -> np.ndarray:
        """Continuous exp maps (T, J, 3) of unit quaternions in this encoder's chart.

        chart="mean": the principal log of ``ref^-1 R``, nearest the reference.  chart="absolute":
        the representative of ``log R`` nearest the reference's own exp map on the first frame.
        Both then unwrap along time, so a take's frames never jump by 2*pi.
        """
        r = _quat_to_rotvec(self._chart_quaternions(q))
        if self.chart == "absolute" and len(r):
            r[0] = nearest_representative(r[0], _quat_to_rotvec(self.reference_rotations_))
        return unwrap_rotvec(r)

    def _encode(self, m: Motion) -> np.ndarray:
        T, J, dt = m.n_frames, m.n_joints, self.frame_time_
        pos = m.translations[:, 0]
        if self.root == "global":
            q = self._local_quaternions(m)
            root_feats = [pos, _forward_difference(pos, dt)]
        else:
            h = self._heading(Rotation.from_quat(m.rotations[:, 0]))
            q = self._local_quaternions(m, heading=h)
            hvel = np.zeros((T, 3))
            dh = np.zeros(T)
            if T > 1:  # forward differences, the last frame repeating the previous value
                hvel[:-1] = _yaw_rotation(-h[:-1]).apply(pos[1:] - pos[:-1]) / dt
                hvel[-1] = hvel[-2]
                dh[:-1] = np.angle(np.exp(1j * (h[1:] - h[:-1])))  # wrap to (-pi, pi]
                dh[-1] = dh[-2]
            root_feats = [pos[:, 1:2], hvel, (dh / dt)[:, None]]
        rotvec = self._rotation_vectors(q)
        angvel = _angular_velocity(q, dt)  # body frame: unchanged by the chart's left factor
        return np.concatenate(root_feats + [rotvec.reshape(T, -1), angvel.reshape(T, -1)], axis=1)

    def transform(self, motions):
        """Pose vectors of a motion (or of each motion in a list).

        Parameters
        ----------
        motions : Motion or sequence of Motion
            Must contain the fitted joints; converted to ``unit_`` and, if ``fps`` was
            given, resampled.

        Returns
        -------
        ndarray, shape (T, D), or list of such arrays for a list input
        """
        self._check_fitted()
        if isinstance(motions, Motion):
            return self._encode(self._prepare(motions))
        return [self._encode(self._prepare(m)) for m in _as_motion_list(motions, "motions")]

    def fit_transform(self, motions, y=None):
        """``fit(motions)`` then ``transform(motions)``."""
        return self.fit(motions).transform(motions)

    def initial_state(self, motion: Motion) -> dict:
        """Keyword arguments that make :meth:`inverse_transform` place a motion where ``motion`` is.

        Returns ``{"initial_position": root position at frame 0, "initial_heading": heading
        at frame 0}`` in heading mode and ``{}`` in global mode (positions are absolute), so
        ``inverse_transform(transform(m), **initial_state(m))`` reproduces ``m`` in both.
        """
        self._check_fitted()
        if self.root == "global":
            return {}
        m = self._prepare(motion)
        h = self._heading(Rotation.from_quat(m.rotations[:1, 0]))
        return {"initial_position": m.translations[0, 0].copy(), "initial_heading": float(h[0])}

    # -- decoding -------------------------------------------------------------------------
    def inverse_transform(self, X, *, initial_position=None, initial_heading: float = 0.0):
        """Motions on :attr:`skeleton_` from pose vectors.

        Parameters
        ----------
        X : ndarray, shape (T, D), or list of such arrays
        initial_position : array-like of 3 floats, optional
            Heading mode only: world root position at frame 0 (its height, Y, is ignored
            because the height is encoded); default the origin.
        initial_heading : float, default 0.0
            Heading mode only: heading (yaw, radians) at frame 0.

        Returns
        -------
        Motion or list of Motion
            Local rotations from the exp maps (angular velocities are redundant and not
            used), root translation from the position dims (global) or integrated from
            the heading-frame velocity and yaw rate (heading), bone vectors from
            ``bone_offsets_``; frame time ``frame_time_``, unit ``unit_``.
        """
        self._check_fitted()
        if isinstance(X, (list, tuple)):
            return [self.inverse_transform(x, initial_position=initial_position,
                                           initial_heading=initial_heading) for x in X]
        X = np.asarray(X, dtype=float)
        D = self.n_features_out_
        if X.ndim != 2 or X.shape[1] != D:
            raise ValueError(
                f"X must have shape (T, {D}) (expected D={D} columns for root={self.root!r} on "
                f"{self.n_joints_} joints); got shape {X.shape}"
            )
        if X.shape[0] == 0:
            raise ValueError("X has no rows (frames)")
        bad = ~np.isfinite(X)
        if bad.any():
            t, d = np.argwhere(bad)[0]
            raise ValueError(
                f"X contains NaN/inf ({int(bad.sum())} values; first at row {t}, column {d} "
                f"{self.feature_names_[d]!r})"
            )
        if self.root == "global" and (initial_position is not None or initial_heading != 0.0):
            raise ValueError(
                'initial_position/initial_heading apply to root="heading" only; with '
                'root="global" the root position and rotation are absolute'
            )
        T, J, dt = X.shape[0], self.n_joints_, self.frame_time_
        rot = Rotation.from_rotvec(X[:, self._dims("rot")].reshape(-1, 3))
        q = rot.as_quat().reshape(T, J, 4)
        if self.chart == "mean":
            q = _quat_mul(self.reference_rotations_, q)
        trans = np.broadcast_to(self.bone_offsets_, (T, J, 3)).copy()
        if self.root == "global":
            trans[:, 0] = X[:, self._dims("pos")]
        else:
            p0 = np.zeros(3) if initial_position is None else np.asarray(initial_position, dtype=float)
            if p0.shape != (3,) or not np.all(np.isfinite(p0)):
                raise ValueError(f"initial_position must be 3 finite floats; got {initial_position!r}")
            h0 = float(initial_heading)
            if not np.isfinite(h0):
                raise ValueError(f"initial_heading must be a finite angle; got {initial_heading!r}")
            yawrate = X[:, self._dims("yawrate")[0]]
            h = h0 + np.concatenate([[0.0], np.cumsum(yawrate[:-1] * dt)])
            H = _yaw_rotation(h)
            step = H.apply(X[:, self._dims("hvel")]) * dt
            planar = p0 + np.concatenate([np.zeros((1, 3)), np.cumsum(step[:-1], axis=0)])
            trans[:, 0, 0] = planar[:, 0]
            trans[:, 0, 1] = X[:, self._dims("height")[0]]
            trans[:, 0, 2] = planar[:, 2]
            q[:, 0] = (H * Rotation.from_quat(q[:, 0])).as_quat()
        q = canonical_quaternions(q)
        return Motion(self.skeleton_.copy(), dt, q, trans, self.unit_)


def _without_static_roots(joints: list[str], motions: list[Motion]) -> list[str]:
    """``joints`` (all of the skeleton's, in order) without leading roots that carry no motion.

    A root is dropped while it has exactly one child, its local translation and rotation are
    the same in every frame of every motion, and the child's translation does vary (only then
    would keeping the root lose motion): its child then becomes the root, whose translation is
    the one the pose vector encodes.
    """
    sk = motions[0].skeleton
    root, dropped = 0, set()
    while True:
        children = np.flatnonzero(sk.parents == root)
        if children.size != 1:
            break
        static, child_moves = True, False
        for m in motions:
            t, q = m.translations[:, root], m.rotations[:, root]
            if np.ptp(t, axis=0).max(initial=0.0) > _BONE_TOLERANCE or \
                    np.any(1.0 - np.abs(q @ q[0]) > 1e-12):
                static = False
                break
            child_moves |= bool(np.ptp(m.translations[:, children[0]], axis=0).max(initial=0.0) > _BONE_TOLERANCE)
        if not (static and child_moves):
            break
        dropped.add(sk.names[root])
        root = int(children[0])
    return [n for n in joints if n not in dropped]


def _as_motion_list(motions, argname: str) -> list[Motion]:
    if isinstance(motions, Motion):
        return [motions]
    if isinstance(motions, (str, bytes)) or not isinstance(motions, Sequence):
        raise TypeError(f"{argname} must be a Motion or a list of Motions; got {type(motions).__name__}")
    motions = list(motions)
    if not motions:
        raise ValueError(f"{argname} is empty")
    for i, m in enumerate(motions):
        if not isinstance(m, Motion):
            raise TypeError(f"{argname}[{i}] is a {type(m).__name__}, not a Motion")
    return motions
