"""Errors that are *results*: a fit that fails is an outcome the experiments record.

Every class carries the detail a report needs as attributes, and a message that names it.
"""
from __future__ import annotations


class FitFailure(RuntimeError):
    """Base class of the ways an EM fit can fail. ``reason`` is a short machine tag."""

    reason = "failed"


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
    """

    reason = "singular"

    def __init__(self, structure, block, min_eigenvalue, condition_number, context=""):
        self.structure = structure
        self.block = tuple(int(b) for b in block)
        self.min_eigenvalue = float(min_eigenvalue)
        self.condition_number = float(condition_number)
        self.context = context
        shown = self.block if len(self.block) <= 8 else f"{len(self.block)} dims {self.block[:4]}..."
        msg = (
            f"{structure} covariance block {shown} is singular: smallest eigenvalue "
            f"{self.min_eigenvalue:.3g}, condition number {self.condition_number:.3g}"
        )
        if context:
            msg += f" ({context})"
        super().__init__(msg)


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
