"""Claim 1: full Gaussians become singular on 120-D motion capture with few frames.

The runs with ``structure = full``, split by their training frames per mixture component
(``frames_per_component_per_dim``, else ``n_train_frames / (N M)`` over the pose dimension D
``n_features``), in two parts:

(a) the failure is the full covariance's: the singular rate of the few-frame runs (fewer frames
    per component than D) minus the singular rate of the structured covariances
    (:data:`STRUCTURED`) in the same configurations, > 0;
(b) the failure is for lack of data -- the control: the singular rate of the few-frame full runs
    minus that of the full runs with at least D frames per component (the training-size axis,
    ``experiment=training_size``), > 0.  Without control runs (b) is inconclusive: the report
    then cannot tell "little data" from "degenerate features".

Rates: Newcombe interval over runs with one data unit, Student-t over the data units' paired
differences with several (:func:`reports.stats.rate_difference`).  Supported when both parts
are, refuted when either is.  Evidence: frames per component against D, the failing
component's effective frame count (from the failure detail), which singularity test failed --
exact rank deficiency or the condition bound -- when the runs record it (``singular_by_rank``,
``singular_by_condition``, ``rank_deficiency``), and the N = M = 1 runs.  Judged on one synthesis
method's runs (each fit counted once).
"""
from __future__ import annotations

import math
import re

import pandas as pd

from reports.collect import SweepData, metric
from reports.selection import config_key, judged_method, method_scope, one_method
from reports.stats import format_estimate, format_number, format_range, rate_difference, rate_estimate
from reports.tables import claim_subsection
from reports.verdicts import INCONCLUSIVE, Claim, ClaimSources, combine, threshold_verdict

#: Row of the claims table.
NUMBER = 1
#: Shown beside (not judged): the singular rate of full alone against this level.
SINGULAR_RATE = 0.5
#: The structured covariances full is contrasted with.
STRUCTURED = ("diag", "tree", "dtg")
#: Per-run outcome fields that say which singularity test failed (logged by the fit outcome when
#: the code records them): (column, what it counts).
SINGULAR_TESTS = ((metric("singular_by_rank"), "exact rank deficiency (rank test)"),
                  (metric("singular_by_condition"), "condition number above the bound (full rank)"))

_EFFECTIVE = re.compile(r"([0-9.]+(?:e[+-]?[0-9]+)?) effective frames")


def effective_frames(detail: str) -> float:
    """Effective frame count (sum of responsibilities) of the component whose covariance failed,
    from a failure detail such as ``... (clique; state 0, component 0, EM iteration 0, 47 effective
    frames)``; NaN when the detail does not name it."""
    m = _EFFECTIVE.search(str(detail or ""))
    return float(m.group(1)) if m else math.nan


def frames_per_dim(runs: pd.DataFrame) -> pd.Series:
    """Training frames per mixture component over the pose dimension D, per run: the logged
    ``frames_per_component_per_dim`` where present, else ``n_train_frames / (N M) / n_features``."""
    logged = pd.to_numeric(runs[metric("frames_per_component_per_dim")], errors="coerce") \
        if metric("frames_per_component_per_dim") in runs else pd.Series(math.nan, index=runs.index)
    T = pd.to_numeric(runs.get(metric("n_train_frames")), errors="coerce")
    D = pd.to_numeric(runs.get(metric("n_features")), errors="coerce")
    return logged.where(logged.notna(), T / (runs["N"] * runs["M"]) / D)


def _test_counts(singular: pd.DataFrame) -> str:
    """Which test the singular runs failed, when they record it (``-`` otherwise)."""
    parts = []
    for col, what in SINGULAR_TESTS:
        if col in singular and pd.to_numeric(singular[col], errors="coerce").notna().any():
            parts.append(f"{int((pd.to_numeric(singular[col], errors='coerce') > 0).sum())} {what}")
    if metric("rank_deficiency") in singular:
        rd = pd.to_numeric(singular[metric("rank_deficiency")], errors="coerce")
        if rd.notna().any():
            parts.append(f"rank deficiency {format_range(rd)}")
    return "; ".join(parts) if parts else "not recorded by these runs"


def claim_full_singular(data: SweepData) -> Claim:
    """The claim checked on the runs of ``data`` by the rule of the module docstring."""
    method = judged_method(data.runs)
    scope = method_scope(data, method)
    data = one_method(data, method)
    runs = data.runs[(data.runs["structure"] == "full") & ~data.runs["crashed"]].copy()
    statement = "Full Gaussians become singular on 120-D motion capture with few frames."
    rule = (f"Runs with structure = full, split by training frames per component (T / (N M)) against the "
            f"dimension D. (a) The singular rate of the few-frame runs (fewer than D) minus the singular rate of the "
            f"structured covariances ({', '.join(STRUCTURED)}) in the same configurations > 0 (the failure is the "
            f"full covariance's). (b) The control: the singular rate of the few-frame full runs minus that of the "
            f"full runs with at least D frames per component > 0 (the failure is for lack of data; needs the "
            f"training-size axis, experiment=training_size). Rates: Newcombe interval over runs with one data unit, "
            f"Student-t over the data units' paired differences with several. Supported if both parts are, refuted "
            f"if either is. Shown beside: the singular rate of full alone, and which singularity test failed.")
    if runs.empty:
        return Claim(NUMBER, statement, rule, INCONCLUSIVE, "the sweep has no full-covariance runs")
    runs["singular"] = (runs["outcome"] == "singular").astype(float)
    fpd = frames_per_dim(runs)
    few, many = runs[fpd < 1], runs[fpd >= 1]
    others = data.runs[data.runs["structure"].isin(STRUCTURED) & ~data.runs["crashed"]].copy()
    others = others[config_key(others).isin(set(config_key(few)))]
    others["singular"] = (others["outcome"] == "singular").astype(float)
    # (a) full against the structured covariances, same configurations
    diff = rate_difference(few, others, "singular")
    v_a, r_a = threshold_verdict(diff, 0.0, ">")
    if few.empty:
        v_a, r_a = INCONCLUSIVE, "no full-covariance run has fewer frames per component than dimensions"
    elif others.empty:
        v_a, r_a = INCONCLUSIVE, f"no {'/'.join(STRUCTURED)} run shares a configuration with the few-frame full runs"
    # (b) the control: enough data stops it
    control = rate_difference(few, many, "singular")
    v_b, r_b = threshold_verdict(control, 0.0, ">")
    if few.empty or many.empty:
        v_b = INCONCLUSIVE
        r_b = ("no control: no full-covariance run has at least D frames per component, so 'little data' cannot be "
               "told from degenerate features (run the training-size axis, experiment=training_size)"
               if many.empty else "no few-frame full run to contrast the control with")
    verdict = combine([v_a, v_b])
    reason = f"(a) full minus {'/'.join(STRUCTURED)}: {v_a} ({r_a}); (b) few frames minus enough frames: {v_b} ({r_b})"
    D = sorted(set(runs[metric("n_features")].dropna().astype(int))) if metric("n_features") in runs else []
    singular = runs[runs["singular"] > 0]
    eff = singular["detail"].map(effective_frames)
    est_few = rate_estimate(few, "singular")
    evidence = [
        scope,
        ("pose dimension D", ", ".join(map(str, D)) or "-"),
        ("frames per component / D: few-frame runs; control runs", f"{format_range(fpd[few.index])}; "
         f"{format_range(fpd[many.index]) if len(many) else 'none in this sweep'}"),
        ("effective frames of the failing component (sum of its responsibilities), singular runs",
         (format_range(eff) + f" ({int(eff.notna().sum())} of {len(singular)} runs name it)")
         if len(singular) else "-"),
        ("singular / runs, full (few frames)", f"{int(few['singular'].sum())} / {len(few)}"
         + (f"; {format_estimate(est_few)} over {est_few.over}; {threshold_verdict(est_few, SINGULAR_RATE, '>=')[0]} "
            f"against >= {format_number(SINGULAR_RATE)} (shown, not judged)" if est_few.has_interval else "")),
        (f"(a) singular rate, full minus {'/'.join(STRUCTURED)} in the same configurations",
         format_estimate(diff) + f" ({int(others['singular'].sum())} / {len(others)} structured runs singular)"),
        ("singular / runs, full with frames per component >= D (the control)",
         f"{int(many['singular'].sum())} / {len(many)}"
         + (f"; {format_estimate(rate_estimate(many, 'singular'))}" if len(many) >= 2 else "")),
        ("(b) singular rate, few frames minus enough frames (full)", format_estimate(control)),
        ("which test the singular full runs failed: few frames; control",
         f"{_test_counts(singular[singular.index.isin(few.index)])}; "
         f"{_test_counts(singular[singular.index.isin(many.index)])}"),
    ]
    one = runs[(runs["N"] == 1) & (runs["M"] == 1)]
    if not one.empty:
        eff1 = one.loc[one["singular"] > 0, "detail"].map(effective_frames)
        evidence.append(("N = M = 1 (one Gaussian for all frames): singular / runs",
                         f"{int(one['singular'].sum())} / {len(one)}"
                         + (f"; effective frames {format_range(eff1)}" if eff1.notna().any() else "")))
    else:
        evidence.append(("N = M = 1 (one Gaussian for all frames)", "not in this sweep"))
    return Claim(NUMBER, statement, rule, verdict, reason, diff, evidence,
                 runs=sorted(set(few["run_id"]) | set(many["run_id"]) | set(others["run_id"])))


def check(sources: ClaimSources) -> Claim:
    """The claim checked against the tracked runs."""
    return claim_full_singular(sources.data)


def blocks(claim: Claim) -> list:
    """The claim's subsection of the Claims section."""
    return claim_subsection(claim)
