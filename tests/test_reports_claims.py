"""Unit tests of the report's statistics, verdict rules, seed caution, build-time float64
check and Figure 7b's training-frame overlay.

References: scipy.stats (t-intervals, multivariate normal densities), hand computation on
small tables, closed forms for the underflow/overflow of the unscaled forward pass, and the
known state path of frames drawn from well-separated states.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from scipy.special import logsumexp

from reports.claims.claim_linear_interpolation import claim_linear_interpolation, interior_relative_error
from support.sweep_tables import sweep_data as _data
from reports.float64_vs_mpmath import check_float64
from reports.selection import representative
from reports.stats import Estimate, format_estimate, paired_difference, per_seed, seed_estimate, t_interval
from reports.verdicts import INCONCLUSIVE, REFUTED, SUPPORTED, combine, threshold_verdict


# -- intervals -------------------------------------------------------------------------------------

def test_t_interval_matches_scipy():
    x = np.array([0.31, 0.47, 0.12, 0.55, 0.29])
    e = t_interval(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert e.n == 5 and e.mean == pytest.approx(x.mean(), rel=1e-15)
    assert e.lo == pytest.approx(lo, rel=1e-12) and e.hi == pytest.approx(hi, rel=1e-12)
    e90 = t_interval(x, level=0.9)
    lo90, hi90 = stats.t.interval(0.9, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert (e90.lo, e90.hi) == pytest.approx((lo90, hi90), rel=1e-12)


def test_t_interval_drops_nan_and_needs_two_values():
    e = t_interval([1.0, np.nan, 3.0])
    assert e.n == 2 and e.mean == 2.0
    # two values: half-width t_{.975,1} * s / sqrt(2) with s = sqrt(2)
    assert e.hi - e.mean == pytest.approx(stats.t.ppf(0.975, 1) * math.sqrt(2) / math.sqrt(2), rel=1e-12)
    one = t_interval([4.0])
    assert one.n == 1 and one.mean == 4.0 and math.isnan(one.lo) and not one.has_interval
    assert t_interval([]).n == 0
    assert format_estimate(one) == "4 (1 seed)"
    with pytest.raises(ValueError, match="level"):
        t_interval([1, 2], level=1.5)


def test_per_seed_aggregation_is_mean_of_seed_means():
    df = pd.DataFrame({"seed": [0, 0, 1, 2, 2, 2], "v": [1.0, 3.0, 10.0, 0.0, 3.0, np.nan]})
    s = per_seed(df, "v")
    assert s.to_dict() == {0: 2.0, 1: 10.0, 2: 1.5}
    e = seed_estimate(df, "v")
    assert e.mean == pytest.approx((2.0 + 10.0 + 1.5) / 3) and e.n == 3
    d = paired_difference(pd.Series({0: 5.0, 1: 7.0, 3: 1.0}), pd.Series({0: 1.0, 1: 2.0, 2: 9.0}))
    assert d.values == (4.0, 5.0) and d.mean == 4.5


# -- verdict rules -------------------------------------------------------------------------------------

@pytest.mark.parametrize("lo,hi,side,threshold,expected", [
    (0.6, 0.9, ">=", 0.5, SUPPORTED), (0.5, 0.9, ">=", 0.5, SUPPORTED), (0.1, 0.4, ">=", 0.5, REFUTED),
    (0.3, 0.7, ">=", 0.5, INCONCLUSIVE),
    (0.0, 0.0, ">", 0.0, REFUTED), (0.01, 0.2, ">", 0.0, SUPPORTED), (-0.1, 0.2, ">", 0.0, INCONCLUSIVE),
    (0.01, 0.09, "<=", 0.1, SUPPORTED), (0.11, 0.3, "<=", 0.1, REFUTED), (0.05, 0.2, "<=", 0.1, INCONCLUSIVE),
])
def test_threshold_verdict(lo, hi, side, threshold, expected):
    verdict, reason = threshold_verdict(Estimate((lo + hi) / 2, lo, hi, 3), threshold, side)
    assert verdict == expected
    assert "3 seeds" in reason


def test_threshold_verdict_without_interval_is_inconclusive():
    assert threshold_verdict(Estimate(1.0, math.nan, math.nan, 1), 0.5, ">=")[0] == INCONCLUSIVE
    assert threshold_verdict(None, 0.5, ">=")[0] == INCONCLUSIVE
    assert combine([SUPPORTED, SUPPORTED]) == SUPPORTED
    assert combine([SUPPORTED, INCONCLUSIVE]) == INCONCLUSIVE
    assert combine([INCONCLUSIVE, REFUTED]) == REFUTED


# -- claims on a hand-made run table --------------------------------------------------------------

def _run(i, structure, N, M, seed, outcome, k=None, **metrics):
    failed = outcome not in ("ok", "empty-component")
    row = {"run_id": f"r{i:03d}", "status": "FAILED" if failed else "FINISHED",
           "start_time": pd.Timestamp("2026-01-01", tz="UTC") + pd.Timedelta(seconds=i),
           "params.structure.name": structure, "params.hmm.n_states": str(N), "params.hmm.n_mix": str(M),
           "params.hmm.seed": str(seed), "params.data.holdout": "null", "params.structure.block": "dim",
           "params.structure.n_components": str(k) if k is not None else None,
           "tags.sdtg.outcome": outcome, "tags.sdtg.config_hash": f"h{i:03d}",
           "tags.mlflow.runName": f"{structure}{k or ''}-N{N}-M{M}-s{seed}",
           "metrics.fit_failed": float(failed), "metrics.n_features": 120.0, "metrics.n_train_frames": 400.0}
    row.update({f"metrics.{key}": v for key, v in metrics.items()})
    return row


# Claims 1-3 under today's rules (Newcombe/Wilson contrasts, held-out likelihood against the
# baselines, the k grid) are recomputed from hand-made run tables in tests/test_report_rules.py.


def test_interior_relative_error_by_hand():
    cols = {f"metrics.synth_measure/{t:g}": [m] for t, m in zip((0, .25, .5, .75, 1), (0.0, 0.3, 0.5, 0.7, 1.0))}
    cols.update({f"metrics.synth_target/{t:g}": [t * 2.0] for t in (0, .25, .5, .75, 1)})
    df = pd.DataFrame(cols)
    # targets 0, .5, 1, 1.5, 2 (span 2); interior errors |.3-.5|, |.5-1|, |.7-1.5| = .2, .5, .8
    assert interior_relative_error(df).iloc[0] == pytest.approx((0.2 + 0.5 + 0.8) / 3 / 2.0)
    rows = []
    for seed in (0, 1):
        r = _run(seed, "dtg", 4, 2, seed, "ok")
        r.update({k: v[0] for k, v in cols.items()})
        rows.append(r)
    c = claim_linear_interpolation(_data(rows))
    assert c.estimate.mean == pytest.approx(0.25) and c.verdict == REFUTED     # [0.25, 0.25] > 0.1


def test_representative_prefers_the_papers_dtg_config():
    rows = [_run(0, "dtg", 2, 1, 0, "ok"), _run(1, "dtg", 4, 2, 1, "ok"), _run(2, "dtg", 4, 2, 0, "ok"),
            _run(3, "tree", 4, 2, 0, "ok"), _run(4, "dtg", 4, 2, 2, "singular")]
    rep = representative(_data(rows))
    assert list(rep["run_id"]) == ["r002", "r001"]        # DTG N=4 M=2, usable, by seed


# -- claim 5's build-time computation -----------------------------------------------------------

def _mixture_model(scale: float):
    """N=1 state, M=2 components, D=3, P=1, diagonal covariances scale**2 * diag(1, 2, 3)."""
    from sdtg.model import StyleHMM

    means = np.zeros((1, 2, 3, 2))
    means[0, 0, :, 0], means[0, 0, :, 1] = [1.0, -1.0, 0.5], [0.0, 0.0, 0.0]
    means[0, 1, :, 0], means[0, 1, :, 1] = [-0.5, 0.0, 1.0], [2.0, 1.0, -1.0]
    var = scale ** 2 * np.array([[[1.0, 2.0, 3.0], [3.0, 1.0, 2.0]]])
    return StyleHMM.from_params([1.0], [[1.0]], [[0.3, 0.7]], means, var, structure="diag"), means, var


def _reference_loglik(X, theta, means, var, weights=(0.3, 0.7)):
    om = np.array([theta, 1.0])
    comp = [np.log(w) + stats.multivariate_normal(means[0, m] @ om, np.diag(var[0, m])).logpdf(X)
            for m, w in enumerate(weights)]
    return float(np.sum(logsumexp(np.stack(comp), axis=0)))


def test_float64_check_against_scipy_and_underflow():
    model, means, var = _mixture_model(1.0)
    rng = np.random.default_rng(3)
    X = rng.normal(size=(1500, 3))
    c = check_float64(model, "r", style=0.4, X=X)
    ref = _reference_loglik(X, 0.4, means, var)
    assert ref < -745 * 1.5                      # exp(ref) is far below the smallest float64
    assert c.loglik_float64 == pytest.approx(ref, rel=1e-12)
    assert c.loglik_mpmath == pytest.approx(ref, rel=1e-12)
    assert c.rel_error < 1e-12 and c.abs_error == abs(c.loglik_float64 - c.loglik_mpmath)
    assert c.naive_likelihood == 0.0 and c.naive_failure == "underflow"


def test_float64_check_overflow_with_sharp_densities():
    model, means, var = _mixture_model(1e-3)     # densities ~ 1e8 per frame
    X, _ = model.sample(300, [0.0], random_state=1)
    c = check_float64(model, "r", style=0.0, X=X)
    ref = _reference_loglik(X, 0.0, means, var)
    assert ref > 710                              # exp(ref) overflows float64
    assert c.loglik_mpmath == pytest.approx(ref, rel=1e-12)
    assert c.naive_failure == "overflow"
    assert c.n_frames == 300 and c.style == 0.0


# -- the seed-variation caution ------------------------------------------------------------------

def test_seed_identical_counts_only_configurations_with_usable_fits():
    from reports.tables import seed_identical

    rows = [
        # full N=4 M=2: singular on both seeds, the same deterministic way -- not a seed question
        _run(0, "full", 4, 2, 0, "singular", n_iter=0.0), _run(1, "full", 4, 2, 1, "singular", n_iter=0.0),
        # dtg N=4 M=2: both seeds converge to the same fit -> counted, identical
        _run(2, "dtg", 4, 2, 0, "ok", n_iter=7.0, train_loglik_per_frame=12.5),
        _run(3, "dtg", 4, 2, 1, "ok", n_iter=7.0, train_loglik_per_frame=12.5),
        # dtg N=2 M=1: different fits -> counted, not identical
        _run(4, "dtg", 2, 1, 0, "ok", n_iter=5.0, train_loglik_per_frame=11.0),
        _run(5, "dtg", 2, 1, 1, "ok", n_iter=6.0, train_loglik_per_frame=11.2),
        # diag N=2 M=1: one usable seed only -> not a configuration with several usable seeds
        _run(6, "diag", 2, 1, 0, "ok", n_iter=4.0, train_loglik_per_frame=9.0),
        _run(7, "diag", 2, 1, 1, "singular", n_iter=2.0),
    ]
    data = _data(rows)
    assert seed_identical(data.runs) == (2, 1)      # counting failures too would give (4, 2)
    from reports.assembly import ReportBuilder
    from reports.sections.claims import claims_section

    builder = ReportBuilder(data, "Generated <time>", float64_checks=[])
    notes = [b.text for b in claims_section(builder).blocks if getattr(b, "css", None) == "note"]
    assert any(n.startswith("Caution: in 1 of 2 configurations with usable fits on several seeds") for n in notes)


# -- Figure 7b ---------------------------------------------------------------------------------------

def _two_state_frames():
    """N=2 states 20 standard deviations apart in D=3, P=1; two sequences at theta 0 and 1 whose
    true state path is known (state 0 then 1, sticky chain)."""
    from experiments.training_features import TrainingFeatures
    from sdtg.model import StyleHMM

    means = np.zeros((2, 1, 3, 2))
    means[1, 0, :, 1] = [20.0, -20.0, 10.0]            # state 2's offset
    means[:, 0, 0, 0] = 1.0                            # both states move along dim 0 with theta
    var = np.full((2, 1, 3), 1.0)
    model = StyleHMM.from_params([0.5, 0.5], [[0.9, 0.1], [0.1, 0.9]], [[1.0], [1.0]], means, var,
                                 structure="diag")
    rng = np.random.default_rng(0)
    truth, seqs = [], []
    for theta, (n0, n1) in ((0.0, (30, 20)), (1.0, (15, 35))):
        path = np.r_[np.zeros(n0, int), np.ones(n1, int)]
        seqs.append(means[path, 0] @ np.array([theta, 1.0]) + rng.normal(size=(len(path), 3)))
        truth.append(path)
    frames = TrainingFeatures(np.concatenate(seqs), np.array([50, 50]), np.array([[0.0], [1.0]]),
                              np.array(["a", "b"]), np.array(["", ""]), np.array(["knob"]))
    return model, frames, np.concatenate(truth)


def test_figure_7b_draws_each_training_frame_in_its_viterbi_state():
    import matplotlib.pyplot as plt

    from reports.motion_figures import state_density_figure, state_densities

    model, frames, truth = _two_state_frames()
    fig = state_density_figure(model, frames=frames)
    coolwarm = plt.get_cmap("coolwarm")
    theta = np.repeat([0.0, 1.0], 50)
    for j, ax in enumerate(fig.axes[:2]):
        (dots,) = ax.collections                          # the training frames, nothing else
        assert len(dots.get_offsets()) == int((truth == j).sum())       # 30+15 and 20+35
        want = coolwarm(0.05 + 0.9 * theta[truth == j])                  # coloured by their theta
        assert np.allclose(dots.get_facecolors()[:, :3], want[:, :3])
        assert ax.get_title().endswith(f"{int((truth == j).sum())} frames")
    plt.close(fig)
    # Without training features (older runs): model draws, n_samples per state and theta.
    fig = state_density_figure(model, frames=None, n_samples=50)
    drawn = sum(len(line.get_xdata()) for ax in fig.axes[:2] for line in ax.get_lines()
                if line.get_marker() == "." and line.get_linestyle() == "None")
    assert drawn == 50 * 2 * 2 and all(not ax.collections for ax in fig.axes[:2])
    plt.close(fig)
    # The seed draws only the fallback samples: with training frames it changes nothing, without
    # them it changes the dots.
    assert state_densities(model, frames=frames, seed=0) == state_densities(model, frames=frames, seed=5)
    assert state_densities(model, frames=None, n_samples=50, seed=0) != \
        state_densities(model, frames=None, n_samples=50, seed=5)
