# @package _global_
# Summary: training pairs of the shared Bandai walks (the unit of replication) x structures x synthesis x seeds
# The real-data study with data as the unit of replication (issue 20): training pairs of the shared
# Bandai walks drawn by measured right-hand height (data.select=pair: two takes of two different
# styles at least 5 cm apart, the widest first, no style in two pairs; docs/experiments.md
# "Training pairs"), x structures x EM seeds x synthesis (the paper's keypose, and the ML
# trajectory with planted feet, which uses the covariances). Each run holds out the other take
# of each training style (metrics .../within_style) and takes of the other styles
# (.../other_style); runs land in the data set's experiment (bandai_dataset1_walk).
#   python -m experiments.run experiment=real_pairs     # 5 x 7 x 3 x 2 = 210 jobs, 2 in parallel
#   python -m experiments.run experiment=real_pairs data.pair=0 synthesis=keypose   # a slice
#   python -m reports.studies --study real_pairs     # its tables, from the tracked runs (--docs: into docs/)
# The data set is fetched on first use (8.6 MB, verified) unless a verified copy is found in the
# shared mocap folder; data=bvh uses a folder instead (the same experiment when it holds these takes).
defaults:
  - paper
  - override /data: bandai1
  - override /hydra/launcher: joblib
  - _self_

data:
  select: pair
  min_pair_span: 0.05        # metres of right-hand height: 6 pairs on the shared takes, 0..4 swept
  other_style_heldout: 6     # of the ~25 takes of untrained styles, 6 spread over the measured range
                             #   (null: all; each held-out take costs a synthesis, a DTW and a style estimate)

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      data.pair: 0,1,2,3,4
      structure: diag,tree,dtg,pca5,pca10,pca20,full
      synthesis: keypose,mlpg_planted
      hmm.seed: 0,1,2
