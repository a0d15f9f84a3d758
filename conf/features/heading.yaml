# As paper19, with the heading-relative root (D = 119 for 19 joints).
defaults:
  - paper19
  - _self_
root: heading
# The heading averaged over about half a gait cycle (Gaussian, seconds): its rate is the walk's turning,
# not the pelvis' swing within each stride, so long syntheses keep the captures' heading (issue 21).
heading_smoothing: 0.5
