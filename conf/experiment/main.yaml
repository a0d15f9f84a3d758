# @package _global_
# Summary: the README's main job: the paper's setting on the walker, 6 structures x keypose/mlpg x 3 seeds
# The README's main job: the paper's setting on the built-in walker (experiment=paper), the full,
# diagonal and DTG covariances and PCA at k = 5, 10, 40 (too few, the real takes' best, too many for
# claim 3; pca20 left out for time: the ML trajectory is most of a job's cost) x both synthesis
# methods (the paper's keypose; the ML trajectory with planted feet, which uses the covariances, so
# claim 3 can be judged on it) x seeds 0-2 (on the walker a seed
# also varies the walks' noise), 2 jobs in parallel. Runs land in the experiment `walker`.
#   python -m experiments.run experiment=main && python -m reports.build --experiment walker --out report
#   python -m experiments.run experiment=main synthesis=keypose          # the paper's method only
defaults:
  - paper
  - override /hydra/launcher: joblib
  - _self_

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      structure: full,diag,dtg,pca5,pca10,pca40
      synthesis: keypose,mlpg_planted
      hmm.seed: 0,1,2
