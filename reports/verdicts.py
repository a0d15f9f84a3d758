"""What every claim shares: the :class:`Claim` it returns, what it is judged from, and the verdict rule.

The rule (stated in the report): a claim reduces to a number whose interval over replicates
(:mod:`reports.stats`: training data units such as pairs of takes, with seeds nested inside,
or seeds or runs when there is one data unit; method and replicates named beside it) is
compared with a threshold fixed in the claim's module, never the mean alone: *supported* when
the whole interval lies on the claim's side of the threshold, *refuted* when it lies on the
other side, *inconclusive* when it straddles the threshold, when there is no interval (fewer
than two replicates) or when no run tests the claim (:func:`threshold_verdict`).  Every reason
names what the interval is over and how many (:attr:`reports.stats.Estimate.over`).

A part whose metric is zero or undefined in every run cannot tell one model from another: it is
*not measurable*, with the reason (:func:`unmeasurable`), never supported or refuted.  A claim
with several parts is refuted when any part is, supported when every part is, not measurable
when every part is, and inconclusive otherwise (:func:`combine`).  A deterministic build-time
computation (claim 5) is decided by its worst case instead.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from reports.collect import SweepData, tag
from reports.stats import METHODS, Estimate, format_number

SUPPORTED, REFUTED, INCONCLUSIVE = "supported", "refuted", "inconclusive"
#: The verdict of a part whose metric is zero or undefined in every run (:func:`unmeasurable`).
NOT_MEASURABLE = "not measurable"
#: Tag of the reasons a run refused a ratio against the captures (its captures' figure ~0; helper
#: tags are logged as ``sdtg.<key>``).
REFUSED_RATIOS_TAG = tag("sdtg.refused_ratios")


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
        :data:`SUPPORTED`, :data:`REFUTED`, :data:`INCONCLUSIVE` or :data:`NOT_MEASURABLE`.
    reason : str
        Why this verdict (which bound crossed which threshold, or what was missing).
    estimate : Estimate or None
        The deciding number: mean over replicates (data units, or seeds) with its interval.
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
    control : pandas.DataFrame or None
        Claim 1's control runs (:func:`reports.control.collect_control`: the full-covariance runs of
        the store's training-size studies on the same data set), or None without any.
    """

    data: SweepData
    model: Callable = no_models
    float64_checks: list | None = None
    control: pd.DataFrame | None = None


def threshold_verdict(est: Estimate | None, threshold: float, side: str) -> tuple[str, str]:
    """Verdict of "the quantity is ``side`` ``threshold``" from its interval over replicates.

    Parameters
    ----------
    est : Estimate or None
    threshold : float
    side : {">=", ">", "<="}
        The claim's side of the threshold.

    Returns
    -------
    (verdict, reason)
        The reason names the interval's method, bounds and what it is over (``over 5 pairs, 3
        seeds each ...``; ``over 3 EM seeds of one training set: ... measures the optimiser ...``).
    """
    if side not in (">=", ">", "<="):
        raise ValueError(f"side must be '>=', '>' or '<='; got {side!r}")
    if est is None or est.n == 0:
        return INCONCLUSIVE, "no runs test this claim"
    if not est.has_interval:
        return INCONCLUSIVE, f"{est.over}: no interval (at least 2 needed)"
    lo, hi, t = est.lo, est.hi, format_number(threshold)
    shown = f"{METHODS.get(est.method, est.method)} interval [{format_number(lo)}, {format_number(hi)}] " \
            f"over {est.over}"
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


def unmeasurable(runs: pd.DataFrame, column: str, name: str | None = None, zero_means_nothing: bool = True) -> str | None:
    """Why ``column`` cannot judge a claim part on ``runs``, or None when it can.

    Not measurable: the metric is absent or undefined (NaN) in every run -- with the runs'
    recorded reasons for a refused ratio (tag :data:`REFUSED_RATIOS_TAG`) when they give one --
    or, with ``zero_means_nothing`` (an amount of an artefact: penetration, skate), exactly zero
    in every run, so that no difference between models can show in it.
    """
    name = name or (column[len("metrics."):] if column.startswith("metrics.") else column)
    n = len(runs)
    values = pd.to_numeric(runs[column], errors="coerce") if column in runs else pd.Series(np.nan, index=runs.index)
    finite = values[np.isfinite(values.astype(float))]
    if finite.empty:
        why = ""
        if REFUSED_RATIOS_TAG in runs:
            reasons = sorted({r.strip() for v in runs[REFUSED_RATIOS_TAG].dropna().astype(str)
                              for r in v.split(";") if r.strip().startswith(name.split("/")[0].replace("_ratio", ""))})
            if reasons:
                why = ": " + "; ".join(reasons[:2]) + ("; ..." if len(reasons) > 2 else "")
        return f"{name} is undefined in every one of the {n} runs{why}" if n else f"no run carries {name}"
    if zero_means_nothing and (finite == 0).all():
        return (f"{name} is 0 in every one of the {len(finite)} runs that carry it: no difference between models "
                "can show in it")
    return None


def combine(parts: list[str]) -> str:
    """Verdict of a conjunction: refuted if any part is, supported if all are, not measurable if
    all are; else inconclusive (a part that cannot be measured leaves the claim undecided)."""
    if REFUTED in parts:
        return REFUTED
    if parts and all(p == SUPPORTED for p in parts):
        return SUPPORTED
    if parts and all(p == NOT_MEASURABLE for p in parts):
        return NOT_MEASURABLE
    return INCONCLUSIVE
