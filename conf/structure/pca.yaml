# Probabilistic PCA: a full Gaussian on the top-k principal subspace + isotropic rest (D-dim likelihood).
name: pca
block: dim
n_components: 20             # k: a count, or a fraction in (0, 1) of explained variance
standardize: false           # true: the subspace of the z-scored features (not the paper's; docs/long_walks.md)
regularization: 0.0
variance_floor: 1.0e-6
shrinkage: 0.0               # covariance prior (pseudo-frames) | auto; see full.yaml
shrinkage_grid: [0.0, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0]
validation_fraction: 0.25
