"""Claim 4: style values interpolate the motion linearly.

The usable ``dtg`` runs (all usable runs if there is none) whose synthesis is plausible
(``implausible_thetas == 0``; the excluded runs are counted), judged against the right yardstick:

- **on the walker** (runs that carry ``walker_style_mae``), against the walker's exact truth --
  the walker generated at the same knob: per run ``walker_style_mae`` (mean over the theta grid
  of |measure - the truth's measure|) divided by the span of the linear target.  The linear
  target of the training takes is shown beside (the walker's own measure bows away from it, so
  judging against it blames every structure for the walker's nonlinearity);
- **on real takes**, against the linear interpolation of the training takes' measured styles:
  per run the mean, over the interior style values of the grid (0.25, 0.5, 0.75), of
  ``|measure - linear target|`` divided by the span of the target (``synth_measure/<theta>``,
  ``synth_target/<theta>``).

Bootstrap interval over the replicates (data units with seeds nested inside; else seeds)
<= :data:`INTERP_RELATIVE_ERROR`; a deciding number undefined in every run is *not measurable*.
Forward speed against its linear target (``speed_relative_error``) and the held-out takes of
other styles are shown beside.  One synthesis method: the ML trajectory when the sweep has it
(with planted feet when present), else keypose.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from reports.collect import SweepData, metric, thetas_of
from reports.selection import IMPLAUSIBLE_EVIDENCE, judged_method, method_scope, one_method, plausible_mask
from reports.stats import format_estimate, format_number, seed_estimate
from reports.tables import claim_subsection
from reports.units import measure_display
from reports.verdicts import INCONCLUSIVE, NOT_MEASURABLE, Claim, ClaimSources, threshold_verdict, unmeasurable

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


def walker_truth_relative_error(runs: pd.DataFrame) -> pd.Series:
    """Per run: ``walker_style_mae`` (mean over the grid of |measure - the walker's exact measure at
    that knob|) over the span of the linear target; NaN where the run has no walker truth."""
    targets = dict((round(t, 12), c) for t, c in thetas_of(runs, "synth_target/"))
    col = metric("walker_style_mae")
    if col not in runs or len(targets) < 2:
        return pd.Series(np.nan, index=runs.index)
    lo, hi = min(targets), max(targets)
    span = (runs[targets[hi]] - runs[targets[lo]]).abs()
    return (pd.to_numeric(runs[col], errors="coerce") / span.where(span > 0)).astype(float)


def on_walker(runs: pd.DataFrame) -> bool:
    """True when the runs carry the walker's exact-truth comparison (``walker_style_mae``)."""
    col = metric("walker_style_mae")
    return col in runs and pd.to_numeric(runs[col], errors="coerce").notna().any()


def claim_linear_interpolation(data: SweepData) -> Claim:
    """The claim checked on the runs of ``data`` by the rule of the module docstring."""
    statement = "Style values interpolate the motion linearly (arm height at 0.25 / 0.5 / 0.75)."
    rule = ("Usable dtg runs (all usable runs if none) whose synthesis is plausible (implausible_thetas = 0). On the "
            "walker, against its exact truth: walker_style_mae (mean over the theta grid of |style measure of the "
            "synthesised motion - that of the walker generated at the same knob|) over the span of the linear "
            "target, the linear target shown beside. On real takes, against the linear interpolation of the "
            "training takes' measured styles: mean over the interior style values of |measure - linear target| "
            "over the target's span. Bootstrap interval over the replicates (data units, seeds nested inside; else "
            f"seeds) <= {format_number(INTERP_RELATIVE_ERROR)}; not measurable when undefined in every run. One "
            "synthesis method: the ML trajectory when the sweep has it (with planted feet when present), else keypose.")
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
    walker = on_walker(scored)
    if walker:
        scored["truth_error"] = walker_truth_relative_error(scored)
    deciding = "truth_error" if walker else "interior_error"
    yardstick = ("the walker's exact truth (walker_style_mae over the linear target's span)" if walker else
                 "the linear interpolation of the training takes' measured styles (interior thetas)")
    est = seed_estimate(scored, deciding, kind="positive")
    verdict, reason = threshold_verdict(est, INTERP_RELATIVE_ERROR, "<=")
    why = unmeasurable(scored, deciding, "the deciding error", zero_means_nothing=False) if len(scored) else None
    if scored.empty:
        reason = f"every one of the {len(runs)} runs synthesised implausible motion: none is scored"
    elif why:
        verdict = NOT_MEASURABLE
        reason = (f"{why} (per-theta style measures and targets synth_measure/, synth_target/ with a non-zero span"
                  + (", and walker_style_mae" if walker else "") + " are needed)")
    reason = f"against {yardstick}: {reason}"
    if n_excluded:
        reason += f"; {n_excluded} of {len(runs)} runs excluded as implausible"
    measure = None
    if "params.metrics.style_measure" in runs:
        measure = next(iter(sorted(set(runs["params.metrics.style_measure"].dropna().astype(str)))), None)
    scale, unit = measure_display(measure)
    measures = dict((round(t, 12), c) for t, c in thetas_of(scored, "synth_measure/"))
    targets = dict((round(t, 12), c) for t, c in thetas_of(scored, "synth_target/"))
    evidence = [judged, ("yardstick", yardstick),
                ("runs scored", f"{len(scored)} ({', '.join(sorted(set(runs['label'])))})"),
                (IMPLAUSIBLE_EVIDENCE,
                 f"{n_excluded} of {len(runs)}"
                 + (f"; {n_unchecked} runs carry no plausibility check (implausible_thetas absent) and are kept"
                    if n_unchecked else ""))]
    if walker:
        evidence.append(("shown beside, not judged: interior error against the linear target (fraction of span)",
                         format_estimate(seed_estimate(scored, "interior_error", kind="positive"))))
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
    if walker:
        evidence.append(("walker: style error against the exact truth (measure units)",
                         format_estimate(seed_estimate(scored, metric("walker_style_mae")))))
    for kind, what in (("within_style", "held-out takes of the training styles"),
                       ("other_style", "held-out takes of other styles")):
        col = metric(f"heldout_style_error/{kind}")
        if col in scored and pd.to_numeric(scored[col], errors="coerce").notna().any():
            evidence.append((f"shown apart: style error at the theta of the {what} (fraction of span)",
                             format_estimate(seed_estimate(scored, col, kind="positive"))))
    return Claim(NUMBER, statement, rule, verdict, reason, est, evidence, runs=sorted(scored["run_id"]), method=method)


def check(sources: ClaimSources) -> Claim:
    """The claim checked against the tracked runs."""
    return claim_linear_interpolation(sources.data)


def blocks(claim: Claim) -> list:
    """The claim's subsection of the Claims section."""
    return claim_subsection(claim)
