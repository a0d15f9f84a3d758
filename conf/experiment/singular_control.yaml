# @package _global_
# Summary: claim 1's control: full covariances along training size, with and without degenerate dimensions
# Claim 1's control (issue 20 item 3): full covariances along a training-size axis -- takes of the shared
# set x states x mixture components, so frames per component run from below D (119) to far above it --
# on the features as encoded, without their near-constant dimensions, and without their dependent ones
# (features.drop_near_constant / features.drop_dependent, sdtg.motion.reduced_encoder).  Every singular
# fit records which test failed (rank or the condition bound) and whether it is singular for lack of data.
#   python -m experiments.run experiment=singular_control \
#       tracking.uri=sqlite:////tmp/h-dtg/mlflow.db tracking.artifact_location=/tmp/h-dtg/art
#   python -m reports.studies --study singular_control --tracking-uri sqlite:////tmp/h-dtg/mlflow.db   # the view
#   python -m reports.studies --docs --tracking-uri sqlite:////tmp/h-dtg/mlflow.db   # docs/singular_control.md
defaults:
  - override /data: bvh
  - override /structure: full
  - override /features: heading
  - override /hydra/launcher: joblib

data:
  select: all
  heldout_files: []
hmm:
  n_iter: 10
synthesis:
  thetas: [0.5]
  n_cycles: 1
artifacts:
  model: false
  bvh: false
  plots: false
tracking:
  experiment: singular_control

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      data.n_train_takes: 2,4,10,29
      hmm.n_states: 1,4
      hmm.n_mix: 1,2
      features.drop_near_constant: null,0.005
      features.drop_dependent: null,0.001
