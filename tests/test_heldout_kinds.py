"""Held-out takes of two kinds, logged apart, and the walker's held-out takes across theta.

The default walker holds out walks at theta = 0, .25, .5, .75, 1 (0 and 1: the training
styles with other noise, ``within_style``; the rest ``other_style``).  A model that ignores theta
-- the fitted one with its style slopes zeroed and its intercepts moved to the mean training
style, so it emits the middle style everywhere -- is indistinguishable from the fitted model on a
single walk at theta = 0.5 (the old design: identical likelihood, identical synthesis), and is
caught by the walks across theta: lower held-out likelihood, larger DTW and style errors.
"""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from experiments import pipeline
from experiments.data import load_dataset
from experiments.heldout_styles import place_heldout
from tests.test_experiments import container


@pytest.fixture(scope="module")
def walker(tmp_path_factory):
    # the expected holds 1 / (1 - a_jj): the holds by style (the default) are learned along each model's own
    # Viterbi paths, so the theta-ignoring model would time its walk differently; this compares emissions alone
    cfg = container(["experiment=paper", "structure=diag", "hmm.n_iter=10", "artifacts.bvh=false",
                     "synthesis.durations=expected"])
    data = load_dataset(cfg["data"])
    enc = pipeline._encode(cfg["features"], data)
    fit = pipeline._fit(cfg, enc, None)
    assert not fit.outcome.failed
    return cfg, data, enc, fit.model, tmp_path_factory


def heldout(model, walker_fixture, name):
    """The pipeline's held-out metrics of ``model`` and its per-take record (synthesis.json)."""
    cfg, data, enc, _, factory = walker_fixture
    art = factory.mktemp(name)
    metrics: dict = {}
    per_take = pipeline._score(model, enc, metrics)
    syn = pipeline._synthesise_grid(model, enc, data, cfg, art)
    record = pipeline._measure_synthesis(syn, model, enc, data, cfg, art, metrics)
    pipeline._synthesise_heldout(syn, model, enc, data, cfg)
    placements = place_heldout(model, enc.X_held, data)          # the run's one estimate per held-out take
    pipeline._measure_heldout(syn, model, enc, data, cfg, art, record, metrics, placements, heldout_loglik=per_take)
    record = json.loads((art / "synthesis.json").read_text())
    return metrics, {round(h["theta"][0], 3): h for h in record["heldout"]}


def ignoring_theta(model, thetas):
    """The model with every style slope zeroed, each mean fixed at its value at the mean training theta."""
    out = copy.deepcopy(model)
    centre = np.mean(thetas, axis=0)
    out.means_[..., -1] = out.means_[..., -1] + out.means_[..., :-1] @ centre
    out.means_[..., :-1] = 0.0
    return out


def test_default_walker_holds_out_walks_across_theta(walker):
    _, data, _, _, _ = walker
    assert [float(t.theta[0]) for t in data.heldout] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert [t.heldout_kind for t in data.heldout] == ["within_style"] + ["other_style"] * 3 + ["within_style"]
    p = data.run_params()
    assert (p["data.n_heldout.within_style"], p["data.n_heldout.other_style"], p["data.label"]) == (2, 3, "walker")


def test_kind_metrics_are_the_parts_of_the_plain_mean(walker):
    _, data, enc, model, _ = walker
    m, takes = heldout(model, walker, "fitted")
    frames = {k: sum(len(enc.X_held[i]) for i in data.heldout_of_kind(k)) for k in ("within_style", "other_style")}
    ll = m["heldout_loglik_per_frame"]
    parts = sum(frames[k] * m[f"heldout_loglik_per_frame/{k}"] for k in frames) / sum(frames.values())
    assert ll == pytest.approx(parts, rel=1e-12)
    # each kind's figure is its takes' own: the per-take log-likelihoods, frame-weighted
    within = [takes[t]["loglik_per_frame"] for t in (0.0, 1.0)]
    assert m["heldout_loglik_per_frame/within_style"] == pytest.approx(np.mean(within), rel=1e-12)
    for name in ("heldout_dtw_mpjpe_cm", "heldout_style_error", "heldout_style_estimate_error"):
        n_w, n_o = len(data.heldout_of_kind("within_style")), len(data.heldout_of_kind("other_style"))
        assert m[name] == pytest.approx((n_w * m[f"{name}/within_style"] + n_o * m[f"{name}/other_style"])
                                        / (n_w + n_o), rel=1e-12)
    assert set(pipeline.HELDOUT_KIND_METRICS) <= set(m)


def test_a_model_that_ignores_theta_is_caught_across_theta_not_at_the_middle(walker):
    _, data, enc, model, _ = walker
    fitted, fitted_takes = heldout(model, walker, "fitted2")
    flat, flat_takes = heldout(ignoring_theta(model, enc.thetas), walker, "flat")
    # at theta = 0.5 (the one held-out walk of the old design) the two models are the same model
    assert flat_takes[0.5]["loglik_per_frame"] == pytest.approx(fitted_takes[0.5]["loglik_per_frame"], abs=1e-6)
    assert flat_takes[0.5]["dtw_mpjpe_cm"] == pytest.approx(fitted_takes[0.5]["dtw_mpjpe_cm"], abs=1e-6)
    # across theta the fitted model explains and reproduces the walks better
    for kind in ("other_style", "within_style"):
        assert fitted[f"heldout_loglik_per_frame/{kind}"] > flat[f"heldout_loglik_per_frame/{kind}"] + 1.0
        assert fitted[f"heldout_dtw_mpjpe_cm/{kind}"] < flat[f"heldout_dtw_mpjpe_cm/{kind}"]
        assert fitted[f"heldout_style_error/{kind}"] < 0.5 * flat[f"heldout_style_error/{kind}"]
    for theta in (0.0, 0.25, 0.75, 1.0):   # away from the middle, where ignoring theta costs
        assert fitted_takes[theta]["loglik_per_frame"] > flat_takes[theta]["loglik_per_frame"]
        assert fitted_takes[theta]["dtw_mpjpe_cm"] < flat_takes[theta]["dtw_mpjpe_cm"]


@pytest.mark.slow
@pytest.mark.shared_data
def test_a_real_pair_run_through_the_framework_logs_its_pair_and_both_kinds(mocap_dir, tmp_path):
    """``experiments.run`` with ``data.select=pair`` on the shared takes: the run lands in the data
    set's experiment with the pair's label, its counts per held-out kind, and every held-out metric
    per kind, the plain figure being the takes' mean (DTW: 2 + 2 takes, so exactly the kinds' mean)."""
    import subprocess
    import sys

    from mlflow.tracking import MlflowClient

    from experiments.paths import PROJECT_ROOT

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    cmd = [sys.executable, "-m", "experiments.run", "experiment=paper", "data=bvh",
           f"data.folder={mocap_dir / 'bandai_dataset1_walk'}", "data.select=pair", "data.pair=2",
           "data.other_style_heldout=2", "structure=diag", "hmm.n_iter=3", "synthesis=mlpg_planted",
           "synthesis.thetas=[0.5]", "synthesis.n_cycles=1", "artifacts.plots=false", "artifacts.bvh=false",
           f"tracking.uri={uri}", f"tracking.artifact_location={tmp_path}/art"]
    proc = subprocess.run(cmd, cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert " failed after a successful fit" not in proc.stdout + proc.stderr     # one theta: no step lost
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("bandai_dataset1_walk")       # the data set's label, not "sdtg"
    (run,) = client.search_runs([exp.experiment_id])
    p, m = run.data.params, run.data.metrics
    assert (p["data.label"], p["data.pair_label"]) == ("bandai_dataset1_walk", "sad_002+happy_002")
    assert float(p["data.pair_span"]) == pytest.approx(0.2280, abs=1e-4)      # 15.1 cm - (-7.7 cm)
    assert (p["data.n_heldout.within_style"], p["data.n_heldout.other_style"]) == ("2", "2")
    kinds = {p[f"data.heldout.{i}.name"]: p[f"data.heldout.{i}.kind"] for i in range(4)}
    assert [n for n, k in kinds.items() if k == "within_style"] == ["dataset-1_walk_happy_001.bvh",
                                                                    "dataset-1_walk_sad_001.bvh"]
    for name in ("heldout_loglik_per_frame", "heldout_dtw_mpjpe_cm", "heldout_style_error"):
        within, other = m[f"{name}/within_style"], m[f"{name}/other_style"]
        assert min(within, other) <= m[name] <= max(within, other)
    assert m["heldout_dtw_mpjpe_cm"] == pytest.approx((m["heldout_dtw_mpjpe_cm/within_style"]
                                                       + m["heldout_dtw_mpjpe_cm/other_style"]) / 2, rel=1e-12)
