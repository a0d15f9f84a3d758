"""Data as the unit of replication in the report's verdicts (issue 20 items 1 and 5).

Hand-made run tables with nested seeds: several training pairs (``data.pair_label``), several
EM seeds per pair, several configurations per seed.  Every interval is checked against a
Student-t interval computed here with scipy on the per-pair means of the per-seed means (not
the report's code), and the verdict's reason must name the unit and the count.  A metric zero
or undefined in every run must make its part "not measurable".
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from reports.claims.claim_dtg_learns import FLOOR_SHARE_BOUND, claim_dtg_learns
from reports.claims.claim_linear_interpolation import claim_linear_interpolation
from support.sweep_tables import sweep_data as _data, t_interval as _t
from reports.stats import rate_difference, rate_estimate, seed_estimate
from reports.verdicts import NOT_MEASURABLE, REFUTED, SUPPORTED, unmeasurable

PAIRS = ["tired_002+musical_002", "not-confident_002+proud_002", "sad_002+happy_002", "old_001+childish_002",
         "masculinity_001+angry_001"]


def _run(i, structure, seed, pair=None, N=4, k=None, outcome="ok", data_seed=None, label="bandai_dataset1_walk",
         **metrics):
    failed = outcome not in ("ok", "empty-component")
    row = {"run_id": f"r{i:04d}", "status": "FAILED" if failed else "FINISHED",
           "start_time": pd.Timestamp("2026-01-01", tz="UTC") + pd.Timedelta(seconds=i),
           "params.structure.name": structure, "params.hmm.n_states": str(N), "params.hmm.n_mix": "2",
           "params.hmm.seed": str(seed), "params.data.holdout": "null", "params.structure.block": "dim",
           "params.structure.n_components": None if k is None else str(k), "params.data.label": label,
           "params.metrics.style_measure": "hand_height_right",
           "tags.sdtg.outcome": outcome, "tags.sdtg.config_hash": f"h{i:04d}", "tags.sdtg.outcome_detail": outcome,
           "metrics.fit_failed": float(failed), "metrics.n_features": 100.0, "metrics.n_train_frames": 400.0}
    if pair is not None:
        row["params.data.pair_label"] = pair
    if data_seed is not None:
        row["params.data.seed"] = str(data_seed)
    row.update({f"metrics.{key}": v for key, v in metrics.items()})
    return row


def _nested(values: dict) -> list:
    """{(pair, seed, config): value} -> per pair, the mean over seeds of each seed's mean over configs."""
    out = []
    for p in sorted({k[0] for k in values}):
        seeds = sorted({k[1] for k in values if k[0] == p})
        out.append(np.mean([np.mean([v for k, v in values.items() if k[:2] == (p, s)]) for s in seeds]))
    return out


# -- intervals over data units -------------------------------------------------------------------------

def test_interval_is_over_pairs_with_seeds_nested_inside():
    rng = np.random.default_rng(3)
    rows, values, i = [], {}, 0
    for p, pair in enumerate(PAIRS):
        for seed in range(3 if p else 2):              # unbalanced: the first pair has two seeds
            for N in (4, 8):                           # two configurations per seed
                v = float(rng.normal(10 * p, 1.0 + p))
                values[(pair, seed, N)] = v
                rows.append(_run(i, "dtg", seed, pair, N=N, x=v)); i += 1
    runs = _data(rows).runs
    e = seed_estimate(runs, "metrics.x", kind="real")
    want = _nested(values)
    # per-unit means in unit order (sorted pair labels), not the pooled mean of the 28 runs
    assert sorted(e.values) == pytest.approx(sorted(want), rel=1e-12)
    assert e.mean == pytest.approx(np.mean(want), rel=1e-12)
    assert np.mean(want) != pytest.approx(np.mean(list(values.values())), rel=1e-6)
    assert (e.lo, e.hi) == pytest.approx(_t(want), rel=1e-12)
    assert e.n == 5 and e.unit == "pair"
    assert e.over == "5 pairs, 2-3 seeds each (each pair's seeds averaged first)"
    # a bounded quantity gets the bootstrap over the same per-pair values
    b = seed_estimate(runs.assign(**{"metrics.skate_ratio_synth": runs["metrics.x"] / 100}),
                      "metrics.skate_ratio_synth")
    assert b.method == "bootstrap" and sorted(b.values) == pytest.approx(sorted(np.array(want) / 100), rel=1e-12)


def test_one_pair_is_an_interval_over_em_seeds_that_says_it_measures_the_optimiser():
    rows = [_run(i, "dtg", seed, PAIRS[0], x=float(v)) for i, (seed, v) in enumerate([(0, 1.0), (1, 2.5), (2, 1.7)])]
    e = seed_estimate(_data(rows).runs, "metrics.x", kind="real")
    assert e.values == (1.0, 2.5, 1.7) and (e.lo, e.hi) == pytest.approx(_t([1.0, 2.5, 1.7]), rel=1e-12)
    assert e.unit == "seed"
    assert e.over == (f"3 EM seeds of one training set ({PAIRS[0]}): the seeds change EM's start, not the data, "
                      "so the interval measures the optimiser, not the data")
    # the walker: data.seed follows hmm.seed, so each seed is a new draw of the data too
    walker = [_run(i, "dtg", seed, label="walker", data_seed=seed, x=float(seed)) for i, seed in enumerate(range(3))]
    assert seed_estimate(_data(walker).runs, "metrics.x", kind="real").over == (
        "3 seeds, each a new draw of the data (data.seed follows hmm.seed) and of EM's start")


def test_rates_over_pairs_take_each_pairs_rate_first():
    # singular outcomes of full runs per pair (3 seeds): rates 1, 1, 2/3, 1/3 against dtg's 0, 0, 1/3, 0
    full = {PAIRS[0]: [1, 1, 1], PAIRS[1]: [1, 1, 1], PAIRS[2]: [1, 1, 0], PAIRS[3]: [0, 1, 0]}
    dtg = {PAIRS[0]: [0, 0, 0], PAIRS[1]: [0, 0, 0], PAIRS[2]: [0, 1, 0], PAIRS[3]: [0, 0, 0]}
    rows, i = [], 0
    for pair in full:
        for seed in range(3):
            rows.append(_run(i, "full", seed, pair, singular=float(full[pair][seed]))); i += 1
            rows.append(_run(i, "dtg", seed, pair, singular=float(dtg[pair][seed]))); i += 1
    runs = _data(rows).runs
    f, d = runs[runs["structure"] == "full"], runs[runs["structure"] == "dtg"]
    rate = rate_estimate(f, "metrics.singular")
    assert sorted(rate.values) == pytest.approx(sorted([1.0, 1.0, 2 / 3, 1 / 3]))
    assert rate.method == "bootstrap" and 1 / 3 <= rate.lo <= rate.hi <= 1.0
    assert rate.over == "4 pairs, 3 runs each (each pair's rate taken first)"
    diff = rate_difference(f, d, "metrics.singular")
    per_pair = [1.0, 1.0, 2 / 3 - 1 / 3, 1 / 3]
    lo, hi = _t(per_pair)
    assert sorted(diff.values) == pytest.approx(sorted(per_pair))
    assert (diff.lo, diff.hi) == pytest.approx((lo, min(hi, 1.0)), rel=1e-12)
    assert diff.over == "4 pairs, 6 runs each (each pair's rate taken first)"


def test_a_rate_over_one_data_unit_names_whether_its_seeds_draw_new_data():
    # one real pair: 2 of 3 singular, a Wilson interval over runs that share their data
    real = [_run(i, "full", seed, PAIRS[0], singular=float(v)) for i, (seed, v) in enumerate([(0, 1), (1, 1), (2, 0)])]
    rate = rate_estimate(_data(real).runs, "metrics.singular")
    z = stats.norm.ppf(0.975)
    centre, half = (2 + z * z / 2) / (3 + z * z), z * np.sqrt(2 * 1 / 3 + z * z / 4) / (3 + z * z)
    assert rate.mean == pytest.approx(2 / 3) and (rate.lo, rate.hi) == pytest.approx((centre - half, centre + half))
    assert rate.over == (f"3 runs of one training set ({PAIRS[0]}): runs that share their data, so the interval "
                         "measures the optimiser, not the data")
    # the walker: data.seed follows hmm.seed, so each run is a new draw of the data, and says so
    walker = [_run(i, "full", seed, label="walker", data_seed=seed, singular=float(seed > 0)) for i, seed in
              enumerate(range(3))]
    assert rate_estimate(_data(walker).runs, "metrics.singular").over == (
        "3 runs, each seed a new draw of the data (data.seed follows hmm.seed)")
    # the difference of two walker rates likewise
    other = [_run(10 + i, "dtg", seed, label="walker", data_seed=seed, singular=0.0) for i, seed in enumerate(range(3))]
    runs = _data(walker + other).runs
    diff = rate_difference(runs[runs["structure"] == "full"], runs[runs["structure"] == "dtg"], "metrics.singular")
    assert diff.mean == pytest.approx(2 / 3) and diff.over.startswith("6 runs, each seed a new draw of the data")


# -- claim 2 over pairs, on the within-style held-out takes --------------------------------------------

def _claim2_pairs(dtg_within, diag_within, other_sign=-1.0, dtg_floor=0.0):
    rows, i = [], 0
    for p, pair in enumerate(PAIRS):
        for seed in range(3):
            rows.append(_run(i, "full", seed, pair, outcome="singular")); i += 1
            w_dtg, w_diag = dtg_within[p][seed], diag_within[p][seed]
            # other styles: the opposite order, so judging on them (or pooling them in) would flip (b)
            for lab, w in (("dtg", w_dtg), ("diag", w_diag)):
                rows.append(_run(i, lab, seed, pair, n_iter=9.0, floor_uses=dtg_floor if lab == "dtg" else 0.0,
                                 **{"heldout_loglik_per_frame/within_style": w,
                                    "heldout_loglik_per_frame/other_style": other_sign * w,
                                    "heldout_loglik_per_frame": 0.5 * (w - w)})); i += 1
    return rows


def test_claim2_is_judged_over_pairs_on_within_style_takes_and_names_the_unit():
    rng = np.random.default_rng(7)
    dtg = rng.normal(60.0, 5.0, size=(5, 3))
    diag = dtg - rng.normal(8.0, 3.0, size=(5, 3))      # the DTG ahead within style on every pair
    c = claim_dtg_learns(_data(_claim2_pairs(dtg.tolist(), diag.tolist())))
    gaps = (dtg - diag).mean(axis=1)                      # per pair: the mean over its 3 seeds
    assert sorted(c.estimate.values) == pytest.approx(sorted(gaps), rel=1e-12)
    assert (c.estimate.lo, c.estimate.hi) == pytest.approx(_t(gaps), rel=1e-12)
    assert c.verdict == SUPPORTED
    assert "over 5 pairs, 3 seeds each (each pair's seeds averaged first)" in c.reason
    assert "(b) held-out log-likelihood on the within-style held-out takes" in c.reason
    ev = dict(c.evidence)
    assert ev["(b) held-out takes judged"].startswith("within-style held-out takes")
    # the other styles are shown apart, with the opposite sign, and did not decide
    other = ev["shown apart, not judged: other-style held-out takes (extrapolation in style), DTG minus best baseline"]
    assert float(other.split(" ")[0]) == pytest.approx(-gaps.mean(), rel=1e-3)
    # (a) usable rate dtg minus full, per pair 1 - 0: t over 5 zero-width differences
    assert ev["(a) usable rate, dtg minus full"].startswith("1 [1, 1] over 5 pairs, 6 runs each")
    # the DTG behind within style: refuted over the pairs
    c = claim_dtg_learns(_data(_claim2_pairs(diag.tolist(), dtg.tolist())))
    assert c.verdict == REFUTED


def test_claim2_flags_a_variance_floor_share_above_its_bound():
    dtg = np.full((5, 3), 60.0) + np.arange(3)
    diag = dtg - 5.0
    # floor share = floor_uses / ((n_iter + 1) N M D) = 3000 / (10 * 4 * 2 * 100) = 0.375 > 0.25
    c = claim_dtg_learns(_data(_claim2_pairs(dtg.tolist(), diag.tolist(), dtg_floor=3000.0)))
    assert FLOOR_SHARE_BOUND == 0.25
    assert "flag: the DTG's variance floor holds 0.375 of its variance updates, above the stated bound 0.25" in c.reason
    quiet = claim_dtg_learns(_data(_claim2_pairs(dtg.tolist(), diag.tolist(), dtg_floor=800.0)))   # 0.1
    assert "flag:" not in quiet.reason


# -- claim 4 against the walker's exact truth ----------------------------------------------------------

def test_claim4_on_the_walker_is_judged_against_the_exact_truth_and_shows_the_linear_target():
    # the walker's measure bows 0.055 of the span off the line; the model follows the walker to 0.005
    rows = []
    for seed in range(3):
        targets = {"0": 0.0, "0.25": 0.25, "0.5": 0.5, "0.75": 0.75, "1": 1.0}
        measures = {"0": 0.0, "0.25": 0.25 + 0.055, "0.5": 0.5 + 0.055, "0.75": 0.75 + 0.055, "1": 1.0}
        m = {f"synth_measure/{t}": v for t, v in measures.items()}
        m.update({f"synth_target/{t}": v for t, v in targets.items()})
        rows.append(_run(seed, "dtg", seed, label="walker", data_seed=seed, implausible_thetas=0.0,
                         walker_style_mae=0.004 + 0.001 * seed, **m))
    c = claim_linear_interpolation(_data(rows))
    assert c.estimate.values == pytest.approx((0.004, 0.005, 0.006))      # span of the target: 1
    assert c.verdict == SUPPORTED and c.reason.startswith("against the walker's exact truth")
    ev = dict(c.evidence)
    assert ev["shown beside, not judged: interior error against the linear target (fraction of span)"].startswith("0.055")
    assert "each a new draw of the data" in c.reason


# -- not measurable ------------------------------------------------------------------------------------

def test_a_metric_zero_or_undefined_in_every_run_is_not_measurable():
    runs = _data([_run(i, "dtg", i, PAIRS[i], penetration_max_cm=0.0) for i in range(3)]).runs
    assert unmeasurable(runs, "metrics.penetration_max_cm", "max penetration (cm)") == (
        "max penetration (cm) is 0 in every one of the 3 runs that carry it: no difference between models can "
        "show in it")
    runs = runs.assign(**{"metrics.penetration_max_cm": [0.0, 0.0, 0.2]})
    assert unmeasurable(runs, "metrics.penetration_max_cm") is None
    # a ratio refused in every run (the captures' figure ~0): NaN, with the runs' recorded reason
    why = ("ankle_accel_peak_m_s2: the captures' figure 3e-14 m/s^2 is below 1 m/s^2, the least a ratio is taken "
           "against: ratio refused")
    runs = runs.assign(**{"metrics.ankle_accel_peak_ratio": np.nan, "tags.sdtg.refused_ratios": why})
    assert unmeasurable(runs, "metrics.ankle_accel_peak_ratio") == (
        f"ankle_accel_peak_ratio is undefined in every one of the 3 runs: {why}")
    # an error of 0 is a result (zero_means_nothing=False), an absent metric is not
    assert unmeasurable(runs, "metrics.penetration_max_cm", zero_means_nothing=False) is None
    assert unmeasurable(runs.iloc[0:0], "metrics.x") == "no run carries x"
    assert NOT_MEASURABLE == "not measurable"
