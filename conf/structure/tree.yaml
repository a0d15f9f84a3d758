# Chow-Liu tree on Gaussian mutual information.
name: tree
block: dim
regularization: 0.0
variance_floor: 1.0e-6
