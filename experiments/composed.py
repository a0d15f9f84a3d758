"""Renamed :mod:`experiments.config_cache`; this name stays only while ``experiments/validate.py``
(another helper's file) still imports ``composed`` from it.  Delete it once that import reads
``from experiments.config_cache import composed``."""
from experiments.config_cache import composed  # noqa: F401
