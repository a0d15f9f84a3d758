# @package _global_
# Summary: claim 1's control: K shared takes x structures x N x M, frames per component from 0.2 D to 55 D
# Claim 1's control (issue 20): training size against the dimension on the shared Bandai walks.
# K takes of measured right-hand height (data.n_train_takes: the first K of an order that spreads
# over the measured range -- lowest, highest, then the middles; theta scaled over all takes, so a
# take's theta is the same at every K) x structures x N x M: frames per component T / (N M) from
# about 0.2 D (one take, N = 4, M = 2) to about 55 D (every take, N = M = 1), D = 119. Each run
# logs frames_per_component and frames_per_component_per_dim beside its fit outcome. Runs land in
# the data set's experiment (bandai_dataset1_walk), a sweep of their own.
#   python -m experiments.run experiment=training_size        # 6 x 4 x 2 x 2 = 96 jobs
#   python -m experiments.run experiment=training_size structure=full hmm.n_states=1 hmm.n_mix=1
#   python -m reports.studies --study training_size     # its tables, from the tracked runs (--docs: into docs/)
defaults:
  - paper
  - override /data: bandai1
  - override /hydra/launcher: joblib
  - _self_

data:
  select: all
  n_train_takes: null
hmm:
  n_iter: 20                 # the fit's outcome (singular or not) is decided in the first iterations

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      data.n_train_takes: 1,2,4,8,16,null    # null: all 29 takes of at least data.min_frames
      structure: full,diag,dtg,pca10
      hmm.n_states: 1,4
      hmm.n_mix: 1,2
      hmm.seed: 0
