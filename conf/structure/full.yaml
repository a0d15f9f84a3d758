# One full covariance per component: singular when a component sees fewer frames than dims.
name: full
block: dim                   # dim: one vertex per dimension | joint: one vertex per 3-vector block
regularization: 0.0          # ridge added to every scatter (default none: singularity is the result)
variance_floor: 1.0e-6       # floor on small cliques (graph structures only), counted when used
