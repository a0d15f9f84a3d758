# @package _global_
# Summary: the paper's setting on the shared Bandai pair: init, covariance tying and synthesis per structure
# Learning style across real takes (docs/real_data.md): the paper's setting on the shared pair
# (experiment=paper data=bvh), comparing the initialisation and covariance tying that decide
# whether mixture components span the takes, and both synthesis methods, per structure (claim 3
# is judged on mlpg, the synthesis that uses the covariance; keypose is shown beside it). Two more
# takes are held out for the held-out per-joint error and likelihood.
#   python -m experiments.run experiment=takes                       # 7 x 2 x 2 x 2 x 3 = 168 jobs
#   python -m experiments.run experiment=takes data=bandai1          # fetched instead of ../shared
defaults:
  - paper
  - override /data: bvh
  - override /hydra/launcher: joblib
  - _self_

data:
  heldout_files: [dataset-1_walk_musical_001.bvh, dataset-1_walk_happy_001.bvh]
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
      structure: full,diag,tree,dtg,pca5,pca10,pca40   # full where it fits; PCA on both sides of singular
      hmm.init: kmeans,phase
      hmm.covariance_tying: none,state
      synthesis.method: keypose,mlpg
      hmm.seed: 0,1,2
