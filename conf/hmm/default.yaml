# StyleHMM (sdtg.model): N states, M mixture components per state, EM.
n_states: 4
n_mix: 2
n_iter: 50                   # maximum EM iterations
tol: 1.0e-3                  # stop when the log-likelihood gain falls below this
init: kmeans                 # kmeans | uniform (segmentation)
seed: 0                      # EM initialisation seed (random_state)
