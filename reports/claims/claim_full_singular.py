"""Claim 1: full Gaussians become singular on 120-D motion capture with few frames.

The runs with ``structure = full`` whose training frames per mixture component
(``n_train_frames / (N M)``) are fewer than the pose dimension D (``n_features``): their singular
rate minus the singular rate of the structured covariances (:data:`STRUCTURED`) in the same
configurations (Newcombe interval over runs) > 0.  Evidence: the failing component's effective
frame count (sum of its responsibilities, from the failure detail), and the N = M = 1 runs where
the sweep has them.  Judged on one synthesis method's runs (each fit counted once).
"""
from __future__ import annotations

import math
import re

from reports.collect import SweepData, metric
from reports.selection import config_key, judged_method, method_scope, one_method
from reports.stats import format_estimate, format_number, format_range, newcombe_difference, rate_estimate
from reports.tables import claim_subsection
from reports.verdicts import INCONCLUSIVE, Claim, ClaimSources, threshold_verdict

#: Row of the claims table.
NUMBER = 1
#: Shown beside (not judged): the singular rate of full alone against this level.
SINGULAR_RATE = 0.5
#: The structured covariances full is contrasted with.
STRUCTURED = ("diag", "tree", "dtg")

_EFFECTIVE = re.compile(r"([0-9.]+(?:e[+-]?[0-9]+)?) effective frames")


def effective_frames(detail: str) -> float:
    """Effective frame count (sum of responsibilities) of the component whose covariance failed,
    from a failure detail such as ``... (clique; state 0, component 0, EM iteration 0, 47 effective
    frames)``; NaN when the detail does not name it."""
    m = _EFFECTIVE.search(str(detail or ""))
    return float(m.group(1)) if m else math.nan


def claim_full_singular(data: SweepData) -> Claim:
    """The claim checked on the runs of ``data`` by the rule of the module docstring."""
    method = judged_method(data.runs)
    scope = method_scope(data, method)
    data = one_method(data, method)
    runs = data.runs[(data.runs["structure"] == "full") & ~data.runs["crashed"]].copy()
    statement = "Full Gaussians become singular on 120-D motion capture with few frames."
    rule = (f"Runs with structure = full and fewer training frames per component (T / (N M)) than "
            f"dimensions D: their singular rate (outcome 'singular') minus the singular rate of the structured "
            f"covariances ({', '.join(STRUCTURED)}) in the same configurations, Newcombe interval over runs, > 0 "
            f"(the failure is the full covariance's, not the data's). Shown beside: the singular rate of full "
            f"alone (Wilson).")
    if runs.empty:
        return Claim(NUMBER, statement, rule, INCONCLUSIVE, "the sweep has no full-covariance runs")
    runs["singular"] = (runs["outcome"] == "singular").astype(float)
    fpc = runs[metric("n_train_frames")] / (runs["N"] * runs["M"])
    few = runs[fpc < runs[metric("n_features")]]
    many = runs[~(fpc < runs[metric("n_features")])]
    est = rate_estimate(few, "singular")
    others = data.runs[data.runs["structure"].isin(STRUCTURED) & ~data.runs["crashed"]]
    others = others[config_key(others).isin(set(config_key(few)))]
    n_other = int((others["outcome"] == "singular").sum())
    diff = newcombe_difference(int(few["singular"].sum()), len(few), n_other, len(others))
    v_b, r_b = threshold_verdict(diff, 0.0, ">")
    if others.empty:
        r_b = f"no {'/'.join(STRUCTURED)} run shares a configuration with the few-frame full runs"
    verdict, reason = v_b, r_b
    if few.empty:
        reason = "no full-covariance run has fewer frames per component than dimensions"
    D = sorted(set(runs[metric("n_features")].dropna().astype(int)))
    singular = runs[runs["singular"] > 0]
    eff = singular["detail"].map(effective_frames)
    evidence = [
        scope,
        ("pose dimension D", ", ".join(map(str, D)) or "-"),
        ("nominal frames per component T / (N M), few-frame runs", format_range(fpc[few.index])),
        ("effective frames of the failing component (sum of its responsibilities), singular runs",
         (format_range(eff) + f" ({int(eff.notna().sum())} of {len(singular)} runs name it)")
         if len(singular) else "-"),
        ("singular / runs, full (few frames)", f"{int(few['singular'].sum())} / {len(few)}"
         + (f"; Wilson {format_estimate(est)}; {threshold_verdict(est, SINGULAR_RATE, '>=')[0]} against "
            f">= {format_number(SINGULAR_RATE)} (shown, not judged)" if est.has_interval else "")),
        (f"singular rate, full minus {'/'.join(STRUCTURED)} in the same configurations",
         format_estimate(diff) + f" ({n_other} / {len(others)} structured runs singular)"),
        ("singular / runs, full with frames per component >= D", f"{int(many['singular'].sum())} / {len(many)}"
         + (f"; Wilson {format_estimate(rate_estimate(many, 'singular'))}" if len(many) >= 2 else "")),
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
                 runs=sorted(set(few["run_id"]) | set(others["run_id"])))


def check(sources: ClaimSources) -> Claim:
    """The claim checked against the tracked runs."""
    return claim_full_singular(sources.data)


def blocks(claim: Claim) -> list:
    """The claim's subsection of the Claims section."""
    return claim_subsection(claim)
