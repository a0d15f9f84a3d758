# sdtg experiment: one run = load data -> encode -> fit -> synthesise -> metrics -> one MLflow run.
# Usage (docs/experiments.md):
#   python -m experiments.run                                  # one run, defaults below
#   python -m experiments.run experiment=paper                 # the paper's setting (walker data)
#   python -m experiments.run -m structure=full,tree,dtg,pca hmm.n_states=2,4,8 hmm.n_mix=1,2
defaults:
  - data: walker
  - features: heading        # heading-relative root; paper19 is the paper-literal global root
  - structure: dtg
  - hmm: default
  - synthesis: default
  - metrics: default
  - tracking: sqlite
  - _self_
  - experiment: null     # presets (paper, ablation, holdout) come last so they override the above

# Rerun a configuration even when a run with the same config hash already completed.
force: false

# What each run logs besides params and metrics.
artifacts:
  model: true        # model.npz + model.json
  bvh: true          # one synthesised BVH per theta
  plots: true        # stick-figure filmstrip and learning-curve PNGs

hydra:
  job:
    chdir: false     # the run never changes directory: relative paths and the tracking store stay put
  run:
    dir: ${sdtg.root:}/outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: ${sdtg.root:}/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  callbacks:
    sweep_tracking:
      # Creates the tracking store and experiment and the sweep's parent run before any job
      # starts; closes it with a summary table when the sweep ends.
      _target_: experiments.callbacks.SweepTracking
