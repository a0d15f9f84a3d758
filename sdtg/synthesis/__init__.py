"""Synthesis: how motion is made from a fitted StyleHMM at any style (section II.D, DESIGN section 4).

The rooms, in the order a synthesis passes them:

* :mod:`~sdtg.synthesis.state_path` -- the state path: the most probable path from a start
  to an end state, or the best cycle (the paper's most probable one, or Karp's maximum
  mean cycle);
* :mod:`~sdtg.synthesis.durations` -- how long each state is held (expected, Viterbi,
  sampled, or the training passes as lines in the style) and the frame-level state sequence;
* :mod:`~sdtg.synthesis.keypose` -- the paper's key poses and the Hermite curve through them
  (optionally one key pose per part of each state's hold, so feet lift);
* :mod:`~sdtg.synthesis.phase_statistics` -- per state and part of its hold, a quantity's line
  in the style along the training takes' Viterbi paths (shared by the side models);
* :mod:`~sdtg.synthesis.mlpg` -- the maximum-likelihood trajectory that uses the covariances
  (windows, normal equations, solvers, penalties, fixed points);
* :mod:`~sdtg.synthesis.contacts` and :mod:`~sdtg.synthesis.planted_feet` -- which feet the
  states put down, and the penalty that keeps them still in the ML trajectory;
* :mod:`~sdtg.synthesis.floor` -- the captures' floor and contact heights, terms that keep the
  ML trajectory's feet on the floor;
* :mod:`~sdtg.synthesis.accelerations` -- the states' accelerations, a delta-delta window
  as a side model of the ML trajectory (smooth swings);
* :mod:`~sdtg.synthesis.heading_hold` -- the training takes' turning per metre, and the yaw-rate
  correction that keeps a long walk's heading (heading-relative root);
* :mod:`~sdtg.synthesis.phase_means` -- the states' means per part of their hold, so the ML
  trajectory of a state that spans a swing rises and falls;
* :mod:`~sdtg.synthesis.generate` -- :func:`synthesize`, composing them, and
  :func:`sample_motion`, which draws from the model instead;
* :mod:`~sdtg.synthesis.style_path` -- :func:`synthesize_style_path`, one walk whose theta follows
  keyframes, and :func:`measure_per_cycle` along it;
* :mod:`~sdtg.synthesis.calibration` -- :class:`StyleCalibration`, the monotone map from theta to
  the synthesised motion's measured style, for requests in physical units.
"""
from sdtg.motion.rotations import right_jacobian
from sdtg.synthesis.accelerations import AccelerationPrior, StateAccelerations
from sdtg.synthesis.calibration import JointStyleCalibration, StyleCalibration
from sdtg.synthesis.contacts import PHASE_BINS, StateContacts, hold_bins
from sdtg.synthesis.durations import (StateDurations, expected_durations, pass_holds, pass_runs, sample_durations,
                                     state_sequence, viterbi_durations)
from sdtg.synthesis.encoder_dims import drifting_pairs, encoder_exp_maps
from sdtg.synthesis.floor import FloorContact, FloorLevels
from sdtg.synthesis.heading_hold import TurningTarget, hold_heading
from sdtg.synthesis.generate import MAX_FRAMES, METHODS, mlpg_along_path, sample_motion, synthesize
from sdtg.synthesis.keypose import KEY_POSE_MODES, PhaseKeyPoses, hermite_frames, key_poses
from sdtg.synthesis.mlpg import (MIXTURE_MODES, SOLVERS, difference_velocities, marginal_precision,
                                 mlpg_trajectory, structured_precision, trajectory_log_likelihood)
from sdtg.synthesis.phase_means import PhaseMeans
from sdtg.synthesis.planted_feet import SIGMA_M_S, PlantedFeet
from sdtg.synthesis.result import ExtrapolationWarning, SynthesisResult, check_style
from sdtg.synthesis.state_path import CYCLES, best_path
from sdtg.synthesis.style_path import measure_per_cycle, style_at, synthesize_style_path

__all__ = [
    "AccelerationPrior", "CYCLES", "ExtrapolationWarning", "FloorContact", "FloorLevels", "KEY_POSE_MODES",
    "MAX_FRAMES", "METHODS", "MIXTURE_MODES", "PHASE_BINS", "PhaseKeyPoses", "PhaseMeans", "PlantedFeet", "SIGMA_M_S", "SOLVERS",
    "JointStyleCalibration", "StateAccelerations", "StateContacts", "StyleCalibration", "SynthesisResult",
    "TurningTarget", "hold_heading",
    "mlpg_along_path",
    "best_path", "check_style", "difference_velocities", "drifting_pairs", "encoder_exp_maps",
    "StateDurations", "expected_durations", "pass_holds", "pass_runs", "hermite_frames", "hold_bins", "key_poses", "marginal_precision",
    "mlpg_trajectory", "right_jacobian", "sample_durations", "sample_motion", "state_sequence",
    "structured_precision", "synthesize", "trajectory_log_likelihood", "viterbi_durations",
    "measure_per_cycle", "style_at", "synthesize_style_path",
]
