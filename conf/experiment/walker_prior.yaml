# @package _global_
# Summary: the DTG on the walker with and without its covariance prior: does its synthesis step, or sink and stomp?
# Issue 20 item 4 on the walker, where the truth is known: the DTG fitted as the paper does (maximum
# likelihood with the variance floor, structure.shrinkage=0) against the DTG with the inverse-Wishart
# prior whose strength is chosen on the last quarter of each *training* take (structure.shrinkage=auto),
# x N = 4, 8 x the paper's keypose and the ML trajectory with planted feet x seeds 0-2 (on the walker a
# seed also draws new walks: the seeds are data replicates here). The question is the motion, not only
# the held-out likelihood: on the walker the unregularised DTG scores the highest held-out likelihood
# while its synthesis sinks and stomps (the gait checks of sdtg.metrics.plausibility).
#   python -m experiments.run experiment=walker_prior tracking.uri=sqlite:////abs/studies.db   # 24 jobs
#   python -m reports.studies --study walker_prior --tracking-uri sqlite:////abs/studies.db
defaults:
  - paper
  - override /hydra/launcher: joblib
  - _self_

tracking:
  experiment: walker_prior

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      structure: dtg
      structure.shrinkage: 0,auto
      hmm.n_states: 4,8
      synthesis: keypose,mlpg_planted
      hmm.seed: 0,1,2
