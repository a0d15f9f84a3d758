"""Hydra + MLflow experiments around the sdtg library.

``python -m experiments.run`` is the Hydra app (see ``docs/experiments.md``).  The modules
keep one job each:

- :mod:`experiments.paths`: the project root, the shared mocap folder, OmegaConf resolvers;
- :mod:`experiments.config_cache`: composed configs kept on disk, for the command line's quick answers;
- :mod:`experiments.validate`: the whole configuration checked before any work;
- :mod:`experiments.data`: the ``data`` config group turned into training/held-out motions;
- :mod:`experiments.pipeline`: one run, config -> data -> encoder -> model -> synthesis -> metrics;
- :mod:`experiments.training_features`: the artifact of the encoded data a model was fit to;
- :mod:`experiments.tracking`: everything that talks to MLflow;
- :mod:`experiments.tracking_process` / :mod:`experiments.tracking_sidecar`: a single run's tracking
  in a second process (``tracking.process``), the job's end and the process's;
- :mod:`experiments.tracking_uri`: what a tracking URI opens, before MLflow loads;
- :mod:`experiments.forked`: one call in a forked copy of the process (a single run's figures);
- :mod:`experiments.callbacks`: the Hydra callback that owns a sweep's parent run;
- :mod:`experiments.sweep_parent`: how a sweep's jobs find and follow its main process;
- :mod:`experiments.redact`: credentials out of everything written or printed;
- :mod:`experiments.plots`: matplotlib (Agg) figures logged as artifacts.

The library ``sdtg`` knows nothing of Hydra or MLflow; only this package does.
"""
import os

# One BLAS thread per job unless the user says otherwise: the matrices are small (D ~ 120),
# sweeps run jobs in parallel, and on a 2-core machine threaded OpenBLAS made EM iterations
# slower, not faster (0.20 s vs 0.32 s per DTG iteration of the paper preset).  This must
# run before numpy is first imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from experiments.paths import register_resolvers  # noqa: E402

register_resolvers()
