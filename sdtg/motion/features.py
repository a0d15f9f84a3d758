"""Pose vectors: the paper's 120-D pose space and its exact inverse.

:class:`PoseEncoder` turns a :class:`~sdtg.motion.motion.Motion` into one pose vector per
frame and back.  The paper (section III) describes the space as "the global position,
global velocity, joint rotations and angular velocities of joints together form a 120D
pose space" for 19 joints parameterised by exponential maps; DESIGN section 3 adds a
heading-relative alternative for the root, because a global position does not stay
stationary on a straight walk.

The rotation maths (exp maps, quaternions) is :mod:`sdtg.motion.rotations`, the heading frame
:mod:`sdtg.motion.heading`, and the vector's layout metadata :mod:`sdtg.motion.pose_layout`.
"""
from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from sdtg.motion import presets
from sdtg.motion.heading import estimate_forward_axis, heading_angles, heading_root_features, integrate_heading_root
from sdtg.motion.heading import smoothed_heading
from sdtg.motion.motion import Motion, canonical_quaternions, format_length
from sdtg.motion.pose_layout import FeatureDim, PoseLayout
from sdtg.motion.rotations import (body_angular_velocity, mean_rotations, nearest_representative,
                                   normalise_quaternions, quat_conjugate, quat_multiply, quat_to_rotvec,
                                   unwrap_rotvec, yaw_rotation)
from sdtg.motion.skeleton import resample, select_joints

__all__ = ["FeatureDim", "NotFittedError", "PoseEncoder"]

_ROOT_MODES = ("global", "heading")
_CHARTS = ("mean", "absolute")
_BONE_TOLERANCE = 1e-6    # (motion unit) variation of a bone vector that the pose vector drops


class NotFittedError(ValueError, AttributeError):
    """Raised when a :class:`PoseEncoder` is used before :meth:`PoseEncoder.fit`.

    Mirrors ``sklearn.exceptions.NotFittedError`` (also a ValueError and an
    AttributeError) without depending on scikit-learn.
    """


def _forward_difference(x: np.ndarray, dt: float) -> np.ndarray:
    """``(x[t+1] - x[t]) / dt`` along axis 0; the last frame repeats the previous value."""
    v = np.zeros_like(x)
    if len(x) > 1:
        v[:-1] = (x[1:] - x[:-1]) / dt
        v[-1] = v[-2]
    return v


# ----------------------------------------------------------------------------------------
# the encoder
# ----------------------------------------------------------------------------------------
class PoseEncoder(PoseLayout):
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
    chart : {"mean", "absolute"}, default "mean"
        Exp maps relative to each joint's mean training rotation, or of the rotation itself.
    heading_smoothing : float, default 0.0
        ``root="heading"`` only: seconds, the standard deviation of a Gaussian filter on the
        unwrapped heading (:func:`sdtg.motion.heading.smoothed_heading`).  0 is the pelvis'
        instantaneous heading, whose rate swings within every stride; about half a gait cycle
        (0.5 s) makes the yaw rate the path's turning, so a long synthesis keeps the
        captures' heading (issue 21).  Encoding stays exact either way.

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
    :func:`~sdtg.motion.rotations.unwrap_rotvec` so they never jump by 2*pi; the first frame of every encoded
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

    def __init__(self, joints="paper19", root="global", fps=None, forward="auto", chart="mean",
                 heading_smoothing=0.0):
        self.joints = joints
        self.root = root
        self.fps = fps
        self.forward = forward
        self.chart = chart
        self.heading_smoothing = heading_smoothing

    # -- scikit-learn plumbing ----------------------------------------------------------
    _PARAMS = ("joints", "root", "fps", "forward", "chart", "heading_smoothing")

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
            shown = ", ".join(f"{self.joints_[j + 1]} by up to {format_length(spread[j], self.unit_)}"
                              for j in varying[:5])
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
        hs = self.heading_smoothing
        if isinstance(hs, bool) or not isinstance(hs, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(hs) and hs >= 0):
            raise ValueError(f"heading_smoothing must be a number of seconds >= 0; got {hs!r}")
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
        return estimate_forward_axis(selected, self.skeleton_.names)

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
        """The heading of a whole take's root rotations (smoothed over ``heading_smoothing`` s)."""
        h = heading_angles(root_rot, self.forward_)
        return smoothed_heading(h, float(self.heading_smoothing) / self.frame_time_)

    def _local_quaternions(self, m: Motion, heading: np.ndarray | None = None) -> np.ndarray:
        """Unit local quaternions (T, J, 4) as the pose vector sees them (heading mode: the
        root's relative to its heading)."""
        q = m.rotations.copy()
        if self.root == "heading":
            root_rot = Rotation.from_quat(q[:, 0])
            h = self._heading(root_rot) if heading is None else heading
            q[:, 0] = (yaw_rotation(h).inv() * root_rot).as_quat()
        return normalise_quaternions(q)

    def _chart_quaternions(self, q: np.ndarray) -> np.ndarray:
        """The rotations the exp maps encode: relative to the reference (chart="mean")."""
        if self.chart == "mean":
            return quat_multiply(quat_conjugate(self.reference_rotations_), q)
        return q

    def _rotation_vectors(self, q: np.ndarray) -> np.ndarray:
        """Continuous exp maps (T, J, 3) of unit quaternions in this encoder's chart.

        chart="mean": the principal log of ``ref^-1 R``, nearest the reference.  chart="absolute":
        the representative of ``log R`` nearest the reference's own exp map on the first frame.
        Both then unwrap along time, so a take's frames never jump by 2*pi.
        """
        r = quat_to_rotvec(self._chart_quaternions(q))
        if self.chart == "absolute" and len(r):
            r[0] = nearest_representative(r[0], quat_to_rotvec(self.reference_rotations_))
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
            root_feats = heading_root_features(pos, h, dt)
        rotvec = self._rotation_vectors(q)
        angvel = body_angular_velocity(q, dt)  # body frame: unchanged by the chart's left factor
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
        # the whole take: a smoothed heading at frame 0 depends on the frames after it
        h = self._heading(Rotation.from_quat(m.rotations[:, 0]))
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
            q = quat_multiply(self.reference_rotations_, q)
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
            H, planar = integrate_heading_root(X[:, self._dims("hvel")], X[:, self._dims("yawrate")[0]],
                                               p0, h0, dt)
            trans[:, 0, 0] = planar[:, 0]
            trans[:, 0, 1] = X[:, self._dims("height")[0]]
            trans[:, 0, 2] = planar[:, 2]
            q[:, 0] = (H * Rotation.from_quat(q[:, 0])).as_quat()
        q = canonical_quaternions(q)
        skeleton = self.skeleton_.copy()
        # the decoded bones are the fitted takes' mean (bone_offsets_), so the OFFSETs say the same: takes
        # of two skeletons (two CMU subjects) differ, and a joint without position channels writes its OFFSET
        skeleton.offsets[1:] = self.bone_offsets_[1:]
        return Motion(skeleton, dt, q, trans, self.unit_)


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
