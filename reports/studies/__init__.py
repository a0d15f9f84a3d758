"""Study tables built from tracked runs, one module per study (each with its own command).

- :mod:`reports.studies.dtg_generalisation`: held-out log-likelihood of the DTG against diag and
  PCA on same-style held-out takes, with and without the covariance prior, and where the DTG's
  deficit comes from (``docs/dtg_generalisation.md``).
- :mod:`reports.studies.singular_control`: claim 1's control, full covariances along a
  training-size axis, with the rank test and the condition bound apart (``docs/singular_control.md``).
"""
