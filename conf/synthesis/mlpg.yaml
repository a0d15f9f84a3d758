# The ML trajectory (synthesis.method=mlpg: uses the covariances) without planted feet, as a group
# option beside keypose and mlpg_planted, so a sweep can compare the three: synthesis=keypose,mlpg,mlpg_planted.
defaults:
  - default
  - _self_
method: mlpg
planted_feet: false
