# @package _global_
# Summary: does a regularised DTG generalise as well as diag and PCA? training pairs x structures x prior x seeds
# Issue 20 item 4: does a well-regularised DTG generalise at least as well as diag and the best PCA on
# same-style held-out takes?  Training pairs of shared takes chosen by measured style (data.select=pair,
# the unit of replication), EM seeds 0-2 nested in each pair; every structure fitted as the paper does
# (structure.shrinkage=0: maximum likelihood with the variance floor) and with the inverse-Wishart prior
# whose kappa is chosen on the last quarter of every TRAINING take (structure.shrinkage=auto), never on
# the held-out takes.  Each run writes heldout_attribution.json (where the held-out likelihood is lost).
#   python -m experiments.run experiment=dtg_generalisation \
#       tracking.uri=sqlite:////tmp/h-dtg/mlflow.db tracking.artifact_location=/tmp/h-dtg/art
#   python -m reports.studies --study dtg_generalisation --tracking-uri sqlite:////tmp/h-dtg/mlflow.db   # the view
#   python -m reports.studies --docs --tracking-uri sqlite:////tmp/h-dtg/mlflow.db   # docs/dtg_generalisation.md
# 7 structures x 2 priors x 5 pairs x 3 seeds = 210 runs, 2 in parallel (docs/dtg_generalisation.md
# gives the measured time).
defaults:
  - override /data: bvh
  - override /structure: dtg
  - override /features: heading
  - override /hydra/launcher: joblib

data:
  select: pair
  other_style_heldout: 0        # same-style held-out takes only: generalisation, what the study is about
hmm:
  n_states: 4
  n_mix: 2
structure:
  shrinkage_grid: [0.0, 1.0, 3.0, 10.0, 30.0, 100.0]
  validation_fraction: 0.25
metrics:
  heldout_attribution: true
synthesis:                      # the study judges densities; one short synthesis keeps each run cheap
  thetas: [0.5]
  n_cycles: 1
artifacts:
  model: false
  bvh: false
  plots: false
tracking:
  experiment: dtg_generalisation

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      structure: diag,dtg,tree,full,pca5,pca10,pca20
      structure.shrinkage: 0.0,auto
      data.pair: 0,1,2,3,4
      hmm.seed: 0,1,2
