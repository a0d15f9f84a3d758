"""Claim 5: log-space float64 is as accurate as arbitrary precision.

Computed when the report is built (:mod:`reports.float64_vs_mpmath`), not read from a run: the
relative difference between the float64 log-space and the mpmath log-likelihood of a long
sequence drawn from each tracked model of the representative configuration
(:func:`reports.selection.representative`).  A deterministic computation, so the worst case
decides: supported when the largest difference over the models is at most
:data:`FLOAT64_RELATIVE_ERROR` (no interval).
"""
from __future__ import annotations

import math

import numpy as np

from reports.collect import SweepData
from reports.document import Paragraph
from reports.float64_vs_mpmath import MPMATH_DPS, N_FRAMES, Float64Check, check_float64
from reports.selection import representative
from reports.stats import Estimate, format_number
from reports.tables import claim_subsection
from reports.verdicts import INCONCLUSIVE, REFUTED, SUPPORTED, Claim, ClaimSources

#: Row of the claims table.
NUMBER = 5
#: Largest |float64 - mpmath| / |mpmath| of the log-likelihood.
FLOAT64_RELATIVE_ERROR = 1e-10


def float64_checks(sources: ClaimSources) -> list[Float64Check]:
    """The comparison for each model of the representative runs that has one (one per seed), unless
    the caller computed them already (``sources.float64_checks``)."""
    if sources.float64_checks is not None:
        return sources.float64_checks
    checks = []
    for rid in representative(sources.data)["run_id"]:
        model = sources.model(rid)
        if model is not None:
            checks.append(check_float64(model, rid))
    return checks


def claim_float64(data: SweepData, checks: list) -> Claim:
    """Claim 5 from :class:`reports.float64_vs_mpmath.Float64Check` results (one per seed's model)."""
    statement = "Log-space float64 is as accurate as arbitrary precision."
    rule = (f"Computed at build time, not from a run: for a {checks[0].n_frames if checks else ''}-frame "
            "sequence drawn from each tracked model of the representative configuration, "
            "|float64 log-space - mpmath| / |mpmath| of the log-likelihood; a deterministic computation, so "
            f"the worst case decides: the largest over the models <= {format_number(FLOAT64_RELATIVE_ERROR)}.")
    n_nan = int((data.runs["outcome"] == "nan").sum())
    evidence = [("fits with a non-finite likelihood (outcome 'nan'), from the runs",
                 f"{n_nan} / {int((~data.runs['crashed']).sum())}")]
    if not checks:
        return Claim(NUMBER, statement, rule, INCONCLUSIVE, "no tracked model to score (no usable run with a model "
                     "artifact)", None, evidence, source="computed at build time")
    rel = np.array([c.rel_error for c in checks])
    fin = rel[np.isfinite(rel)]
    worst = float(fin.max()) if fin.size else math.nan
    est = Estimate(worst, math.nan, math.nan, int(fin.size), tuple(rel.tolist()), "max")
    if not math.isfinite(worst):
        verdict, reason = INCONCLUSIVE, "the mpmath reference was not finite"
    elif worst <= FLOAT64_RELATIVE_ERROR:
        verdict, reason = SUPPORTED, (f"largest relative difference {format_number(worst)} over {len(checks)} "
                                      f"model(s) <= {format_number(FLOAT64_RELATIVE_ERROR)}")
    else:
        verdict, reason = REFUTED, (f"largest relative difference {format_number(worst)} > "
                                    f"{format_number(FLOAT64_RELATIVE_ERROR)}")
    for c in checks:
        failure = c.naive_failure or "none (stayed in range)"
        evidence.append((f"run {c.run_id[:8]}: log P(X) float64 / mpmath",
                         f"{c.loglik_float64!r} / {c.loglik_mpmath!r} (|diff| {format_number(c.abs_error)}); "
                         f"unscaled float64 recursion: P(X) = {c.naive_likelihood!r}, {failure}"))
    return Claim(NUMBER, statement, rule, verdict, reason, est, evidence, source="computed at build time",
                 runs=sorted(c.run_id for c in checks))


def check(sources: ClaimSources) -> Claim:
    """The claim checked against the representative runs' models."""
    return claim_float64(sources.data, float64_checks(sources))


def blocks(claim: Claim) -> list:
    """The claim's subsection, saying first that its numbers are computed at build time."""
    note = Paragraph(f"These numbers are {claim.source} from the runs' model artifacts "
                     f"(reports/float64_vs_mpmath.py: {N_FRAMES} frames drawn from each model at theta = 0.5, "
                     f"mpmath at {MPMATH_DPS} digits); they are not read from a run.", css="note")
    return claim_subsection(claim, before=[note])
