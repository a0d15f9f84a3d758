"""Metrics of the ablation report (DESIGN section 5).

Array-level functions take world positions (T, J, 3) with their frame rate and length
unit and report physical units (cm, cm/s); the ``motion_*`` wrappers find the joints of a
:class:`~sdtg.motion.motion.Motion` by role.  Above them, what an experiment reports of a
synthesis: its physical quality over a set of motions (:mod:`sdtg.metrics.motion_quality`),
whether the style value steers it (:mod:`sdtg.metrics.style_control`, and per dimension
:mod:`sdtg.metrics.style_axes`), how it does on held-out takes (:mod:`sdtg.metrics.heldout`) and
where it places them on the style axes (:mod:`sdtg.metrics.style_placement`), what the fit cost (:mod:`sdtg.metrics.cost`), and how it walks
over a long look against its captures (:mod:`sdtg.metrics.gait`, :mod:`sdtg.metrics.gait_reference`,
ratios refused near 0 by :mod:`sdtg.metrics.ratios`).
"""
from sdtg.metrics.aggregate import finite_mean
from sdtg.metrics.cost import peak_rss_mb, reset_peak_rss
from sdtg.metrics.dtw import band_mask, dtw, dtw_mpjpe, root_relative
from sdtg.metrics.gait import (ankle_smoothness, cadence, floor_penetration, lateral_crossing_share, motion_gait,
                               path_turning, stride_rates, swing_clearances)
from sdtg.metrics.gait_reference import (GAIT_KEYS, GAIT_TARGETS, GaitReference, compare_gait, fit_gait_reference,
                                         grid_gait)
from sdtg.metrics.heldout import heldout_motion_errors, style_estimate_errors
from sdtg.metrics.interpolation import interpolation_accuracy, walker_style_error
from sdtg.metrics.motion_quality import QUALITY_KEYS, foot_locked, grid_plausibility, motion_quality
from sdtg.metrics.outcome import OUTCOME_CODES, FitOutcome, check_history, classify_fit, em_objective
from sdtg.metrics.penetration import (
    DEFAULT_RADIUS_RATIOS,
    CapsuleModel,
    bone_lengths,
    default_capsules,
    motion_penetration,
    penetration,
    segment_distance,
)
from sdtg.metrics.plausibility import PlausibilityReference, fit_plausibility, gait_checks, plausibility
from sdtg.metrics.ratios import RATIO_SCALES, ratio_to_captures, ratios_to_captures
from sdtg.metrics.skate import (
    estimate_floor,
    foot_contact,
    foot_joint_names,
    foot_skate,
    metres_per_unit,
    motion_foot_skate,
    root_jumps,
    window_frames,
)
from sdtg.metrics.style_axes import cross_effect_ratios, style_effects
from sdtg.metrics.style_placement import (
    MIN_PROFILE_NATS,
    StylePlacement,
    place_style,
    place_styles,
    placement_rows,
    placement_spearman,
)
from sdtg.metrics.style_control import (
    InterpolationTest,
    SpeedTest,
    interpolation_test,
    reproduction_test,
    speed_test,
    style_measure,
    walker_truth_comparison,
)

__all__ = [
    "band_mask", "dtw", "dtw_mpjpe", "root_relative",
    "interpolation_accuracy", "walker_style_error",
    "OUTCOME_CODES", "FitOutcome", "check_history", "classify_fit", "em_objective",
    "DEFAULT_RADIUS_RATIOS", "CapsuleModel", "bone_lengths", "default_capsules", "motion_penetration", "penetration",
    "segment_distance",
    "PlausibilityReference", "fit_plausibility", "plausibility", "gait_checks",
    "RATIO_SCALES", "ratio_to_captures", "ratios_to_captures",
    "ankle_smoothness", "cadence", "floor_penetration", "lateral_crossing_share", "motion_gait", "path_turning",
    "stride_rates", "swing_clearances", "GAIT_KEYS", "GAIT_TARGETS", "GaitReference", "compare_gait",
    "fit_gait_reference", "grid_gait",
    "estimate_floor", "foot_contact", "foot_skate", "metres_per_unit", "motion_foot_skate", "window_frames",
    "foot_joint_names", "root_jumps",
    "finite_mean", "peak_rss_mb", "reset_peak_rss",
    "QUALITY_KEYS", "foot_locked", "grid_plausibility", "motion_quality",
    "InterpolationTest", "SpeedTest", "interpolation_test", "reproduction_test", "speed_test", "style_measure",
    "walker_truth_comparison",
    "heldout_motion_errors", "style_estimate_errors",
    "MIN_PROFILE_NATS", "StylePlacement", "place_style", "place_styles", "placement_rows", "placement_spearman",
    "cross_effect_ratios", "style_effects",
]
