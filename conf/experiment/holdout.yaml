# @package _global_
# Summary: leave-one-style-out over the shared Bandai walks on a measured walking-speed axis
# Leave-one-style-out over the shared Bandai walks, placed on a measured style axis (walking speed):
# each job trains on every take except one style's, synthesises at the held-out takes' measured
# style and compares (DTW per-joint error, style-measure error, held-out log-likelihood).
#   python -m experiments.run experiment=holdout                          # 15 jobs
#   python -m experiments.run experiment=holdout data.style_measure=hand_height_right
defaults:
  - override /data: bvh
  - override /structure: dtg
  - override /hydra/launcher: joblib

data:
  files: null                # every take in the folder (takes under data.min_frames are skipped)
  select: all
  style_measure: speed       # the axis: measured walking speed, scaled so the training takes span 0..1
  scale: unit
hmm:
  n_states: 4
  n_mix: 2
tracking:
  experiment: holdout

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      data.holdout: active,angry,childish,chimpira,feminine,giant,happy,masculinity,musical,normal,not-confident,old,proud,sad,tired
