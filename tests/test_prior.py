"""The inverse-Wishart prior on structured covariances and the choice of its strength.

Closed forms: the posterior scatter, the full structure's posterior mode against the inverse-
Wishart mode formula, the prior's log density against scipy's invwishart up to a constant, the
graph fits keeping the posterior scatter's marginal variances, the limit kappa -> inf; the fit
maximising the penalised objective over its graph; shrinkage 0 bit for bit today's fit; EM
monotone in the log posterior; the chosen kappa the argmax of independently refitted candidates.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import invwishart

from sdtg.model import StyleHMM, load_model
from sdtg.model.shrinkage_selection import (ShrinkageChoice, choose_shrinkage, fit_with_chosen_shrinkage,
                                            validation_split)
from sdtg.structure import (ChowLiuCovariance, DiagonalCovariance, DTGCovariance, FullCovariance,
                            PCACovariance)
from sdtg.structure.prior import DiagonalWishartPrior


def _frames(n=400, D=6, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(D, D)) * np.linspace(0.2, 3.0, D)
    return rng.normal(size=(n, D)) @ A + rng.normal(size=D)


def _scatter(X):
    R = X - X.mean(axis=0)
    return R.T @ R / len(R)


def test_posterior_scatter_is_the_weighted_mean_of_scatter_and_target():
    X = _frames()
    prior = DiagonalWishartPrior.pooled(X, kappa=7.0)
    assert np.allclose(prior.target, X.var(axis=0), rtol=1e-13)
    S = _scatter(X[:50])
    expected = (50 * S + 7.0 * np.diag(X.var(axis=0))) / 57.0
    assert np.allclose(prior.posterior_scatter(S, 50), expected, rtol=1e-13, atol=1e-15)
    assert prior.shrinkage_weight(50) == pytest.approx(7 / 57)


def test_full_fit_is_the_inverse_wishart_posterior_mode():
    X = _frames()
    D, n, kappa = X.shape[1], 40.0, 12.0
    learner = FullCovariance(shrinkage=kappa)
    learner.prepare(X)
    S = _scatter(X[:40])
    g = learner.fit(S, n_samples=n)
    # IW(Psi, nu) posterior after n frames: IW(Psi + n S, nu + n); its mode (Psi + nS)/(nu + n + D + 1)
    psi, nu = kappa * np.diag(X.var(axis=0)), kappa - D - 1
    mode = (psi + n * S) / (nu + n + D + 1)
    assert np.allclose(g.covariance(), mode, rtol=1e-9)


def test_log_density_is_scipy_invwishart_up_to_a_constant():
    X = _frames(D=4)
    D, kappa = 4, 30.0                                  # nu = kappa - D - 1 > D - 1: a proper IW
    prior = DiagonalWishartPrior.pooled(X, kappa)
    learner = FullCovariance()
    sigmas = [_scatter(X[:k]) for k in (60, 150, 400)]
    ours = [prior.log_density(learner.fit(s)) for s in sigmas]
    ref = [invwishart(df=kappa - D - 1, scale=kappa * np.diag(prior.target)).logpdf(s) for s in sigmas]
    assert np.allclose(np.diff(ours), np.diff(ref), rtol=1e-10)
    # (and the values differ enough that a constant function would fail)
    assert abs(ours[0] - ours[2]) > 1.0


@pytest.mark.parametrize("cls", [DiagonalCovariance, ChowLiuCovariance, DTGCovariance, FullCovariance])
def test_graph_fits_keep_the_posterior_variances_and_tend_to_the_target(cls):
    X = _frames(D=7)
    S = _scatter(X[:30])
    learner = cls(shrinkage=5.0)
    learner.prepare(X)
    g = learner.fit(S, n_samples=30)
    post = learner.posterior_scatter(S, 30)
    # a junction tree's ML fit reproduces its cliques' marginals, so every variance is S'_dd
    assert np.allclose(np.diagonal(g.covariance()), np.diagonal(post), rtol=1e-9)
    assert learner.floor_uses_ == 0                      # the prior replaces the floor
    huge = cls(shrinkage=1e12)
    huge.prepare(X)
    assert np.allclose(huge.fit(S, n_samples=30).covariance(), np.diag(X.var(axis=0)), rtol=1e-9, atol=1e-8)


def test_dtg_fit_maximises_the_penalised_objective_on_its_graph():
    X = _frames(D=8)
    S = _scatter(X[:25])
    n, kappa = 25.0, 4.0
    learner = DTGCovariance(shrinkage=kappa)
    learner.prepare(X)
    best = learner.fit(S, n_samples=n)

    def penalised(g):
        q = -0.5 * (g.logdet_ + np.sum(g.precision_ * S))
        return n * q + learner.log_prior(g)

    rng = np.random.default_rng(3)
    plain = DTGCovariance(variance_floor=0.0)
    for _ in range(20):
        E = rng.normal(size=S.shape) * 0.05
        other = plain.refit(learner.posterior_scatter(S, n) + E @ E.T, best)   # another covariance on the graph
        assert penalised(other) < penalised(best)


def test_shrinkage_zero_is_todays_fit_bit_for_bit():
    X = _frames(D=6)
    S = _scatter(X[:20])
    for cls in (DiagonalCovariance, ChowLiuCovariance, DTGCovariance):
        a, b = cls().fit(S, n_samples=20), cls(shrinkage=0.0).fit(S, n_samples=20)
        assert np.array_equal(a.precision_, b.precision_) and a.logdet_ == b.logdet_
    rng = np.random.default_rng(0)
    seqs = [np.cumsum(rng.normal(size=(80, 5)), axis=0) for _ in range(2)]
    m0 = StyleHMM(n_states=2, n_mix=1, structure="dtg", random_state=0, n_iter=5).fit(seqs, [0.0, 1.0])
    m1 = StyleHMM(n_states=2, n_mix=1, structure="dtg", random_state=0, n_iter=5,
                  structure_options={"shrinkage": 0.0}).fit(seqs, [0.0, 1.0])
    assert np.array_equal(m0.means_, m1.means_) and np.array_equal(m0.transmat_, m1.transmat_)
    assert all(np.array_equal(a.precision_, b.precision_)
               for ra, rb in zip(m0.covariances_, m1.covariances_) for a, b in zip(ra, rb))
    assert [r["log_likelihood"] for r in m0.history_] == [r["log_likelihood"] for r in m1.history_]
    assert "log_prior" not in m0.history_[-1]


def test_pca_subspace_block_gets_the_prior_too():
    X = _frames(D=6)
    learner = PCACovariance(n_components=2, shrinkage=10.0)
    learner.prepare(X)
    S = _scatter(X[:30])
    g = learner.fit(S, n_samples=30)
    U, post = learner.basis_, learner.posterior_scatter(S, 30)
    rotated = U.T @ post @ U
    assert np.allclose(g.clique_covs[0], rotated[:2, :2], rtol=1e-9)
    assert learner.residual_variance_ == pytest.approx(np.trace(rotated[2:, 2:]) / 4, rel=1e-12)


def _walks(seed=0, n=3):
    """Short periodic 'walks' in 6 dims whose amplitude grows with the style value."""
    rng = np.random.default_rng(seed)
    t = np.arange(120) / 30.0
    seqs, styles = [], []
    for k in range(n):
        s = k / max(n - 1, 1)
        base = np.stack([np.sin(2 * np.pi * t + p) for p in np.linspace(0, 2, 6)], axis=1)
        seqs.append((1 + s) * base + 0.05 * rng.normal(size=base.shape))
        styles.append(s)
    return seqs, np.array(styles)


def test_em_with_a_prior_never_lowers_the_log_posterior():
    seqs, styles = _walks()
    model = StyleHMM(n_states=3, n_mix=2, structure="dtg", random_state=1, n_iter=15, tol=-np.inf,
                     structure_options={"shrinkage": 20.0}, init="kmeans").fit(seqs, styles)
    objective = np.array([r["log_likelihood"] + r["log_prior"] for r in model.history_])
    em_step = np.array([r["empty_reseeds"] == 0 for r in model.history_[1:]])   # a re-seed is not an EM step
    assert em_step.sum() >= 12
    assert (np.diff(objective)[em_step] >= -1e-8 * (np.abs(objective[:-1][em_step]) + 360)).all()
    # the recorded log prior is the sum over the components of the learner's log density
    expected = sum(model.learner_.log_prior(g) for row in model.covariances_ for g in row)
    assert model.history_[-1]["log_prior"] == pytest.approx(expected, rel=1e-12)
    assert model.history_[-1]["delta"] == pytest.approx(objective[-1] - objective[-2], abs=1e-9)


def test_validation_split_holds_back_the_last_frames():
    seqs = [np.arange(40.0).reshape(20, 2), np.arange(24.0).reshape(12, 2)]
    fit, held = validation_split(seqs, 0.25)
    assert [len(x) for x in fit] == [15, 9] and [len(x) for x in held] == [5, 3]
    assert np.array_equal(held[0], seqs[0][15:]) and np.array_equal(fit[1], seqs[1][:9])
    with pytest.raises(ValueError, match="too short"):
        validation_split([np.zeros((3, 2))], 0.25)
    with pytest.raises(ValueError, match=r"\(0, 1\)"):
        validation_split(seqs, 1.0)


def test_chosen_shrinkage_is_the_argmax_of_the_candidates_on_the_held_back_frames():
    seqs, styles = _walks(seed=2)
    base = StyleHMM(n_states=2, n_mix=1, structure="dtg", random_state=0, n_iter=8, init="kmeans")
    grid = (0.0, 3.0, 30.0, 300.0)
    choice = choose_shrinkage(base, seqs, styles, grid=grid, validation_fraction=0.25)
    fit, held = validation_split(seqs, 0.25)
    scores = []
    for kappa in grid:   # each candidate refitted here, independently of the selection code
        m = StyleHMM(n_states=2, n_mix=1, structure="dtg", random_state=0, n_iter=8, init="kmeans",
                     structure_options={"shrinkage": kappa}).fit(fit, styles)
        scores.append(m.score(held, styles) / sum(len(x) for x in held))
    assert np.allclose(choice.validation_loglik_per_frame, scores, rtol=1e-12)
    assert choice.shrinkage == grid[int(np.argmax(scores))]
    assert len(set(np.round(scores, 6))) == len(grid)          # the candidates do differ
    assert choice.as_metrics()["shrinkage_chosen"] == choice.shrinkage
    assert base.structure_options is None                        # the given model is not touched


def test_fit_with_chosen_shrinkage_saves_and_loads_its_kappa(tmp_path):
    seqs, styles = _walks(seed=4)
    model = StyleHMM(n_states=2, n_mix=1, structure="tree", random_state=0, n_iter=6, init="kmeans")
    model, choice = fit_with_chosen_shrinkage(model, seqs, styles, grid=(1.0, 50.0))
    assert isinstance(choice, ShrinkageChoice)
    assert model.structure_options["shrinkage"] == choice.shrinkage
    model.save(tmp_path / "m")
    back = load_model(tmp_path / "m")
    assert back.structure_options["shrinkage"] == choice.shrinkage
    assert back.history_[-1]["log_prior"] == model.history_[-1]["log_prior"]
    assert back.score(seqs, styles) == model.score(seqs, styles)


def test_bad_shrinkage_values_are_refused():
    with pytest.raises(ValueError, match="shrinkage"):
        DTGCovariance(shrinkage=-1.0)
    learner = DiagonalCovariance(shrinkage=2.0)
    with pytest.raises(ValueError, match="prepare"):
        learner.fit(np.eye(3), n_samples=5)
    learner.prepare(_frames(D=3))
    with pytest.raises(ValueError, match="n_samples"):
        learner.fit(np.eye(3))
    with pytest.raises(ValueError, match="grid"):
        choose_shrinkage(StyleHMM(), *_walks(), grid=())


def test_monitor_checks_the_log_posterior_not_the_likelihood_alone():
    from sdtg.exceptions import LikelihoodDecreaseError
    from sdtg.model.convergence import ConvergenceMonitor

    mon = ConvergenceMonitor(tol=1e-3, monotone_tolerance=1e-8, n_frames=100)
    mon.report(-500.0, 0.0, log_prior=-50.0)
    rec = mon.report(-510.0, 0.0, log_prior=-30.0)     # likelihood down 10, posterior up 10: an EM step
    assert rec["delta"] == pytest.approx(10.0) and rec["log_prior"] == -30.0
    with pytest.raises(LikelihoodDecreaseError):
        mon.report(-505.0, 0.0, log_prior=-40.0)        # likelihood up 5, posterior down 5


@pytest.mark.slow
def test_pipeline_chooses_kappa_and_attributes_the_heldout_likelihood(tmp_path):
    import json

    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    import experiments  # noqa: F401  (resolvers)
    from experiments.paths import CONF_DIR
    from experiments.pipeline import FINAL_METRICS, run

    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=paper", "hmm.n_iter=4", "hmm.n_states=2",
                                           "structure.shrinkage=auto", "structure.shrinkage_grid=[0.0,30.0]",
                                           "metrics.heldout_attribution=true", "features.drop_near_constant=1e-6"])
    cfg = OmegaConf.to_container(cfg, resolve=True)
    cfg["artifacts"] = {"model": True, "bvh": False, "plots": False}
    result = run(cfg, tmp_path)
    art = result.artifact_dir
    m = result.metrics
    assert m["shrinkage_chosen"] in (0.0, 30.0) and "failed_step" not in result.tags
    record = json.loads((art / "shrinkage.json").read_text())
    scores = record["validation_loglik_per_frame"]
    assert record["chosen"] == [0.0, 30.0][int(np.argmax(scores))] == m["shrinkage_chosen"]
    dropped = json.loads((art / "features_dropped.json").read_text())
    assert dropped["n_features_kept"] == m["n_features"] < dropped["n_features_full"]
    att = json.loads((art / "heldout_attribution.json").read_text())
    group = att["groups"]["all"]
    assert group["log_likelihood_per_frame"] == pytest.approx(m["heldout_loglik_per_frame"], rel=1e-9)
    assert len(group["per_dimension"]) == len(att["feature_names"]) == m["n_features"]
    assert sum(group["per_dimension"]) == pytest.approx(group["emission_per_frame"], rel=1e-5)
    assert {"diag", "dtg", "dtg_oracle_blocks", "dtg_prior_100"} <= set(group["variants"])
    from experiments.pipeline import PER_DIMENSION_METRIC_PREFIXES, PER_THETA_PREFIXES

    listed = ("shrinkage_validation", *PER_THETA_PREFIXES, *PER_DIMENSION_METRIC_PREFIXES)
    assert set(m) - {k for k in m if k.startswith(listed)} <= set(FINAL_METRICS)
    assert m["outcome_code"] == 0          # MAP-EM climbs the log posterior, not the log-likelihood


def test_a_dimension_that_never_moves_gets_the_floor_as_its_prior_variance():
    X = _frames(D=4)
    X[:, 2] = 5.0
    learner = DTGCovariance(variance_floor=1e-4, shrinkage=6.0)
    learner.prepare(X)
    assert learner.prior_.target[2] == 1e-4
    assert np.allclose(learner.prior_.target[[0, 1, 3]], X[:, [0, 1, 3]].var(axis=0), rtol=1e-13)
    R = X - X.mean(axis=0)
    g = learner.fit(R.T @ R / len(R), n_samples=len(R))
    assert np.diagonal(g.covariance())[2] == pytest.approx(6.0 * 1e-4 / (len(R) + 6.0), rel=1e-9)


def test_map_em_is_judged_on_the_log_posterior_not_the_log_likelihood():
    """With a prior, EM climbs log-likelihood + log prior; the log-likelihood alone may fall (measured on
    the dtg_generalisation study: 32 of 45 runs with structure.shrinkage=auto were recorded
    "non-monotone" before the outcome read the posterior)."""
    from sdtg.metrics import classify_fit, em_objective

    records = [{"log_likelihood": -100.0, "log_prior": -50.0},
               {"log_likelihood": -90.0, "log_prior": -45.0},
               {"log_likelihood": -90.5, "log_prior": -44.0}]     # ll falls by 0.5, the posterior rises by 0.5
    assert em_objective(records) == [-150.0, -135.0, -134.5]
    assert classify_fit(None, em_objective(records)).status == "ok"
    assert classify_fit(None, [r["log_likelihood"] for r in records]).status == "non-monotone"
    # without a prior the objective is the log-likelihood, and a fall is still caught
    plain = [{"log_likelihood": v} for v in (-100.0, -90.0, -90.5)]
    assert em_objective(plain) == [-100.0, -90.0, -90.5]
    assert classify_fit(None, em_objective(plain)).status == "non-monotone"
