# The ML trajectory with EM over each state's mixture components (synthesis.mixture=em) instead of
# the heaviest component: a group option, because keypose has no EM (sweep synthesis=keypose,mlpg,mlpg_em).
defaults:
  - default
  - _self_
method: mlpg
mixture: em
planted_feet: false
