# @package _global_
# Learning style across real takes (docs/real_data.md): the paper's setting on the shared pair
# (experiment=paper data=bvh), comparing the initialisation and covariance tying that decide
# whether mixture components span the takes, and both synthesis methods, per structure.
#   python -m experiments.run experiment=takes                       # 4 x 2 x 2 x 2 x 3 = 96 jobs
#   python -m experiments.run experiment=takes data=bandai1          # fetched instead of ../shared
defaults:
  - paper
  - override /data: bvh
  - override /hydra/launcher: joblib
  - _self_

synthesis:
  foot_lock: true            # skate after the cleanup is measured beside the raw figure
tracking:
  experiment: takes

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      structure: diag,tree,dtg,pca10
      hmm.init: kmeans,phase
      hmm.covariance_tying: none,state
      synthesis.method: keypose,mlpg
      hmm.seed: 0,1,2
