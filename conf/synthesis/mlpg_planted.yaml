# The ML trajectory (synthesis.method=mlpg, uses the covariances) with the states' planted feet kept
# still (synthesis.planted_feet=true): one group option, because Hydra's sweeper cannot vary two
# keys jointly (synthesis=keypose,mlpg_planted sweeps both settings, not their four combinations).
defaults:
  - default
  - _self_
method: mlpg
planted_feet: true
