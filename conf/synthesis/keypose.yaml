# The paper's synthesis: a Hermite curve through the state means (synthesis.method=keypose), as a
# group option so a sweep can set method and planted feet together: synthesis=keypose,mlpg_planted.
defaults:
  - default
  - _self_
method: keypose
planted_feet: false
