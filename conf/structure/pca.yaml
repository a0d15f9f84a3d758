# Probabilistic PCA: a full Gaussian on the top-k principal subspace + isotropic rest (D-dim likelihood).
name: pca
block: dim
n_components: 20             # k: a count, or a fraction in (0, 1) of explained variance
regularization: 0.0
variance_floor: 1.0e-6
