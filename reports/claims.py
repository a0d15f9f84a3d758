"""The paper's five claims, each checked against the tracked runs by a stated rule.

Every claim reduces to one number per seed; the verdict compares the t-interval over seeds
(:mod:`reports.stats`) with a threshold fixed here, never the mean alone:

- *supported* when the whole interval lies on the claim's side of the threshold,
- *refuted* when the whole interval lies on the other side,
- *inconclusive* when it straddles the threshold, or when there is no interval (fewer than
  two seeds) or no runs that test the claim.

The claims and their numbers:

1. **Full Gaussians become singular on 120-D motion capture with few frames.**  The runs
   with ``structure = full`` whose training frames per mixture component
   (``n_train_frames / (N M)``) are fewer than the pose dimension D (``n_features``);
   per run 1 if the fit ended ``singular``, else 0.  Supported when the singular rate is
   at least :data:`SINGULAR_RATE`.
2. **The DTG learns without PCA.**  The ``dtg`` runs in the configurations (N, M, hold-out)
   where some full-covariance run turned singular (all ``dtg`` runs if none did); per run 1
   for a usable model.  Supported when the success rate is at least :data:`DTG_SUCCESS_RATE`.
3. **Too few PCA dimensions cause foot skate or penetration, too many turn singular.**
   Two paired differences over seeds on the ``pca`` runs: (a) artifacts, the synthesised
   skate ratio (or maximum penetration depth) at the smallest k minus that at the largest k
   that still fits, must be > 0 for skate *or* penetration; (b) singularity, the singular
   rate at the largest k minus that at the smallest k, must be > 0.  Supported when (a) and
   (b) are; refuted when either is refuted.
4. **Style values interpolate the motion linearly.**  The usable ``dtg`` runs (all usable
   runs if there is none); per run the mean, over the interior style values of the grid
   (0.25, 0.5, 0.75), of ``|measure - linear target|`` divided by the span of the target
   over the grid (the per-theta metrics ``synth_measure/<theta>`` and ``synth_target/<theta>``).
   Supported when it is at most :data:`INTERP_RELATIVE_ERROR`.
5. **Log-space float64 is as accurate as arbitrary precision.**  Computed when the report
   is built (:mod:`reports.precision`), not read from a run: the relative difference
   between the float64 log-space and the mpmath log-likelihood of a long sequence drawn
   from each tracked model of the representative configuration.  Supported when every
   model's difference is at most :data:`FLOAT64_RELATIVE_ERROR` (a deterministic
   computation: the worst case decides; the interval is shown).  Shown beside it, from the
   runs: how many fits ended with a non-finite likelihood (outcome ``nan``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from reports.collect import SweepData, metric, thetas_of
from reports.stats import Estimate, format_estimate, format_number, paired_difference, per_seed, \
    seed_estimate, t_interval

SUPPORTED, REFUTED, INCONCLUSIVE = "supported", "refuted", "inconclusive"
VERDICTS = (SUPPORTED, REFUTED, INCONCLUSIVE)

#: Claim 1: minimum singular rate of full Gaussians with fewer frames per component than D.
SINGULAR_RATE = 0.5
#: Claim 2: minimum rate of usable DTG fits.
DTG_SUCCESS_RATE = 0.9
#: Claim 4: largest mean |measure - linear target| at interior thetas, as a fraction of the span.
INTERP_RELATIVE_ERROR = 0.10
#: Claim 5: largest |float64 - mpmath| / |mpmath| of the log-likelihood.
FLOAT64_RELATIVE_ERROR = 1e-10
#: The paper's configuration (N states, M components), preferred for the representative runs.
PAPER_CONFIG = (4, 2)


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
    if not est.has_interval:
        return INCONCLUSIVE, f"{est.n} seed: no interval over seeds (at least 2 needed)"
    lo, hi, t = est.lo, est.hi, format_number(threshold)
    shown = f"interval [{format_number(lo)}, {format_number(hi)}] over {est.n} seeds"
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

def config_key(df: pd.DataFrame) -> pd.Series:
    """(N, M, hold-out) of each run as one string, for matching configurations across structures."""
    return df["N"].astype("Int64").astype(str) + "/" + df["M"].astype("Int64").astype(str) + "/" + \
        df["holdout"].astype(str)


def representative(data: SweepData) -> pd.DataFrame:
    """Usable runs of one configuration, one per seed, for the regenerated paper figures.

    The DTG (the paper's model) at the paper's N = 4, M = 2 if present; else the DTG
    configuration with the most seeds, nearest to N M = 8; else the same among all usable
    runs.  Returns the runs sorted by seed (empty when nothing fitted).
    """
    ok = data.ok_runs()
    ok = ok[ok["holdout"] == ""] if (ok["holdout"] == "").any() else ok
    pool = ok[ok["structure"] == "dtg"] if (ok["structure"] == "dtg").any() else ok
    if pool.empty:
        return pool
    groups = []
    for (label, n, m, hold), g in pool.groupby(["label", "N", "M", "holdout"], sort=True):
        paper = (int(n), int(m)) == PAPER_CONFIG
        groups.append((not paper, -g["seed"].nunique(), abs(n * m - 8), str(label), n, m, str(hold), g))
    best = sorted(groups, key=lambda t: t[:7])[0][-1]
    return best.sort_values(["seed", "run_id"]).drop_duplicates("seed")


# -- the claims ---------------------------------------------------------------------------------

def claim_full_singular(data: SweepData) -> Claim:
    runs = data.runs[(data.runs["structure"] == "full") & ~data.runs["crashed"]].copy()
    statement = "Full Gaussians become singular on 120-D motion capture with few frames."
    rule = (f"Runs with structure = full and fewer training frames per component (T / (N M)) than "
            f"dimensions D; singular rate (outcome 'singular') over seeds >= {format_number(SINGULAR_RATE)}.")
    if runs.empty:
        return Claim(1, statement, rule, INCONCLUSIVE, "the sweep has no full-covariance runs")
    runs["singular"] = (runs["outcome"] == "singular").astype(float)
    fpc = runs[metric("n_train_frames")] / (runs["N"] * runs["M"])
    few = runs[fpc < runs[metric("n_features")]]
    many = runs[~(fpc < runs[metric("n_features")])]
    est = seed_estimate(few, "singular")
    verdict, reason = threshold_verdict(est, SINGULAR_RATE, ">=")
    if few.empty:
        reason = "no full-covariance run has fewer frames per component than dimensions"
    D = sorted(set(runs[metric("n_features")].dropna().astype(int)))
    evidence = [
        ("pose dimension D", ", ".join(map(str, D)) or "-"),
        ("frames per component, few-frame runs", _range(fpc[few.index])),
        ("singular / runs (few frames)", f"{int(few['singular'].sum())} / {len(few)}"),
        ("singular rate with frames per component >= D", format_estimate(seed_estimate(many, "singular"))
         + f" ({int(many['singular'].sum())} / {len(many)} runs)"),
    ]
    return Claim(1, statement, rule, verdict, reason, est, evidence, runs=sorted(few["run_id"]))


def claim_dtg_learns(data: SweepData) -> Claim:
    statement = "The DTG learns without PCA."
    rule = (f"Runs with structure = dtg in the configurations (N, M, hold-out) where a full-covariance run "
            f"turned singular (all dtg runs if none did); rate of usable models over seeds "
            f">= {format_number(DTG_SUCCESS_RATE)}.")
    runs = data.runs[~data.runs["crashed"]].copy()
    dtg = runs[runs["structure"] == "dtg"].copy()
    if dtg.empty:
        return Claim(2, statement, rule, INCONCLUSIVE, "the sweep has no DTG runs")
    full = runs[(runs["structure"] == "full") & (runs["outcome"] == "singular")]
    singular_configs = set(config_key(full))
    scope = "configurations where full turned singular"
    if singular_configs:
        dtg = dtg[config_key(dtg).isin(singular_configs)]
    else:
        scope = "all configurations (no full-covariance run turned singular)"
    dtg["success"] = dtg["ok"].astype(float)
    est = seed_estimate(dtg, "success")
    verdict, reason = threshold_verdict(est, DTG_SUCCESS_RATE, ">=")
    if dtg.empty:
        reason = "no DTG run shares a configuration with a singular full-covariance run"
    pca = runs[runs["structure"] == "pca"].copy()
    if singular_configs:
        pca = pca[config_key(pca).isin(singular_configs)]
    pca["success"] = pca["ok"].astype(float)
    evidence = [
        ("scope", scope),
        ("usable DTG fits / runs", f"{int(dtg['success'].sum())} / {len(dtg)}"),
        ("DTG held-out log-likelihood per frame",
         format_estimate(seed_estimate(dtg[dtg["ok"]], metric("heldout_loglik_per_frame")))),
        ("PCA usable-fit rate, same configurations",
         format_estimate(seed_estimate(pca, "success")) if not pca.empty else "-"),
    ]
    return Claim(2, statement, rule, verdict, reason, est, evidence, runs=sorted(dtg["run_id"]))


def claim_pca_tradeoff(data: SweepData) -> Claim:
    statement = "Too few PCA dimensions cause foot skate or penetration; too many turn singular."
    rule = ("On the pca runs, paired over seeds: (a) skate ratio or maximum penetration (synthesised) at the "
            "smallest k minus at the largest k that still fits > 0, for skate or penetration; (b) singular "
            "rate at the largest k minus at the smallest k > 0. Supported if (a) and (b) are; refuted if "
            "either is refuted.")
    runs = data.runs[(data.runs["structure"] == "pca") & ~data.runs["crashed"]].copy()
    ks = sorted(set(runs["k"].dropna()))
    if len(ks) < 2:
        return Claim(3, statement, rule, INCONCLUSIVE,
                     f"needs PCA runs at two or more k; the sweep has {len(ks)}")
    runs["singular"] = (runs["outcome"] == "singular").astype(float)
    k_min, k_max = ks[0], ks[-1]
    fitted = [k for k in ks if runs[(runs["k"] == k)]["ok"].any()]
    k_ref = fitted[-1] if fitted else None
    parts, reasons, evidence = [], [], []
    # (a) artifacts at the smallest k
    if k_ref is None or k_ref == k_min:
        parts.append(INCONCLUSIVE)
        reasons.append("(a) needs a larger k than the smallest that still fits")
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
    d = paired_difference(per_seed(runs[runs["k"] == k_max], "singular"), per_seed(runs[runs["k"] == k_min], "singular"))
    v, r = threshold_verdict(d, 0.0, ">")
    parts.append(v)
    reasons.append(f"(b) singular rate: {v} ({r})")
    evidence.append((f"(b) singular rate: k={k_max:g} minus k={k_min:g}", format_estimate(d)))
    for k in ks:
        g = runs[runs["k"] == k]
        evidence.append((f"k={k:g}: singular / runs; skate ratio",
                         f"{int(g['singular'].sum())} / {len(g)}; "
                         + format_estimate(seed_estimate(g[g['ok']], metric('skate_ratio_synth')))))
    train = seed_estimate(runs, metric("skate_ratio_train"))
    evidence.append(("training motion's own skate ratio", format_estimate(train)))
    return Claim(3, statement, rule, combine(parts), "; ".join(reasons), est_a, evidence,
                 runs=sorted(runs["run_id"]))


def interior_relative_error(runs: pd.DataFrame) -> pd.Series:
    """Per run: mean over interior thetas of |measure - target| / target span (claim 4)."""
    measures = dict((round(t, 12), c) for t, c in thetas_of(runs, "synth_measure/"))
    targets = dict((round(t, 12), c) for t, c in thetas_of(runs, "synth_target/"))
    grid = sorted(set(measures) & set(targets))
    if len(grid) < 3:
        return pd.Series(np.nan, index=runs.index)
    lo, hi, interior = grid[0], grid[-1], grid[1:-1]
    span = (runs[targets[hi]] - runs[targets[lo]]).abs()
    err = sum((runs[measures[t]] - runs[targets[t]]).abs() for t in interior) / len(interior)
    return (err / span.where(span > 0)).astype(float)


def claim_linear_interpolation(data: SweepData) -> Claim:
    statement = "Style values interpolate the motion linearly (arm height at 0.25 / 0.5 / 0.75)."
    rule = ("Usable dtg runs (all usable runs if none): mean over the interior style values of "
            "|style measure of the synthesised motion - linear interpolation of the training values|, "
            f"divided by the span of that target; over seeds <= {format_number(INTERP_RELATIVE_ERROR)}.")
    ok = data.ok_runs()
    runs = ok[ok["structure"] == "dtg"].copy() if (ok["structure"] == "dtg").any() else ok.copy()
    if runs.empty:
        return Claim(4, statement, rule, INCONCLUSIVE, "no usable run")
    runs["interior_error"] = interior_relative_error(runs)
    est = seed_estimate(runs, "interior_error")
    verdict, reason = threshold_verdict(est, INTERP_RELATIVE_ERROR, "<=")
    if est.n == 0:
        reason = "the runs carry no per-theta style measures and targets (synth_measure/, synth_target/)"
    measures = dict((round(t, 12), c) for t, c in thetas_of(runs, "synth_measure/"))
    targets = dict((round(t, 12), c) for t, c in thetas_of(runs, "synth_target/"))
    evidence = [("runs", f"{len(runs)} ({', '.join(sorted(set(runs['label'])))})")]
    for t in sorted(set(measures) & set(targets))[1:-1]:
        evidence.append((f"theta = {t:g}: measure vs target",
                         f"{format_estimate(seed_estimate(runs, measures[t]))} vs "
                         f"{format_estimate(seed_estimate(runs, targets[t]))}"))
    evidence.append(("R^2 against the linear target (all thetas)",
                     format_estimate(seed_estimate(runs, metric("interp_r2")))))
    if metric("walker_style_mae") in runs:
        evidence.append(("walker: style error against the exact truth",
                         format_estimate(seed_estimate(runs, metric("walker_style_mae")))))
    return Claim(4, statement, rule, verdict, reason, est, evidence, runs=sorted(runs["run_id"]))


def claim_float64(data: SweepData, checks: list) -> Claim:
    """Claim 5 from :class:`reports.precision.PrecisionCheck` results (one per seed's model)."""
    statement = "Log-space float64 is as accurate as arbitrary precision."
    rule = (f"Computed at build time, not from a run: for a {checks[0].n_frames if checks else ''}-frame "
            "sequence drawn from each tracked model of the representative configuration, "
            "|float64 log-space - mpmath| / |mpmath| of the log-likelihood; every model "
            f"<= {format_number(FLOAT64_RELATIVE_ERROR)}.")
    n_nan = int((data.runs["outcome"] == "nan").sum())
    evidence = [("fits with a non-finite likelihood (outcome 'nan'), from the runs",
                 f"{n_nan} / {int((~data.runs['crashed']).sum())}")]
    if not checks:
        return Claim(5, statement, rule, INCONCLUSIVE, "no tracked model to score (no usable run with a model "
                     "artifact)", None, evidence, source="computed at build time")
    rel = np.array([c.rel_error for c in checks])
    est = t_interval(rel)
    worst = float(np.nanmax(rel)) if np.isfinite(rel).any() else math.nan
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
