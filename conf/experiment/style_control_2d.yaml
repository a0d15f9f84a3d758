# @package _global_
# Summary: two measured style dimensions (speed, right-hand height), by the ML trajectory: a 3 x 3 grid, calibrated requests in m/s and m, a ramp of both, cross-effects
# Style as a physical control with two measured dimensions (issue 23 item 2): theta = (speed,
# right-hand height), each scaled over the training takes; every take of the folder trains but one
# per style (data.heldout_takes), a 3 x 3 synthesis grid, a 5 x 5 calibration grid, requests in m/s and m
# at the training range's interior, a ramp of both over eight cycles, and style_cross_effect.
#   python -m experiments.run experiment=style_control_2d                                  # 6 jobs
# Table (docs/style_control.md): python -m experiments.style_table --tracking-uri <uri> --experiment style_control_2d
defaults:
  - override /data: bvh
  - override /structure: dtg
  # the ML trajectory meets the requests and the ramp of both on every seed; the key poses' grid does not
  # reach the training range's raised hands (docs/style_control.md); synthesis=keypose for the paper's
  - override /synthesis: mlpg
  - override /hydra/launcher: joblib

data:
  files: null
  select: all
  heldout_takes: one_per_style
  style_measure: [speed, hand_height_right]
  scale: unit
synthesis:
  thetas: [[0, 0], [0, 0.5], [0, 1], [0.5, 0], [0.5, 0.5], [0.5, 1], [1, 0], [1, 0.5], [1, 1]]
  targets: interior
  # the expected holds 1 / (1 - a_jj), not the holds by style (the default): with 15 training takes the holds'
  # lines shorten the raised-hand states at the grid's ends, so the hand's reach fell (DTG, mlpg, seeds 0-2: the
  # calibration grid covers 0.55-0.91 of the range against 0.75-0.93, worst calibrated request 0.13 against 0.04,
  # calibrated ramp 0.07-0.25 against 0.10-0.14; stores /tmp/final4 and /tmp/final3, docs/style_control.md)
  durations: expected
  # the calibration's own 5 x 5 tensor grid over -0.25..1.25 (the joint grid map misses the hand by 0.08 at the
  # median against 0.13 with 3 x 3; a wider box at 5 x 5 spaces the points too far apart: docs/style_control.md)
  calibration_thetas: [[-0.25, -0.25], [-0.25, 0.125], [-0.25, 0.5], [-0.25, 0.875], [-0.25, 1.25],
                       [0.125, -0.25], [0.125, 0.125], [0.125, 0.5], [0.125, 0.875], [0.125, 1.25],
                       [0.5, -0.25], [0.5, 0.125], [0.5, 0.5], [0.5, 0.875], [0.5, 1.25],
                       [0.875, -0.25], [0.875, 0.125], [0.875, 0.5], [0.875, 0.875], [0.875, 1.25],
                       [1.25, -0.25], [1.25, 0.125], [1.25, 0.5], [1.25, 0.875], [1.25, 1.25]]
  style_path: {times: [0, 8], thetas: [[0, 0], [1, 1]], n_cycles: 8}
  # the same requests also through maps fitted jointly over both dimensions on the calibration grid
  # (calibrated_style_error_grid, _quadratic): the pooled per-dimension map misses the hand (docs/style_control.md)
  joint_calibration: [grid, quadratic]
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
  bvh: true                  # the grid's walks (synth/theta_<a>,<b>.bvh): the report's stick figures over the theta plane
tracking:
  experiment: style_control_2d

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      structure: dtg,diag
      hmm.seed: 0,1,2
