"""Pose vectors without the dimensions the training takes do not move independently.

Two kinds of dimension make a full covariance singular or ill-conditioned at any data size:

* **near-constant** ones -- a hinge's off-axis rotations (a knee's ``rot.x`` / ``rot.z``,
  std ~1e-3 rad on the shared takes): their variance is tiny in their own unit;
* **dependent** ones -- a dimension the others predict almost exactly.  On the shared Bandai
  takes ``Chest.rot`` is about twice ``Spine.rot`` in every frame (the capture's solver bends
  the torso over both joints at a fixed ratio): residual std 6e-5 rad (z) to 2e-3 rad (x, y)
  given the other dimensions, and the three near-null directions of the encoded features.

:class:`ReducedPoseEncoder` wraps a fitted :class:`~sdtg.motion.features.PoseEncoder` and leaves
such dimensions out of the vector the model sees.  A near-constant dimension (std below
``near_constant_std`` over all training frames, in the dimension's own unit: rad, rad/s, cm,
cm/s) is decoded at its training mean; a dependent one (std given the other kept dimensions
below ``dependent_std``) is decoded by its least-squares regression on the kept dimensions.
The kept dimensions pass through unchanged, so decoding is exact for them; what the dropped ones
carried is recorded per dimension (:attr:`ReducedPoseEncoder.dropped_`).

The reduced vector's layout (``feature_spec_``, ``velocity_pairs``, ``joint_blocks``, ...) is the
encoder's without the dropped dimensions; a static dimension whose velocity partner is dropped
(or the reverse) loses the pair.  Synthesis by ``method="mlpg"`` needs every kept joint's exp map
whole, so a joint that keeps only some axes of its rotation refuses it (a clear error from
:func:`sdtg.synthesis.encoder_dims.encoder_exp_maps`).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sdtg.motion.pose_layout import PoseLayout


@dataclass(frozen=True)
class DroppedDimension:
    """One dimension left out of the reduced vector.

    Attributes
    ----------
    name : str
        ``"{joint}.{quantity}.{axis}"``.
    index : int
        Its position in the full pose vector.
    kind : {"near-constant", "dependent"}
    std : float
        Its standard deviation over all training frames (its own unit).
    residual_std : float
        What decoding loses: the std of the training values about the decoded ones (the mean
        for near-constant, the regression for dependent dimensions).
    """

    name: str
    index: int
    kind: str
    std: float
    residual_std: float

    def as_dict(self) -> dict:
        return asdict(self)


def _conditional_stds(X: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Std of each kept column of ``X`` given the other kept columns (least squares with intercept)."""
    Xk = X[:, keep]
    C = np.cov(Xk, rowvar=False, bias=True)
    sd = np.sqrt(np.diagonal(C))
    corr = C / np.outer(sd, sd)
    # var(x_d | rest) = sigma_d^2 / (R^-1)_dd, R the correlation matrix: scale-free to invert.
    inv_diag = np.diagonal(np.linalg.pinv(corr, hermitian=True))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(inv_diag > 0, sd / np.sqrt(inv_diag), 0.0)


class ReducedPoseEncoder(PoseLayout):
    """A fitted pose encoder whose near-constant and dependent dimensions are left out.

    Parameters
    ----------
    encoder : PoseEncoder
        Fitted.  Its attributes (``skeleton_``, ``frame_time_``, ``root``, ...) are read through.
    near_constant_std : float or None
        Drop dimensions whose training std is below this (their own unit); decoded at the mean.
    dependent_std : float or None
        Then drop, one at a time and the best-predicted first, dimensions whose std given the
        other kept dimensions is below this; decoded by regression on the kept dimensions.

    Attributes
    ----------
    kept_ : ndarray of int
        Positions in the full vector of the kept dimensions, in order.
    dropped_ : list of DroppedDimension
    feature_spec_, feature_names_, n_features_out_
        The reduced vector's layout.
    """

    def __init__(self, encoder, near_constant_std: float | None = None, dependent_std: float | None = None):
        for name, v in (("near_constant_std", near_constant_std), ("dependent_std", dependent_std)):
            if v is not None and not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be None or a finite std >= 0 (the dimension's own unit); got {v!r}")
        if not hasattr(encoder, "feature_spec_"):
            raise ValueError("encoder must be a fitted PoseEncoder (it has no feature_spec_)")
        self.encoder = encoder
        self.near_constant_std = near_constant_std
        self.dependent_std = dependent_std

    def __getattr__(self, name):
        # Only called for attributes this object lacks: the wrapped encoder's (skeleton_, root, ...).
        if name == "encoder" or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.encoder, name)

    def _check_fitted(self):
        if not hasattr(self, "kept_"):
            raise ValueError("this ReducedPoseEncoder is not fitted: call fit(motions)")

    # -- fitting -----------------------------------------------------------------------
    def fit(self, motions, y=None) -> "ReducedPoseEncoder":
        """Choose the dimensions to drop from the training ``motions`` (those the encoder was fitted on)."""
        full = self.encoder.transform(motions)
        X = np.concatenate(full if isinstance(full, list) else [full], axis=0)
        D = X.shape[1]
        names = list(self.encoder.feature_names_)
        mean, std = X.mean(axis=0), X.std(axis=0)
        keep = np.ones(D, dtype=bool)
        dropped = []
        if self.near_constant_std is not None:
            for d in np.flatnonzero(std < self.near_constant_std):
                keep[d] = False
                dropped.append(DroppedDimension(names[d], int(d), "near-constant", float(std[d]), float(std[d])))
        dependent = []
        if self.dependent_std is not None:
            while keep.sum() > 1:
                cond = _conditional_stds(X, keep)
                i = int(np.argmin(cond))
                if not cond[i] < self.dependent_std:
                    break
                d = int(np.flatnonzero(keep)[i])
                keep[d] = False
                dependent.append(d)
        kept = np.flatnonzero(keep)
        # Dependent dims decode by least squares on the kept dims (and 1).
        A = np.column_stack([X[:, kept], np.ones(len(X))])
        coef = np.zeros((len(kept) + 1, len(dependent)))
        if dependent:
            coef, *_ = np.linalg.lstsq(A, X[:, dependent], rcond=None)
            resid = (X[:, dependent] - A @ coef).std(axis=0)
            for k, d in enumerate(dependent):
                dropped.append(DroppedDimension(names[d], d, "dependent", float(std[d]), float(resid[k])))
        self.kept_ = kept
        self.dropped_ = sorted(dropped, key=lambda x: x.index)
        self._means = mean
        self._dependent = np.array(dependent, dtype=int)
        self._coef = coef
        self.feature_spec_ = [self.encoder.feature_spec_[d] for d in kept]
        self.feature_names_ = [names[d] for d in kept]
        self.n_features_out_ = len(kept)
        return self

    # -- encoding / decoding ----------------------------------------------------------
    def transform(self, motions):
        """The encoder's pose vectors without the dropped dimensions ((T, D_kept), or a list)."""
        self._check_fitted()
        X = self.encoder.transform(motions)
        return [x[:, self.kept_] for x in X] if isinstance(X, list) else X[:, self.kept_]

    def expand(self, X: np.ndarray) -> np.ndarray:
        """Full pose vectors (T, D) from reduced ones: kept dims as given, dropped ones decoded."""
        self._check_fitted()
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != len(self.kept_):
            raise ValueError(f"X must have shape (T, {len(self.kept_)}) (the reduced vector); got shape {X.shape}")
        full = np.broadcast_to(self._means, (len(X), len(self._means))).copy()
        full[:, self.kept_] = X
        if len(self._dependent):
            full[:, self._dependent] = X @ self._coef[:-1] + self._coef[-1]
        return full

    def inverse_transform(self, X, **kwargs):
        """Motions from reduced pose vectors (the encoder's ``inverse_transform`` of :meth:`expand`)."""
        if isinstance(X, (list, tuple)):
            return [self.inverse_transform(x, **kwargs) for x in X]
        return self.encoder.inverse_transform(self.expand(X), **kwargs)

    def fit_transform(self, motions, y=None):
        return self.fit(motions).transform(motions)

    # -- layout -----------------------------------------------------------------------
    def _reduced(self, full_idx) -> np.ndarray:
        """Positions in the reduced vector of full-vector positions (-1 where dropped)."""
        where = np.full(len(self._means), -1, dtype=int)
        where[self.kept_] = np.arange(len(self.kept_))
        return where[np.asarray(full_idx, dtype=int)]

    def _pairs(self, static, velocity):
        s, v = self._reduced(static), self._reduced(velocity)
        both = (s >= 0) & (v >= 0)
        return s[both], v[both]

    def velocity_pairs(self):
        """The encoder's static/velocity pairs whose two dimensions are both kept, in reduced positions."""
        self._check_fitted()
        return self._pairs(*self.encoder.velocity_pairs())

    def drifting_pairs(self):
        """The encoder's drifting pairs whose two dimensions are both kept, in reduced positions."""
        self._check_fitted()
        return self._pairs(*self.encoder.drifting_pairs())

    def dropped_record(self) -> dict:
        """What was dropped and why, for an artifact: thresholds and one entry per dimension."""
        self._check_fitted()
        return {"near_constant_std": self.near_constant_std, "dependent_std": self.dependent_std,
                "n_features_full": int(len(self._means)), "n_features_kept": int(len(self.kept_)),
                "dropped": [d.as_dict() for d in self.dropped_]}
