"""Metrics of the ablation report (DESIGN section 5).

Array-level functions take world positions (T, J, 3) with their frame rate and length
unit and report physical units (cm, cm/s); the ``motion_*`` wrappers find the joints of a
:class:`~sdtg.motion.motion.Motion` by role.
"""
from sdtg.metrics.dtw import band_mask, dtw, dtw_mpjpe, root_relative
from sdtg.metrics.interpolation import interpolation_accuracy, walker_style_error
from sdtg.metrics.outcome import OUTCOME_CODES, FitOutcome, check_history, classify_fit
from sdtg.metrics.penetration import (
    DEFAULT_RADIUS_RATIOS,
    CapsuleModel,
    bone_lengths,
    default_capsules,
    motion_penetration,
    penetration,
    segment_distance,
)
from sdtg.metrics.plausibility import PlausibilityReference, fit_plausibility, plausibility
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

__all__ = [
    "band_mask", "dtw", "dtw_mpjpe", "root_relative",
    "interpolation_accuracy", "walker_style_error",
    "OUTCOME_CODES", "FitOutcome", "check_history", "classify_fit",
    "DEFAULT_RADIUS_RATIOS", "CapsuleModel", "bone_lengths", "default_capsules", "motion_penetration", "penetration",
    "segment_distance",
    "PlausibilityReference", "fit_plausibility", "plausibility",
    "estimate_floor", "foot_contact", "foot_skate", "metres_per_unit", "motion_foot_skate", "window_frames",
    "foot_joint_names", "root_jumps",
]
