"""StyleHMM's ``params`` / ``init_params`` (hmmlearn's letters s, t, w, m, c): frozen parameters
stay exactly as they were while EM stays monotone, a warm start continues a fit exactly where it
stopped, and with the style and the mixture switched off EM follows hmmlearn's GaussianHMM step
for step (an independent implementation of the same M-step)."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.model import StyleHMM

ATTRS = {"s": "startprob_", "t": "transmat_", "w": "weights_", "m": "means_", "c": "covariances_"}


def _data(seed=11, D=4, T=120):
    """Three styled takes of a two-state walk with correlated noise."""
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(D, D)) / np.sqrt(D)
    seqs, styles = [], [0.0, 0.5, 1.0]
    for s in styles:
        states = (np.arange(T) // 15) % 2
        seqs.append(3.0 * states[:, None] + 1.5 * s * states[:, None] + rng.normal(size=(T, D)) @ L.T)
    return seqs, styles


def _model(**kw):
    options = dict(n_states=2, n_mix=2, structure="dtg", n_iter=8, tol=-np.inf, random_state=0,
                   structure_options={"variance_floor": 0.02})
    options.update(kw)
    return StyleHMM(**options)


def _value(model, letter):
    """A parameter as comparable arrays (covariances: every precision and log-determinant)."""
    if letter == "c":
        return [(g.precision_, g.logdet_) for row in model.covariances_ for g in row]
    return getattr(model, ATTRS[letter])


def _same(a, b) -> bool:
    if isinstance(a, list):
        return len(a) == len(b) and all(np.array_equal(p, q) and x == y for (p, x), (q, y) in zip(a, b))
    return np.array_equal(a, b)


@pytest.fixture(scope="module")
def data():
    return _data()


@pytest.fixture(scope="module")
def initial(data):
    """The initialisation every fit below starts from (n_iter=0: iteration 0 only)."""
    return _model(n_iter=0).fit(*data)


@pytest.mark.parametrize("frozen", ["s", "t", "w", "m", "c", "wc", "stm"])
def test_frozen_parameters_stay_exactly_while_the_others_move(frozen, data, initial):
    model = _model(params="".join(k for k in "stwmc" if k not in frozen)).fit(*data)
    for letter in "stwmc":
        if letter in frozen:
            assert _same(_value(model, letter), _value(initial, letter)), f"{letter} moved"
        else:
            assert not _same(_value(model, letter), _value(initial, letter)), f"{letter} stayed"
    ll = np.array([h["log_likelihood"] for h in model.history_])
    assert len(ll) == 9
    assert np.all(np.diff(ll) >= -1e-9 * np.abs(ll[:-1]))         # still EM: never decreases
    assert ll[-1] > ll[0] + 1.0
    assert ll[0] == initial.history_[0]["log_likelihood"]          # the same starting point
    # the model holds the parameters its last history record scores
    assert model.score(data[0], data[1]) == pytest.approx(ll[-1], rel=1e-12)


def test_freezing_everything_keeps_the_initialisation_and_its_likelihood(data, initial):
    model = _model(params="", n_iter=3).fit(*data)
    for letter in "stwmc":
        assert _same(_value(model, letter), _value(initial, letter))
    assert [h["log_likelihood"] for h in model.history_] == [initial.history_[0]["log_likelihood"]] * 4


def test_warm_start_continues_a_fit_exactly(data):
    """4 iterations, then 6 more from its parameters with init_params='', equal 10 in one go."""
    ten = _model(n_iter=10).fit(*data)
    four = _model(n_iter=4).fit(*data)
    resumed = _model(n_iter=6, init_params="")
    for letter in "stwmc":
        setattr(resumed, ATTRS[letter], getattr(four, ATTRS[letter]))
    resumed.fit(*data)
    for letter in "stwmc":
        assert _same(_value(resumed, letter), _value(ten, letter)), letter
    assert [h["log_likelihood"] for h in resumed.history_] == \
        [h["log_likelihood"] for h in ten.history_[4:]]
    assert resumed.n_iter_ == 6 and resumed.history_[0]["iter"] == 0


def test_warm_start_of_some_parameters_keeps_them_given(data, initial):
    """init_params without 'm': the given means are the initial ones, the rest is initialised."""
    given = initial.means_ + 0.25
    model = _model(n_iter=0, init_params="stwc")
    model.means_ = given
    model.fit(*data)
    assert np.array_equal(model.means_, given)
    # the covariances were initialised about the given means, not about the usual ones
    assert not _same(_value(model, "c"), _value(initial, "c"))
    assert _same(_value(model, "s"), _value(initial, "s"))
    # and a parameter not given is initialised whatever init_params says (hmmlearn's rule)
    bare = _model(n_iter=0, init_params="").fit(*data)
    for letter in "stwmc":
        assert _same(_value(bare, letter), _value(initial, letter))


@pytest.mark.parametrize("attr, value, match", [
    ("startprob_", np.array([0.5, 0.25]),
     r"warm start .*startprob_ must be finite, non-negative, and sum to 1"),
    ("transmat_", np.full((3, 3), 1 / 3), r"transmat_ must have shape \(2, 2\)"),
    ("means_", np.zeros((2, 2, 4, 1)), r"means must have shape \(2, 2, 4, 2\)"),
    ("covariances_", [[None, None], [None, None]], r"every covariance must be a StructuredGaussian of "
                                                    r"dimension 4"),
])
def test_bad_warm_start_is_refused_before_any_work(data, initial, attr, value, match):
    model = _model(init_params="")
    for letter in "stwmc":
        setattr(model, ATTRS[letter], getattr(initial, ATTRS[letter]))
    setattr(model, attr, value)
    with pytest.raises(ValueError, match=match):
        model.fit(*data)
    assert not hasattr(model, "history_")


@pytest.mark.parametrize("name, value, match", [
    ("params", "stx", r"params='stx' has unknown letter\(s\) \['x'\]; expected letters from 'stwmc'"),
    ("init_params", 3, r"init_params must be a string of parameter letters from 'stwmc'"),
])
def test_bad_parameter_letters_are_refused(data, name, value, match):
    with pytest.raises(ValueError, match=match):
        _model(**{name: value}).fit(*data)


@pytest.mark.parametrize("covariance_type", ["full", "diag"])
def test_em_follows_hmmlearn_gaussianhmm_step_for_step(covariance_type):
    """M = 1 and P = 0 (no style: Omega = [1]) make StyleHMM a GaussianHMM; with hmmlearn's priors
    switched off (covars_prior 0) both run the same Baum-Welch.  From the same given parameters
    (init_params=""), the likelihood of every iteration and the parameters after 6 agree."""
    from hmmlearn.hmm import GaussianHMM
    rng = np.random.default_rng(5)
    N, D, lengths = 3, 3, [150, 110]
    centres = np.array([[0.0, 0.0, 0.0], [4.0, 1.0, -2.0], [-3.0, 3.0, 1.0]])
    path = np.concatenate([np.repeat(rng.integers(0, N, size=n // 10), 10) for n in lengths])
    L = rng.normal(size=(N, D, D)) * 0.5
    X = centres[path] + np.einsum("tij,tj->ti", L[path], rng.normal(size=(len(path), D)))
    start = rng.dirichlet(np.ones(N) * 4)
    trans = rng.dirichlet(np.ones(N) * 4, size=N)
    mu = centres + rng.normal(scale=0.7, size=(N, D))
    cov = np.stack([np.cov(X.T) * 0.6 + 0.1 * np.eye(D)] * N)
    if covariance_type == "diag":
        cov = np.einsum("nii->ni", cov)

    peer = GaussianHMM(n_components=N, covariance_type=covariance_type, n_iter=6, tol=-1e300,
                       covars_prior=0.0, covars_weight=1, init_params="", params="stmc")
    peer.startprob_, peer.transmat_, peer.means_, peer.covars_ = start, trans, mu, cov
    peer.fit(X, lengths)

    ours = StyleHMM.from_params(start, trans, np.ones((N, 1)), mu[:, None, :, None],
                                cov[:, None], structure=covariance_type)
    ours.set_params(n_iter=6, tol=-np.inf, init_params="")
    ours.fit(X, np.zeros((len(lengths), 0)), lengths=lengths)

    np.testing.assert_allclose([h["log_likelihood"] for h in ours.history_[:6]], list(peer.monitor_.history),
                               rtol=1e-10)
    np.testing.assert_allclose(ours.startprob_, peer.startprob_, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(ours.transmat_, peer.transmat_, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(ours.means_[:, 0, :, 0], peer.means_, rtol=1e-8, atol=1e-10)
    peer_cov = peer.covars_                          # (N, D, D) for both types
    np.testing.assert_allclose([g[0].covariance() for g in ours.covariances_], peer_cov, rtol=1e-7)
    assert abs(ours.history_[-1]["log_likelihood"] - ours.history_[0]["log_likelihood"]) > 1.0


def test_params_survive_saving_and_default_files_do_not_change(data, initial, tmp_path):
    import json

    from sdtg.model import load_model
    frozen = _model(n_iter=2, params="stwm", init_params="stwmc").fit(*data)
    frozen.save(tmp_path / "frozen")
    back = load_model(tmp_path / "frozen")
    assert back.get_params()["params"] == "stwm" and back.get_params()["init_params"] == "stwmc"
    assert _same(_value(back, "c"), _value(frozen, "c"))
    # a default fit writes the same json keys as before params existed (its files are unchanged)
    initial.save(tmp_path / "default")
    saved = json.loads((tmp_path / "default.json").read_text())["hyperparameters"]
    assert "params" not in saved and "init_params" not in saved
    assert json.loads((tmp_path / "frozen.json").read_text())["hyperparameters"]["params"] == "stwm"
