# @package _global_
# Summary: style as a physical control (issue 23): every shared take trains but one per style, held-out takes placed on the axis, requests in physical units, by the ML trajectory
# Style as a physical control (issue 23) on a real folder: train on every take of the folder with
# its measured style (data.select=all), one take of each style held out (data.heldout_takes), and
# judge (a) where estimate_style places the held-out takes against their measured value
# (heldout_style_spearman), (b) requests in the measure's unit through the calibration fitted on the
# synthesised grid (calibrated_style_error) beside raw theta control (uncalibrated_style_error).
#   python -m experiments.run experiment=style_control                                   # 12 jobs
#   python -m experiments.run experiment=style_control data.folder=/path/to/other/walks    # any folder
# Two style dimensions: experiment=style_control_2d.  Table (docs/style_control.md):
#   python -m experiments.style_table --tracking-uri <uri> --experiment style_control
defaults:
  - override /data: bvh
  - override /structure: dtg
  # the ML trajectory meets the requests and the calibrated ramps better than the key poses on every cell the
  # preset sweeps (DTG and diag, speed and hand, seeds 0-2; docs/style_control.md); synthesis=keypose for the paper's
  - override /synthesis: mlpg
  - override /hydra/launcher: joblib

data:
  files: null                # every take in the folder (takes under data.min_frames are skipped)
  select: all
  heldout_takes: one_per_style
  style_measure: speed
  scale: unit
synthesis:
  targets: interior          # the training takes' measured range at 25, 50, 75 %
  # the expected holds 1 / (1 - a_jj), not the holds by style (the default): with 15 training takes the holds'
  # lines shorten the raised-hand states at the grid's ends, so the hand's reach fell (DTG, mlpg, seeds 0-2: the
  # calibration grid covers 0.55-0.91 of the range against 0.75-0.93, worst calibrated request 0.13 against 0.04,
  # calibrated ramp 0.07-0.25 against 0.10-0.14; stores /tmp/final4 and /tmp/final3, docs/style_control.md)
  durations: expected
  # the calibration's own grid, wider than thetas: the synthesis between theta 0 and 1 need not reach
  # the training range's ends (hand height: the musical takes' raised hand)
  calibration_thetas: [-0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5]
  style_path: {times: [0, 8], thetas: [0, 1], n_cycles: 8}   # a ramp over eight cycles (style_path_error)
metrics:
  # held-out takes placed by their component means against the training takes' spread about the line:
  # the HMM likelihood counts a take's own pose offset once per frame (docs/style_control.md)
  style_estimator: between_takes
  # ... reading only the directions the style measures depend on: their gradients through the encoder at each
  # component's pose (hand height through the arm's forward kinematics; docs/style_control.md)
  between_takes_directions: measures
hmm:
  n_states: 4
  n_mix: 2
artifacts:
  bvh: false
tracking:
  experiment: style_control

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      structure: dtg,diag
      data.style_measure: speed,hand_height_right
      hmm.seed: 0,1,2
