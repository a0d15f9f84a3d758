"""The report's claim rules recomputed from hand-made run tables, and its interval methods
against closed forms and published values (issue 14, items 1-8)."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from reports import motion_figures, run_figures
from reports.claims.claim_dtg_learns import claim_dtg_learns
from reports.claims.claim_float64 import FLOAT64_RELATIVE_ERROR, claim_float64
from reports.claims.claim_full_singular import claim_full_singular, effective_frames
from reports.claims.claim_linear_interpolation import claim_linear_interpolation
from reports.claims.claim_pca_tradeoff import claim_pca_tradeoff
from reports.collect import derive
from support.sweep_tables import sweep_data as _data, t_interval as _t
from reports.selection import IMPLAUSIBLE_EVIDENCE
from reports.float64_vs_mpmath import Float64Check
from reports.stats import (bootstrap_interval, format_estimate, kind_of, newcombe_difference, seed_estimate,
                           wilson_interval)
from reports.units import measure_display
from reports.verdicts import INCONCLUSIVE, NOT_MEASURABLE, REFUTED, SUPPORTED, combine

Z = stats.norm.ppf(0.975)


# -- intervals ---------------------------------------------------------------------------------------

def _wilson_by_roots(k, n, z=Z):
    """Wilson's interval as the two roots in p of (k/n - p)^2 = z^2 p (1 - p) / n (the score test)."""
    ph = k / n
    a, b, c = 1 + z * z / n, -(2 * ph + z * z / n), ph * ph
    return tuple(sorted(np.roots([a, b, c]).real))


@pytest.mark.parametrize("k,n", [(0, 10), (2, 2), (3, 7), (10, 10), (56, 70), (1, 40)])
def test_wilson_equals_the_score_test_roots(k, n):
    e = wilson_interval(k, n)
    lo, hi = _wilson_by_roots(k, n)
    assert e.mean == pytest.approx(k / n)
    assert (e.lo, e.hi) == pytest.approx((max(lo, 0.0), min(hi, 1.0)), abs=1e-12)
    assert 0.0 <= e.lo <= e.mean <= e.hi <= 1.0
    assert e.method == "wilson"


def test_wilson_known_values_and_edges():
    # 0 of 10: the upper bound is z^2 / (n + z^2) (k = 0 closed form).
    assert wilson_interval(0, 10).hi == pytest.approx(Z ** 2 / (10 + Z ** 2), rel=1e-12)
    assert wilson_interval(0, 10).lo == 0.0
    assert not wilson_interval(1, 1).has_interval
    assert wilson_interval(0, 0).n == 0
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_newcombe_matches_the_published_example():
    # Newcombe (1998), Statistics in Medicine 17:873, example (a): 56/70 - 48/80, method 10.
    e = newcombe_difference(56, 70, 48, 80)
    assert e.mean == pytest.approx(0.2)
    assert (round(e.lo, 4), round(e.hi, 4)) == (0.0524, 0.3339)
    # Its definition from the two Wilson intervals, and the range [-1, 1] for extreme rates.
    w1, w2 = wilson_interval(56, 70), wilson_interval(48, 80)
    assert e.lo == pytest.approx(0.2 - math.hypot(w1.mean - w1.lo, w2.hi - w2.mean), rel=1e-12)
    assert e.hi == pytest.approx(0.2 + math.hypot(w1.hi - w1.mean, w2.mean - w2.lo), rel=1e-12)
    full = newcombe_difference(2, 2, 0, 2)
    assert -1.0 <= full.lo < full.hi <= 1.0 and full.mean == 1.0


def test_bootstrap_of_two_values_is_their_range():
    # Resampled means of (a, b): a, (a+b)/2, b with probabilities 1/4, 1/2, 1/4, so the
    # 2.5% and 97.5% quantiles are a and b exactly.
    e = bootstrap_interval([0.2, 0.6])
    assert e.mean == pytest.approx(0.4)
    assert (e.lo, e.hi) == (0.2, 0.6)
    assert e.method == "bootstrap"


def test_bootstrap_matches_the_exact_bootstrap_distribution():
    x = np.array([0.01, 0.02, 0.5, 0.03])
    # All 4^4 equally likely resamples: the exact percentile bounds.
    means = np.array([np.mean(c) for c in itertools.product(x, repeat=len(x))])
    lo, hi = np.quantile(means, [0.025, 0.975])
    e = bootstrap_interval(x)
    span = x.max() - x.min()
    assert abs(e.lo - lo) < 0.03 * span and abs(e.hi - hi) < 0.03 * span


@pytest.mark.parametrize("values,low,high", [
    ([0.0, 0.0, 1e-3], 0.0, None),                 # a non-negative difference near 0
    ([1.0, 0.2, 4.1, 0.05], 0.0, None),            # seconds per fit, skewed
    ([0.99, 0.6, 1.0], None, 1.0),                 # R^2 near its ceiling
    ([0.0, 1.0, 1.0], 0.0, 1.0),                   # a fraction at both ends
])
def test_bootstrap_bounds_stay_in_the_valid_range(values, low, high):
    e = bootstrap_interval(values)
    t = stats.t.interval(0.95, len(values) - 1, loc=np.mean(values), scale=stats.sem(values))
    if low is not None:
        assert e.lo >= low and t[0] < low          # the t-interval would leave the range here
    if high is not None:
        assert e.hi <= high
    assert min(values) <= e.lo <= e.mean <= e.hi <= max(values)


def test_interval_kinds():
    assert kind_of("metrics.skate_ratio_synth") == "fraction"
    assert kind_of("metrics.interp_r2") == "r2"
    assert kind_of("metrics.fit_seconds") == "positive"
    assert kind_of("metrics.synth_speed/0.5") == "positive"
    assert kind_of("metrics.heldout_loglik_per_frame") == "real"
    df = pd.DataFrame({"seed": [0, 1, 2], "metrics.fit_seconds": [0.1, 0.2, 5.0], "metrics.x": [1.0, 2.0, 3.0]})
    assert seed_estimate(df, "metrics.fit_seconds").lo >= 0.1
    assert seed_estimate(df, "metrics.x").method == "t"
    rate = seed_estimate(pd.DataFrame({"seed": [0, 0, 1], "ok": [1.0, 0.0, 1.0]}), "ok", kind="rate")
    assert (rate.lo, rate.hi) == pytest.approx(_wilson_by_roots(2, 3), abs=1e-12)


def test_measure_display_and_effective_frames():
    assert measure_display("hand_height_right") == (100.0, "cm")
    assert measure_display("speed") == (1.0, "m/s")
    detail = ("full covariance block 119 dims (0, 1, 2, 3)... is singular: smallest eigenvalue -2.4e-15, "
              "condition number inf (clique; state 0, component 0, EM iteration 0, 47 effective frames)")
    assert effective_frames(detail) == 47.0
    assert effective_frames("state 1, component 0, EM iteration 3, 15.25 effective frames") == 15.25
    assert math.isnan(effective_frames("singular"))


# -- claims on hand-made run tables -----------------------------------------------------------------------

def _run(i, structure, N, M, seed, outcome, k=None, detail="", method=None, **metrics):
    failed = outcome not in ("ok", "empty-component")
    row = {"run_id": f"r{i:03d}", "status": "FAILED" if failed else "FINISHED",
           "start_time": pd.Timestamp("2026-01-01", tz="UTC") + pd.Timedelta(seconds=i),
           "params.structure.name": structure, "params.hmm.n_states": str(N), "params.hmm.n_mix": str(M),
           "params.hmm.seed": str(seed), "params.data.holdout": "null", "params.structure.block": "dim",
           "params.structure.n_components": str(k) if k is not None else None,
           "params.metrics.style_measure": "hand_height_right",
           "tags.sdtg.outcome": outcome, "tags.sdtg.config_hash": f"h{i:03d}",
           "tags.sdtg.outcome_detail": detail or outcome,
           "tags.mlflow.runName": f"{structure}{k or ''}-N{N}-M{M}-s{seed}",
           "metrics.fit_failed": float(failed), "metrics.n_features": 100.0, "metrics.n_train_frames": 400.0}
    if method is not None:
        row["params.synthesis.method"] = method
    row.update({f"metrics.{key}": v for key, v in metrics.items()})
    return row


def _claim1_rows(control_outcome):
    rows, i = [], 0
    for seed in range(3):
        rows.append(_run(i, "full", 4, 2, seed, "singular",
                         detail=f"... (clique; state 0, component 1, EM iteration 0, {15 + seed} effective frames)"))
        i += 1
        rows.append(_run(i, "dtg", 4, 2, seed, "ok")); i += 1
        rows.append(_run(i, "full", 1, 1, seed, control_outcome,
                         detail="... (clique; state 0, component 0, EM iteration 0, 157 effective frames)"))
        i += 1
    return rows


def test_claim1_contrasts_full_with_the_structured_covariances_and_reports_effective_frames():
    # few frames: 400 / 8 = 50 < D = 100; the control N = M = 1: 400 frames >= D, fits
    c = claim_full_singular(_data(_claim1_rows("ok")))
    ev = dict(c.evidence)
    ref = newcombe_difference(3, 3, 0, 3)           # (a) full 3 / 3 singular against dtg's 0 / 3
    assert c.estimate.method == "newcombe"
    assert (c.estimate.mean, c.estimate.lo, c.estimate.hi) == pytest.approx((1.0, ref.lo, ref.hi), rel=1e-12)
    assert ref.lo > 0
    assert ev["(b) singular rate, few frames minus enough frames (full)"] == format_estimate(newcombe_difference(3, 3, 0, 3))
    assert c.verdict == SUPPORTED
    assert "over 6 runs of one training set" in c.reason      # the unit of replication and its count
    key = [k for k in ev if k.startswith("effective frames")][0]
    assert ev[key].startswith("15 to 17")
    assert ev["frames per component / D: few-frame runs; control runs"] == "0.5; 4"
    # the control singular too (157 effective frames >= D): the failure is not for lack of data, and
    # (b) cannot support the claim: 3 / 3 against 3 / 3
    c = claim_full_singular(_data(_claim1_rows("singular")))
    assert c.verdict == INCONCLUSIVE and "(b) few frames minus enough frames: inconclusive" in c.reason
    one = [k for k in dict(c.evidence) if k.startswith("N = M = 1")][0]
    assert dict(c.evidence)[one].startswith("3 / 3") and "157" in dict(c.evidence)[one]
    # without control runs (b) says what is missing
    rows = [r for r in _claim1_rows("ok") if r["params.hmm.n_states"] == "4"]
    c = claim_full_singular(_data(rows))
    assert c.verdict == INCONCLUSIVE and "no control" in c.reason and "experiment=training_size" in c.reason
    # 2 of 3 singular against 0 of 3: the Newcombe lower bound of (a) falls below 0
    rows = _claim1_rows("ok")
    rows[0]["tags.sdtg.outcome"], rows[0]["metrics.fit_failed"], rows[0]["status"] = "ok", 0.0, "FINISHED"
    c = claim_full_singular(_data(rows))
    assert newcombe_difference(2, 3, 0, 3).lo < 0 and c.verdict == INCONCLUSIVE
    # the DTG singular as often as full: the failure is the data's, not the full covariance's
    for r in rows:
        if r["params.structure.name"] == "dtg":
            r["tags.sdtg.outcome"], r["metrics.fit_failed"], r["status"] = "singular", 1.0, "FAILED"
    c = claim_full_singular(_data(rows))
    ref = newcombe_difference(2, 3, 3, 3)
    assert (c.estimate.mean, c.estimate.lo, c.estimate.hi) == pytest.approx((-1 / 3, ref.lo, ref.hi), rel=1e-12)
    assert c.verdict == (REFUTED if ref.hi <= 0 else INCONCLUSIVE)


def test_claim1_reads_the_logged_training_size_and_which_test_failed():
    rows = _claim1_rows("singular")
    for r in rows:
        if r["params.structure.name"] == "full":
            few = r["params.hmm.n_states"] == "4"
            # the logged figure wins over T / (N M) / D (here deliberately different: 0.3 and 2.5)
            r["metrics.frames_per_component_per_dim"] = 0.3 if few else 2.5
            r["metrics.singular_by_rank"] = 1.0 if few else 0.0
            r["metrics.singular_by_condition"] = 0.0 if few else 1.0
            r["metrics.rank_deficiency"] = 51.0 if few else 0.0
    ev = dict(claim_full_singular(_data(rows)).evidence)
    assert ev["frames per component / D: few-frame runs; control runs"] == "0.3; 2.5"
    tests = ev["which test the singular full runs failed: few frames; control"]
    assert tests == ("3 exact rank deficiency (rank test); 0 condition number above the bound (full rank); rank "
                     "deficiency 51; 0 exact rank deficiency (rank test); 3 condition number above the bound (full "
                     "rank); rank deficiency 0")


def _control_case(many_outcomes, other_encoding=False):
    """Claim 1 on 5 judged pairs (full at 0.5 D, singular for lack of data; dtg fits) with a training-size
    control of three training sets (two full runs at 0.5 D each, and two at the sizes of ``many_outcomes``:
    {set: [(frames per component / D, outcome)]}); with ``other_encoding`` also the same axis with
    dependent dimensions dropped (fits from 2 D), which must be shown beside and never pooled."""
    rows, i = [], 0

    def full(fpd, outcome, unit, pair=True, drop="null"):
        nonlocal i
        lack, by_condition = (float(fpd < 1), float(fpd >= 1)) if outcome == "singular" else (math.nan, math.nan)
        r = _run(i, "full", 4, 2, 0, outcome, frames_per_component_per_dim=fpd, singular_for_lack_of_data=lack,
                 singular_by_condition=by_condition, singular_by_rank=1.0 - by_condition)
        r["params.features.drop_dependent"] = drop
        r["params.data.label"] = "bandai"
        if pair:
            r["params.data.pair_label"] = unit
        else:
            for j, name in enumerate(unit):
                r[f"params.data.train.{j}.name"] = name
        rows.append(r)
        i += 1

    for p in range(5):
        full(0.5, "singular", f"P{p}")
        rows.append(_run(i, "dtg", 4, 2, 0, "ok")); rows[-1]["params.data.pair_label"] = f"P{p}"; i += 1
    judged = list(rows)
    control, drop = [], ["null"] + (["0.001"] if other_encoding else [])
    for d in drop:
        for unit, sizes in many_outcomes.items():
            start = len(rows)
            takes = [f"take_{c}" for c in unit]
            for fpd, outcome in [(0.5, "singular"), (0.5, "singular")] + sizes:
                full(fpd, "ok" if d != "null" and fpd >= 1 else outcome, takes, pair=False, drop=d)
            control += rows[start:]
    return _data(judged), derive(pd.DataFrame(control))


def test_claim1_is_judged_with_its_control_and_says_whether_singularity_is_for_lack_of_data():
    # enough data stops it: per training set the few-frame rate minus the enough-frames rate is 1, 0.5, 1
    judged, control = _control_case({"abc": [(2.0, "ok"), (10.0, "ok")], "ab": [(1.5, "singular"), (3.0, "ok")],
                                     "abcd": [(2.0, "ok"), (10.0, "ok")]})
    c = claim_full_singular(judged, control)
    ev = dict(c.evidence)
    lo, hi = _t([1.0, 0.5, 1.0])
    est = ev["(b) singular rate, few frames minus enough frames (full)"]
    assert est == format_estimate(claim_full_singular(judged, control).estimate) or est.startswith("0.8333")
    assert est.startswith(f"0.8333 [{lo:.4g}, 1]") and lo > 0 and hi > 1      # clipped to a rate difference
    assert c.verdict == SUPPORTED and "over 3 training sets" in c.reason       # the control's units, counted
    assert ev["singular / runs, full with frames per component >= D (the control)"].startswith("1 / 6")
    assert ev["singular for lack of data: few frames; at least D frames per component"] == (
        "11 of 11 for lack of data; 0 by the condition bound (full rank); 0 rank-deficient with enough effective "
        "frames; 0 of 1 for lack of data; 1 by the condition bound (full rank); 0 rank-deficient with enough "
        "effective frames")
    # singular up to 1.5 D, every fit from 2 D up: 5 of the 5 + 12 pooled runs lie at or above it
    assert ev["where enough data stops it (as encoded)"] == (
        "every full run fits from 2 D frames per component (5 of 17 runs, up to 10 D); singular up to 1.5 D")
    assert "5 in the sweep, 12 from its control" in ev["full runs judged: encoding; from the sweep, from the control"]


def test_claim1_refuted_when_enough_data_does_not_stop_it_and_other_encodings_stay_apart():
    # as encoded every size is singular by the condition bound: the features', not the data's
    sizes = [(2.0, "singular"), (10.0, "singular")]
    judged, control = _control_case({"abc": sizes, "ab": sizes, "abcd": sizes}, other_encoding=True)
    c = claim_full_singular(judged, control)
    ev = dict(c.evidence)
    assert c.verdict == REFUTED and "(b) few frames minus enough frames: refuted" in c.reason
    assert ev["(b) singular rate, few frames minus enough frames (full)"].startswith("0 [0, 0]")
    # the dropped-dependent runs (fitting from 2 D) are not pooled: 6 of 6 enough-frames runs singular
    assert ev["singular / runs, full with frames per component >= D (the control)"].startswith("6 / 6")
    assert ev["where enough data stops it (as encoded)"] == "never: singular up to 10 D, the largest size run (17 runs)"
    assert ev["where enough data stops it (dropped: dependent std < 0.001; shown, not pooled)"] == (
        "every full run fits from 2 D frames per component (6 of 12 runs, up to 10 D); singular up to 0.5 D")
    assert "0 of 6 for lack of data; 6 by the condition bound" in c.reason
    # without the control, (b) names what is missing
    c = claim_full_singular(judged)
    assert c.verdict == INCONCLUSIVE and "no control" in c.reason


def _claim2_rows(dtg_ll, diag_ll, pca_ll, tree_ll=None, dtg_floor=10.0, diag_floor=10.0):
    rows, i = [], 0
    for seed in range(3):
        rows.append(_run(i, "full", 4, 2, seed, "singular")); i += 1
        rows.append(_run(i, "dtg", 4, 2, seed, "ok", heldout_loglik_per_frame=dtg_ll[seed], n_iter=9.0,
                         floor_uses=dtg_floor)); i += 1
        rows.append(_run(i, "diag", 4, 2, seed, "ok", heldout_loglik_per_frame=diag_ll[seed], n_iter=9.0,
                         floor_uses=diag_floor)); i += 1
        rows.append(_run(i, "pca", 4, 2, seed, "ok", k=10, heldout_loglik_per_frame=pca_ll[seed], n_iter=9.0)); i += 1
        rows.append(_run(i, "pca", 4, 2, seed, "singular", k=40)); i += 1
        if tree_ll is not None:
            rows.append(_run(i, "tree", 4, 2, seed, "ok", heldout_loglik_per_frame=tree_ll[seed])); i += 1
    return rows


def test_claim2_refuted_when_the_dtg_loses_held_out_likelihood_to_a_baseline():
    # The real-data case: the DTG fits every time but has the worst held-out likelihood.
    dtg, diag, pca = [-2400.0, -2300.0, -2500.0], [-420.0, -430.0, -410.0], [-150.0, -160.0, -140.0]
    c = claim_dtg_learns(_data(_claim2_rows(dtg, diag, pca)))
    gap = np.array(dtg) - np.maximum(diag, pca)
    assert c.estimate.mean == pytest.approx(gap.mean())
    assert (c.estimate.lo, c.estimate.hi) == pytest.approx(_t(gap), rel=1e-12)
    assert c.verdict == REFUTED
    assert "pca10 (3)" in dict(c.evidence)["(b) best baseline per DTG run"]


def test_claim2_supported_when_it_fits_where_full_fails_and_beats_diag_and_pca():
    dtg, diag, pca, tree = [300.0, 310.0, 305.0], [100.0, 90.0, 95.0], [50.0, 40.0, 45.0], [320.0, 330.0, 325.0]
    c = claim_dtg_learns(_data(_claim2_rows(dtg, diag, pca, tree)))
    assert newcombe_difference(3, 3, 0, 3).lo > 0          # (a) 3 / 3 usable against full's 0 / 3
    assert c.verdict == SUPPORTED
    ev = dict(c.evidence)
    # the tree is a rival shown beside, not a baseline that decides: DTG - tree = -20 every seed
    assert ev["shown, not judged: DTG minus tree, held-out log-likelihood per frame"].startswith("-20")
    # floor share floor_uses / ((n_iter + 1) N M D) = 10 / (10 * 4 * 2 * 100)
    assert ev["shown, not judged: variance-floor share, dtg"].startswith("0.00125")


def test_claim2_without_held_out_takes_is_not_decided_by_the_fit_finishing():
    rows = [r for r in _claim2_rows([1.0] * 3, [0.0] * 3, [0.0] * 3)]
    for r in rows:
        r.pop("metrics.heldout_loglik_per_frame", None)
    c = claim_dtg_learns(_data(rows))
    # (a) supported, (b) not measurable: the claim stays undecided, and says why
    assert c.verdict == INCONCLUSIVE
    assert "(b) not measurable: heldout_loglik_per_frame is undefined in every one of the" in c.reason


def _grid_runs(ks_ok, ks_singular, skate, method="mlpg"):
    rows, i = [], 0
    for seed in range(3):
        for k in ks_ok:
            rows.append(_run(i, "pca", 4, 2, seed, "ok", k=k, skate_ratio_synth=skate[k][seed], method=method,
                             penetration_max_cm=0.0, skate_ratio_train=0.1)); i += 1
        for k in ks_singular:
            rows.append(_run(i, "pca", 4, 2, seed, "singular", k=k, skate_ratio_train=0.1, method=method)); i += 1
    return rows


def test_claim3_decided_by_the_grid_5_10_20_40():
    skate = {5: [0.6, 0.7, 0.65], 10: [0.3, 0.35, 0.3], 20: [0.2, 0.25, 0.22]}
    c = claim_pca_tradeoff(_data(_grid_runs((5, 10, 20), (40,), skate)))
    d = np.array(skate[5]) - np.array(skate[20])       # smallest k minus the largest that fits
    assert c.estimate.mean == pytest.approx(d.mean())
    assert (c.estimate.lo, c.estimate.hi) == pytest.approx(_t(d), rel=1e-12)
    b = newcombe_difference(3, 3, 0, 3)
    assert b.lo > 0
    assert c.verdict == SUPPORTED
    ev = dict(c.evidence)
    assert ev["(b) singular rate: k=40 minus k=5"] == format_estimate(b)
    assert any("training takes" in k for k in ev)
    # penetration is 0 in every run: not measurable, and the skate alone decides (a)
    assert "(a) max penetration (cm): not measurable (max penetration (cm) is 0 in every one of the 6 runs" in c.reason
    assert "over 3 EM seeds of one training set" in c.reason and "measures the optimiser, not the data" in c.reason


def test_claim3_with_every_artefact_zero_is_not_measurable():
    # skate and penetration 0 in every run (the walker's planted feet): (a) cannot be measured, and
    # (b) alone cannot support the claim
    zero = {5: [0.0] * 3, 10: [0.0] * 3, 20: [0.0] * 3}
    c = claim_pca_tradeoff(_data(_grid_runs((5, 10, 20), (40,), zero)))
    assert "(a) skate ratio: not measurable (skate ratio is 0 in every one of the 6 runs" in c.reason
    assert c.verdict == INCONCLUSIVE
    assert combine([NOT_MEASURABLE, NOT_MEASURABLE]) == NOT_MEASURABLE
    assert combine([NOT_MEASURABLE, SUPPORTED]) == INCONCLUSIVE and combine([NOT_MEASURABLE, REFUTED]) == REFUTED


def test_claim3_with_only_5_and_40_says_the_grid_cannot_decide():
    c = claim_pca_tradeoff(_data(_grid_runs((5,), (40,), {5: [0.6, 0.7, 0.65]})))
    assert c.verdict == INCONCLUSIVE
    assert "needs a k above the smallest (5)" in c.reason and "5, 40" in c.reason


# -- claim 3 judged on the synthesis that uses the structure (issue 12 item 4) ----------------------------

def _method_rows(skate, method, start=0, penetration=None, k_singular=(40,), **extra):
    """Runs of one synthesis method: ``skate[label][seed]`` for usable structures (``dtg``, ``diag``,
    ``pca5`` ...), plus PCA at ``k_singular`` singular on every seed."""
    rows, i = [], start
    for seed in range(3):
        for lab, values in skate.items():
            k = int(lab[3:]) if lab.startswith("pca") else None
            metrics = {"skate_ratio_synth": values[seed], "skate_ratio_train": 0.0,
                       "penetration_max_cm": (penetration or {}).get(lab, [0.0] * 3)[seed],
                       **{key: v[lab][seed] for key, v in extra.items() if lab in v}}
            rows.append(_run(i, "pca" if k else lab, 4, 2, seed, "ok", k=k, method=method, **metrics)); i += 1
        for k in k_singular:
            rows.append(_run(i, "pca", 4, 2, seed, "singular", k=k, method=method, skate_ratio_train=0.0)); i += 1
    return rows


MLPG_SKATE = {"dtg": [0.10, 0.12, 0.11], "pca5": [0.40, 0.45, 0.43], "pca20": [0.15, 0.13, 0.16]}
# keypose alone would refute (a): its skate is lower at k = 5 than at k = 20 on every seed
KEYPOSE_SKATE = {"dtg": [0.30, 0.31, 0.29], "pca5": [0.20, 0.22, 0.21], "pca20": [0.35, 0.36, 0.34]}


def test_claim3_is_judged_on_mlpg_and_resolves_the_structure_that_differs():
    rows = _method_rows(MLPG_SKATE, "mlpg") + _method_rows(KEYPOSE_SKATE, "keypose", start=100)
    c = claim_pca_tradeoff(_data(rows))
    assert c.method == "mlpg" and c.reason.startswith("judged on the mlpg synthesis")
    assert "the sweep also has keypose" in c.reason
    # (a) on the mlpg runs only: skate at k = 5 minus k = 20 per seed, t-interval
    d = np.array(MLPG_SKATE["pca5"]) - np.array(MLPG_SKATE["pca20"])
    assert c.estimate.values == pytest.approx(tuple(d))
    assert (c.estimate.lo, c.estimate.hi) == pytest.approx(_t(d), rel=1e-12)
    assert c.estimate.lo > 0 and c.verdict == SUPPORTED
    # keypose alone would refute (a) (and is not judged: it is not the evidence): the verdict really comes from mlpg
    alone = claim_pca_tradeoff(_data(_method_rows(KEYPOSE_SKATE, "keypose")))
    assert "(a) skate ratio: refuted" in alone.reason and alone.verdict == INCONCLUSIVE
    # limb penetration reads 0 on every run: not measurable, it cannot refute; a measure not logged is left out
    assert "(a) max penetration (cm): not measurable (max penetration (cm) is 0 in every one of the 6 runs" in alone.reason
    assert dict(alone.evidence)["(a) deepest ankle under the floor (cm): k=5 minus k=20"] == "not logged by these runs"
    # on the ML trajectory, where both penetrations are measured and lower at k = 5 too, it is refuted
    lower = {"dtg": [1.0, 1.1, 1.2], "pca5": [0.5, 0.6, 0.4], "pca20": [1.5, 1.4, 1.6]}
    low = claim_pca_tradeoff(_data(_method_rows(KEYPOSE_SKATE, "mlpg", penetration=lower,
                                                floor_penetration_depth_cm=lower)))
    assert low.verdict == REFUTED
    assert dict(low.evidence)["(a) deepest ankle under the floor (cm): k=5 minus k=20"] == \
        format_estimate(t_interval_of(np.array(lower["pca5"]) - np.array(lower["pca20"])))
    # feet sinking deeper at k = 5 than at k = 20 on every seed support (a) on their own
    deeper = {"dtg": [1.0, 1.1, 1.2], "pca5": [4.0, 4.5, 3.8], "pca20": [1.5, 1.4, 1.6]}
    sinks = claim_pca_tradeoff(_data(_method_rows(KEYPOSE_SKATE, "mlpg", floor_penetration_depth_cm=deeper)))
    assert sinks.verdict == SUPPORTED and "(a) deepest ankle under the floor (cm): supported" in sinks.reason
    cmp = c.comparison
    assert cmp.methods == ["keypose", "mlpg"] and cmp.reference == "dtg"
    # pca5 - dtg on the mlpg runs: [.30, .33, .32], resolved; pca20 - dtg: [.05, .01, .05], straddles 0
    col = "metrics.skate_ratio_synth"
    d5 = np.array(MLPG_SKATE["pca5"]) - np.array(MLPG_SKATE["dtg"])
    e5 = cmp.vs_reference[("mlpg", "pca5", col)]
    assert e5.values == pytest.approx(tuple(d5)) and (e5.lo, e5.hi) == pytest.approx(_t(d5), rel=1e-12)
    d20 = np.array(MLPG_SKATE["pca20"]) - np.array(MLPG_SKATE["dtg"])
    assert _t(d20)[0] < 0 < _t(d20)[1]
    assert [(lab, name) for lab, name, _ in cmp.resolved()] == [("pca5", "skate ratio, raw")]
    # penetration is 0 in all 18 usable runs: not measurable, so only the 2 skate contrasts count
    assert "1 of 2 differences resolved" in c.reason
    assert [n for n, _ in cmp.unmeasurable] == ["max penetration cm"]
    assert f"pca5 skate ratio, raw +{format_estimate(e5)}" in c.reason and format_estimate(e5).startswith("0.3167 [")
    # per method and structure, never pooled: mlpg dtg is the mean of mlpg's values only
    assert cmp.values[("mlpg", "dtg", col)].mean == pytest.approx(np.mean(MLPG_SKATE["dtg"]))
    assert cmp.values[("keypose", "dtg", col)].mean == pytest.approx(np.mean(KEYPOSE_SKATE["dtg"]))
    # mlpg minus keypose for the same fit (configuration and seed)
    kd = np.array(MLPG_SKATE["dtg"]) - np.array(KEYPOSE_SKATE["dtg"])
    assert cmp.vs_keypose[("dtg", col)].values == pytest.approx(tuple(kd))


def test_claim3_says_plainly_when_no_structure_difference_is_resolved():
    skate = {"dtg": [0.1, 0.3, 0.2], "diag": [0.3, 0.1, 0.25], "pca5": [0.4, 0.2, 0.1], "pca20": [0.2, 0.3, 0.3]}
    c = claim_pca_tradeoff(_data(_method_rows(skate, "mlpg")))
    assert c.method == "mlpg"
    for lab in ("diag", "pca5", "pca20"):
        d = np.array(skate[lab]) - np.array(skate["dtg"])
        lo, hi = _t(d)
        assert lo < 0 < hi
        e = c.comparison.vs_reference[("mlpg", lab, "metrics.skate_ratio_synth")]
        assert (e.lo, e.hi) == pytest.approx((lo, hi), rel=1e-12)
    assert c.comparison.resolved() == []
    # 3 structures x skate contrasts with dtg; penetration is 0 everywhere: not measurable, no contrast
    assert "no difference is resolved: every one of the 3 intervals contains 0" in c.reason
    assert "not measurable, left out of the comparison: max penetration cm is 0 in every one of the" in c.reason


def test_claim3_on_a_keypose_only_sweep_says_so():
    # runs that predate synthesis.method are keypose (the paper's synthesis): not the evidence the
    # claim is about, so (a) stays inconclusive though its numbers would support it
    c = claim_pca_tradeoff(_data(_method_rows(MLPG_SKATE, None)))
    assert c.method == "keypose" and c.comparison.methods == ["keypose"]
    assert c.reason.startswith("judged on the keypose synthesis")
    assert "the sweep has no mlpg runs" in c.reason
    assert "(a) skate ratio: supported" in c.reason and "(a) taken as inconclusive, not supported" in c.reason
    assert c.verdict == INCONCLUSIVE and c.comparison.vs_keypose == {}
    assert [(lab, name) for lab, name, _ in c.comparison.resolved()] == [("pca5", "skate ratio, raw")]


def test_claim3_table_marks_resolved_contrasts_and_the_contact_speed_ratio():
    from reports.claims.claim_pca_tradeoff import structure_comparison_blocks
    from reports.document import Table

    speed = {"dtg": [10.0, 12.0, 11.0], "pca5": [30.0, 33.0, 31.0], "pca20": [12.0, 10.0, 12.0]}
    train = {lab: [5.0, 5.0, 5.0] for lab in speed}
    rows = _method_rows(MLPG_SKATE, "mlpg", median_contact_speed_cm_s_synth=speed,
                        median_contact_speed_cm_s_train=train) + _method_rows(KEYPOSE_SKATE, "keypose", start=100)
    c = claim_pca_tradeoff(_data(rows))
    cmp = c.comparison
    ratio = cmp.values[("mlpg", "pca5", "contact_speed_ratio")]
    assert ratio.values == pytest.approx((6.0, 6.6, 6.2))            # synthesised / captures' 5 cm/s
    tables = {b.id: b for b in structure_comparison_blocks(cmp) if isinstance(b, Table)}
    main = tables["claim-3-table"]
    assert [(r[0].text, r[1].text) for r in main.rows] == [
        ("mlpg", "dtg"), ("mlpg", "pca5"), ("mlpg", "pca20"), ("keypose", "dtg"), ("keypose", "pca5"),
        ("keypose", "pca20"), ("captures", "training takes")]
    assert "no row, per synthesis method: pca40 (0 of 3 runs usable)" in main.note     # singular on every seed
    vs = tables["claim-3-vs-dtg"]
    head = vs.header.index("skate ratio, raw")
    cells = {(r[0].text, r[1].text): r[head].text for r in vs.rows}
    assert cells[("mlpg", "pca5 minus dtg")].endswith("(resolved)")
    assert not cells[("mlpg", "pca20 minus dtg")].endswith("(resolved)")
    assert "mlpg-vs-keypose" in "".join(tables)


def test_claim3_leaves_implausible_synthesis_out_of_its_contrast_and_counts_it():
    """pca5's synthesis on seed 2 is implausible (it sinks, say: implausible_thetas 3): claim 3 (a) pairs
    the two plausible seeds only, and the reason and the evidence say 1 of the usable pca runs was
    excluded; with every seed's pca5 implausible (a) has nothing to pair and is inconclusive."""
    bad = {"pca5": [0.0, 0.0, 3.0], "pca20": [0.0, 0.0, 0.0], "dtg": [0.0, 0.0, 0.0]}
    c = claim_pca_tradeoff(_data(_method_rows(MLPG_SKATE, "mlpg", implausible_thetas=bad)))
    ev = dict(c.evidence)
    assert ev[IMPLAUSIBLE_EVIDENCE] == "1 of 6 usable pca runs"
    assert "(a) 1 of 6 usable pca runs excluded as implausible" in c.reason
    d = ev["(a) skate ratio: k=5 minus k=20"]
    assert d == format_estimate(t_interval_of([0.40 - 0.15, 0.45 - 0.13]))       # seeds 0 and 1 paired
    every = {**bad, "pca5": [1.0, 2.0, 3.0]}
    c = claim_pca_tradeoff(_data(_method_rows(MLPG_SKATE, "mlpg", implausible_thetas=every)))
    assert dict(c.evidence)[IMPLAUSIBLE_EVIDENCE] == "3 of 6 usable pca runs"
    assert c.verdict == INCONCLUSIVE


def t_interval_of(values):
    from reports.stats import t_interval

    return t_interval(np.asarray(values, dtype=float))


def test_the_contact_speed_ratio_to_feet_that_never_move_is_refused():
    """The walker's planted feet never move: its captures' median contact-foot speed is 3.8e-13 cm/s
    (round-off) and a synthesis sliding at 2-3 cm/s divided by it printed 2e13-1.7e14 in the table and
    the figure.  Below the scale of sdtg.metrics.ratios (0.1 cm/s) the ratio is refused: no value, and
    the table's note says why; a real capture's 5 cm/s still gives its ratio."""
    from reports.claims.claim_pca_tradeoff import structure_comparison_blocks
    from reports.document import Table

    speed = {"dtg": [2.0, 3.0, 2.5], "pca5": [6.0, 6.5, 6.2]}
    train = {"dtg": [3.8e-13] * 3, "pca5": [5.0] * 3}
    rows = _method_rows({lab: MLPG_SKATE[lab] for lab in speed}, "mlpg",
                        median_contact_speed_cm_s_synth=speed, median_contact_speed_cm_s_train=train)
    cmp = claim_pca_tradeoff(_data(rows)).comparison
    assert cmp.values[("mlpg", "dtg", "contact_speed_ratio")].n == 0
    assert np.isnan(cmp.values[("mlpg", "dtg", "contact_speed_ratio")].mean)
    assert cmp.values[("mlpg", "pca5", "contact_speed_ratio")].mean == pytest.approx(6.233 / 5.0, rel=1e-3)
    table = {b.id: b for b in structure_comparison_blocks(cmp) if isinstance(b, Table)}["claim-3-table"]
    assert "refused (no value) where the takes' is below 0.1 cm/s" in table.note
    cells = [c.text for r in table.rows for c in r]
    assert not any("e+1" in c for c in cells)


def test_fits_repeated_per_synthesis_method_are_counted_once_and_never_pooled():
    from reports.selection import config_key

    rows, i = [], 0
    for method in ("keypose", "mlpg"):
        for seed in range(3):
            rows.append(_run(i, "full", 4, 2, seed, "singular", method=method)); i += 1
            rows.append(_run(i, "dtg", 4, 2, seed, "ok", method=method)); i += 1
    data = _data(rows)
    keys = config_key(data.runs)
    assert keys[data.runs["method"] == "mlpg"].iloc[0] != keys[data.runs["method"] == "keypose"].iloc[0]
    c = claim_full_singular(data)
    ref = newcombe_difference(3, 3, 0, 3)          # each fit once, not 6 / 6 against 0 / 6
    assert (c.estimate.n, c.estimate.lo, c.estimate.hi) == (3, pytest.approx(ref.lo), pytest.approx(ref.hi))
    assert "synthesis.method = mlpg only" in dict(c.evidence)["runs counted"]


def test_paired_differences_match_configuration_and_seed_not_just_seed():
    from reports.claims.claim_pca_tradeoff import paired_by_config

    # two EM initialisations per seed: each pca5 run is paired with the dtg run of its own init
    rows, i, skate = [], 0, {("dtg", "kmeans"): [0.1, 0.2, 0.3], ("dtg", "phase"): [0.5, 0.5, 0.6],
                             ("pca5", "kmeans"): [0.2, 0.4, 0.5], ("pca5", "phase"): [0.5, 0.6, 0.6]}
    for (lab, init), values in skate.items():
        for seed, v in enumerate(values):
            r = _run(i, "pca" if lab == "pca5" else "dtg", 4, 2, seed, "ok", k=5 if lab == "pca5" else None,
                     method="mlpg", skate_ratio_synth=v)
            r["params.hmm.init"] = init
            rows.append(r); i += 1
    runs = _data(rows).runs
    d = paired_by_config(runs[runs["label"] == "pca5"], runs[runs["label"] == "dtg"], "metrics.skate_ratio_synth")
    # per seed: the mean over the two inits of (pca5 - dtg) within each init
    per_seed = [np.mean([skate[("pca5", g)][s] - skate[("dtg", g)][s] for g in ("kmeans", "phase")]) for s in range(3)]
    assert d.values == pytest.approx(tuple(per_seed))
    assert (d.lo, d.hi) == pytest.approx(_t(per_seed), rel=1e-12)


def _claim4_rows(errors, implausible):
    rows, i = [], 0
    for seed, (err, bad) in enumerate(zip(errors, implausible)):
        m = {"synth_target/0": 0.0, "synth_target/0.5": 0.5, "synth_target/1": 1.0,
             "synth_measure/0": 0.0, "synth_measure/0.5": 0.5 + err, "synth_measure/1": 1.0,
             "implausible_thetas": float(bad), "interp_r2": 0.9, "speed_relative_error": 0.1}
        rows.append(_run(i, "dtg", 4, 2, seed, "ok", **m)); i += 1
    return rows


def test_claim4_scores_only_plausible_synthesis_and_counts_the_rest():
    errors, implausible = [0.02, 0.03, 0.9, 0.04], [0, 0, 2, 0]
    c = claim_linear_interpolation(_data(_claim4_rows(errors, implausible)))
    kept = np.array([0.02, 0.03, 0.04])       # span 1: the relative error is the error
    assert c.estimate.values == pytest.approx(tuple(kept))
    assert c.estimate.method == "bootstrap"
    assert c.estimate.hi <= max(c.estimate.values) and c.verdict == SUPPORTED
    assert "1 of 4 runs excluded as implausible" in c.reason
    ev = dict(c.evidence)
    assert ev[IMPLAUSIBLE_EVIDENCE].startswith("1 of 4")
    assert "stomps, sinks or curves" in IMPLAUSIBLE_EVIDENCE           # the gait checks of issue 21 count
    assert "theta = 0.5: hand_height_right vs target (cm)" in ev     # hand height shown in cm
    assert ev["theta = 0.5: hand_height_right vs target (cm)"].split(" vs ")[1].startswith("50 ")
    assert any(k.startswith("forward speed") for k in ev)


def test_claim4_every_run_implausible_is_not_scored():
    c = claim_linear_interpolation(_data(_claim4_rows([0.0, 0.0], [1, 3])))
    assert c.verdict == INCONCLUSIVE and "none is scored" in c.reason


def _check(run_id, rel):
    return Float64Check(run_id, 1000, 0.5, -1.0, -1.0, rel, rel, 0.0)


def test_claim5_worst_case_decides_without_an_interval():
    data = _data([_run(0, "dtg", 4, 2, 0, "ok")])
    ok = claim_float64(data, [_check("a", 1e-15), _check("b", 5e-11)])
    assert ok.verdict == SUPPORTED and ok.estimate.mean == 5e-11 and not ok.estimate.has_interval
    bad = claim_float64(data, [_check("a", 1e-15), _check("b", 10 * FLOAT64_RELATIVE_ERROR)])
    assert bad.verdict == REFUTED       # one model over the threshold refutes, whatever the mean
    assert "worst case decides" in bad.rule


# -- figures with nothing to show ---------------------------------------------------------------------------

def test_degenerate_figures_are_omitted_with_a_reason():
    one = derive(pd.DataFrame([_run(0, "dtg", 4, 2, 0, "ok", penetration_max_cm=0.0, penetration_ratio=0.0,
                                    seconds_per_iter=0.1),
                               _run(1, "dtg", 4, 2, 1, "ok", penetration_max_cm=0.0, penetration_ratio=0.0,
                                    seconds_per_iter=0.2)]))
    assert "single cell" in run_figures.heatmap_omission(one)
    assert "penetrates" in run_figures.penetration_omission(one)
    assert "nothing to be plotted against" in run_figures.cost_omission(one)
    two = derive(pd.DataFrame([_run(0, "dtg", 4, 2, 0, "ok", penetration_max_cm=1.5, seconds_per_iter=0.1),
                               _run(1, "dtg", 8, 2, 0, "ok", penetration_max_cm=0.0, seconds_per_iter=0.3)]))
    assert run_figures.heatmap_omission(two) is None
    assert run_figures.penetration_omission(two) is None
    assert run_figures.cost_omission(two) is None


def test_foot_heights_of_the_walker_touch_their_floor():
    from sdtg.motion.walker import generate_walk

    walk = generate_walk(n_frames=120)
    feet = motion_figures.foot_heights(walk)
    for side, (t, h, contact) in feet.items():
        assert t[1] - t[0] == pytest.approx(walk.frame_time)
        assert contact.any() and not contact.all()
        # in contact the foot is within the contact height (5 cm) of its own floor
        assert np.all(h[contact] < 5.0 + 1e-9)
        assert np.quantile(h, 0.10) == pytest.approx(0.0, abs=1e-9)


def test_training_takes_table_reads_the_data_params():
    from reports.assembly import ReportBuilder
    from reports.sections.setup import training_takes_table

    rows = []
    for i, seed in enumerate((0, 1)):
        r = _run(i, "dtg", 4, 2, seed, "ok")
        r.update({"params.data.train.0.name": "walk_normal_001.bvh", "params.data.train.0.label": "normal",
                  "params.data.train.0.theta": "0.0", "params.data.train.0.measured": "-0.0463",
                  "params.data.train.1.name": "walk_musical_002.bvh", "params.data.train.1.label": "musical",
                  "params.data.train.1.theta": "1.0", "params.data.train.1.measured": "0.3312",
                  "params.data.heldout.0.name": "walk_happy_003.bvh", "params.data.train": "null"})
        rows.append(r)
    table = training_takes_table(ReportBuilder(_data(rows), "now", float64_checks=[]))
    cells = [[c.text for c in row] for row in table.rows]
    # measured hand height shown in cm (tracked in m)
    assert cells == [["0", "walk_normal_001.bvh", "normal", "0.0", "-4.63"],
                     ["1", "walk_musical_002.bvh", "musical", "1.0", "33.12"]]
    assert "walk_happy_003.bvh" in table.caption and table.header[-1] == "measured hand_height_right (cm)"


def test_plausibility_table_flags_implausible_runs_as_a_rate():
    from reports.assembly import ReportBuilder
    from reports.sections.motion import plausibility_table

    rows = _claim4_rows([0.02, 0.03, 0.9, 0.04], [0, 0, 2, 0])
    table = plausibility_table(ReportBuilder(_data(rows), "now", float64_checks=[]))
    row = {table.header[i]: c for i, c in enumerate(table.rows[0])}
    flag = row["runs with implausible synthesis"]
    ref = wilson_interval(1, 4)
    assert flag.value == pytest.approx(0.25) and flag.text == format_estimate(ref)
    assert row["implausible thetas"].value == pytest.approx(0.5)       # mean over seeds of 0, 0, 2, 0


def test_planted_feet_runs_are_a_method_of_their_own():
    """synthesis.planted_feet=true on mlpg runs is labelled mlpg+planted (never pooled with plain mlpg,
    and the judged method whenever present: the ML trajectory with planted feet, issue 20 item 5);
    keypose runs keep their label."""
    from reports.selection import judged_method, methods_present

    rows = [_run(0, "dtg", 4, 2, 0, "ok", method="mlpg"), _run(1, "dtg", 4, 2, 0, "ok", method="mlpg"),
            _run(2, "dtg", 4, 2, 0, "ok", method="keypose")]
    rows[1]["params.synthesis.planted_feet"] = "True"
    rows[2]["params.synthesis.planted_feet"] = "False"
    df = derive(pd.DataFrame(rows))
    assert df.set_index("run_id").loc[["r000", "r001", "r002"], "method"].tolist() == ["mlpg", "mlpg+planted", "keypose"]
    assert methods_present(df) == ["keypose", "mlpg", "mlpg+planted"]
    assert judged_method(df) == "mlpg+planted"
    assert judged_method(df[df.method != "mlpg+planted"]) == "mlpg"
    assert judged_method(df[df.method == "keypose"]) == "keypose"


def _gait_run(i, structure, seed, per_theta, k=None, **run_metrics):
    """A usable mlpg run with gait figures per theta: ``per_theta[theta] = {figure: value}``; the
    run's own figure is the mean over its thetas, as the pipeline logs it."""
    figures = {f"{key}/{t}": v for t, fig in per_theta.items() for key, v in fig.items()}
    keys = {key for fig in per_theta.values() for key in fig}
    means = {key: float(np.nanmean([fig.get(key, np.nan) for fig in per_theta.values()])) for key in keys}
    return _run(i, "pca" if k else structure, 4, 2, seed, "ok", k=k, method="mlpg",
                **figures, **means, **run_metrics)


GOOD_GAIT = {"heading_change_deg_per_10m": 3.0, "net_speed_relative_error": 0.05, "ankle_accel_peak_ratio": 1.2,
             "ankle_accel_p95_ratio": 1.0, "floor_penetration_share": 0.0, "swing_clearance_ratio": 0.9,
             "steps": 1.0}


def test_the_long_look_table_counts_thetas_meeting_issue_21s_targets_per_method_and_structure():
    """dtg: seed 0 curves at theta 1 (30 deg/10 m > 10), seed 1's swing-clearance ratio is refused
    (NaN: neither meets nor fails), every other (run, theta) meets every target: 5 of 6.  pca5 sinks
    (30 % of frames under the floor > 2 %) at every theta: 0 of 6, and its 2 flagged thetas per run
    show as 6 of 6.  A failed fit is left out; the training takes' heading is the last row."""
    from reports.long_look import long_look_table, theta_targets_met

    rows = []
    for seed in range(3):
        curve = {**GOOD_GAIT, "heading_change_deg_per_10m": 30.0} if seed == 0 else \
            {**GOOD_GAIT, "swing_clearance_ratio": np.nan} if seed == 1 else GOOD_GAIT
        rows.append(_gait_run(seed, "dtg", seed, {"0": GOOD_GAIT, "1": curve}, implausible_thetas=0.0,
                              heading_change_deg_per_10m_train=1.0 + seed))
        sink = {**GOOD_GAIT, "floor_penetration_share": 0.3}
        rows.append(_gait_run(10 + seed, "pca", seed, {"0": sink, "1": sink}, k=5, implausible_thetas=2.0,
                              heading_change_deg_per_10m_train=1.0 + seed))
    rows.append(_run(20, "full", 4, 2, 0, "singular", method="mlpg"))
    runs = _data(rows).runs
    assert theta_targets_met(runs[runs["label"] == "dtg"]) == (5, 6)
    assert theta_targets_met(runs[runs["label"] == "pca5"]) == (0, 6)
    table = long_look_table(runs)
    head = table.header
    by_label = {r[1].text: r for r in table.rows}
    assert set(by_label) == {"dtg", "pca5", ""}                                     # no row for the failed fit
    met = head.index("(run, theta) meeting every target")
    assert by_label["dtg"][met].text == "5 of 6 (83%)" and by_label["pca5"][met].text == "0 of 6 (0%)"
    flagged = head.index("thetas implausible")
    assert by_label["pca5"][flagged].text == "6 of 6" and by_label["dtg"][flagged].text == "0 of 6"
    heading = head.index("heading change deg/10 m")
    assert by_label["dtg"][heading].value == pytest.approx(np.mean([(3 + 30) / 2, 3.0, 3.0]))
    assert by_label[""][0].text == "the training takes" and by_label[""][heading].value == pytest.approx(2.0)
    assert by_label["dtg"][0].text == "mlpg"


def test_claim3_on_planted_mlpg_alone_says_what_it_was_judged_on():
    """A sweep of mlpg with planted feet only (experiment=gait) is judged on that method, whose
    trajectory does use the covariance: the reason must not say the sweep has no mlpg runs."""
    rows = _method_rows(MLPG_SKATE, "mlpg")
    for r in rows:
        r["params.synthesis.planted_feet"] = "True"
    c = claim_pca_tradeoff(_data(rows))
    assert c.method == "mlpg+planted"
    assert c.reason.startswith("judged on the mlpg+planted synthesis (the maximum-likelihood trajectory with the "
                               "contact feet planted")
    assert "no mlpg runs" not in c.reason
