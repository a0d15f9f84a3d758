# PCA with k = 20, as its own structure option so a sweep varies k only where it means something
# (structure=full,dtg,pca5,pca10,... instead of a structure x n_components product).
defaults:
  - pca
  - _self_
n_components: 20
