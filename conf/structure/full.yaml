# One full covariance per component: singular when a component sees fewer frames than dims.
name: full
block: dim                   # dim: one vertex per dimension | joint: one vertex per 3-vector block
regularization: 0.0          # ridge added to every scatter (default none: singularity is the result)
variance_floor: 1.0e-6       # floor on small cliques (graph structures only), counted when used
shrinkage: 0.0                # pseudo-frames of an inverse-Wishart prior toward the pooled variances
                             #   (sdtg.structure.prior; replaces the floor) | auto: chosen on the last
                             #   validation_fraction of every training take from shrinkage_grid
shrinkage_grid: [0.0, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0]
validation_fraction: 0.25
