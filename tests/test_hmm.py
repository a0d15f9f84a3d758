"""StyleHMM: EM monotonicity per structure, style regression, decoding, persistence, bad input,
and agreement with brute force and with hmmlearn (an independent peer)."""
from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.stats import multivariate_normal

from sdtg.exceptions import SingularCovarianceError
from sdtg.model import StyleHMM, load_model
from sdtg.model.emissions import regress_means


STRUCTURE_OPTIONS = {"full": None, "diag": None, "tree": None, "dtg": None,
                     "pca": {"n_components": 3}}


def known_model(rng, D=4, N=3, M=2, P=1, sep=8.0, noise=0.3, slope=2.0, structure="full"):
    """A StyleHMM with well-separated states, correlated covariances and known W."""
    startprob = np.full(N, 1.0 / N)
    transmat = 0.9 * np.eye(N) + 0.1 * np.roll(np.eye(N), 1, axis=1)
    weights = rng.dirichlet(np.ones(M) * 5, size=N)
    mu = sep * np.arange(N)[:, None, None] + rng.normal(scale=1.5, size=(N, M, D))
    W = rng.uniform(-slope, slope, size=(N, M, D, P))
    means = np.concatenate([W, mu[..., None]], axis=-1)
    L = rng.normal(size=(N, M, D, D)) * noise / np.sqrt(D)
    covs = L @ np.swapaxes(L, -1, -2) + (noise ** 2) * 0.5 * np.eye(D)
    if structure == "diag":
        covs = np.einsum("nmii->nmi", covs)
    return StyleHMM.from_params(startprob, transmat, weights, means, covs, structure=structure)


def sample_training(model, styles, T, seed):
    rng = np.random.default_rng(seed)
    out = [model.sample(T, s, random_state=rng) for s in styles]
    return [x for x, _ in out], [s for _, s in out]


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(7)
    truth = known_model(rng, D=6, N=3, M=2)
    seqs, _ = sample_training(truth, [0.0, 0.5, 1.0], T=200, seed=1)
    return truth, seqs, [0.0, 0.5, 1.0]


# ----------------------------------------------------------------------------- EM monotone
@pytest.mark.parametrize("structure", list(STRUCTURE_OPTIONS))
def test_em_log_likelihood_never_decreases(structure, synthetic):
    truth, seqs, styles = synthetic
    model = StyleHMM(n_states=3, n_mix=2, structure=structure, n_iter=12, tol=-np.inf,
                     random_state=0, structure_options=STRUCTURE_OPTIONS[structure])
    model.fit(seqs, styles)
    ll = np.array([h["log_likelihood"] for h in model.history_])
    assert len(ll) == 13 and model.n_iter_ == 12
    assert np.all(np.isfinite(ll))
    assert np.all(np.diff(ll) >= -1e-9 * np.abs(ll[:-1]))
    assert ll[-1] > ll[0]                                            # EM did improve the fit
    if structure == "full":
        # the data come from a full-covariance model of this size: its maximum likelihood on its
        # own training data is at least the true parameters' likelihood
        assert ll[-1] >= truth.score(seqs, np.array(styles)) - 1e-9 * abs(ll[-1])
    # history_ is the likelihood of the parameters the model now holds
    assert model.score(seqs, np.array(styles)) == pytest.approx(ll[-1], rel=1e-12)
    if structure == "full":                     # an exact M-step never needs the GEM safeguard
        assert model.n_covariance_keeps_ == 0


def test_history_records_and_callback(synthetic):
    _, seqs, styles = synthetic
    seen = []
    model = StyleHMM(n_states=3, n_mix=1, structure="diag", n_iter=30, tol=1e-3, random_state=0,
                     callback=lambda m, rec: seen.append(dict(rec)))
    model.fit(seqs, styles)
    assert seen == model.history_
    assert [h["iter"] for h in model.history_] == list(range(model.n_iter_ + 1))
    assert np.isnan(model.history_[0]["delta"])
    deltas = np.diff([h["log_likelihood"] for h in model.history_])
    np.testing.assert_allclose([h["delta"] for h in model.history_[1:]], deltas, rtol=1e-12)
    assert model.converged_ and model.history_[-1]["delta"] < 1e-3
    assert all(h["seconds"] > 0 for h in model.history_)
    # the seed fixes the initialisation, hence the whole fit
    again = StyleHMM(n_states=3, n_mix=1, structure="diag", n_iter=30, tol=1e-3, random_state=0)
    again.fit(seqs, styles)
    assert [h["log_likelihood"] for h in again.history_] == [h["log_likelihood"] for h in model.history_]


def test_uniform_init_is_a_left_to_right_walk(synthetic):
    """n_iter=0 leaves the initialisation: equal consecutive segments, counts plus one."""
    _, seqs, styles = synthetic
    model = StyleHMM(n_states=3, n_mix=2, structure="diag", n_iter=0, init="uniform",
                     random_state=0).fit(seqs, styles)
    np.testing.assert_allclose(model.startprob_, np.array([1 + 3, 1, 1]) / 6)
    labels = [np.arange(200) * 3 // 200 for _ in seqs]             # segments of 67, 67, 66 frames
    counts = np.ones((3, 3))
    for lab in labels:
        np.add.at(counts, (lab[:-1], lab[1:]), 1)
    np.testing.assert_allclose(model.transmat_, counts / counts.sum(axis=1, keepdims=True))
    assert counts[0, 0] == 1 + 3 * 66 and counts[0, 1] == 1 + 3 and counts[1, 0] == 1
    assert model.n_iter_ == 0 and len(model.history_) == 1 and not model.converged_


def test_verbose_prints_one_line_per_record(synthetic, capsys):
    _, seqs, styles = synthetic
    model = StyleHMM(n_states=2, n_mix=1, structure="diag", n_iter=3, tol=-np.inf, random_state=0,
                     verbose=True).fit(seqs, styles)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("StyleHMM[diag]")]
    assert len(lines) == len(model.history_) == 4
    assert f"{model.history_[-1]['log_likelihood']:.8g}" in lines[-1]


# ----------------------------------------------------------------------------- posteriors, brute force
def brute_force_score(model, X, theta):
    """log P(X) and gamma by enumerating all N^T state paths, emissions from scipy.stats."""
    N, M = model.weights_.shape
    mu = model.means_ @ np.append(theta, 1.0)
    B = np.stack([sum(model.weights_[j, m] * multivariate_normal(
        mu[j, m], model.covariances_[j][m].covariance()).pdf(X) for m in range(M))
        for j in range(N)], axis=1)
    T = len(X)
    paths = np.array(list(itertools.product(range(N), repeat=T)))
    p = model.startprob_[paths[:, 0]] * B[0, paths[:, 0]]
    for t in range(1, T):
        p = p * model.transmat_[paths[:, t - 1], paths[:, t]] * B[t, paths[:, t]]
    gamma = np.array([[p[paths[:, t] == j].sum() for j in range(N)] for t in range(T)]) / p.sum()
    return np.log(p.sum()), gamma


def test_from_params_score_and_posteriors_against_brute_force():
    rng = np.random.default_rng(3)
    model = known_model(rng, D=2, N=2, M=2, sep=1.5, noise=1.0)
    X = rng.normal(scale=2.0, size=(6, 2)) + 1.0
    ll_ref, gamma_ref = brute_force_score(model, X, 0.7)
    ll, gamma = model.score_samples(X, 0.7)
    assert ll == pytest.approx(ll_ref, rel=1e-12)
    assert model.score(X, 0.7) == pytest.approx(ll_ref, rel=1e-12)
    np.testing.assert_allclose(gamma, gamma_ref, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(gamma.sum(axis=1), 1.0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(model.predict_proba(X, 0.7), gamma, rtol=1e-14)


# ----------------------------------------------------------------------------- style regression
def test_style_regression_recovers_known_W():
    """Data sampled from a known model at five 2-D styles; EM recovers W and mu."""
    rng = np.random.default_rng(12)
    truth = known_model(rng, D=3, N=3, M=1, P=2, sep=10.0, noise=0.3, slope=2.0)
    styles = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [0.5, 0.5]], float)
    seqs, states = sample_training(truth, styles, T=160, seed=4)
    model = StyleHMM(n_states=3, n_mix=1, structure="full", n_iter=30, random_state=1)
    model.fit(seqs, styles)
    # match fitted states to true states by their mean at the central style
    cost = np.linalg.norm(truth.state_means([0.5, 0.5])[:, None] - model.state_means([0.5, 0.5])[None],
                          axis=-1)
    true_idx, fit_idx = linear_sum_assignment(cost)
    X, S = np.concatenate(seqs), np.concatenate(states)
    omega = np.repeat(np.c_[styles, np.ones(5)], 160, axis=0)
    for ti, fi in zip(true_idx, fit_idx):
        # independent reference: least squares on the frames of the TRUE state
        O, Y = omega[S == ti], X[S == ti]
        Z_ls = np.linalg.lstsq(O, Y, rcond=None)[0].T
        np.testing.assert_allclose(model.means_[fi, 0], Z_ls, atol=1e-6)
        # and the truth, within 5 standard errors of that regression (W and mu)
        resid_var = (Y - O @ Z_ls.T).var(axis=0)
        se = np.sqrt(np.outer(resid_var, np.diag(np.linalg.inv(O.T @ O))))
        assert np.all(np.abs(model.means_[fi, 0] - truth.means_[ti, 0]) < 5 * se)
        assert se[:, :2].max() < 0.1                      # the slopes (|W| up to 2) are pinned down
    assert model.ridge_uses_ == 0


def test_degenerate_style_gram_uses_the_ridge_and_reports_it():
    """All sequences share one style: W is not identified; the ridge zeroes it, counts it,
    and leaves the component mean at the seen style equal to the weighted frame mean."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(50, 3)) + [1.0, 2.0, 3.0]
    w = rng.random(50)
    resp = w[:, None, None] * np.ones((1, 1, 1))
    omega = np.tile([0.8, 1.0], (50, 1))
    Z, degenerate = regress_means(resp, X, omega, ridge=1e-6, style_scale=np.zeros(1))
    assert degenerate.tolist() == [[True]]
    np.testing.assert_allclose(Z[0, 0, :, 0], 0.0, atol=1e-9)          # slope W shrunk to 0
    np.testing.assert_allclose(Z[0, 0] @ [0.8, 1.0], w @ X / w.sum(), rtol=1e-12)
    # through the estimator: every component of every M-step is counted
    seqs = [rng.normal(size=(40, 2)), rng.normal(size=(40, 2)) + 3]
    model = StyleHMM(n_states=2, n_mix=1, structure="diag", n_iter=3, tol=-np.inf, random_state=0)
    model.fit(seqs, [0.5, 0.5])
    assert model.ridge_uses_ == 2 * 4
    assert [h["ridge_uses"] for h in model.history_] == [2, 2, 2, 2]
    np.testing.assert_allclose(model.means_[..., 0], 0.0, atol=1e-8)


def test_viterbi_recovers_true_states(synthetic):
    truth, seqs, styles = synthetic
    model = StyleHMM(n_states=3, n_mix=2, structure="full", n_iter=20, random_state=0).fit(seqs, styles)
    X, true_states = truth.sample(300, 0.25, random_state=99)
    path = model.predict(X, 0.25)
    confusion = np.zeros((3, 3))
    np.add.at(confusion, (true_states, path), 1)
    rows, cols = linear_sum_assignment(-confusion)
    assert confusion[rows, cols].sum() / len(X) >= 0.99
    # the true model itself decodes its own sample (Viterbi on exact parameters)
    assert np.mean(truth.predict(X, 0.25) == true_states) >= 0.99
    lp, path2 = model.decode(X, 0.25)
    assert np.array_equal(path, path2) and lp <= model.score(X, 0.25)


def test_empty_component_is_reseeded_from_worst_explained_frames():
    model = StyleHMM(n_states=1, n_mix=2)
    model.n_empty_reseeds_ = 0
    resp = np.zeros((10, 1, 2))
    resp[:, 0, 0] = 1.0
    log_comp = np.zeros((10, 1, 2))
    log_comp[:, 0, 0] = -np.arange(10.0)                    # frame 9 explained worst
    assert model._reseed_empty(resp, log_comp) == 1
    assert model.n_empty_reseeds_ == 1
    assert resp[:, 0, 1].tolist() == [0, 0, 0, 0, 0, 1, 1, 1, 1, 1]   # the worst half moved
    np.testing.assert_array_equal(resp.sum(axis=2), 1.0)


# ----------------------------------------------------------------------------- peer: hmmlearn
@pytest.mark.parametrize("covariance_type", ["full", "diag"])
def test_matches_hmmlearn_gmmhmm_when_style_is_ignored(covariance_type):
    from hmmlearn.hmm import GMMHMM
    rng = np.random.default_rng(21)
    N, M, D = 3, 2, 5
    startprob = rng.dirichlet(np.ones(N))
    transmat = rng.dirichlet(np.ones(N), size=N)
    weights = rng.dirichlet(np.ones(M), size=N)
    mu = rng.normal(scale=3.0, size=(N, M, D))
    L = rng.normal(size=(N, M, D, D))
    covs = L @ np.swapaxes(L, -1, -2) + 0.5 * np.eye(D)
    if covariance_type == "diag":
        covs = np.einsum("nmii->nmi", covs)
    peer = GMMHMM(n_components=N, n_mix=M, covariance_type=covariance_type, init_params="", params="")
    peer.startprob_, peer.transmat_, peer.weights_, peer.means_, peer.covars_ = \
        startprob, transmat, weights, mu, covs
    peer.n_features = D
    means = np.concatenate([np.zeros((N, M, D, 1)), mu[..., None]], axis=-1)      # W = 0
    ours = StyleHMM.from_params(startprob, transmat, weights, means, covs, structure=covariance_type)
    X = rng.normal(scale=3.0, size=(80, D))
    for theta in (0.0, 0.9):
        assert ours.score(X, theta) == pytest.approx(peer.score(X), rel=1e-11)
    np.testing.assert_allclose(ours.predict_proba(X, 0.3), peer.predict_proba(X), atol=1e-9)
    np.testing.assert_array_equal(ours.predict(X, 0.3), peer.predict(X))


# ----------------------------------------------------------------------------- persistence
@pytest.mark.parametrize("structure", ["diag", "dtg", "pca"])
def test_save_load_scores_identically(structure, synthetic, tmp_path):
    _, seqs, styles = synthetic
    model = StyleHMM(n_states=2, n_mix=2, structure=structure, n_iter=4, random_state=0,
                     structure_options=STRUCTURE_OPTIONS[structure]).fit(seqs, styles)
    npz, js = model.save(tmp_path / "model")
    assert npz.name == "model.npz" and js.name == "model.json"
    loaded = load_model(tmp_path / "model.npz")
    X = seqs[1][:50]
    assert loaded.score(X, 0.3) == model.score(X, 0.3)                 # bit-identical
    np.testing.assert_array_equal(loaded.predict(X, 0.3), model.predict(X, 0.3))
    for name in ("startprob_", "transmat_", "weights_", "means_"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(model, name))
    assert loaded.get_params(deep=False)["structure_options"] == model.structure_options
    assert [h["log_likelihood"] for h in loaded.history_] == [h["log_likelihood"] for h in model.history_]
    assert loaded.n_style_ == 1 and loaded.n_features_in_ == 6
    if structure == "pca":
        np.testing.assert_array_equal(loaded.learner_.basis_, model.learner_.basis_)


def test_load_rejects_damaged_or_foreign_files(synthetic, tmp_path):
    _, seqs, styles = synthetic
    model = StyleHMM(n_states=2, n_mix=1, structure="diag", n_iter=2, random_state=0).fit(seqs, styles)
    npz, js = model.save(tmp_path / "m")
    payload = npz.read_bytes()
    meta = json.loads(js.read_text())

    npz.write_bytes(payload[: len(payload) // 2])                    # truncated
    with pytest.raises(ValueError, match=r"m\.npz.*(corrupted|truncated)"):
        load_model(tmp_path / "m")
    npz.write_bytes(b"not a zip at all")                             # garbage with a matching digest
    import hashlib
    js.write_text(json.dumps({**meta, "npz_sha256": hashlib.sha256(b"not a zip at all").hexdigest()}))
    with pytest.raises(ValueError, match=r"m\.npz: cannot be read as a numpy npz"):
        load_model(tmp_path / "m")
    npz.write_bytes(payload)
    js.write_text(json.dumps({"format": "something.else", "version": 3}))    # foreign json
    with pytest.raises(ValueError, match=r"m\.json: not an sdtg StyleHMM file"):
        load_model(tmp_path / "m")
    js.write_text('{"format": "sdtg.StyleHMM", ')                             # broken json
    with pytest.raises(ValueError, match=r"m\.json: not a valid JSON"):
        load_model(tmp_path / "m")
    bad = dict(meta)
    bad["shapes"] = {**meta["shapes"], "n_features": 7}                       # inconsistent shapes
    js.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match=r"m\.npz: array 'means' has shape"):
        load_model(tmp_path / "m")
    with pytest.raises(FileNotFoundError, match="nothere"):
        load_model(tmp_path / "nothere")


# ----------------------------------------------------------------------------- failures, bad input
def test_singular_full_covariance_reports_where():
    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(12, 10)), rng.normal(size=(12, 10))]       # 24 frames < D per component
    model = StyleHMM(n_states=2, n_mix=1, structure="full", random_state=0)
    with pytest.raises(SingularCovarianceError, match=r"state \d, component 0, EM iteration 0") as info:
        model.fit(seqs, [0.0, 1.0])
    assert info.value.iteration == 0 and info.value.component == 0 and info.value.state in (0, 1)
    assert model.failure_ is info.value and model.history_ == []


GOOD = [np.zeros((5, 3)) + np.arange(5)[:, None], np.ones((6, 3)) * np.arange(6)[:, None]]


@pytest.mark.parametrize("kwargs, sequences, styles, match", [
    ({}, [GOOD[0], np.zeros((6, 4))], [0, 1], r"sequences\[1\] has 4 columns"),
    ({}, GOOD, [0, 1, 2], r"styles must have one row per sequence"),
    ({}, GOOD, np.zeros((3, 2)), r"styles must have one row per sequence"),
    ({}, [GOOD[0], np.where(np.eye(6, 3) == 1, np.nan, 1.0)], [0, 1], r"sequences\[1\] contains NaN"),
    ({}, [np.full((5, 3), np.inf), GOOD[1]], [0, 1], r"sequences\[0\] contains NaN or inf"),
    ({}, [GOOD[0], np.zeros((1, 3))], [0, 1], r"sequences\[1\] has 1 frame"),
    ({"n_states": 0}, GOOD, [0, 1], r"n_states must be an integer >= 1"),
    ({"n_mix": 0}, GOOD, [0, 1], r"n_mix must be an integer >= 1"),
    ({"structure": "banana"}, GOOD, [0, 1], r"structure must be one of"),
    ({"init": "random"}, GOOD, [0, 1], r"init must be one of"),
    ({}, GOOD, [0, np.nan], r"styles contains NaN"),
])
def test_bad_input_is_rejected_before_any_work(kwargs, sequences, styles, match):
    params = {"n_states": 2, "n_mix": 1, "structure": "diag", **kwargs}
    model = StyleHMM(**params)
    with pytest.raises(ValueError, match=match):
        model.fit(sequences, styles)
    assert not hasattr(model, "history_") and not hasattr(model, "covariances_")


def test_scoring_input_checks(synthetic):
    truth, seqs, _ = synthetic
    with pytest.raises(ValueError, match="X has 5 columns; the model has 6"):
        truth.score(np.zeros((4, 5)), 0.0)
    with pytest.raises(ValueError, match="style must have 1 value"):
        truth.score(seqs[0], [0.0, 1.0])
    with pytest.raises(ValueError, match="style is required"):
        truth.predict(seqs[0])
    with pytest.raises(ValueError, match="not fitted"):
        StyleHMM().score(seqs[0], 0.0)


# ----------------------------------------------------------------------------- sampling, means
def test_sample_statistics_and_means(synthetic):
    truth, _, _ = synthetic
    n = 20000
    X, states = truth.sample(n, 0.6, random_state=5)
    # The cyclic chain 0.9 I + 0.1 P is doubly stochastic: uniform stationary distribution.
    # Autocorrelation time ~13 frames -> ~1500 effective draws, sd ~0.012; 0.05 is 4 sd.
    np.testing.assert_allclose(np.bincount(states, minlength=3) / n, 1 / 3, atol=0.05)
    weighted = truth.state_means(0.6, mode="weighted")
    for j in range(3):  # ~6700 independent draws per state, sd of the mean ~0.015
        np.testing.assert_allclose(X[states == j].mean(axis=0), weighted[j], atol=0.08)
    mu = truth.component_means(0.6)
    np.testing.assert_allclose(mu, truth.means_[..., 0] * 0.6 + truth.means_[..., 1], rtol=1e-14)
    dominant = truth.state_means(0.6)
    np.testing.assert_array_equal(dominant, mu[np.arange(3), truth.weights_.argmax(axis=1)])
    assert np.array_equal(truth.sample(50, 0.6, random_state=5)[0], truth.sample(50, 0.6, random_state=5)[0])


# ----------------------------------------------------------------------------- the paper's claim
def test_walker_full_is_singular_while_dtg_fits():
    """Two 120-D walker walks (styles 0 and 1), N = 4, M = 2: the full Gaussian cannot be
    estimated from ~50 frames per component, the DTG can (paper section III)."""
    import sdtg.motion.features as features
    import sdtg.motion.walker as walker
    walks = [walker.generate_walk(style={"arm_raise": 0.0}, n_frames=220),
             walker.generate_walk(style={"arm_raise": 1.0}, n_frames=189)]
    encoder = features.PoseEncoder(joints="paper19", fps=1000 / 30).fit(walks)
    seqs = [encoder.transform(w) for w in walks]
    assert all(x.shape[1] == 120 for x in seqs)
    full = StyleHMM(n_states=4, n_mix=2, structure="full", random_state=0)
    with pytest.raises(SingularCovarianceError):
        full.fit(seqs, [0.0, 1.0])
    dtg = StyleHMM(n_states=4, n_mix=2, structure="dtg", n_iter=8, random_state=0).fit(seqs, [0.0, 1.0])
    ll = np.array([h["log_likelihood"] for h in dtg.history_])
    assert np.all(np.isfinite(ll)) and np.all(np.diff(ll) >= -1e-9 * np.abs(ll[:-1]))
    # each walk is more likely at its own style than at the other's: theta is learned
    assert dtg.score(seqs[0], 0.0) > dtg.score(seqs[0], 1.0)
    assert dtg.score(seqs[1], 1.0) > dtg.score(seqs[1], 0.0)
