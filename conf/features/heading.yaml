# As paper19, with the heading-relative root (D = 119 for 19 joints).
defaults:
  - paper19
  - _self_
root: heading
