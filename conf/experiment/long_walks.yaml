# @package _global_
# Summary: issue 21 before/after: three shared pairs, N 4 and 8, seeds 0-2, 10 cycles, mlpg+planted with the accelerations and floor terms (defaults; second command: off)
# Issue 21's long walks, before/after the ML trajectory's side terms (docs/long_walks.md): DTG, M = 2,
# N = 4 and 8, on three shared pairs of real takes of two styles, seeds 0-2, synthesised for 10
# cycles along theta = 0, .25, .5, .75, 1 with the ML trajectory and planted feet, once with the
# states' accelerations and the floor (the defaults) and once without (18 jobs each, ~70 s a job on a loaded 2-core machine); the paper's
# keypose with and without phase key poses is the third and fourth command.
#   python -m experiments.run experiment=long_walks tracking.uri=sqlite:////abs/long.db
#   python -m experiments.run experiment=long_walks tracking.uri=sqlite:////abs/long.db \
#       synthesis.accelerations=false synthesis.floor=false
#   python -m experiments.run experiment=long_walks tracking.uri=sqlite:////abs/long.db \
#       synthesis.method=keypose synthesis.planted_feet=false synthesis.keypose_phase_bins=0,3
#   python -m experiments.long_walks_table --tracking-uri sqlite:////abs/long.db --experiment long_walks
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
      hmm.n_states: 4,8
      hmm.seed: 0,1,2
