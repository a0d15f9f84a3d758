# @package _global_
# Summary: keypose against the ML trajectory (dominant component, EM over components) on two shared pairs, N = 4, 8, heading and global root
# Keypose against the maximum-likelihood trajectory on the shared Bandai walks (docs/mlpg.md): two
# pairs (normal_001 at theta 0 with active_001 or feminine_001 at 1, given as labels: their measured
# right-hand heights are only 0.2-1.7 cm apart, under data.min_style_gap; the study compares how the
# synthesis methods move the feet, not the interpolation) x
# N = 4, 8 x the heading root (features=heading) and the paper's global root (features=paper19) x
# synthesis keypose, mlpg (heaviest component) and mlpg_em (EM over the components), seed 0.
#   python -m experiments.run experiment=mlpg_takes                   # 2 x 2 x 2 x 3 = 24 jobs
#   python -m reports.studies --study mlpg_takes                      # its table, from the tracked runs
defaults:
  - paper
  - override /data: bvh
  - override /hydra/launcher: joblib
  - _self_

data:
  select: all
  styles: [0.0, 1.0]         # theta by label, in data.files order (see above)

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      data.files: >-
        [dataset-1_walk_normal_001.bvh,dataset-1_walk_active_001.bvh],
        [dataset-1_walk_normal_001.bvh,dataset-1_walk_feminine_001.bvh]
      hmm.n_states: 4,8
      features: heading,paper19
      synthesis: keypose,mlpg,mlpg_em
      hmm.seed: 0
