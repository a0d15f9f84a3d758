# Decomposable triangulated graph (greedy search of Song, Goncalves & Perona): the paper's model.
name: dtg
block: dim
regularization: 0.0
variance_floor: 1.0e-6
