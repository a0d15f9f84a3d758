"""Hydra + MLflow experiments around the sdtg library.

``python -m experiments.run`` is the Hydra app (see ``docs/experiments.md``).  The modules
keep one job each:

- :mod:`experiments.paths`: the project root, the shared mocap folder, OmegaConf resolvers;
- :mod:`experiments.validate`: the whole configuration checked before any work;
- :mod:`experiments.data`: the ``data`` config group turned into training/held-out motions;
- :mod:`experiments.pipeline`: one run, load -> encode -> fit -> synthesise -> metrics;
- :mod:`experiments.tracking`: everything that talks to MLflow;
- :mod:`experiments.callbacks`: the Hydra callback that owns a sweep's parent run;
- :mod:`experiments.plots`: matplotlib (Agg) figures logged as artifacts.

The library ``sdtg`` knows nothing of Hydra or MLflow; only this package does.
"""
from experiments.paths import register_resolvers

register_resolvers()
