"""Claim 1: full Gaussians become singular on 120-D motion capture with few frames.

The runs with ``structure = full``, split by their training frames per mixture component
(``frames_per_component_per_dim``, else ``n_train_frames / (N M)`` over the pose dimension D
``n_features``), in two parts:

(a) the failure is the full covariance's: the singular rate of the few-frame runs (fewer frames
    per component than D) minus the singular rate of the structured covariances
    (:data:`STRUCTURED`) in the same configurations, > 0;
(b) the failure is for lack of data -- the control: the singular rate of the few-frame full runs
    minus that of the full runs with at least D frames per component, > 0.  The full runs are the
    judged sweep's and its control's (:mod:`reports.control`: the full-covariance runs of
    ``experiment=training_size`` / ``singular_control`` on the same data set, ``ClaimSources.control``)
    of the judged runs' encoding; runs of other encodings (``features.drop_dependent``, ...) are shown
    beside, never pooled.  Without control runs (b) is inconclusive: the report then cannot tell
    "little data" from "degenerate features".

Whether a singular fit is for lack of data is read from the runs (``singular_for_lack_of_data``:
the rank test failed on a block of more dimensions than the component's effective frames; a fit
singular by the condition bound, ``singular_by_condition``, is of full rank and not short of data),
and where enough data stops it is shown per encoding (:func:`enough_data_point`: the frames per
component / D from which every full run fits, or "never" when the largest is still singular).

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
from reports.control import encodings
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


def _flag(runs: pd.DataFrame, name: str) -> pd.Series:
    """A logged 0/1 per-run figure (NaN where the run does not record it)."""
    col = metric(name)
    return pd.to_numeric(runs[col], errors="coerce") if col in runs else pd.Series(math.nan, index=runs.index)


def lack_of_data_counts(singular: pd.DataFrame) -> str:
    """How many singular full runs are singular for lack of data (the rank test on a block of more
    dimensions than the component's effective frames) and how many are not -- by the condition
    bound (full rank) or rank-deficient with enough effective frames -- from the logged
    ``singular_for_lack_of_data`` / ``singular_by_condition``; ``-`` without singular runs."""
    if singular.empty:
        return "-"
    lack, by_condition = _flag(singular, "singular_for_lack_of_data"), _flag(singular, "singular_by_condition")
    known = lack.notna()
    if not known.any():
        return f"not recorded by these {len(singular)} singular runs"
    text = (f"{int((lack[known] > 0).sum())} of {int(known.sum())} for lack of data; "
            f"{int(((lack == 0) & (by_condition > 0)).sum())} by the condition bound (full rank); "
            f"{int(((lack == 0) & ~(by_condition > 0)).sum())} rank-deficient with enough effective frames")
    return text + (f" ({int((~known).sum())} do not record it)" if (~known).any() else "")


def enough_data_point(runs: pd.DataFrame, fpd: pd.Series) -> tuple[float | None, float | None, int]:
    """Where enough data stops a full covariance turning singular, along frames per component / D.

    Parameters
    ----------
    runs : DataFrame
        Full-covariance runs with a 0/1 ``singular`` column.
    fpd : Series
        Their frames per component over D (:func:`frames_per_dim`, same index).

    Returns
    -------
    (stops_at, largest_singular, n_above)
        ``stops_at``: the least frames per component / D of a run that fits and above which every run
        fits (None when the largest run is singular, or no run fits above the last singular one);
        ``largest_singular``: the largest frames per component / D of a singular run (None: none is);
        ``n_above``: how many runs lie at or above ``stops_at``.
    """
    known = fpd.notna()
    bad = fpd[known & (runs["singular"] > 0)]
    largest = float(bad.max()) if len(bad) else None
    fits = fpd[known & (runs["singular"] == 0)]
    above = fits[fits > largest] if largest is not None else fits
    if above.empty:
        return None, largest, 0
    stop = float(above.min())
    return stop, largest, int((fpd[known] >= stop).sum())


def describe_enough_data(runs: pd.DataFrame, fpd: pd.Series) -> str:
    """:func:`enough_data_point` in words: ``every full run fits from 1.874 D (3 runs up to 63.7 D); singular
    up to 1.15 D``, or ``never: singular up to 63.7 D, the largest size run``."""
    stop, largest, n = enough_data_point(runs, fpd)
    top = format_number(float(fpd.max())) if fpd.notna().any() else "-"
    if stop is None:
        return (f"never: singular up to {format_number(largest)} D, the largest size run ({len(runs)} runs)"
                if largest is not None else "no run with a known training size")
    return (f"every full run fits from {format_number(stop)} D frames per component ({n} of {len(runs)} runs, up to "
            f"{top} D)" + (f"; singular up to {format_number(largest)} D" if largest is not None else "; none singular"))


def claim_full_singular(data: SweepData, control: pd.DataFrame | None = None) -> Claim:
    """The claim checked on the runs of ``data`` by the rule of the module docstring.

    Parameters
    ----------
    data : SweepData
        The judged sweep.
    control : DataFrame, optional
        Claim 1's control runs (:func:`reports.control.collect_control`): full-covariance runs of the
        control studies on the same data set; those of the judged runs' encoding join (b), the others
        are shown beside.
    """
    method = judged_method(data.runs)
    scope = method_scope(data, method)
    data = one_method(data, method)
    runs = data.runs[(data.runs["structure"] == "full") & ~data.runs["crashed"]].copy()
    statement = "Full Gaussians become singular on 120-D motion capture with few frames."
    rule = (f"Runs with structure = full, split by training frames per component (T / (N M)) against the "
            f"dimension D. (a) The singular rate of the few-frame runs (fewer than D) minus the singular rate of the "
            f"structured covariances ({', '.join(STRUCTURED)}) in the same configurations > 0 (the failure is the "
            f"full covariance's). (b) The control: the singular rate of the few-frame full runs minus that of the "
            f"full runs with at least D frames per component > 0 (the failure is for lack of data), over the sweep's "
            f"and its control's full runs of the same encoding (the training-size axis, experiment=training_size, "
            f"or experiment=singular_control on the same data set). Rates: Newcombe interval over runs with one data "
            f"unit, Student-t over the data units' paired differences with several. Supported if both parts are, "
            f"refuted if either is. Shown beside: whether each singular fit is for lack of data "
            f"(singular_for_lack_of_data) or by the condition bound, where enough data stops it per encoding, and "
            f"the singular rate of full alone.")
    if runs.empty:
        return Claim(NUMBER, statement, rule, INCONCLUSIVE, "the sweep has no full-covariance runs")
    runs["singular"] = (runs["outcome"] == "singular").astype(float)
    fpd_judged = frames_per_dim(runs)
    few_judged = runs[fpd_judged < 1]
    # the control joins (b) when it used the judged runs' encoding: a control of another encoding
    # (fewer dimensions) controls other features, so it is shown beside, never pooled
    judged_encodings = set(encodings(runs))
    control = control if control is not None else pd.DataFrame()
    if not control.empty:
        control = control[~control["run_id"].isin(set(runs["run_id"]))].copy()
        control["singular"] = (control["outcome"] == "singular").astype(float)
        control["_encoding"] = encodings(control)
    same = control[control["_encoding"].isin(judged_encodings)] if not control.empty else control
    pooled = pd.concat([runs, same.drop(columns="_encoding", errors="ignore")], ignore_index=True) \
        if not same.empty else runs.reset_index(drop=True)
    fpd = frames_per_dim(pooled)
    few, many = pooled[fpd < 1], pooled[fpd >= 1]
    others = data.runs[data.runs["structure"].isin(STRUCTURED) & ~data.runs["crashed"]].copy()
    others = others[config_key(others).isin(set(config_key(few_judged)))]
    others["singular"] = (others["outcome"] == "singular").astype(float)
    # (a) full against the structured covariances, same configurations (the judged sweep's own runs)
    diff = rate_difference(few_judged, others, "singular")
    v_a, r_a = threshold_verdict(diff, 0.0, ">")
    if few_judged.empty:
        v_a, r_a = INCONCLUSIVE, "no full-covariance run has fewer frames per component than dimensions"
    elif others.empty:
        v_a, r_a = INCONCLUSIVE, f"no {'/'.join(STRUCTURED)} run shares a configuration with the few-frame full runs"
    # (b) the control: enough data stops it
    control_est = rate_difference(few, many, "singular")
    v_b, r_b = threshold_verdict(control_est, 0.0, ">")
    if few.empty or many.empty:
        v_b = INCONCLUSIVE
        r_b = ("no control: no full-covariance run has at least D frames per component, so 'little data' cannot be "
               "told from degenerate features (run the training-size axis, experiment=training_size)"
               if many.empty else "no few-frame full run to contrast the control with")
    else:
        n_many_sing = int(many["singular"].sum())
        r_b += (f"; with at least D frames per component {n_many_sing} of {len(many)} full runs are singular"
                + (f" ({lack_of_data_counts(many[many['singular'] > 0])})" if n_many_sing else "")
                + f"; enough data stops it: {describe_enough_data(pooled, fpd)}")
    verdict = combine([v_a, v_b])
    reason = f"(a) full minus {'/'.join(STRUCTURED)}: {v_a} ({r_a}); (b) few frames minus enough frames: {v_b} ({r_b})"
    beside = sorted(set(control["_encoding"]) - judged_encodings) if not control.empty else []
    if beside:
        reason += "; other encodings (shown, not pooled): " + "; ".join(
            f"{e}: {describe_enough_data(g, frames_per_dim(g))}"
            for e in beside for g in [control[control["_encoding"] == e]])
    D = sorted(set(pooled[metric("n_features")].dropna().astype(int))) if metric("n_features") in pooled else []
    singular = pooled[pooled["singular"] > 0]
    eff = singular["detail"].map(effective_frames)
    est_few = rate_estimate(few_judged, "singular")
    judged_note = f"{', '.join(sorted(judged_encodings))}; {len(runs)} in the sweep, {len(same)} from its control"
    evidence = [
        scope,
        ("pose dimension D", ", ".join(map(str, D)) or "-"),
        ("full runs judged: encoding; from the sweep, from the control", judged_note),
        ("frames per component / D: few-frame runs; control runs", f"{format_range(fpd[few.index])}; "
         f"{format_range(fpd[many.index]) if len(many) else 'none in this sweep or its control'}"),
        ("effective frames of the failing component (sum of its responsibilities), singular runs",
         (format_range(eff) + f" ({int(eff.notna().sum())} of {len(singular)} runs name it)")
         if len(singular) else "-"),
        ("singular / runs, full (few frames, the sweep)", f"{int(few_judged['singular'].sum())} / {len(few_judged)}"
         + (f"; {format_estimate(est_few)} over {est_few.over}; {threshold_verdict(est_few, SINGULAR_RATE, '>=')[0]} "
            f"against >= {format_number(SINGULAR_RATE)} (shown, not judged)" if est_few.has_interval else "")),
        (f"(a) singular rate, full minus {'/'.join(STRUCTURED)} in the same configurations",
         format_estimate(diff) + f" ({int(others['singular'].sum())} / {len(others)} structured runs singular)"),
        ("singular / runs, full with frames per component >= D (the control)",
         f"{int(many['singular'].sum())} / {len(many)}"
         + (f"; {format_estimate(rate_estimate(many, 'singular'))}" if len(many) >= 2 else "")),
        ("(b) singular rate, few frames minus enough frames (full)", format_estimate(control_est)),
        ("singular for lack of data: few frames; at least D frames per component",
         f"{lack_of_data_counts(singular[singular.index.isin(few.index)])}; "
         f"{lack_of_data_counts(singular[singular.index.isin(many.index)])}"),
        ("which test the singular full runs failed: few frames; control",
         f"{_test_counts(singular[singular.index.isin(few.index)])}; "
         f"{_test_counts(singular[singular.index.isin(many.index)])}"),
        (f"where enough data stops it ({', '.join(sorted(judged_encodings))})", describe_enough_data(pooled, fpd)),
    ]
    for e in beside:
        g = control[control["_encoding"] == e]
        evidence.append((f"where enough data stops it ({e}; shown, not pooled)", describe_enough_data(g, frames_per_dim(g))))
    one = pooled[(pooled["N"] == 1) & (pooled["M"] == 1)]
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
    return claim_full_singular(sources.data, sources.control)


def blocks(claim: Claim) -> list:
    """The claim's subsection of the Claims section."""
    return claim_subsection(claim)
