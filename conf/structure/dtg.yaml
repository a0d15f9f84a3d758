# Decomposable triangulated graph (greedy search of Song, Goncalves & Perona): the paper's model.
name: dtg
block: dim
regularization: 0.0
variance_floor: 1.0e-6
shrinkage: 0.0               # covariance prior (pseudo-frames) | auto; see full.yaml
shrinkage_grid: [0.0, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0]
validation_fraction: 0.25
