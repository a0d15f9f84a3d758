# @package _global_
# Summary: the paper's setting (section III): two walks as theta 0 and 1, N = 4, M = 2, DTG; walker, or data=bvh
# The paper's setting (Wang, Liu & Zhou, section III): two walks labelled 0 and 1, N = 4 states,
# M = 2 mixture components, DTG covariances, the 19 major joints at 33.3 fps (heading-relative root,
# D = 119; features=paper19 gives the paper-literal 120-D global root),
# synthesis at theta = 0.25, 0.5, 0.75 (plus the training values 0 and 1).
#   python -m experiments.run experiment=paper             # procedural walker (embedded, default)
#   python -m experiments.run experiment=paper data=bvh    # two shared Bandai takes, chosen by measured
#                                                          # right-hand height (conf/data/bvh.yaml)
defaults:
  - override /structure: dtg
  - override /features: heading   # features=paper19 for the paper-literal global root (D = 120)

hmm:
  n_states: 4
  n_mix: 2
synthesis:
  thetas: [0.0, 0.25, 0.5, 0.75, 1.0]
# tracking.experiment is not set: runs land in their data set's experiment (walker,
# bandai_dataset1_walk, ...; conf/tracking/sqlite.yaml), so walker and real-data sweeps of this
# preset never mix in one experiment.
