"""What every claim shares: the :class:`Claim` it returns, what it is judged from, and the verdict rule.

The rule (stated in the report): a claim reduces to a number whose interval over seeds or
runs (:mod:`reports.stats`, method named beside it) is compared with a threshold fixed in
the claim's module, never the mean alone: *supported* when the whole interval lies on the
claim's side of the threshold, *refuted* when it lies on the other side, *inconclusive*
when it straddles the threshold, when there is no interval (fewer than two seeds or runs)
or when no run tests the claim (:func:`threshold_verdict`).  A claim with several parts is
supported when every part is and refuted when any part is (:func:`combine`).  A
deterministic build-time computation (claim 5) is decided by its worst case instead.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from reports.collect import SweepData
from reports.stats import METHODS, Estimate, format_number

SUPPORTED, REFUTED, INCONCLUSIVE = "supported", "refuted", "inconclusive"


@dataclass
class Claim:
    """One claim's check.

    Attributes
    ----------
    number : int
        Its row in the claims table (the ``NUMBER`` of its module in :mod:`reports.claims`).
    statement : str
    rule : str
        The verdict rule in words, with its threshold.
    verdict : str
        :data:`SUPPORTED`, :data:`REFUTED` or :data:`INCONCLUSIVE`.
    reason : str
        Why this verdict (which bound crossed which threshold, or what was missing).
    estimate : Estimate or None
        The deciding number: mean over seeds with its interval.
    evidence : list of (str, str)
        Further numbers, already formatted, as (name, value).
    source : str
        ``"tracked runs"`` or ``"computed at build time"``.
    runs : list of str
        Run ids the claim's numbers come from.
    method : str or None
        The synthesis method the verdict was judged on (:func:`reports.selection.judged_method`),
        for claims whose numbers depend on it.
    comparison : object or None
        Claim 3's between-structure comparison
        (:class:`reports.claims.claim_pca_tradeoff.StructureComparison`), shown as its own tables.
    """

    number: int
    statement: str
    rule: str
    verdict: str
    reason: str
    estimate: Estimate | None = None
    evidence: list = field(default_factory=list)
    source: str = "tracked runs"
    runs: list = field(default_factory=list)
    method: str | None = None
    comparison: object = None


def no_models(run_id: str) -> None:
    """A model source with no models (claims judged from the run table alone)."""
    return None


@dataclass
class ClaimSources:
    """What a claim is checked against.

    Attributes
    ----------
    data : SweepData
        The collected runs.
    model : callable
        ``model(run_id)``: the run's fitted :class:`sdtg.model.StyleHMM` from its artifacts, or None
        (loaded once per run by the report builder).
    float64_checks : list or None
        Claim 5's :class:`reports.float64_vs_mpmath.Float64Check` results when the caller computed
        them already; None: claim 5 computes them from :attr:`model`.
    """

    data: SweepData
    model: Callable = no_models
    float64_checks: list | None = None


def threshold_verdict(est: Estimate | None, threshold: float, side: str) -> tuple[str, str]:
    """Verdict of "the quantity is ``side`` ``threshold``" from its interval over seeds.

    Parameters
    ----------
    est : Estimate or None
    threshold : float
    side : {">=", ">", "<="}
        The claim's side of the threshold.

    Returns
    -------
    (verdict, reason)
    """
    if side not in (">=", ">", "<="):
        raise ValueError(f"side must be '>=', '>' or '<='; got {side!r}")
    if est is None or est.n == 0:
        return INCONCLUSIVE, "no runs test this claim"
    unit = "runs" if est.method in ("wilson", "newcombe") else "seeds"
    if not est.has_interval:
        return INCONCLUSIVE, f"{est.n} {unit[:-1] if est.n == 1 else unit}: no interval (at least 2 needed)"
    lo, hi, t = est.lo, est.hi, format_number(threshold)
    shown = f"{METHODS.get(est.method, est.method)} interval [{format_number(lo)}, {format_number(hi)}] " \
            f"over {est.n} {unit}"
    if side == ">=":
        if lo >= threshold:
            return SUPPORTED, f"{shown} lies at or above {t}"
        if hi < threshold:
            return REFUTED, f"{shown} lies below {t}"
    elif side == ">":
        if lo > threshold:
            return SUPPORTED, f"{shown} lies above {t}"
        if hi <= threshold:
            return REFUTED, f"{shown} lies at or below {t}"
    else:
        if hi <= threshold:
            return SUPPORTED, f"{shown} lies at or below {t}"
        if lo > threshold:
            return REFUTED, f"{shown} lies above {t}"
    return INCONCLUSIVE, f"{shown} straddles {t}"


def combine(parts: list[str]) -> str:
    """Verdict of a conjunction: refuted if any part is, supported if all are."""
    if REFUTED in parts:
        return REFUTED
    if parts and all(p == SUPPORTED for p in parts):
        return SUPPORTED
    return INCONCLUSIVE
