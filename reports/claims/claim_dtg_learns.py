"""Claim 2: the DTG learns without PCA.

The ``dtg`` runs in the configurations (N, M, hold-out, data unit) where some full-covariance
run turned singular (all ``dtg`` runs if none did); two parts: (a) usable-fit rate minus that of
``full`` in the same configurations (Newcombe over runs with one data unit, Student-t over the
units' paired differences with several) > 0 -- the DTG learns where the full covariance cannot;
(b) held-out log-likelihood per frame of the DTG minus that of the best usable baseline
(:data:`BASELINES`: ``diag`` and ``pca`` at each k -- ignoring correlations, or reducing the
dimension, the alternatives the claim dismisses) of the same configuration, data unit and seed,
t-interval over the replicates (data units, seeds nested inside; else seeds), > 0.  Supported
when both parts are, refuted when either is.

The held-out takes of (b) are those *within style* when the runs have them
(``heldout_loglik_per_frame/within_style``: the other take of each training style, captures the
model has not seen of styles it was trained on -- generalisation, what the claim is about); the
takes of other styles (``.../other_style``: extrapolation in style) are shown apart, never
pooled in.  Without within-style takes, the plain figure over every held-out take is used, and
the reason says so.  No held-out figure in any run: (b) is not measurable.

Shown beside, not judged: the gap to ``tree`` (a sub-graph of the same family, a rival rather
than a baseline) and the variance-floor share (``floor_uses`` over ``(n_iter + 1) N M D``
clique updates) against diag's -- floor counts do not compare across structures (a DTG clique
that holds a constant dimension is floored where diag floors the dimension once: the walker,
whose DTG interpolates exactly, floors 0.30 of its cliques against diag's 0.11, more excess
than the real takes' 0.15 against 0.02).  A DTG floor share above :data:`FLOOR_SHARE_BOUND` is
flagged in the reason: so many variances at the floor make the held-out likelihood partly the
floor's, not the learned covariance's.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from reports.collect import SweepData, metric
from reports.selection import config_key, judged_method, method_scope, one_method
from reports.stats import format_estimate, format_number, format_range, rate_difference, rate_estimate, seed_estimate
from reports.tables import claim_subsection
from reports.verdicts import INCONCLUSIVE, NOT_MEASURABLE, Claim, ClaimSources, combine, threshold_verdict, \
    unmeasurable

#: Row of the claims table.
NUMBER = 2
#: Shown beside (not judged): the usable rate of the DTG alone against this level.
DTG_SUCCESS_RATE = 0.9
#: Structures the DTG's held-out likelihood is judged against (PCA at each of its k).
BASELINES = ("diag", "pca")
#: Structures compared with the DTG and shown, not judged.
RIVALS = ("tree",)
#: The DTG's variance-floor share above which the reason flags it (a quarter of its variance
#: updates at the floor: the walker's DTG reaches 0.30-0.46, diag 0.11; real takes 0.15).
FLOOR_SHARE_BOUND = 0.25
#: Held-out log-likelihood per frame: over the within-style held-out takes (judged), over the
#: other styles' (shown apart), over every held-out take (the fallback when a run has no kinds).
HELDOUT_WITHIN = metric("heldout_loglik_per_frame/within_style")
HELDOUT_OTHER = metric("heldout_loglik_per_frame/other_style")
HELDOUT_ALL = metric("heldout_loglik_per_frame")


def heldout_column(runs: pd.DataFrame) -> tuple[str, str]:
    """(column, what it is) of the held-out log-likelihood claim 2 judges: within style when some
    run carries it, else over every held-out take."""
    if HELDOUT_WITHIN in runs and pd.to_numeric(runs[HELDOUT_WITHIN], errors="coerce").notna().any():
        return HELDOUT_WITHIN, "within-style held-out takes (the other take of each training style)"
    return HELDOUT_ALL, ("every held-out take (the runs record no within-style held-out takes, so styles not "
                         "trained on are pooled in)")


def floor_share(runs: pd.DataFrame) -> pd.Series:
    """Per run: variance-floor uses over the variance updates of the fit, (n_iter + 1) N M D."""
    updates = (pd.to_numeric(runs.get(metric("n_iter")), errors="coerce") + 1) * runs["N"] * runs["M"] * \
        pd.to_numeric(runs.get(metric("n_features")), errors="coerce")
    return (pd.to_numeric(runs.get(metric("floor_uses")), errors="coerce") / updates.where(updates > 0)).astype(float)


def baseline_gap(runs: pd.DataFrame, dtg: pd.DataFrame, column: str,
                 structures=BASELINES) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per usable DTG run: ``column`` minus the best usable run of ``structures`` in the same
    configuration and seed (column ``gap``; ``best`` names it).  Also returns those runs' own
    values (rows: label, seed, value, cfg)."""
    base = runs[runs["structure"].isin(structures) & runs["ok"]].copy()
    base["cfg"] = config_key(base)
    base["value"] = pd.to_numeric(base.get(column), errors="coerce")
    base = base.dropna(subset=["value"])
    out = dtg[dtg["ok"]].copy()
    out["cfg"] = config_key(out)
    gaps, best = [], []
    for _, r in out.iterrows():
        pool = base[(base["cfg"] == r["cfg"]) & (base["seed"] == r["seed"])]
        v = pd.to_numeric(pd.Series([r.get(column)]), errors="coerce").iloc[0]
        if pool.empty or not np.isfinite(v):
            gaps.append(math.nan)
            best.append("")
            continue
        top = pool.loc[pool["value"].idxmax()]
        gaps.append(float(v - top["value"]))
        best.append(str(top["label"]))
    out["gap"], out["best"] = gaps, best
    return out, base[["label", "seed", "value", "cfg"]]


def claim_dtg_learns(data: SweepData) -> Claim:
    """The claim checked on the runs of ``data`` by the rule of the module docstring."""
    statement = "The DTG learns without PCA."
    rule = (f"Runs with structure = dtg in the configurations (N, M, hold-out, data unit) where a full-covariance "
            f"run turned singular (all dtg runs if none did): (a) usable-fit rate minus that of full in the same "
            f"configurations > 0 (Newcombe over runs with one data unit; Student-t over the units' paired "
            f"differences with several); (b) held-out log-likelihood per frame on the within-style held-out takes "
            f"(the other take of each training style; every held-out take when the runs have no such kinds) minus "
            f"that of the best usable baseline (diag, pca at each k) of the same configuration, data unit and seed, "
            f"t-interval over the replicates (data units, seeds nested inside; else seeds), > 0. Supported if both "
            f"are, refuted if either is; (b) not measurable without held-out takes. Shown, not judged: other-style "
            f"held-out takes apart, the gap to tree and the variance-floor share (floor_uses / ((n_iter + 1) N M D)) "
            f"beside diag's, flagged above {format_number(FLOOR_SHARE_BOUND)}.")
    method = judged_method(data.runs)
    counted = method_scope(data, method)
    data = one_method(data, method)
    runs = data.runs[~data.runs["crashed"]].copy()
    dtg = runs[runs["structure"] == "dtg"].copy()
    if dtg.empty:
        return Claim(NUMBER, statement, rule, INCONCLUSIVE, "the sweep has no DTG runs")
    full = runs[(runs["structure"] == "full") & (runs["outcome"] == "singular")]
    singular_configs = set(config_key(full))
    scope = "configurations where full turned singular"
    if singular_configs:
        dtg = dtg[config_key(dtg).isin(singular_configs)]
        runs = runs[config_key(runs).isin(singular_configs)]
    else:
        scope = "all configurations (no full-covariance run turned singular)"
    if dtg.empty:
        return Claim(NUMBER, statement, rule, INCONCLUSIVE,
                     "no DTG run shares a configuration with a singular full-covariance run", None, [("scope", scope)])
    dtg["success"] = dtg["ok"].astype(float)
    fulls = runs[(runs["structure"] == "full") & config_key(runs).isin(set(config_key(dtg)))].copy()
    fulls["success"] = fulls["ok"].astype(float)
    est_a = rate_difference(dtg, fulls, "success")
    v_a, r_a = threshold_verdict(est_a, 0.0, ">")
    if fulls.empty:
        r_a = "no full-covariance run in the same configurations to contrast with"
    col, judged_takes = heldout_column(runs)
    parts, reasons = [v_a], [f"(a) usable rate, dtg minus full: {v_a} ({r_a})"]
    evidence = [("scope", scope), counted,
                ("(a) usable fits / runs: dtg; full", f"{int(dtg['success'].sum())} / {len(dtg)}; "
                 f"{int(fulls['ok'].sum())} / {len(fulls)}"),
                ("(a) usable rate, dtg minus full", format_estimate(est_a) + f" over {est_a.over}"),
                ("usable rate of the DTG alone", format_estimate(rate_estimate(dtg, "success"))
                 + f"; {threshold_verdict(rate_estimate(dtg, 'success'), DTG_SUCCESS_RATE, '>=')[0]} against "
                 f">= {format_number(DTG_SUCCESS_RATE)} (shown, not judged)"),
                ("(b) held-out takes judged", judged_takes)]
    missing = unmeasurable(runs, col, zero_means_nothing=False)
    if missing:
        est_b = None
        parts.append(NOT_MEASURABLE)
        reasons.append(f"(b) not measurable: {missing} (no held-out takes: set data.heldout_files, or use "
                       "data.select=pair, whose runs hold out the other take of each training style)")
    else:
        gaps, base = baseline_gap(runs, dtg, col)
        est_b = seed_estimate(gaps, "gap", kind="real")
        v_b, r_b = threshold_verdict(est_b, 0.0, ">")
        if est_b.n == 0:
            r_b = "no usable baseline (diag, pca) shares a configuration and seed with a usable DTG run"
        parts.append(v_b)
        reasons.append(f"(b) held-out log-likelihood on the {'within-style' if col == HELDOUT_WITHIN else 'all'} "
                       f"held-out takes vs the best baseline: {v_b} ({r_b})")
        evidence.append(("(b) DTG minus best baseline, held-out log-likelihood per frame", format_estimate(est_b)))
        if (gaps["best"] != "").any():
            evidence.append(("(b) best baseline per DTG run",
                             ", ".join(f"{b} ({n})" for b, n in gaps.loc[gaps['best'] != '', 'best']
                                       .value_counts().sort_index().items())))
        evidence.append(("held-out log-likelihood per frame: dtg", format_estimate(
            seed_estimate(dtg[dtg["ok"]], col, kind="real"))))
        for lab in dict.fromkeys(base["label"]):
            b = base[base["label"] == lab]
            evidence.append((f"held-out log-likelihood per frame: {lab}",
                             format_estimate(seed_estimate(b, "value", kind="real"))))
    if col == HELDOUT_WITHIN and unmeasurable(runs, HELDOUT_OTHER, zero_means_nothing=False) is None:
        other, _ = baseline_gap(runs, dtg, HELDOUT_OTHER)
        evidence.append(("shown apart, not judged: other-style held-out takes (extrapolation in style), DTG minus "
                         "best baseline", format_estimate(seed_estimate(other, "gap", kind="real"))))
        evidence.append(("shown apart: other-style held-out log-likelihood per frame, dtg",
                         format_estimate(seed_estimate(dtg[dtg["ok"]], HELDOUT_OTHER, kind="real"))))
    if col in runs and (runs["structure"].isin(RIVALS) & runs["ok"]).any():
        rival, _ = baseline_gap(runs, dtg, col, RIVALS)
        evidence.append(("shown, not judged: DTG minus tree, held-out log-likelihood per frame",
                         format_estimate(seed_estimate(rival, "gap", kind="real"))))
    if metric("floor_uses") in dtg:
        usable = dtg[dtg["ok"]].copy()
        usable["floor_share"] = floor_share(usable)
        share = seed_estimate(usable, "floor_share", kind="fraction")
        evidence.append(("shown, not judged: variance-floor share, dtg",
                         format_estimate(share)
                         + f"; floor uses per fit {format_range(usable[metric('floor_uses')])}"))
        diag = runs[(runs["structure"] == "diag") & runs["ok"]].copy()
        if not diag.empty:
            diag["floor_share"] = floor_share(diag)
            evidence.append(("shown, not judged: variance-floor share, diag",
                             format_estimate(seed_estimate(diag, "floor_share", kind="fraction"))))
        if share.n and share.mean > FLOOR_SHARE_BOUND:
            reasons.append(f"flag: the DTG's variance floor holds {format_number(share.mean, 3)} of its variance "
                           f"updates, above the stated bound {format_number(FLOOR_SHARE_BOUND)}: its held-out "
                           "likelihood is partly the floor's, not the learned covariance's")
    return Claim(NUMBER, statement, rule, combine(parts), "; ".join(reasons), est_b if est_b is not None else est_a,
                 evidence, runs=sorted(dtg["run_id"]))


def check(sources: ClaimSources) -> Claim:
    """The claim checked against the tracked runs."""
    return claim_dtg_learns(sources.data)


def blocks(claim: Claim) -> list:
    """The claim's subsection of the Claims section."""
    return claim_subsection(claim)


def run_blocks(claim: Claim, builder) -> list:
    """When the DTG loses held-out likelihood, why: its deficit decomposed from the runs' artifacts
    (:func:`reports.heldout_deficit.deficit_blocks`)."""
    from reports.heldout_deficit import deficit_blocks

    return deficit_blocks(claim, builder, NUMBER)
