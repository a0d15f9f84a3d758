"""Every inference method takes one array, a list of sequences, or one array with ``lengths``
(hmmlearn's convention), one style per sequence, and answers for K sequences exactly what it
answers for each alone: log-likelihoods summed in order, posteriors and paths concatenated."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.model import StyleHMM


@pytest.fixture(scope="module")
def fitted():
    rng = np.random.default_rng(4)
    D = 4
    seqs, styles = [], [0.0, 0.4, 1.0]
    for s in styles:
        states = (np.arange(90) // 12) % 3
        seqs.append(2.5 * states[:, None] + s * np.arange(D) + rng.normal(size=(90, D)))
    model = StyleHMM(n_states=3, n_mix=2, structure="tree", n_iter=5, random_state=0).fit(seqs, styles)
    # held-out sequences of different lengths and styles
    tests = [seqs[0][:31] + 0.1, seqs[1][5:75], seqs[2][:17] - 0.2]
    return model, tests, np.array([0.1, 0.6, 0.9])


def _three_ways(tests, thetas):
    """The same K sequences as a list, as one array with lengths, and their styles as (K, P)."""
    return [(tests, None), (np.concatenate(tests), [len(x) for x in tests])], thetas[:, None]


def test_score_is_the_sum_of_the_sequences_scores(fitted):
    model, tests, thetas = fitted
    total = 0.0
    for x, th in zip(tests, thetas):
        total += model.score(x, th)
    ways, per_row = _three_ways(tests, thetas)
    for X, lengths in ways:
        assert model.score(X, thetas, lengths=lengths) == total          # exactly, (K,) styles
        assert model.score(X, per_row, lengths=lengths) == total         # and (K, P)
    assert np.isfinite(total) and total < 0


def test_score_samples_and_predict_proba_concatenate(fitted):
    model, tests, thetas = fitted
    singles = [model.score_samples(x, th) for x, th in zip(tests, thetas)]
    total = 0.0
    for ll, _ in singles:
        total += ll
    gamma = np.concatenate([g for _, g in singles])
    for X, lengths in _three_ways(tests, thetas)[0]:
        ll, post = model.score_samples(X, thetas, lengths=lengths)
        assert ll == total
        np.testing.assert_array_equal(post, gamma)
        np.testing.assert_array_equal(model.predict_proba(X, thetas, lengths=lengths), gamma)
    np.testing.assert_allclose(gamma.sum(axis=1), 1.0, rtol=1e-12)
    assert gamma.shape == (sum(len(x) for x in tests), 3)


def test_decode_and_predict_concatenate(fitted):
    model, tests, thetas = fitted
    singles = [model.decode(x, th) for x, th in zip(tests, thetas)]
    total = 0.0
    for lp, _ in singles:
        total += lp
    path = np.concatenate([p for _, p in singles])
    for X, lengths in _three_ways(tests, thetas)[0]:
        lp, p = model.decode(X, thetas, lengths=lengths)
        assert lp == total
        np.testing.assert_array_equal(p, path)
        np.testing.assert_array_equal(model.predict(X, thetas, lengths=lengths), path)
    # the Viterbi path is no more likely than the data: log P(path, X) <= log P(X)
    assert total <= model.score(tests, thetas)
    assert len(np.unique(path)) == 3


def test_estimate_style_per_sequence(fitted):
    model, tests, _ = fitted
    singles = [model.estimate_style(x) for x in tests[:2]]
    thetas, lls = model.estimate_style(tests[:2])
    np.testing.assert_array_equal(thetas, np.stack([t for t, _ in singles]))
    np.testing.assert_array_equal(lls, [ll for _, ll in singles])
    thetas2, lls2 = model.estimate_style(np.concatenate(tests[:2]), lengths=[len(tests[0]), len(tests[1])])
    np.testing.assert_array_equal(thetas2, thetas)
    np.testing.assert_array_equal(lls2, lls)
    assert thetas.shape == (2, 1)
    # each estimate is at least as likely as the style the sequence came from (0.0 and 0.4)
    for x, th, ll in zip(tests[:2], (0.0, 0.4), lls):
        assert ll >= model.score(x, th) - 1e-9 * abs(ll)


def test_one_array_is_one_sequence(fitted):
    model, tests, thetas = fitted
    x = tests[1]
    assert model.score(x, thetas[1]) == model.score([x], thetas[1:2]) == \
        model.score(x, thetas[1:2], lengths=[len(x)])
    np.testing.assert_array_equal(model.predict(x, thetas[1]), model.predict([x], [thetas[1]]))


def test_style_free_model_takes_no_style(fitted):
    model, tests, _ = fitted
    free = StyleHMM.from_params(model.startprob_, model.transmat_, model.weights_,
                                model.means_[..., 1:], model.covariances_, structure="tree")
    total = 0.0
    for x in tests:
        total += free.score(x)
    assert free.score(tests) == total == free.score(np.concatenate(tests), lengths=[len(x) for x in tests])
    with pytest.raises(ValueError, match=r"no style dimensions \(P = 0\)"):
        free.score(tests, [0.0, 0.0, 0.0])


@pytest.mark.parametrize("call, match", [
    (lambda m, t: m.predict(t, [0.1, 0.2]), r"style must have shape \(3, 1\) for 3 sequences; got \(2,\)"),
    (lambda m, t: m.score(np.concatenate(t), [0.1] * 3, lengths=[31, 70, 16]),
     r"lengths sum to 117; X has 118 frames"),
    (lambda m, t: m.score(np.concatenate(t), [0.1] * 3, lengths=[31, 0, 87]),
     r"lengths\[1\] = 0; every sequence needs at least 1 frame"),
    (lambda m, t: m.score(np.concatenate(t), [0.1] * 2, lengths=[31.0, 87.0]), r"lengths must be integers"),
    (lambda m, t: m.score(t, [0.1] * 3, lengths=[31, 70, 17]), r"lengths cut one concatenated array; X is "
                                                                r"already a list of 3 sequences"),
    (lambda m, t: m.predict([t[0], t[1][:, :3]], [0.1, 0.2]), r"X\[1\] has 3 columns; the model has 4"),
    (lambda m, t: m.decode(t[:2], [0.1, np.nan]), r"style\[1\] contains NaN or inf"),
    (lambda m, t: m.predict_proba(t[:2]), r"style is required: the model has 1 style dimension"),
    (lambda m, t: m.score([], []), r"X is an empty list"),
])
def test_bad_sequences_or_styles_are_named(fitted, call, match):
    model, tests, _ = fitted
    with pytest.raises(ValueError, match=match):
        call(model, tests)


def test_fit_takes_lengths_too():
    rng = np.random.default_rng(8)
    seqs = [rng.normal(size=(40, 2)) + k for k in range(3)]
    a = StyleHMM(n_states=2, n_mix=1, structure="full", n_iter=3, random_state=1).fit(seqs, [0.0, 0.5, 1.0])
    b = StyleHMM(n_states=2, n_mix=1, structure="full", n_iter=3, random_state=1).fit(
        np.concatenate(seqs), [0.0, 0.5, 1.0], lengths=[40, 40, 40])
    np.testing.assert_array_equal(a.means_, b.means_)
    assert [h["log_likelihood"] for h in a.history_] == [h["log_likelihood"] for h in b.history_]
