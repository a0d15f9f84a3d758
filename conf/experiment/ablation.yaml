# @package _global_
# Summary: the ablation grid on the walker: every structure x N states x M mixtures x 3 seeds
# The ablation grid: structure x n_states x n_mix x seeds, with PCA's k as part of the structure.
#   python -m experiments.run experiment=ablation          # 8 x 5 x 3 x 3 = 360 jobs, 2 in parallel
#
# PCA k varies only for PCA: k is not a separate axis (a structure x k product would repeat every
# non-PCA configuration four times) but four structure options, conf/structure/pca5.yaml ...
# pca40.yaml, each `defaults: [pca]` with its own n_components.  The sweep is then a plain
# cartesian product Hydra's basic sweeper understands, and any subset is one override away:
#   python -m experiments.run experiment=ablation structure=dtg,pca10 hmm.seed=0
# (command-line overrides replace the matching sweeper params below).
defaults:
  - override /hydra/launcher: joblib

hmm:
  n_iter: 20                 # EM iterations per fit (the grid's cost is dominated by the large models)
tracking:
  experiment: ablation

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      structure: full,diag,tree,dtg,pca5,pca10,pca20,pca40
      hmm.n_states: 1,2,4,8,12
      hmm.n_mix: 1,2,3
      hmm.seed: 0,1,2
