"""The named options of :class:`sdtg.model.StyleHMM`, importable without numpy: a command line
checks a configuration against them before it loads the library."""

#: ``StyleHMM(init=...)``: how the first state and component labels are drawn (:mod:`sdtg.model.init`).
INIT_METHODS = ("kmeans", "uniform", "phase")
#: ``StyleHMM(covariance_tying=...)``: one covariance per component, or one per state shared by its components.
COVARIANCE_TYINGS = ("none", "state")

__all__ = ["COVARIANCE_TYINGS", "INIT_METHODS"]
