"""sdtg: style-directed HMM/Mix-SDTG models of human motion (Wang, Liu & Zhou).

The library knows nothing of Hydra or MLflow; see ``experiments/`` and ``reports/``.
"""
__version__ = "0.1.0"
