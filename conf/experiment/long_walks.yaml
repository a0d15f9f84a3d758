# @package _global_
# Summary: issue 21's judging grid: three shared pairs x DTG, diag, PCA-10 x N 4, 8, 16 x seeds 0-2, 10 cycles, mlpg+planted with the accelerations and floor terms (defaults); keypose and a CMU-like skeleton by override
# Issue 21's long walks as it judges them (docs/long_walks.md): M = 2 on three shared pairs of real
# takes of two styles, DTG, diag and PCA-10 x N = 4, 8, 16 x seeds 0-2 (81 jobs, ~40-90 s each on a
# shared 2-core machine), synthesised for 10 cycles along theta = 0, .25, .5, .75, 1 with the ML
# trajectory, planted feet and the states' accelerations and floor terms (the defaults).  Every run
# logs the gait figures per theta (sdtg.metrics.gait_reference); the study view long_walks
# (python -m reports.studies --study long_walks) tables them against issue 21's bounds.
#   python -m experiments.run experiment=long_walks tracking.uri=sqlite:////abs/long.db      # the grid
#   python -m experiments.run experiment=long_walks tracking.uri=... structure=diag,pca10 hmm.n_states=4,8  # a slice
#   python -m experiments.run experiment=long_walks tracking.uri=... structure=dtg hmm.n_states=4,8 \
#       synthesis.method=keypose synthesis.planted_feet=false                                 # the paper's keypose
#   python -m experiments.run experiment=long_walks tracking.uri=... structure=dtg hmm.n_states=4,8 \
#       synthesis.method=keypose synthesis.keypose_phase_bins=3      # keypose with its planted feet pinned by IK
#   python -m experiments.run experiment=long_walks tracking.uri=... data.folder=/abs/cmu_like \
#       data.unit=0.0564444                   # the second skeleton: python -m tools.cmu_like SRC /abs/cmu_like
#   python -m reports.studies --study long_walks --tracking-uri sqlite:////abs/long.db
defaults:
  - paper
  - override /data: bvh
  - override /hydra/launcher: joblib
  - _self_

data:
  select: all                # both files of the pair, labelled 0 and 1 by measured right-hand height
synthesis:
  n_cycles: 10               # long enough to see a walk curve (issue 21)
  method: mlpg
  planted_feet: true
tracking:
  experiment: long_walks

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      data.files: >-
        [dataset-1_walk_normal_001.bvh,dataset-1_walk_musical_002.bvh],
        [dataset-1_walk_tired_001.bvh,dataset-1_walk_happy_002.bvh],
        [dataset-1_walk_sad_001.bvh,dataset-1_walk_proud_002.bvh]
      structure: dtg,diag,pca10
      hmm.n_states: 16,8,4      # longest first
      hmm.seed: 0,1,2
