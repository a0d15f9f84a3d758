# Independent dimensions.
name: diag
block: dim
regularization: 0.0
variance_floor: 1.0e-6
