"""What "singular" means for a covariance block: exact rank deficiency or a condition bound.

A Gaussian density needs its covariance positive definite; in float64 two different things can
stop a block from being inverted, and they say different things about the data:

* **rank deficiency** -- the block is singular to working precision: some eigenvalue's
  magnitude is at most ``tol = k * eps * lambda_max`` (k the block size, eps the float64
  machine epsilon; the tolerance of ``numpy.linalg.matrix_rank``).  This is what too few frames
  cause (a scatter of n frames about fitted means has rank at most n - 1 - P) and what an
  exact linear dependence between dimensions causes at any data size.
* **the condition bound** -- the block is full rank and positive definite but
  lambda_max / lambda_min exceeds ``max_condition`` (1e12 by default).  The ratio depends on
  the features' units: a hinge joint's off-axis rotation (std 1e-3 rad) beside a root velocity
  (std 30 cm/s) makes it large without any dependence.

:func:`covariance_diagnostics` measures both, plus the condition number of the block's
correlation matrix (the block scaled to unit diagonal), which is free of units: it is large
only when dimensions are (nearly) linearly dependent.  The project's definition: a fit is
*singular* when a block fails either test; *singular for lack of data* when the test that failed
is the rank test and the component saw fewer effective frames than the block has dimensions.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class CovarianceDiagnostics:
    """Rank and conditioning of one symmetric block (see the module docstring).

    Attributes
    ----------
    size : int
        k, the block's dimension.
    rank : int
        Eigenvalues of magnitude above ``tolerance``.
    rank_deficiency : int
        ``size - rank``.
    tolerance : float
        ``k * eps * max |lambda|``.
    min_eigenvalue, max_eigenvalue : float
    condition_number : float
        lambda_max / lambda_min (``inf`` when lambda_min <= 0).
    correlation_condition_number : float
        The same for the block scaled to unit diagonal (``inf`` if a variance is <= 0).
    """

    size: int
    rank: int
    rank_deficiency: int
    tolerance: float
    min_eigenvalue: float
    max_eigenvalue: float
    condition_number: float
    correlation_condition_number: float

    def failed_test(self, max_condition: float) -> str | None:
        """``"rank"``, ``"indefinite"`` or ``"condition"`` (:data:`sdtg.exceptions.SINGULAR_TESTS`) for
        the first test the block fails against the bound ``max_condition``; None if it passes."""
        if self.rank_deficiency > 0:
            return "rank"
        if self.min_eigenvalue <= 0:
            return "indefinite"
        if not self.condition_number <= max_condition:
            return "condition"
        return None

    def as_dict(self) -> dict:
        return asdict(self)


def covariance_diagnostics(A: np.ndarray, eigenvalues: np.ndarray | None = None) -> CovarianceDiagnostics:
    """Numerical rank, condition number and correlation condition number of a symmetric block.

    Parameters
    ----------
    A : ndarray (k, k)
        Symmetric block (a clique covariance, a component's scatter).
    eigenvalues : ndarray (k,), optional
        Its eigenvalues in ascending order, if already computed.

    Returns
    -------
    CovarianceDiagnostics

    Raises
    ------
    ValueError
        If ``A`` is not a finite square matrix.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"A must be a non-empty square matrix; got shape {A.shape}")
    if not np.isfinite(A).all():
        raise ValueError("A contains NaN or inf")
    A = 0.5 * (A + A.T)
    k = len(A)
    w = np.linalg.eigvalsh(A) if eigenvalues is None else np.sort(np.asarray(eigenvalues, dtype=float))
    top = float(np.abs(w).max())
    tolerance = k * EPS * top
    rank = int(np.sum(np.abs(w) > tolerance))
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = float(w[-1] / w[0]) if w[0] > 0 else np.inf
    d = np.diagonal(A)
    if (d > 0).all():
        s = 1.0 / np.sqrt(d)
        wc = np.linalg.eigvalsh(A * s[:, None] * s[None, :])
        corr = float(wc[-1] / wc[0]) if wc[0] > 0 else np.inf
    else:
        corr = np.inf
    return CovarianceDiagnostics(k, rank, k - rank, tolerance, float(w[0]), float(w[-1]), cond, corr)
