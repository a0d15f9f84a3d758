"""The pose vector's layout: which dimension holds which joint's quantity on which axis.

:class:`PoseLayout` gives a fitted :class:`~sdtg.motion.features.PoseEncoder` its metadata
(the feature spec, the static/velocity pairs synthesis needs, the drifting root position, the
per-vertex blocks of the structure's graph); the layouts themselves are tabulated in the
encoder's Notes.
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

#: One dimension of the pose vector: which joint, which quantity, which axis.
#: ``quantity`` is one of ``"pos"``, ``"vel"``, ``"rot"``, ``"angvel"`` (paper layout) or,
#: for the root in heading mode, ``"height"``, ``"hvel"``, ``"yawrate"``.
FeatureDim = namedtuple("FeatureDim", ["joint", "quantity", "axis"])


class PoseLayout:
    """The layout metadata of a pose encoder (mixed into :class:`~sdtg.motion.features.PoseEncoder`).

    Reads the host's ``root`` ({"global", "heading"}) and, once fitted, ``root_joint_``,
    ``joints_`` and ``feature_spec_``; the host's ``_check_fitted()`` raises before a fit.
    """

    def _build_spec(self) -> list:
        """``FeatureDim`` of every dimension, in order (the layouts of :class:`~sdtg.motion.features.PoseEncoder`)."""
        root, xyz = self.root_joint_, ("x", "y", "z")
        if self.root == "global":
            spec = [FeatureDim(root, "pos", a) for a in xyz] + [FeatureDim(root, "vel", a) for a in xyz]
        else:
            spec = ([FeatureDim(root, "height", "y")] + [FeatureDim(root, "hvel", a) for a in xyz]
                    + [FeatureDim(root, "yawrate", "y")])
        spec += [FeatureDim(j, "rot", a) for j in self.joints_ for a in xyz]
        spec += [FeatureDim(j, "angvel", a) for j in self.joints_ for a in xyz]
        return spec

    def get_feature_names_out(self, input_features=None) -> np.ndarray:
        """Names of the D output dimensions (``"{joint}.{quantity}.{axis}"``), dtype object."""
        self._check_fitted()
        return np.asarray(self.feature_names_, dtype=object)

    def _dims(self, quantity: str, joint: str | None = None) -> np.ndarray:
        """Indices of the dimensions of ``quantity`` (of ``joint`` only, if given), in order."""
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
              (:func:`~sdtg.motion.rotations.exp_map_rate`), which differs from ``w`` by ``O(|rot| |w|)``.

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
