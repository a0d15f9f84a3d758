"""Claim 4: style values interpolate the motion linearly.

The usable ``dtg`` runs (all usable runs if there is none) whose synthesis is plausible
(``implausible_thetas == 0``; the excluded runs are counted); per run the mean, over the
interior style values of the grid (0.25, 0.5, 0.75), of ``|measure - linear target|`` divided by
the span of the target (``synth_measure/<theta>``, ``synth_target/<theta>``); bootstrap interval
over seeds <= :data:`INTERP_RELATIVE_ERROR`.  Forward speed against its linear target
(``speed_relative_error``) is shown beside it.  One synthesis method: mlpg when the sweep has
it, else keypose.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from reports.collect import SweepData, metric, thetas_of
from reports.selection import IMPLAUSIBLE_EVIDENCE, judged_method, method_scope, one_method, plausible_mask
from reports.stats import format_estimate, format_number, seed_estimate
from reports.tables import claim_subsection
from reports.units import measure_display
from reports.verdicts import INCONCLUSIVE, Claim, ClaimSources, threshold_verdict

#: Row of the claims table.
NUMBER = 4
#: Largest mean |measure - linear target| at interior thetas, as a fraction of the span.
INTERP_RELATIVE_ERROR = 0.10


def interior_relative_error(runs: pd.DataFrame, prefix: str = "synth_measure/",
                            target_prefix: str = "synth_target/") -> pd.Series:
    """Per run: mean over interior thetas of |measure - target| / target span (claim 4)."""
    measures = dict((round(t, 12), c) for t, c in thetas_of(runs, prefix))
    targets = dict((round(t, 12), c) for t, c in thetas_of(runs, target_prefix))
    grid = sorted(set(measures) & set(targets))
    if len(grid) < 3:
        return pd.Series(np.nan, index=runs.index)
    lo, hi, interior = grid[0], grid[-1], grid[1:-1]
    span = (runs[targets[hi]] - runs[targets[lo]]).abs()
    err = sum((runs[measures[t]] - runs[targets[t]]).abs() for t in interior) / len(interior)
    return (err / span.where(span > 0)).astype(float)


def claim_linear_interpolation(data: SweepData) -> Claim:
    """The claim checked on the runs of ``data`` by the rule of the module docstring."""
    statement = "Style values interpolate the motion linearly (arm height at 0.25 / 0.5 / 0.75)."
    rule = ("Usable dtg runs (all usable runs if none) whose synthesis is plausible (implausible_thetas = 0): "
            "mean over the interior style values of |style measure of the synthesised motion - linear "
            "interpolation of the training values|, divided by the span of that target; bootstrap interval over "
            f"seeds <= {format_number(INTERP_RELATIVE_ERROR)}. One synthesis method: mlpg when the sweep has it, "
            f"else keypose.")
    method = judged_method(data.runs)
    judged = method_scope(data, method, "synthesis judged")
    data = one_method(data, method)
    ok = data.ok_runs()
    runs = ok[ok["structure"] == "dtg"].copy() if (ok["structure"] == "dtg").any() else ok.copy()
    if runs.empty:
        return Claim(NUMBER, statement, rule, INCONCLUSIVE, "no usable run")
    plausible = plausible_mask(runs)
    n_excluded, n_unchecked = int((plausible == False).sum()), int(plausible.isna().sum())  # noqa: E712
    scored = runs[plausible != False].copy()                                              # noqa: E712
    scored["interior_error"] = interior_relative_error(scored)
    est = seed_estimate(scored, "interior_error")
    verdict, reason = threshold_verdict(est, INTERP_RELATIVE_ERROR, "<=")
    if scored.empty:
        reason = f"every one of the {len(runs)} runs synthesised implausible motion: none is scored"
    elif est.n == 0:
        reason = "the runs carry no per-theta style measures and targets (synth_measure/, synth_target/)"
    if n_excluded:
        reason += f"; {n_excluded} of {len(runs)} runs excluded as implausible"
    measure = None
    if "params.metrics.style_measure" in runs:
        measure = next(iter(sorted(set(runs["params.metrics.style_measure"].dropna().astype(str)))), None)
    scale, unit = measure_display(measure)
    measures = dict((round(t, 12), c) for t, c in thetas_of(scored, "synth_measure/"))
    targets = dict((round(t, 12), c) for t, c in thetas_of(scored, "synth_target/"))
    evidence = [judged, ("runs scored", f"{len(scored)} ({', '.join(sorted(set(runs['label'])))})"),
                (IMPLAUSIBLE_EVIDENCE,
                 f"{n_excluded} of {len(runs)}"
                 + (f"; {n_unchecked} runs carry no plausibility check (implausible_thetas absent) and are kept"
                    if n_unchecked else ""))]
    for t in sorted(set(measures) & set(targets))[1:-1]:
        s = scored.assign(_m=scored[measures[t]] * scale, _t=scored[targets[t]] * scale)
        evidence.append((f"theta = {t:g}: {measure or 'measure'} vs target{f' ({unit})' if unit else ''}",
                         f"{format_estimate(seed_estimate(s, '_m', kind='real'))} vs "
                         f"{format_estimate(seed_estimate(s, '_t', kind='real'))}"))
    evidence.append(("R² against the linear target (all thetas)",
                     format_estimate(seed_estimate(scored, metric("interp_r2")))))
    if metric("speed_relative_error") in scored:
        evidence.append(("forward speed: largest |speed - linear target| / target over theta",
                         format_estimate(seed_estimate(scored, metric("speed_relative_error")))))
        speed_err = seed_estimate(scored.assign(_s=interior_relative_error(scored, "synth_speed/",
                                                                            "synth_speed_target/")), "_s",
                                  kind="positive")
        if speed_err.n:      # needs training takes of different speeds (a span)
            evidence.append(("forward speed: mean interior |speed - target| / target span (as the deciding number)",
                             format_estimate(speed_err)))
    if metric("reproduce_style_error") in scored:
        evidence.append(("theta = training values vs their own takes: style error (fraction of span); DTW cm",
                         format_estimate(seed_estimate(scored, metric("reproduce_style_error"))) + "; "
                         + format_estimate(seed_estimate(scored, metric("reproduce_dtw_mpjpe_cm")))))
    if metric("walker_style_mae") in scored:
        evidence.append(("walker: style error against the exact truth",
                         format_estimate(seed_estimate(scored, metric("walker_style_mae")))))
    return Claim(NUMBER, statement, rule, verdict, reason, est, evidence, runs=sorted(scored["run_id"]), method=method)


def check(sources: ClaimSources) -> Claim:
    """The claim checked against the tracked runs."""
    return claim_linear_interpolation(sources.data)


def blocks(claim: Claim) -> list:
    """The claim's subsection of the Claims section."""
    return claim_subsection(claim)
