"""A synthesis' gait against its captures: the captures' own figures, and the ratios to them.

:func:`fit_gait_reference` measures the captures (a run's training takes, as the model saw
them) with :func:`sdtg.metrics.gait.motion_gait`: their floor (per ankle, pooled over the takes),
their contact thresholds (:func:`sdtg.motion.contact.calibrate_contact_thresholds`), and the
figures a synthesis is compared with.  :func:`compare_gait` measures one motion against them;
:func:`grid_gait` does it along a theta grid under the metric names of docs/experiments.md.
Every ratio goes through :func:`sdtg.metrics.ratios.ratio_to_captures`: NaN with a reason when
the captures' figure is ~0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sdtg.metrics.aggregate import finite_mean
from sdtg.metrics.gait import FLOOR_PERCENTILE, motion_gait
from sdtg.metrics.ratios import ratio_to_captures

__all__ = ["GAIT_KEYS", "GAIT_TARGETS", "GaitReference", "compare_gait", "fit_gait_reference", "grid_gait"]

#: The per-motion figures :func:`compare_gait` returns, in docs/experiments.md's order.
GAIT_KEYS = ("heading_change_deg_per_10m", "straightness", "net_speed_relative_error", "ankle_accel_peak_ratio",
             "ankle_accel_p95_ratio", "ankle_jerk_p95_ratio", "floor_penetration_share", "floor_penetration_depth_cm",
             "swing_clearance_ratio", "cadence_steps_per_s", "steps", "lateral_crossing_share")
#: Issue 21's targets for a synthesis ("how it is judged"), per figure of :data:`GAIT_KEYS`:
#: (comparison, bound).  Stricter than the plausibility checks (sdtg.metrics.plausibility), which
#: flag what no real take does; these say what a good synthesis does.  Shown beside the figures
#: (``python -m experiments.gait_table``, the report's long-look table), never used to exclude a run.
GAIT_TARGETS = {
    "heading_change_deg_per_10m": ("<=", 10.0),
    "net_speed_relative_error": ("<=", 0.10),
    "ankle_accel_peak_ratio": ("<=", 1.5),
    "ankle_accel_p95_ratio": ("<=", 1.2),
    "floor_penetration_share": ("<=", 0.02),
    "swing_clearance_ratio": (">=", 0.6),
    "steps": (">=", 1.0),
}
#: The captures' own figures logged as ``<name>_train`` (means over the takes, except the floor
#: figures, which are the takes against their own pooled floor).
TRAIN_KEYS = ("heading_change_deg_per_10m", "straightness", "ankle_accel_peak_m_s2", "ankle_accel_p95_m_s2",
              "ankle_jerk_p95_m_s3", "floor_penetration_share", "floor_penetration_depth_cm", "swing_clearance_cm",
              "cadence_steps_per_s", "lateral_crossing_share")


@dataclass
class GaitReference:
    """What the captures do, for the comparisons of :func:`compare_gait`.

    Attributes
    ----------
    floor : ndarray, shape (2,)
        Left and right ankle floor, in ``unit``: the :data:`~sdtg.metrics.gait.FLOOR_PERCENTILE`
        th percentile of each ankle's heights pooled over the takes.
    unit : str or float
        The captures' length unit.
    thresholds : sdtg.motion.contact.ContactThresholds
    takes : list of dict
        Per take, :func:`~sdtg.metrics.gait.motion_gait`'s scalars (and the floor figures).
    accel_peak_m_s2, accel_p95_m_s2, jerk_p95_m_s3 : float
        The largest of the takes' figures (a synthesis between two styles may stomp as much as
        the stompier).
    swing_clearance_m : ndarray, shape (2,)
        Per ankle, the median clearance of every swing of every take.
    stride_rate_hz : tuple of float
        The slowest and fastest stride rate of any take's foot (the "does it step" range,
        widened by :data:`STRIDE_RATE_MARGIN`).
    """

    floor: np.ndarray
    unit: object
    thresholds: object
    takes: list
    accel_peak_m_s2: float
    accel_p95_m_s2: float
    jerk_p95_m_s3: float
    swing_clearance_m: np.ndarray
    stride_rate_hz: tuple
    reasons: list = field(default_factory=list)

    def train_metrics(self) -> dict:
        """The captures' own figures as ``<name>_train`` (means over the takes)."""
        out = {}
        for key in TRAIN_KEYS:
            values = [t.get(key) for t in self.takes]
            out[f"{key}_train"] = finite_mean(values)
        return out

    def to_dict(self) -> dict:
        """Plain JSON form, for a run's artifacts."""
        return {"floor": np.asarray(self.floor).tolist(), "unit": self.unit, "thresholds": self.thresholds.to_dict(),
                "accel_peak_m_s2": self.accel_peak_m_s2, "accel_p95_m_s2": self.accel_p95_m_s2,
                "jerk_p95_m_s3": self.jerk_p95_m_s3, "swing_clearance_m": np.asarray(self.swing_clearance_m).tolist(),
                "stride_rate_hz": list(self.stride_rate_hz), "takes": self.takes}


#: The "does it step" range: each foot's stride rate within the captures' [slowest, fastest]
#: widened by this factor either way.  Measured within style on the 29 shared takes (728
#: comparisons: the other take of each style of a training pair, against the pair): a real take
#: strides at up to 1.80x the pair's fastest foot (not-confident_002 against not-confident_001 +
#: proud_001) and down to 0.56x its slowest (not-confident_001 against angry_001 +
#: not-confident_002); the bound is that rounded up.  A glide strides at 0, a shuffle at several Hz.
STRIDE_RATE_MARGIN = 2.0


def _scalars(g: dict) -> dict:
    out = {k: v for k, v in g.items() if np.isscalar(v)}
    out["swing_clearance_cm"] = float(np.min(g["swing_clearance_median_m"]) * 100.0)
    return out


def fit_gait_reference(captures, thresholds=None) -> GaitReference:
    """Measure the captures once: floor, thresholds, per-take figures and their envelope.

    Parameters
    ----------
    captures : sequence of Motion
        The training takes (one skeleton, as the model saw them), at least one of 4 frames.
    thresholds : sdtg.motion.contact.ContactThresholds, optional
        Default: :func:`~sdtg.motion.contact.calibrate_contact_thresholds` on the captures'
        ankles.

    Returns
    -------
    GaitReference
    """
    from sdtg.motion.contact import calibrate_contact_thresholds
    from sdtg.motion.presets import role_map

    captures = list(captures)
    if not captures:
        raise ValueError("captures is empty: a gait reference needs at least one take")
    units = {c.unit for c in captures}
    if len(units) != 1:
        raise ValueError(f"captures must share one length unit; got {sorted(map(str, units))}")
    if thresholds is None:
        thresholds = calibrate_contact_thresholds(captures, use_toes=False)
    heights = []
    for c in captures:
        roles = role_map(c.joint_names)
        P = c.world_positions()
        heights.append(np.stack([P[:, c.joint_names.index(roles[r]), 1] for r in ("l_foot", "r_foot")], axis=1))
    floor = np.percentile(np.concatenate(heights), FLOOR_PERCENTILE, axis=0)
    gaits = [motion_gait(c, thresholds, floor) for c in captures]
    rates = np.concatenate([g["stride_rate_hz"] for g in gaits])
    clear = [np.concatenate([g["swing_clearance_m"][k] for g in gaits]) for k in range(2)]
    return GaitReference(
        floor=floor, unit=captures[0].unit, thresholds=thresholds, takes=[_scalars(g) for g in gaits],
        accel_peak_m_s2=float(max(g["ankle_accel_peak_m_s2"] for g in gaits)),
        accel_p95_m_s2=float(max(g["ankle_accel_p95_m_s2"] for g in gaits)),
        jerk_p95_m_s3=float(max(g["ankle_jerk_p95_m_s3"] for g in gaits)),
        swing_clearance_m=np.array([np.median(c) for c in clear]),
        stride_rate_hz=(float(rates.min()), float(rates.max())))


def compare_gait(motion, reference: GaitReference, target_speed_m_s: float | None = None) -> dict:
    """One motion's gait figures and their ratios to the captures'.

    Parameters
    ----------
    motion : Motion
        In the captures' unit (e.g. a synthesis on the model's skeleton).
    reference : GaitReference
    target_speed_m_s : float, optional
        The speed it should walk at (e.g. the line through the training takes' speeds at its
        theta, :func:`sdtg.metrics.style_control.speed_test`); gives ``net_speed_relative_error``.

    Returns
    -------
    dict
        The keys of :data:`GAIT_KEYS` (``steps`` is 1.0 when both feet stride at a rate within
        the captures' range widened by :data:`STRIDE_RATE_MARGIN`, else 0.0), the underlying
        physical figures (``ankle_accel_peak_m_s2``, ``swing_clearance_cm``, ``net_speed_m_s``,
        ``stride_rate_hz`` as a list, ...), and ``refused``: a list of the reasons a ratio is NaN.
    """
    if motion.unit != reference.unit:
        raise ValueError(f"motion is in {motion.unit!r} and the captures in {reference.unit!r}: convert it first "
                         "(Motion.to_unit)")
    g = motion_gait(motion, reference.thresholds, reference.floor)
    refused = []

    def ratio(value, captured, name):
        r, why = ratio_to_captures(value, captured, name)
        if why:
            refused.append(why)
        return r

    clearance = g["swing_clearance_median_m"] * 100.0
    lo, hi = reference.stride_rate_hz
    rates = g["stride_rate_hz"]
    out = {
        "heading_change_deg_per_10m": g["heading_change_deg_per_10m"],
        "straightness": g["straightness"],
        "net_speed_relative_error": (abs(g["net_speed_m_s"] - target_speed_m_s) / abs(target_speed_m_s)
                                     if target_speed_m_s else math.nan),
        "ankle_accel_peak_ratio": ratio(g["ankle_accel_peak_m_s2"], reference.accel_peak_m_s2, "ankle_accel_peak_m_s2"),
        "ankle_accel_p95_ratio": ratio(g["ankle_accel_p95_m_s2"], reference.accel_p95_m_s2, "ankle_accel_p95_m_s2"),
        "ankle_jerk_p95_ratio": ratio(g["ankle_jerk_p95_m_s3"], reference.jerk_p95_m_s3, "ankle_jerk_p95_m_s3"),
        "floor_penetration_share": g["floor_penetration_share"],
        "floor_penetration_depth_cm": g["floor_penetration_depth_cm"],
        "swing_clearance_ratio": min(ratio(c, 100.0 * r, "swing_clearance_cm")
                                     for c, r in zip(clearance, reference.swing_clearance_m)),
        "cadence_steps_per_s": g["cadence_steps_per_s"],
        "steps": float(bool(np.all((rates >= lo / STRIDE_RATE_MARGIN) & (rates <= hi * STRIDE_RATE_MARGIN)))),
        "lateral_crossing_share": g["lateral_crossing_share"],
    }
    out.update({k: g[k] for k in ("heading_change_deg", "path_length_m", "net_speed_m_s", "ankle_accel_peak_m_s2",
                                  "ankle_accel_p95_m_s2", "ankle_jerk_p95_m_s3", "stride_period_s")})
    out.update(swing_clearance_cm=clearance.tolist(), stride_rate_hz=rates.tolist(), refused=refused)
    return out


def grid_gait(motions, captures, target_speeds=None, thresholds=None) -> tuple[list[dict], GaitReference]:
    """:func:`compare_gait` for each motion of a grid against one reference of the captures.

    Parameters
    ----------
    motions : sequence of Motion
    captures : sequence of Motion or GaitReference
    target_speeds : sequence of float, optional
        One per motion (m/s).
    thresholds : ContactThresholds, optional
        For :func:`fit_gait_reference` when ``captures`` are motions.

    Returns
    -------
    per_motion : list of dict
    reference : GaitReference
    """
    reference = captures if isinstance(captures, GaitReference) else fit_gait_reference(captures, thresholds)
    motions = list(motions)
    targets = [None] * len(motions) if target_speeds is None else list(target_speeds)
    if len(targets) != len(motions):
        raise ValueError(f"target_speeds has {len(targets)} values for {len(motions)} motions")
    return [compare_gait(m, reference, t) for m, t in zip(motions, targets)], reference
