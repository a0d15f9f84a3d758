"""Model files that cannot lie: both files checksummed, every array validated on load.

Each tampering below is one an editor or an attacker can make; the ones that keep the
digests consistent (rewritten by hand with :func:`_rehash`) must be caught by the content
checks themselves, with a :class:`ModelFileError` naming the file and the field.
"""
from __future__ import annotations

import hashlib
import io
import json

import numpy as np
import pytest

from sdtg.model import StyleHMM, load_model
from sdtg.model.file_schema import meta_digest
from sdtg.model.io import FORMAT_VERSION, ModelFileError


def _training(seed=3, D=5, T=150):
    """Two-state data with correlated features and a style offset."""
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(D, D)) / np.sqrt(D)
    seqs, styles = [], [0.0, 0.5, 1.0]
    for s in styles:
        states = (np.arange(T) // 25) % 2
        seqs.append(4.0 * states[:, None] + s + rng.normal(size=(T, D)) @ L.T)
    return seqs, styles


@pytest.fixture(scope="module")
def fitted():
    seqs, styles = _training()
    model = StyleHMM(n_states=2, n_mix=2, structure="dtg", n_iter=6, tol=-np.inf, random_state=0,
                     structure_options={"variance_floor": 0.05}).fit(seqs, styles)
    return model, seqs


@pytest.fixture
def saved(fitted, tmp_path):
    model, _ = fitted
    npz, js = model.save(tmp_path / "m")
    return npz, js


def _arrays(npz):
    with np.load(npz, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _rehash(npz, js, arrays=None, meta=None):
    """Write ``arrays``/``meta`` back with BOTH digests recomputed (a careful forger)."""
    if arrays is not None:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        npz.write_bytes(buf.getvalue())
    meta = json.loads(js.read_text()) if meta is None else meta
    meta["npz_sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
    meta["sha256"] = meta_digest(meta)
    js.write_text(json.dumps(meta))


def _refused(path, field, match):
    with pytest.raises(ModelFileError, match=match) as info:
        load_model(path)
    return info.value


def test_round_trip_is_exact(fitted, saved):
    model, seqs = fitted
    npz, js = saved
    loaded = load_model(npz)
    for name in ("startprob_", "transmat_", "weights_", "means_"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(model, name))
    for j in range(2):
        for m in range(2):
            a, b = model.covariances_[j][m], loaded.covariances_[j][m]
            np.testing.assert_array_equal(a.precision_, b.precision_)
            assert a.logdet_ == b.logdet_
    X = seqs[1][:60]
    assert loaded.score(X, 0.5) == model.score(X, 0.5)
    for name in ("n_iter_", "ridge_uses_", "n_empty_reseeds_", "floor_uses_", "n_covariance_keeps_"):
        assert getattr(loaded, name) == getattr(model, name), name
    assert loaded.learner_.floor_uses_ == model.learner_.floor_uses_
    assert loaded.learner_.n_fits_ == model.learner_.n_fits_
    # The counters are really exercised by this fit (else the check above proves little).
    assert model.floor_uses_ > 0 and model.n_covariance_keeps_ > 0
    assert [h["covariance_keeps"] for h in loaded.history_] == \
        [h["covariance_keeps"] for h in model.history_]
    assert sum(h["covariance_keeps"] for h in model.history_) == model.n_covariance_keeps_


def test_edited_json_n_states_is_refused(saved):
    npz, js = saved
    meta = json.loads(js.read_text())
    assert meta["hyperparameters"]["n_states"] == 2
    meta["hyperparameters"]["n_states"] = 7                      # the edit, digest stale
    js.write_text(json.dumps(meta))
    err = _refused(js, "hyperparameters.n_states", r"m\.json: hyperparameters\.n_states = 7 disagrees "
                                                  r"with shapes\.n_states = 2")
    assert err.path == js and err.field == "hyperparameters.n_states"
    # Both n_states entries edited and the digests recomputed: the rest of the json still says 2.
    meta["shapes"]["n_states"] = 7
    _rehash(npz, js, meta=meta)
    err = _refused(js, "covariance_structures", r"m\.json: covariance_structures: expected 7 lists of 2")
    assert err.path == js
    # The whole json made to say 7: the npz (never read this far before) lacks states 2..6.
    meta["covariance_structures"] = [["dtg", "dtg"]] * 7
    meta["arrays"] = sorted(set(meta["arrays"]) | {a.replace("cov_1_", f"cov_{j}_") for a in meta["arrays"]
                                                   for j in range(2, 7) if a.startswith("cov_1_")})
    _rehash(npz, js, meta=meta)
    err = _refused(js, "cov_2_0__clique_index", r"m\.npz: missing arrays \['cov_2_0__clique_index'")
    assert err.path == npz
    # And an array of the wrong shape, with the json as saved, is refused by its header.
    meta["shapes"]["n_states"] = meta["hyperparameters"]["n_states"] = 2
    meta["covariance_structures"] = [["dtg", "dtg"]] * 2
    added = tuple(f"cov_{j}_" for j in range(2, 7))
    meta["arrays"] = sorted(a for a in meta["arrays"] if not a.startswith(added))
    arrays = _arrays(npz)
    arrays["startprob"] = np.full(3, 1 / 3)
    _rehash(npz, js, arrays, meta)
    err = _refused(npz, "startprob", r"m\.npz: array 'startprob' has shape \(3,\), expected \(2,\) "
                                     r"from m\.json shapes")
    assert err.field == "startprob"


def test_any_other_json_edit_breaks_its_digest(saved):
    npz, js = saved
    meta = json.loads(js.read_text())
    meta["fitted"]["floor_uses"] += 1
    js.write_text(json.dumps(meta, indent=4))
    err = _refused(js, "sha256", r"m\.json: sha256: contents were changed after saving")
    assert err.field == "sha256"
    # Re-indenting alone is not an edit.
    meta["fitted"]["floor_uses"] -= 1
    js.write_text(json.dumps(meta, indent=7))
    load_model(js)


def test_nan_means_are_refused(saved):
    npz, js = saved
    arrays = _arrays(npz)
    arrays["means"] = arrays["means"].copy()
    arrays["means"][1, 0, 3, 1] = np.nan
    _rehash(npz, js, arrays)
    err = _refused(npz, "means", r"m\.npz: array 'means' contains NaN or inf \(first at \(1, 0, 3, 1\)\)")
    assert err.field == "means"


def test_negated_precision_with_updated_hash_is_refused(fitted, saved):
    model, seqs = fitted
    npz, js = saved
    arrays = _arrays(npz)
    arrays["cov_0_1__precision"] = -arrays["cov_0_1__precision"]
    _rehash(npz, js, arrays)
    err = _refused(npz, "cov_0_1__precision", r"m\.npz: cov_0_1__precision: covariance of state 0, "
                                              r"component 1: precision is not positive definite")
    assert err.field == "cov_0_1__precision"


def test_precision_that_is_not_the_inverse_is_refused(saved):
    npz, js = saved
    arrays = _arrays(npz)
    arrays["cov_1_0__precision"] = 2.0 * arrays["cov_1_0__precision"]       # still SPD
    _rehash(npz, js, arrays)
    _refused(npz, "cov_1_0__precision", r"cov_1_0__precision.*differs from the inverse of its "
                                        r"covariance blocks")
    arrays["cov_1_0__precision"] = 0.5 * arrays["cov_1_0__precision"]       # restored
    arrays["cov_1_0__logdet"] = arrays["cov_1_0__logdet"] + 1.0
    _rehash(npz, js, arrays)
    _refused(npz, "cov_1_0__logdet", r"cov_1_0__logdet.*stored log-determinant")


def test_covariance_blocks_must_be_symmetric_positive_definite(saved):
    npz, js = saved
    arrays = _arrays(npz)
    good = arrays["cov_0_0__clique_values"].copy()
    arrays["cov_0_0__clique_values"] = -good
    _rehash(npz, js, arrays)
    _refused(npz, "cov_0_0__clique_values", r"cov_0_0__clique_values.*not positive definite")
    asym = good.copy()
    asym[1] += 0.3                                    # entry (0, 1) of the first 3x3 clique
    arrays["cov_0_0__clique_values"] = asym
    _rehash(npz, js, arrays)
    _refused(npz, "cov_0_0__clique_values", r"cov_0_0__clique_values.*clique 0 covariance is not "
                                            r"symmetric")


@pytest.mark.parametrize("name, edit, match", [
    ("startprob", lambda a: a * 0.9, r"array 'startprob' sums to 0\.9, expected 1"),
    ("transmat", lambda a: a + np.array([[0.0, 0.0], [0.2, 0.0]]), r"array 'transmat' row 1 sums to 1\.2"),
    ("weights", lambda a: a[:, ::-1] * np.array([[1.0, 1.0], [-1.0, 3.0]]),
     r"array 'weights' has a negative probability"),
    ("transmat", lambda a: np.full_like(a, np.inf), r"array 'transmat' contains NaN or inf"),
])
def test_probabilities_must_be_finite_and_sum_to_one(saved, name, edit, match):
    npz, js = saved
    arrays = _arrays(npz)
    arrays[name] = edit(arrays[name])
    _rehash(npz, js, arrays)
    err = _refused(npz, name, r"m\.npz: " + match)
    assert err.field == name


def test_format_version_1_has_no_json_digest_and_is_refused(saved):
    npz, js = saved
    meta = json.loads(js.read_text())
    assert meta["format_version"] == FORMAT_VERSION == 2
    meta["format_version"] = 1
    meta.pop("sha256")
    js.write_text(json.dumps(meta))
    _refused(js, "format_version", r"m\.json: format_version 1 has no checksum")
