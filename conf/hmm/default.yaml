# StyleHMM (sdtg.model): N states, M mixture components per state, EM.
n_states: 4
n_mix: 2
n_iter: 50                   # maximum EM iterations
tol: 1.0e-3                  # stop when the log-likelihood gain falls below this
init: phase                  # phase (gait phase, aligned across takes) | kmeans | uniform (segmentation)
covariance_tying: none       # none (paper: one covariance per component) | state (shared by a state's components)
seed: 0                      # EM initialisation seed (random_state)
