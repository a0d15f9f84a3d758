"""A heading that holds over a long synthesis: the walk turns per metre as the training takes do.

With the heading-relative root (``PoseEncoder(root="heading")``) decoding integrates the yaw
rate ``root.yawrate.y``.  Nothing in the model makes the states' yaw rates sum, over one cycle,
to the captures' turning: a bias of a degree per cycle is invisible in two cycles and bends a
straight walk by tens of degrees over ten (issue 21).  :class:`TurningTarget` learns the
training takes' turning per unit of path length, linear in the style like the model's means;
:func:`hold_heading` adds to each frame's yaw rate a term proportional to its planar speed so
that the synthesis turns by exactly the target over its path.  The correction is a constant
turning per metre, so the periodic yaw of each stride is kept as synthesised, and a root that
stands still is not turned.  What the model alone would have turned is kept in the result
(``SynthesisResult.heading``), so the uncorrected figure stays measurable.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdtg.motion.motion import metres_per_unit

#: A path shorter than this (file units) has no turning per length to speak of.
MIN_PATH_LENGTH = 1e-9


def heading_dims(encoder) -> tuple[int, np.ndarray] | None:
    """Positions of ``root.yawrate.y`` and of ``root.hvel.x`` / ``root.hvel.z`` in ``encoder``'s vector.

    Returns None for an encoder without them (a global root, or a reduced vector that dropped one).
    """
    spec = getattr(encoder, "feature_spec_", None)
    if spec is None:
        raise ValueError("encoder is not fitted: it has no feature_spec_")
    yaw = [i for i, d in enumerate(spec) if d.quantity == "yawrate"]
    hvel = {d.axis: i for i, d in enumerate(spec) if d.quantity == "hvel"}
    if len(yaw) != 1 or "x" not in hvel or "z" not in hvel:
        return None
    return yaw[0], np.array([hvel["x"], hvel["z"]])


def _turning_slope(X: np.ndarray, dims) -> tuple[float, float]:
    """(turning per unit of path, path length in units x 1/dt) of one sequence.

    The turning is the least-squares slope of the integrated heading against the integrated
    path length, frame by frame: a stride's periodic yaw averages out of a slope over many
    frames, where a difference of the first and last headings would carry it whole (a take that
    starts and ends at different phases of the pelvis' swing).  Decoding integrates frames
    0..T-2 (the last frame repeats the one before), so these do too.  The slope is NaN for a
    path shorter than :data:`MIN_PATH_LENGTH`.
    """
    yaw, hvel = dims
    steps = X[:-1] if len(X) > 1 else X
    h = np.concatenate([[0.0], np.cumsum(steps[:, yaw])])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(steps[:, hvel], axis=1))])
    if s[-1] <= MIN_PATH_LENGTH:
        return float("nan"), float(s[-1])
    ds = s - s.mean()
    return float(ds @ (h - h.mean()) / (ds @ ds)), float(s[-1])


@dataclass(frozen=True)
class TurningTarget:
    """The training takes' turning per unit of path length, linear in the style.

    Attributes
    ----------
    coefficients : ndarray (P + 1,)
        ``kappa(theta) = coefficients[:P] @ theta + coefficients[P]``, radians per file unit of
        path (signed: + turns from +Z toward +X, the heading's sense).
    per_take : ndarray (K,)
        Each training take's own turning per unit (NaN for a take that does not move).
    unit : str or float
        The takes' length unit.
    """

    coefficients: np.ndarray
    per_take: np.ndarray
    unit: str | float

    @classmethod
    def learn(cls, encoder, sequences, styles) -> "TurningTarget":
        """Fit on the encoded training takes ``sequences`` (each (T_k, D)) of styles ``styles`` (K, P).

        Each take's turning per unit is the slope of its integrated heading against its path
        length (:func:`_turning_slope`); the line in the style is their least-squares fit (the
        mean when the takes span no style direction).

        Raises
        ------
        ValueError
            The encoder has no heading root, or sequences and styles disagree.
        """
        dims = heading_dims(encoder)
        if dims is None:
            raise ValueError("a turning target needs the heading-relative root's yaw rate and planar velocity "
                             "(PoseEncoder(root='heading'))")
        S = np.atleast_2d(np.asarray(styles, dtype=float))
        if S.shape[0] == 1 and len(sequences) != 1:
            S = S.T
        if S.shape[0] != len(sequences):
            raise ValueError(f"{len(sequences)} sequences but {S.shape[0]} styles")
        per_take = np.full(len(sequences), np.nan)
        for k, X in enumerate(sequences):
            per_take[k] = _turning_slope(np.asarray(X, dtype=float), dims)[0]
        ok = np.isfinite(per_take)
        coef = np.zeros(S.shape[1] + 1)
        if ok.any():
            A = np.column_stack([S[ok], np.ones(ok.sum())])
            coef = np.linalg.lstsq(A, per_take[ok], rcond=None)[0]
        return cls(coef, per_take, encoder.unit_)

    def at(self, style) -> np.ndarray:
        """kappa (rad per unit) at ``style``: (P,) gives a scalar array, (T, P) one per frame."""
        th = np.asarray(style, dtype=float)
        return th @ self.coefficients[:-1] + self.coefficients[-1]

    def to_dict(self) -> dict:
        m = metres_per_unit(self.unit)
        return {"coefficients_rad_per_unit": self.coefficients.tolist(),
                "per_take_deg_per_10m": [None if not np.isfinite(v) else float(np.degrees(v) / m * 10.0)
                                         for v in self.per_take],
                "unit": self.unit}


def hold_heading(poses, encoder, target: TurningTarget, style, frame_time: float | None = None
                 ) -> tuple[np.ndarray, dict]:
    """``poses`` with the yaw rate corrected so that the path turns by ``target`` per unit of length.

    Frame t's ``root.yawrate.y`` gains ``(kappa_t - b) |hvel_xz,t|``: ``b`` is the synthesis' own
    turning per unit (the slope of :func:`_turning_slope`), ``kappa_t`` the target at the frame's
    style.  At one style the corrected walk's slope is the target exactly; the heading-frame
    velocities are untouched, so the path's length and speed are too, and a stride's periodic
    yaw is kept as synthesised.

    Parameters
    ----------
    poses : ndarray (T, D)
        Synthesised pose vectors in ``encoder``'s layout.
    encoder : PoseEncoder or ReducedPoseEncoder
        With the heading root.
    target : TurningTarget
    style : array_like (P,) or (T, P)
        The synthesis' style (one per frame for a style path).
    frame_time : float, optional
        Seconds per frame of ``poses`` (only for ``path_length_m``); default the encoder's.

    Returns
    -------
    poses : ndarray (T, D)
        A corrected copy (unchanged when the root does not move).
    info : dict
        ``turning_deg_per_10m_model`` (signed: the synthesis as the model made it),
        ``turning_deg_per_10m_target`` (the target's mean along the path),
        ``correction_deg_per_10m`` (their difference), ``path_length_m``; NaN turnings when the
        root does not move.
    """
    dims = heading_dims(encoder)
    if dims is None:
        raise ValueError("hold_heading needs the heading-relative root's yaw rate and planar velocity")
    X = np.array(poses, dtype=float, copy=True)
    yaw, hvel = dims
    speed = np.linalg.norm(X[:, hvel], axis=1)
    own, length = _turning_slope(X, dims)
    kappa = np.broadcast_to(target.at(style), (len(X),))
    steps = slice(0, len(X) - 1) if len(X) > 1 else slice(None)
    wanted = float(np.sum(kappa[steps] * speed[steps]) / length) if np.isfinite(own) else float("nan")
    if np.isfinite(own):
        X[:, yaw] += (kappa - own) * speed
    m = metres_per_unit(target.unit)
    dt = encoder.frame_time_ if frame_time is None else frame_time
    per10 = lambda v: float(np.degrees(v) / m * 10.0)                     # noqa: E731 (rad per unit -> deg per 10 m)
    info = {"turning_deg_per_10m_model": per10(own), "turning_deg_per_10m_target": per10(wanted),
            "correction_deg_per_10m": per10(wanted - own), "path_length_m": float(length * m * dt)}
    return X, info
