# @package _global_
# Summary: issue 21's long look: five shared real pairs, 10 cycles, mlpg with planted feet for DTG, diag, PCA-10 x seeds 0-2; gait figures per theta
# Issue 21's long look, measured (docs/gait.md): the paper's setting (N = 4, M = 2) on five shared
# pairs of real takes of two styles, synthesised for 10 cycles along theta = 0, .25, .5, .75, 1, with
# the maximum-likelihood trajectory and planted feet for DTG, diag and PCA-10, seeds 0-2 (45 jobs);
# the paper's keypose synthesis for DTG is the second command (15 jobs).  Every run logs the gait
# figures of sdtg.metrics.gait_reference per theta; the table is built from the tracked runs.
#   python -m experiments.run experiment=gait tracking.uri=sqlite:////abs/gait.db
#   python -m experiments.run experiment=gait tracking.uri=sqlite:////abs/gait.db \
#       synthesis.method=keypose synthesis.planted_feet=false structure=dtg
#   python -m experiments.gait_table --tracking-uri sqlite:////abs/gait.db --experiment gait [--docs]
defaults:
  - paper
  - override /data: bvh
  - override /hydra/launcher: joblib
  - _self_

data:
  select: all                # both files of the pair, labelled 0 and 1 by measured right-hand height
synthesis:
  n_cycles: 10               # long enough to see drift (issue 21)
  method: mlpg
  planted_feet: true
tracking:
  experiment: gait

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      data.files: >-
        [dataset-1_walk_normal_001.bvh,dataset-1_walk_musical_002.bvh],
        [dataset-1_walk_tired_001.bvh,dataset-1_walk_happy_002.bvh],
        [dataset-1_walk_sad_001.bvh,dataset-1_walk_proud_002.bvh],
        [dataset-1_walk_feminine_001.bvh,dataset-1_walk_childish_002.bvh],
        [dataset-1_walk_masculinity_002.bvh,dataset-1_walk_not-confident_001.bvh]
      structure: dtg,diag,pca10
      hmm.seed: 0,1,2
