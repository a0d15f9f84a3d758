# @package _global_
# Summary: training pairs of the shared Bandai walks (the unit of replication) x structures x synthesis x seeds
# The real-data study with data as the unit of replication (issue 20): training pairs of the shared
# Bandai walks drawn by measured right-hand height (data.select=pair: two takes of two different
# styles at least 5 cm apart, the widest first, no style in two pairs; docs/experiments.md
# "Training pairs"), x structures x EM seeds x synthesis (the paper's keypose, and the ML
# trajectory with planted feet, which uses the covariances). Each run holds out the other take
# of each training style (metrics .../within_style) and takes of the other styles
# (.../other_style); runs land in the data set's experiment (bandai_dataset1_walk).
#   python -m experiments.run experiment=real_pairs     # 5 x 5 x 3 x 2 = 150 jobs, 2 in parallel
#   python -m experiments.run experiment=real_pairs data.pair=0 synthesis=keypose   # a slice
#   python -m reports.studies --study real_pairs     # its tables, from the tracked runs (--docs: into docs/)
# Cut to run here (issue 20): the first version (7 structures, 6 other-style takes, 8 cycles, plots)
# was 210 jobs of ~30 s (keypose) to ~4-10 min (mlpg with a PCA covariance) on 2 cores shared at load
# ~15, about 5 h (4 cycles and 2 other-style takes still ~3 min per mlpg diag job, ~2 h in all); this
# one keeps what the claims read (below) and is measured in README / docs/real_data.md.
# Everything cut comes back from the command line, e.g. structure=full,diag,tree,dtg,pca5,pca10,pca20
# data.other_style_heldout=6 synthesis.n_cycles=8 artifacts.plots=true.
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
  other_style_heldout: 1     # of the ~25 takes of untrained styles, the one of lowest measured hand height
                             #   (k takes: lowest, highest, then the middles; experiments.data.spread_order)
                             #   (null: all; each held-out take costs a synthesis, a DTW and a style estimate;
                             #   extrapolation is shown beside, claim 2 reads the within-style takes)
metrics:
  heldout_attribution: true  # where the held-out log-likelihood is lost (heldout_attribution.json): claim 2
                             #   shows it when the DTG loses (a few refits per component: seconds per run)
synthesis:
  n_cycles: 2                # not the main job's 8: the claims read per-frame skate, hand height and speed,
                             #   and mlpg's cost grows with the cycles (the long look is the main job's)
artifacts:
  plots: false               # the run's PNGs (stick figures, long root view) cost a 10-cycle synthesis each
                             #   at n_cycles < 8; the report draws its own figures from the metrics and BVH

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      # the last key varies fastest: seeds outermost, pairs innermost, so a sweep stopped early has
      # every pair at the seeds it reached
      hmm.seed: 0,1,2
      synthesis: keypose,mlpg_planted
      # what the claims read (reports/claims): full (claim 1), diag and dtg (claim 1's contrast, claim 2's
      # DTG and baseline), pca5 and pca10 (claim 2's best baseline on these takes, within a few nats of
      # each other; claim 3's two k). Left out: tree (a rival claim 2 only shows beside) and pca20 (far
      # behind on these takes). The banded ML trajectory made a PCA run's mlpg synthesis cheap enough
      # (5x, docs/mlpg.md) to carry the second k.
      structure: full,diag,dtg,pca5,pca10
      data.pair: 0,1,2,3,4
