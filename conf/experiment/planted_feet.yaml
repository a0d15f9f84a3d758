# @package _global_
# Summary: planted feet in the ML trajectory: five shared pairs x N = 4, 8, 16 x keypose, mlpg, mlpg_planted (+ foot_lock) x seeds 0-2
# Planted feet in the ML trajectory on pairs of the shared Bandai walks (docs/mlpg.md; issue 12): the
# pairs of the earlier study (theta = right-hand height, 0..1 over each pair) x N = 4, 8, 16 states x
# synthesis keypose (the paper's), mlpg (the ML trajectory alone) and mlpg_planted (the states'
# planted feet as a soft constraint) x EM seeds. foot_lock=true also measures every synthesis after
# foot_lock (two-bone IK) beside its raw figures: the mlpg runs' locked figures are "mlpg+lock".
#   python -m experiments.run experiment=planted_feet                     # 5 x 3 x 3 x 3 = 135 jobs
#   python -m experiments.run experiment=planted_feet hmm.seed=0          # one seed: 45 jobs
#   python -m reports.studies --study planted_feet                        # its tables, from the tracked runs
# DTG, M = 2, init=phase, cycle=mean, contact probabilities per third of each hold (the defaults).
defaults:
  - paper
  - override /data: bvh
  - override /hydra/launcher: joblib
  - _self_

data:
  select: all                # both takes of data.files train (theta 0 and 1 by measured hand height)
synthesis:
  foot_lock: true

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
      hmm.n_states: 4,8,16
      synthesis: keypose,mlpg,mlpg_planted
      hmm.seed: 0,1,2
