"""The paper's five claims, each checked against the tracked runs by a stated rule.

Claims 1-4 reduce to numbers over the tracked runs whose interval (method named beside it,
:mod:`reports.stats`) is compared with a threshold fixed here, never the mean alone:
*supported* when the whole interval lies on the claim's side of the threshold, *refuted*
when it lies on the other side, *inconclusive* when it straddles the threshold, or when
there is no interval (fewer than two seeds or runs) or no run that tests the claim.  A
claim with several parts is supported when every part is and refuted when any part is.
Claim 5 is a deterministic build-time computation: its worst case decides (no interval).

1. **Full Gaussians become singular on 120-D motion capture with few frames.**  The runs
   with ``structure = full`` whose training frames per mixture component
   (``n_train_frames / (N M)``) are fewer than the pose dimension D (``n_features``):
   their singular rate minus the singular rate of the structured covariances
   (:data:`STRUCTURED`) in the same configurations (Newcombe interval over runs) > 0.  Evidence: the
   failing component's effective frame count (sum of its responsibilities, from the
   failure detail), and the N = M = 1 runs where the sweep has them.
2. **The DTG learns without PCA.**  The ``dtg`` runs in the configurations (N, M, hold-out)
   where some full-covariance run turned singular (all ``dtg`` runs if none did); two parts:
   (a) usable-fit rate minus that of ``full`` in the same configurations (Newcombe) > 0 --
   the DTG learns where the full covariance cannot; (b) held-out log-likelihood per
   frame of the DTG minus that of the best usable baseline (:data:`BASELINES`: ``diag`` and
   ``pca`` at each k -- ignoring correlations, or reducing the dimension, the alternatives the
   claim dismisses) of the same configuration and seed, paired over seeds (t-interval), > 0.
   Shown beside, not judged: the gap to ``tree`` (a sub-graph of the same family, a rival
   rather than a baseline) and the variance-floor share (``floor_uses`` over
   ``(n_iter + 1) N M D`` clique updates) against diag's -- floor counts do not compare across
   structures (a DTG clique that holds a constant dimension is floored where diag floors the
   dimension once: the walker, whose DTG interpolates exactly, floors 0.30 of its cliques
   against diag's 0.11, more excess than the real takes' 0.15 against 0.02).
3. **Too few PCA dimensions cause foot skate or penetration, too many turn singular.**
   Judged on one synthesis method, never both pooled: ``mlpg`` (the maximum-likelihood
   trajectory, which uses each structure's covariance) when the sweep has mlpg runs, else
   ``keypose`` (the paper's curve through the state means, which the covariance never
   touches); the claim's reason names it.  On the ``pca`` runs of that method: (a) the
   synthesised skate ratio (or maximum penetration depth) at the smallest k minus that at
   the largest k that still fits, paired over seeds (t-interval), > 0 for skate *or*
   penetration; (b) the singular rate at the largest k minus that at the smallest k
   (Newcombe interval over runs) > 0.  Supported when (a) and (b) are.  The grid must hold
   k on both sides of the point where PCA turns singular (e.g. 5, 10, 20, 40).  Shown
   beside, not judged (:func:`compare_structures`): per synthesis method and structure the
   skate ratio raw and foot-locked, the median contact-foot speed (and its ratio to the
   captures'), penetration, interpolation error and held-out per-joint error; each
   structure minus the DTG, and mlpg minus keypose, paired over configuration and seed
   (t-interval).  A difference is *resolved* when its interval excludes 0; the reason says
   which are, or plainly that none is.
4. **Style values interpolate the motion linearly.**  The usable ``dtg`` runs (all usable
   runs if there is none) whose synthesis is plausible (``implausible_thetas == 0``; the
   excluded runs are counted); per run the mean, over the interior style values of the grid
   (0.25, 0.5, 0.75), of ``|measure - linear target|`` divided by the span of the target
   (``synth_measure/<theta>``, ``synth_target/<theta>``); bootstrap interval over seeds
   <= :data:`INTERP_RELATIVE_ERROR`.  Forward speed against its linear target
   (``speed_relative_error``) is shown beside it.
5. **Log-space float64 is as accurate as arbitrary precision.**  Computed when the report
   is built (:mod:`reports.precision`), not read from a run: the relative difference
   between the float64 log-space and the mpmath log-likelihood of a long sequence drawn
   from each tracked model of the representative configuration.  Supported when the
   largest difference over the models is at most :data:`FLOAT64_RELATIVE_ERROR`.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from reports.collect import DEFAULT_METHOD, SweepData, metric, param, thetas_of
from reports.stats import METHODS, Estimate, format_estimate, format_number, newcombe_difference, \
    paired_difference, per_seed, rate_estimate, seed_estimate, t_interval

SUPPORTED, REFUTED, INCONCLUSIVE = "supported", "refuted", "inconclusive"
VERDICTS = (SUPPORTED, REFUTED, INCONCLUSIVE)

#: Claim 1, shown beside (not judged): the singular rate of full alone against this level.
SINGULAR_RATE = 0.5
#: Claim 2, shown beside (not judged): the usable rate of the DTG alone against this level.
DTG_SUCCESS_RATE = 0.9
#: Claims 1 and 2: the structured covariances full is contrasted with.
STRUCTURED = ("diag", "tree", "dtg")
#: Claim 2: structures the DTG's held-out likelihood is judged against (PCA at each of its k).
BASELINES = ("diag", "pca")
#: Claim 2: structures compared with the DTG and shown, not judged.
RIVALS = ("tree",)
#: Claim 4: largest mean |measure - linear target| at interior thetas, as a fraction of the span.
INTERP_RELATIVE_ERROR = 0.10
#: Claim 5: largest |float64 - mpmath| / |mpmath| of the log-likelihood.
FLOAT64_RELATIVE_ERROR = 1e-10
#: The paper's configuration (N states, M components), preferred for the representative runs.
PAPER_CONFIG = (4, 2)
#: The synthesis that uses the covariance structure (sdtg.mlpg); claims are judged on it when present.
STRUCTURED_SYNTHESIS = "mlpg"
#: The paper's synthesis (Hermite curve through the state means), judged on when there is no mlpg run.
PAPER_SYNTHESIS = DEFAULT_METHOD
#: What each synthesis method uses, as the report says it.
SYNTHESIS_NOTES = {"mlpg": "the maximum-likelihood trajectory, which uses each structure's covariance",
                   "keypose": "the paper's Hermite curve through the state means, which the covariance never "
                              "touches"}
#: Claim 3: the structure every other is contrasted with (the paper's model).
CLAIM3_REFERENCE = "dtg"
#: Claim 3: quantities compared per synthesis method and structure, as (name, column).  The
#: contact-speed ratios are derived per run (synthesised over the captures' own median speed).
CLAIM3_QUANTITIES = (
    ("skate ratio, raw", metric("skate_ratio_synth")),
    ("skate ratio, foot-locked", metric("skate_ratio_synth_locked")),
    ("median contact-foot speed cm/s", metric("median_contact_speed_cm_s_synth")),
    ("median contact-foot speed / captures'", "contact_speed_ratio"),
    ("median contact-foot speed / captures', foot-locked", "contact_speed_ratio_locked"),
    ("max penetration cm", metric("penetration_max_cm")),
    ("interpolation error (fraction of span)", metric("interp_relative_error")),
    ("held-out DTW per-joint error cm", metric("heldout_dtw_mpjpe_cm")),
)
#: Claim 3: the captures' own value of a quantity (training motion through the same features).
CLAIM3_TRAINING = {metric("skate_ratio_synth"): metric("skate_ratio_train"),
                   metric("median_contact_speed_cm_s_synth"): metric("median_contact_speed_cm_s_train"),
                   metric("penetration_max_cm"): metric("penetration_max_cm_train")}


@dataclass
class Claim:
    """One claim's check.

    Attributes
    ----------
    number : int
    statement : str
    rule : str
        The verdict rule in words, with its threshold.
    verdict : str
        One of :data:`VERDICTS`.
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
        The synthesis method judged (:func:`judged_method`).
    comparison : StructureComparison or None
        Claim 3's between-structure comparison.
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
    #: The synthesis method the verdict was judged on (claims whose numbers depend on it).
    method: str | None = None
    #: Claim 3's per-structure comparison (:class:`StructureComparison`), shown as its own tables.
    comparison: object = None


# -- verdict rules ---------------------------------------------------------------------------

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


# -- run selections ---------------------------------------------------------------------------

def _param_text(df: pd.DataFrame, key: str) -> pd.Series:
    col = param(key)
    if col not in df:
        return pd.Series("", index=df.index)
    return df[col].astype(object).where(df[col].notna(), "").astype(str)


def config_key(df: pd.DataFrame, with_method: bool = True) -> pd.Series:
    """(N, M, hold-out, EM initialisation, covariance tying[, synthesis method]) of each run as one
    string, for matching configurations across structures.

    The synthesis method is part of the configuration (runs of different methods are never one
    configuration); ``with_method=False`` leaves it out, to pair each method's run of the same fit.
    """
    key = df["N"].astype("Int64").astype(str) + "/" + df["M"].astype("Int64").astype(str) + "/" + \
        df["holdout"].astype(str) + "/" + _param_text(df, "hmm.init") + "/" + _param_text(df, "hmm.covariance_tying")
    if with_method:
        key = key + "/" + (df["method"].astype(str) if "method" in df else DEFAULT_METHOD)
    return key


def methods_present(runs: pd.DataFrame) -> list[str]:
    """Synthesis methods of the runs that did not crash: keypose, mlpg, then others alphabetically."""
    if "method" not in runs:
        return [DEFAULT_METHOD] if len(runs) else []
    found = set(runs.loc[~runs["crashed"], "method"].astype(str)) if "crashed" in runs else set(runs["method"])
    order = [PAPER_SYNTHESIS, STRUCTURED_SYNTHESIS]
    return [m for m in order if m in found] + sorted(found - set(order))


def judged_method(runs: pd.DataFrame) -> str:
    """The synthesis method the claims are judged on: mlpg when the sweep has mlpg runs (the synthesis
    that uses the covariance structure), else keypose, else the only method present."""
    present = methods_present(runs)
    for m in (STRUCTURED_SYNTHESIS, PAPER_SYNTHESIS):
        if m in present:
            return m
    return present[0] if present else PAPER_SYNTHESIS


def one_method(data: SweepData, method: str | None = None) -> SweepData:
    """``data`` with the runs of one synthesis method only (default :func:`judged_method`).

    A sweep over ``synthesis.method`` repeats every fit once per method (the fit does not depend
    on it): the fit claims count each fit once this way, and no number pools two methods.
    """
    if "method" not in data.runs:
        return data
    method = judged_method(data.runs) if method is None else method
    return replace(data, runs=data.runs[data.runs["method"] == method])


def method_scope(data: SweepData, method: str, what: str = "runs counted") -> tuple[str, str]:
    """Evidence line naming the synthesis method a claim's runs were taken from."""
    present = methods_present(data.runs)
    if len(present) > 1:
        return (what, f"synthesis.method = {method} only (the sweep has {', '.join(present)}: it repeats each fit "
                      "once per method, and no number pools two methods)")
    return (what, f"synthesis.method = {method} (the only method in the sweep)")


def representative(data: SweepData) -> pd.DataFrame:
    """Usable runs of one configuration, one per seed, for the regenerated paper figures.

    The DTG (the paper's model) at the paper's N = 4, M = 2 if present; else the DTG
    configuration with the most seeds, nearest to N M = 8; else the same among all usable
    runs.  One synthesis method: the judged one (:func:`judged_method`).  Returns the runs
    sorted by seed (empty when nothing fitted).
    """
    ok = data.ok_runs()
    ok = ok[ok["holdout"] == ""] if (ok["holdout"] == "").any() else ok
    if "method" in ok and len(ok):
        judged = judged_method(data.runs)
        ok = ok[ok["method"] == judged] if (ok["method"] == judged).any() else ok
    pool = ok[ok["structure"] == "dtg"] if (ok["structure"] == "dtg").any() else ok
    if pool.empty:
        return pool
    pool = pool.assign(_cfg=config_key(pool))
    groups = []
    for (label, n, m, cfg), g in pool.groupby(["label", "N", "M", "_cfg"], sort=True):
        paper = (int(n), int(m)) == PAPER_CONFIG
        groups.append((not paper, -g["seed"].nunique(), abs(n * m - 8), str(label), n, m, str(cfg), g))
    best = sorted(groups, key=lambda t: t[:7])[0][-1]
    return best.drop(columns="_cfg").sort_values(["seed", "run_id"]).drop_duplicates("seed")


# -- the claims ---------------------------------------------------------------------------------

#: Style measures shown in another unit than the one they are tracked in: name -> (scale, unit).
MEASURE_DISPLAY = {"hand_height_right": (100.0, "cm"), "hand_height_left": (100.0, "cm"),
                   "stride_length": (100.0, "cm"), "arm_swing_right": (100.0, "cm"),
                   "arm_swing_left": (100.0, "cm"), "speed": (1.0, "m/s"), "cadence": (1.0, "steps/min")}

_EFFECTIVE = re.compile(r"([0-9.]+(?:e[+-]?[0-9]+)?) effective frames")


def measure_display(measure: str | None) -> tuple[float, str]:
    """(scale, unit) that turns a tracked style measure (m, m/s, ...) into the unit the report shows."""
    return MEASURE_DISPLAY.get(str(measure), (1.0, ""))


def effective_frames(detail: str) -> float:
    """Effective frame count (sum of responsibilities) of the component whose covariance failed,
    from a failure detail such as ``... (clique; state 0, component 0, EM iteration 0, 47 effective
    frames)``; NaN when the detail does not name it."""
    m = _EFFECTIVE.search(str(detail or ""))
    return float(m.group(1)) if m else math.nan


def claim_full_singular(data: SweepData) -> Claim:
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
        return Claim(1, statement, rule, INCONCLUSIVE, "the sweep has no full-covariance runs")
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
        ("nominal frames per component T / (N M), few-frame runs", _range(fpc[few.index])),
        ("effective frames of the failing component (sum of its responsibilities), singular runs",
         (_range(eff) + f" ({int(eff.notna().sum())} of {len(singular)} runs name it)") if len(singular) else "-"),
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
                         + (f"; effective frames {_range(eff1)}" if eff1.notna().any() else "")))
    else:
        evidence.append(("N = M = 1 (one Gaussian for all frames)", "not in this sweep"))
    return Claim(1, statement, rule, verdict, reason, diff, evidence,
                 runs=sorted(set(few["run_id"]) | set(others["run_id"])))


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
    statement = "The DTG learns without PCA."
    rule = (f"Runs with structure = dtg in the configurations (N, M, hold-out) where a full-covariance run "
            f"turned singular (all dtg runs if none did): (a) usable-fit rate minus that of full in the same "
            f"configurations (Newcombe interval over runs) > 0; (b) held-out log-likelihood per frame minus that "
            f"of the best "
            f"usable baseline (diag, pca at each k) of the same configuration and seed, t-interval over seeds, "
            f"> 0. Supported if both are, refuted if either is. Shown, not judged: the gap to tree and the "
            f"variance-floor share (floor_uses / ((n_iter + 1) N M D)) beside diag's.")
    method = judged_method(data.runs)
    counted = method_scope(data, method)
    data = one_method(data, method)
    runs = data.runs[~data.runs["crashed"]].copy()
    dtg = runs[runs["structure"] == "dtg"].copy()
    if dtg.empty:
        return Claim(2, statement, rule, INCONCLUSIVE, "the sweep has no DTG runs")
    full = runs[(runs["structure"] == "full") & (runs["outcome"] == "singular")]
    singular_configs = set(config_key(full))
    scope = "configurations where full turned singular"
    if singular_configs:
        dtg = dtg[config_key(dtg).isin(singular_configs)]
        runs = runs[config_key(runs).isin(singular_configs)]
    else:
        scope = "all configurations (no full-covariance run turned singular)"
    if dtg.empty:
        return Claim(2, statement, rule, INCONCLUSIVE,
                     "no DTG run shares a configuration with a singular full-covariance run", None, [("scope", scope)])
    dtg["success"] = dtg["ok"].astype(float)
    fulls = runs[(runs["structure"] == "full") & config_key(runs).isin(set(config_key(dtg)))]
    est_a = newcombe_difference(int(dtg["ok"].sum()), len(dtg), int(fulls["ok"].sum()), len(fulls))
    v_a, r_a = threshold_verdict(est_a, 0.0, ">")
    if fulls.empty:
        r_a = "no full-covariance run in the same configurations to contrast with"
    col = metric("heldout_loglik_per_frame")
    parts, reasons = [v_a], [f"(a) usable rate, dtg minus full: {v_a} ({r_a})"]
    evidence = [("scope", scope), counted,
                ("(a) usable fits / runs: dtg; full", f"{int(dtg['success'].sum())} / {len(dtg)}; "
                 f"{int(fulls['ok'].sum())} / {len(fulls)}"),
                ("(a) usable rate, dtg minus full (Newcombe)", format_estimate(est_a)),
                ("usable rate of the DTG alone (Wilson)", format_estimate(rate_estimate(dtg, "success"))
                 + f"; {threshold_verdict(rate_estimate(dtg, 'success'), DTG_SUCCESS_RATE, '>=')[0]} against "
                 f">= {format_number(DTG_SUCCESS_RATE)} (shown, not judged)")]
    if col not in runs or pd.to_numeric(runs[col], errors="coerce").notna().sum() == 0:
        est_b = None
        parts.append(INCONCLUSIVE)
        reasons.append("(b) no run has held-out takes (heldout_loglik_per_frame; set data.heldout_files to judge it)")
    else:
        gaps, base = baseline_gap(runs, dtg, col)
        est_b = seed_estimate(gaps, "gap", kind="real")
        v_b, r_b = threshold_verdict(est_b, 0.0, ">")
        if est_b.n == 0:
            r_b = "no usable baseline (diag, tree, pca) shares a configuration and seed with a usable DTG run"
        parts.append(v_b)
        reasons.append(f"(b) held-out log-likelihood vs the best baseline: {v_b} ({r_b})")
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
    if col in runs and (runs["structure"].isin(RIVALS) & runs["ok"]).any():
        rival, _ = baseline_gap(runs, dtg, col, RIVALS)
        evidence.append(("shown, not judged: DTG minus tree, held-out log-likelihood per frame",
                         format_estimate(seed_estimate(rival, "gap", kind="real"))))
    if metric("floor_uses") in dtg:
        usable = dtg[dtg["ok"]].copy()
        usable["floor_share"] = floor_share(usable)
        evidence.append(("shown, not judged: variance-floor share, dtg",
                         format_estimate(seed_estimate(usable, "floor_share", kind="fraction"))
                         + f"; floor uses per fit {_range(usable[metric('floor_uses')])}"))
        diag = runs[(runs["structure"] == "diag") & runs["ok"]].copy()
        if not diag.empty:
            diag["floor_share"] = floor_share(diag)
            evidence.append(("shown, not judged: variance-floor share, diag",
                             format_estimate(seed_estimate(diag, "floor_share", kind="fraction"))))
    return Claim(2, statement, rule, combine(parts), "; ".join(reasons), est_b if est_b is not None else est_a,
                 evidence, runs=sorted(dtg["run_id"]))


@dataclass
class StructureComparison:
    """Claim 3's comparison of structures per synthesis method (:func:`compare_structures`).

    Attributes
    ----------
    judged : str
        The synthesis method the verdict uses.
    methods : list of str
        Methods in the sweep (keypose, mlpg, ...).
    reference : str or None
        The structure label every other is contrasted with (``dtg`` when it has usable runs).
    quantities : list of (str, str)
        (name, column) of :data:`CLAIM3_QUANTITIES` that some run carries.
    labels : dict
        method -> structure labels with usable runs, in report order.
    values : dict
        (method, label, column) -> Estimate over seeds (usable runs).
    training : dict
        column -> Estimate of the captures' own value (every run that did not crash, all methods:
        it does not depend on the synthesis).
    vs_reference : dict
        (method, label, column) -> Estimate of label minus the reference, paired over
        configuration and seed (t-interval over seeds).
    vs_keypose : dict
        (label, column) -> Estimate of mlpg minus keypose for the same fit, paired likewise.
    unusable : dict
        method -> [(label, runs)] of the structures with runs but no usable fit (absent from the table).
    """

    judged: str
    methods: list
    reference: str | None
    quantities: list
    labels: dict
    values: dict
    training: dict
    vs_reference: dict
    vs_keypose: dict
    unusable: dict = field(default_factory=dict)

    def resolved(self, method: str | None = None) -> list:
        """(label, quantity name, Estimate) of the contrasts with the reference whose interval excludes 0."""
        method = self.judged if method is None else method
        out = []
        for lab in self.labels.get(method, []):
            for name, col in self.quantities:
                e = self.vs_reference.get((method, lab, col))
                if e is not None and e.has_interval and (e.lo > 0 or e.hi < 0):
                    out.append((lab, name, e))
        return out

    def contrasts(self, method: str | None = None) -> list:
        """Every contrast with the reference that has a value: (label, quantity name, Estimate)."""
        method = self.judged if method is None else method
        return [(lab, name, self.vs_reference[(method, lab, col)]) for lab in self.labels.get(method, [])
                for name, col in self.quantities
                if (method, lab, col) in self.vs_reference and self.vs_reference[(method, lab, col)].n]

    def summary(self, method: str | None = None) -> str:
        """One plain sentence: which differences from the reference the intervals resolve, or that none does."""
        method = self.judged if method is None else method
        head = f"between structures ({method} synthesis, each minus {self.reference}, paired over seeds)"
        if self.reference is None or not [lab for lab in self.labels.get(method, []) if lab != self.reference]:
            return f"between structures ({method} synthesis): only one structure has usable runs, nothing to compare"
        every = self.contrasts(method)
        with_interval = [c for c in every if c[2].has_interval]
        if not with_interval:
            return (f"{head}: no difference can be resolved: none of the {len(every)} contrasts has an interval "
                    "(fewer than two seeds paired)")
        found = self.resolved(method)
        if not found:
            return (f"{head}: no difference is resolved: every one of the {len(with_interval)} intervals contains 0"
                    + (f" ({len(every) - len(with_interval)} more contrasts have no interval)"
                       if len(every) > len(with_interval) else ""))
        shown = "; ".join(f"{lab} {name} {_signed(e)}" + (" (zero width: every seed gave the same difference)"
                                                          if e.lo == e.hi else "")
                          for lab, name, e in found[:8])
        more = f"; and {len(found) - 8} more" if len(found) > 8 else ""
        return f"{head}: {len(found)} of {len(with_interval)} differences resolved (interval excludes 0): {shown}{more}"


def _signed(e: Estimate) -> str:
    return ("+" if e.mean > 0 else "") + format_estimate(e)


def _with_ratios(runs: pd.DataFrame) -> pd.DataFrame:
    """``runs`` plus the per-run contact-speed ratios of :data:`CLAIM3_QUANTITIES` (synthesised over the
    captures' own median contact-foot speed; NaN where either is missing or the captures' is below
    the scale of :data:`sdtg.metrics.ratios.RATIO_SCALES` -- the walker's planted feet read 3.8e-13 cm/s,
    and a ratio to that is refused, never printed)."""
    from sdtg.metrics.ratios import ratios_to_captures

    def num(col):
        return pd.to_numeric(runs[col], errors="coerce") if col in runs else pd.Series(math.nan, index=runs.index)

    train = num(metric("median_contact_speed_cm_s_train"))
    stem = "median_contact_speed_cm_s"
    return runs.assign(contact_speed_ratio=ratios_to_captures(num(metric(f"{stem}_synth")), train, stem),
                       contact_speed_ratio_locked=ratios_to_captures(num(metric(f"{stem}_synth_locked")), train, stem))


def paired_by_config(a: pd.DataFrame, b: pd.DataFrame, column: str, with_method: bool = True) -> Estimate:
    """``column`` of runs ``a`` minus runs ``b`` matched on configuration (:func:`config_key`) and seed;
    the differences averaged per seed (the report's aggregation rule), t-interval over seeds."""
    def side(df):
        v = pd.to_numeric(df[column], errors="coerce") if column in df else pd.Series(math.nan, index=df.index)
        return pd.DataFrame({"cfg": config_key(df, with_method), "seed": df["seed"], "v": v}) \
            .dropna().groupby(["cfg", "seed"], as_index=False)["v"].mean()

    if a.empty or b.empty:
        return t_interval([])
    m = side(a).merge(side(b), on=["cfg", "seed"], suffixes=("_a", "_b"))
    d = (m["v_a"] - m["v_b"]).groupby(m["seed"]).mean().sort_index()
    return t_interval(d.to_numpy())


def compare_structures(runs: pd.DataFrame) -> StructureComparison:
    """Claim 3's table: per synthesis method and structure (usable runs), each of
    :data:`CLAIM3_QUANTITIES` with its interval over seeds; each structure minus the reference
    (the DTG), and mlpg minus keypose, paired over configuration and seed."""
    runs = _with_ratios(runs[~runs["crashed"]])
    ok = runs[runs["ok"]]
    judged = judged_method(runs)
    methods = methods_present(runs)
    quantities = [(n, c) for n, c in CLAIM3_QUANTITIES
                  if c in ok and pd.to_numeric(ok[c], errors="coerce").notna().any()]
    labels = {m: list(dict.fromkeys(ok.loc[ok["method"] == m, "label"])) for m in methods}
    judged_labels = labels.get(judged, [])
    reference = CLAIM3_REFERENCE if CLAIM3_REFERENCE in judged_labels else (judged_labels[0] if judged_labels
                                                                             else None)
    values, vs_ref, vs_key = {}, {}, {}
    for m in methods:
        for lab in labels[m]:
            g = ok[(ok["method"] == m) & (ok["label"] == lab)]
            ref = ok[(ok["method"] == m) & (ok["label"] == reference)]
            for _, col in quantities:
                values[(m, lab, col)] = seed_estimate(g, col)
                if reference is not None and lab != reference:
                    vs_ref[(m, lab, col)] = paired_by_config(g, ref, col)
    if STRUCTURED_SYNTHESIS in methods and PAPER_SYNTHESIS in methods:
        for lab in labels[STRUCTURED_SYNTHESIS]:
            a = ok[(ok["method"] == STRUCTURED_SYNTHESIS) & (ok["label"] == lab)]
            b = ok[(ok["method"] == PAPER_SYNTHESIS) & (ok["label"] == lab)]
            for _, col in quantities:
                e = paired_by_config(a, b, col, with_method=False)
                if e.n:
                    vs_key[(lab, col)] = e
    training = {col: seed_estimate(runs, tcol) for col, tcol in CLAIM3_TRAINING.items() if tcol in runs}
    unusable = {m: [(lab, int((g["label"] == lab).sum())) for lab in dict.fromkeys(g["label"]) if lab not in labels[m]]
                for m in methods for g in [runs[runs["method"] == m]]}
    return StructureComparison(judged, methods, reference, quantities, labels, values, training, vs_ref, vs_key,
                               unusable)


def claim_pca_tradeoff(data: SweepData) -> Claim:
    statement = "Too few PCA dimensions cause foot skate or penetration; too many turn singular."
    rule = ("Judged on one synthesis method, never both pooled: mlpg (the maximum-likelihood trajectory, which uses "
            "each structure's covariance) when the sweep has mlpg runs, else keypose (the paper's curve through the "
            "state means). On the pca runs of that method: (a) skate ratio or maximum penetration (synthesised) at "
            "the smallest k minus at the largest k that still fits, paired over seeds (t-interval), > 0 for skate "
            "or penetration; (b) singular rate at the largest k minus at the smallest k (Newcombe interval over "
            "runs) > 0. Supported if (a) and (b) are; refuted if either is. Needs k on both sides of where PCA "
            "turns singular (e.g. 5, 10, 20, 40). Shown beside, not judged: per method and structure skate (raw, "
            f"foot-locked), median contact-foot speed, penetration, interpolation and held-out error, each "
            f"structure minus {CLAIM3_REFERENCE} and mlpg minus keypose paired over configuration and seed "
            "(t-interval); a difference is resolved when its interval excludes 0.")
    comparison = compare_structures(data.runs)
    method = comparison.judged
    others = [m for m in comparison.methods if m != method]
    judged_note = (f"judged on the {method} synthesis ({SYNTHESIS_NOTES.get(method, 'as configured')}"
                   + (f"; the sweep also has {', '.join(others)}, shown beside" if others else
                      "; the sweep has no mlpg runs, so the covariance structure does not shape the judged motion"
                      if method != STRUCTURED_SYNTHESIS else "") + ")")
    data = one_method(data, method)
    runs = data.runs[(data.runs["structure"] == "pca") & ~data.runs["crashed"]].copy()
    ks = sorted(set(runs["k"].dropna()))
    evidence = [("synthesis judged", f"{method}: {SYNTHESIS_NOTES.get(method, 'as configured')}"
                 + (f" (also in the sweep, shown beside: {', '.join(others)})" if others else ""))]
    if len(ks) < 2:
        return Claim(3, statement, rule, INCONCLUSIVE,
                     f"{judged_note}; needs PCA runs at two or more k; the sweep has {len(ks)}; "
                     f"{comparison.summary()}", evidence=evidence, runs=sorted(runs["run_id"]),
                     method=method, comparison=comparison)
    runs["singular"] = (runs["outcome"] == "singular").astype(float)
    k_min, k_max = ks[0], ks[-1]
    fitted = [k for k in ks if runs[(runs["k"] == k)]["ok"].any()]
    k_ref = fitted[-1] if fitted else None
    parts, reasons = [], [judged_note]
    # (a) artifacts at the smallest k
    if k_ref is None or k_ref == k_min:
        parts.append(INCONCLUSIVE)
        reasons.append(f"(a) needs a k above the smallest ({k_min:g}) that still fits; the grid has "
                       f"{', '.join(f'{k:g}' for k in ks)}, and only "
                       f"{', '.join(f'{k:g}' for k in fitted) or 'none'} fit")
        est_a = None
    else:
        ok = runs[runs["ok"]]
        lo_k, hi_k = ok[ok["k"] == k_min], ok[ok["k"] == k_ref]
        sub = []
        for name, col in (("skate ratio", metric("skate_ratio_synth")),
                          ("max penetration (cm)", metric("penetration_max_cm"))):
            d = paired_difference(per_seed(lo_k, col), per_seed(hi_k, col))
            v, r = threshold_verdict(d, 0.0, ">")
            sub.append((v, d))
            evidence.append((f"(a) {name}: k={k_min:g} minus k={k_ref:g}", format_estimate(d)))
            reasons.append(f"(a) {name}: {v} ({r})")
        verdicts = [v for v, _ in sub]
        part_a = SUPPORTED if SUPPORTED in verdicts else (REFUTED if all(v == REFUTED for v in verdicts)
                                                          else INCONCLUSIVE)
        parts.append(part_a)
        est_a = sub[0][1]
    # (b) singularity at the largest k
    hi_runs, lo_runs = runs[runs["k"] == k_max], runs[runs["k"] == k_min]
    d = newcombe_difference(int(hi_runs["singular"].sum()), len(hi_runs), int(lo_runs["singular"].sum()), len(lo_runs))
    v, r = threshold_verdict(d, 0.0, ">")
    parts.append(v)
    reasons.append(f"(b) singular rate: {v} ({r})")
    evidence.append((f"(b) singular rate: k={k_max:g} minus k={k_min:g}", format_estimate(d)))
    for k in ks:
        g = runs[runs["k"] == k]
        evidence.append((f"k={k:g}: singular / runs; skate ratio synthesised (training takes)",
                         f"{int(g['singular'].sum())} / {len(g)}; "
                         + format_estimate(seed_estimate(g[g['ok']], metric('skate_ratio_synth')))
                         + f" ({format_estimate(seed_estimate(g, metric('skate_ratio_train')))})"))
    reasons.append(comparison.summary())
    return Claim(3, statement, rule, combine(parts), "; ".join(reasons), est_a if est_a is not None else d, evidence,
                 runs=sorted(runs["run_id"]), method=method, comparison=comparison)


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


def plausible_mask(runs: pd.DataFrame) -> pd.Series:
    """True for runs whose synthesis passed the plausibility checks (``implausible_thetas == 0``),
    False where some theta failed them, NA where the run predates the check."""
    v = pd.to_numeric(runs.get(metric("implausible_thetas"), pd.Series(np.nan, index=runs.index)), errors="coerce")
    return (v == 0).where(v.notna())


def claim_linear_interpolation(data: SweepData) -> Claim:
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
        return Claim(4, statement, rule, INCONCLUSIVE, "no usable run")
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
                ("runs excluded: synthesis implausible at some theta (implausible_thetas > 0)",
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
    return Claim(4, statement, rule, verdict, reason, est, evidence, runs=sorted(scored["run_id"]), method=method)


def claim_float64(data: SweepData, checks: list) -> Claim:
    """Claim 5 from :class:`reports.precision.PrecisionCheck` results (one per seed's model)."""
    statement = "Log-space float64 is as accurate as arbitrary precision."
    rule = (f"Computed at build time, not from a run: for a {checks[0].n_frames if checks else ''}-frame "
            "sequence drawn from each tracked model of the representative configuration, "
            "|float64 log-space - mpmath| / |mpmath| of the log-likelihood; a deterministic computation, so "
            f"the worst case decides: the largest over the models <= {format_number(FLOAT64_RELATIVE_ERROR)}.")
    n_nan = int((data.runs["outcome"] == "nan").sum())
    evidence = [("fits with a non-finite likelihood (outcome 'nan'), from the runs",
                 f"{n_nan} / {int((~data.runs['crashed']).sum())}")]
    if not checks:
        return Claim(5, statement, rule, INCONCLUSIVE, "no tracked model to score (no usable run with a model "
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
    return Claim(5, statement, rule, verdict, reason, est, evidence, source="computed at build time",
                 runs=sorted(c.run_id for c in checks))


def all_claims(data: SweepData, precision_checks: list) -> list[Claim]:
    """The five claims, in the paper's order."""
    return [claim_full_singular(data), claim_dtg_learns(data), claim_pca_tradeoff(data),
            claim_linear_interpolation(data), claim_float64(data, precision_checks)]


def _range(values) -> str:
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    if not a.size:
        return "-"
    lo, hi = a.min(), a.max()
    return format_number(lo) if lo == hi else f"{format_number(lo)} to {format_number(hi)}"
