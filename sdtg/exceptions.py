"""Errors that are *results*: a fit that fails is an outcome the experiments record.

Every class carries the detail a report needs as attributes, and a message that names it.
"""
from __future__ import annotations


class FitFailure(RuntimeError):
    """Base class of the ways an EM fit can fail. ``reason`` is a short machine tag."""

    reason = "failed"


#: Which test declared a covariance block singular (:attr:`SingularCovarianceError.test`):
#: ``"rank"`` -- numerically rank-deficient (an eigenvalue within round-off of zero, the
#: block is exactly singular in float64); ``"indefinite"`` -- an eigenvalue clearly below zero
#: (not a covariance); ``"condition"`` -- full rank and positive definite, but its condition
#: number exceeds the bound (``max_condition``).
SINGULAR_TESTS = ("rank", "indefinite", "condition")


class SingularCovarianceError(FitFailure, ValueError):
    """A covariance block that must be inverted is not (numerically) positive definite.

    Attributes
    ----------
    structure : str
        Structure name (``"full"``, ``"dtg"``, ...).
    block : tuple of int
        Dimensions of the offending block (clique or separator).
    min_eigenvalue : float
        Smallest eigenvalue of the block.
    condition_number : float
        Ratio of largest to smallest eigenvalue (``inf`` when the smallest is <= 0).
    rank_deficiency : int or None
        Block size minus its numerical rank: eigenvalues of magnitude at most
        ``k * eps * lambda_max`` count as zero (the tolerance of ``numpy.linalg.matrix_rank``).
    correlation_condition_number : float or None
        Condition number of the block scaled to unit diagonal (its correlation matrix): free of
        the features' units, so a tiny-variance dimension (a hinge's off-axis rotation) does
        not raise it, an (almost) linear dependence between dimensions does.
    test : str or None
        Which test failed, one of :data:`SINGULAR_TESTS`.
    """

    reason = "singular"

    def __init__(self, structure, block, min_eigenvalue, condition_number, context="",
                 rank_deficiency=None, correlation_condition_number=None, test=None):
        self.structure = structure
        self.block = tuple(int(b) for b in block)
        self.min_eigenvalue = float(min_eigenvalue)
        self.condition_number = float(condition_number)
        self.context = context
        self.rank_deficiency = None if rank_deficiency is None else int(rank_deficiency)
        self.correlation_condition_number = (None if correlation_condition_number is None
                                             else float(correlation_condition_number))
        if test is not None and test not in SINGULAR_TESTS:
            raise ValueError(f"test must be one of {SINGULAR_TESTS} or None; got {test!r}")
        self.test = test
        shown = self.block if len(self.block) <= 8 else f"{len(self.block)} dims {self.block[:4]}..."
        msg = (
            f"{structure} covariance block {shown} is singular: smallest eigenvalue "
            f"{self.min_eigenvalue:.3g}, condition number {self.condition_number:.3g}"
        )
        if test is not None:
            msg += (f"; failed the {test} test (rank deficiency {self.rank_deficiency}, condition number "
                    f"of its correlations {self.correlation_condition_number:.3g})")
        if context:
            msg += f" ({context})"
        super().__init__(msg)

    def diagnostics(self) -> dict:
        """The keyword arguments that carry this error's diagnosis into a re-raised copy."""
        return {"rank_deficiency": self.rank_deficiency,
                "correlation_condition_number": self.correlation_condition_number, "test": self.test}


class NonFiniteLikelihoodError(FitFailure):
    """The log-likelihood became NaN or infinite."""

    reason = "nan"

    def __init__(self, iteration, value):
        self.iteration = int(iteration)
        self.value = float(value)
        super().__init__(f"log-likelihood is {value} at EM iteration {iteration}")


class LikelihoodDecreaseError(FitFailure):
    """EM decreased the log-likelihood beyond round-off (EM guarantees it cannot)."""

    reason = "non-monotone"

    def __init__(self, iteration, previous, current, tolerance):
        self.iteration = int(iteration)
        self.previous = float(previous)
        self.current = float(current)
        self.tolerance = float(tolerance)
        super().__init__(
            f"log-likelihood fell from {previous:.10g} to {current:.10g} at EM iteration "
            f"{iteration} (drop {previous - current:.3g} > tolerance {tolerance:.3g})"
        )
