"""PCA on z-scored features (``PCACovariance(standardize=True)``, ``structure.standardize``).

Against independent references: numpy's SVD of the z-scored frames (the subspace, the explained
variances, the projection), scipy's multivariate normal of S U diag(C_k, sigma^2 I) U^T S built by
hand (the density), closed forms (the correlation matrix's eigenvalues sum to the count of
non-constant features; at k = D the projection is the identity), and a saved model's round trip.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from sdtg.structure import make_covariance
from sdtg.structure.pca import feature_scale, in_own_eigenbasis

#: Feature scales spanning six decades, as the shared walks' (root speed in cm/s beside angles in rad).
SCALES = np.array([100.0, 1.0, 0.01, 5.0, 1.0, 0.3])


def mixed_units(rng, n=400):
    """Correlated frames whose columns differ in scale by up to 1e4."""
    A = rng.normal(size=(6, 6))
    return (rng.normal(size=(n, 6)) @ A) * SCALES + rng.normal(size=6)


def test_standardized_subspace_is_the_svd_of_the_z_scored_frames():
    X = mixed_units(np.random.default_rng(0))
    learner = make_covariance("pca", n_components=3, standardize=True)
    learner.prepare(X)
    Z = (X - X.mean(axis=0)) / X.std(axis=0)
    _, sv, vt = np.linalg.svd(Z, full_matrices=False)
    np.testing.assert_allclose(learner.scale_, X.std(axis=0), rtol=1e-12)
    np.testing.assert_allclose(learner.explained_variance_, sv ** 2 / len(X), rtol=1e-10)
    # a correlation matrix's eigenvalues sum to its size: the ratios are the eigenvalues / D
    np.testing.assert_allclose(learner.explained_variance_.sum(), 6.0, rtol=1e-12)
    np.testing.assert_allclose(learner.explained_variance_ratio_, sv ** 2 / len(X) / 6.0, rtol=1e-10)
    np.testing.assert_allclose(np.abs(learner.basis_[:, :3].T @ vt[:3].T), np.eye(3), atol=1e-9)
    # the paper's PCA on the same frames is dominated by the 100x column: a different subspace
    paper = make_covariance("pca", n_components=3)
    paper.prepare(X)
    assert paper.explained_variance_ratio_[0] > 0.9 > learner.explained_variance_ratio_[0]
    np.testing.assert_array_equal(paper.scale_, np.ones(6))


def test_standardized_projection_is_the_z_space_reconstruction_and_exact_at_full_rank():
    X = mixed_units(np.random.default_rng(1))
    learner = make_covariance("pca", n_components=2, standardize=True)
    learner.prepare(X)
    c, s = X.mean(axis=0), X.std(axis=0)
    u, sv, vt = np.linalg.svd((X - c) / s, full_matrices=False)
    reference = c + (u[:, :2] * sv[:2]) @ vt[:2] * s
    P = learner.project(X)
    np.testing.assert_allclose(P, reference, atol=1e-9 * np.abs(X).max())
    np.testing.assert_allclose(learner.project(P), P, atol=1e-9 * np.abs(X).max())
    # the z-scored reconstruction error is the discarded correlation eigenvalues
    assert np.mean(np.sum(((X - P) / s) ** 2, axis=1)) == pytest.approx(learner.explained_variance_[2:].sum(),
                                                                         rel=1e-9)
    full = make_covariance("pca", n_components=6, standardize=True)
    full.prepare(X)
    np.testing.assert_allclose(full.project(X), X, atol=1e-9 * np.abs(X).max())


def test_standardized_density_is_the_z_space_model_mapped_back():
    rng = np.random.default_rng(2)
    X = mixed_units(rng)
    learner = make_covariance("pca", n_components=2, standardize=True)
    learner.prepare(X)
    S = np.cov(X[:150].T, bias=True)            # a component's scatter, not the frames'
    g = learner.fit(S)
    s, U = X.std(axis=0), learner.basis_
    R = U.T @ (S / np.outer(s, s)) @ U
    sigma2 = np.trace(R[2:, 2:]) / 4
    assert learner.residual_variance_ == pytest.approx(sigma2, rel=1e-12)
    inner = np.zeros((6, 6))
    inner[:2, :2], inner[2:, 2:] = R[:2, :2], sigma2 * np.eye(4)
    cov = np.diag(s) @ U @ inner @ U.T @ np.diag(s)
    Y = rng.normal(size=(30, 6)) * SCALES
    np.testing.assert_allclose(g.logpdf(Y), multivariate_normal(np.zeros(6), cov).logpdf(Y), rtol=1e-8)
    np.testing.assert_allclose(np.linalg.inv(g.precision_), cov, rtol=1e-7, atol=1e-12 * np.abs(cov).max())
    # the residual variance of feature i is sigma^2 s_i^2 along the directions outside the subspace
    assert np.allclose(g.basis.T @ g.basis, np.eye(6), atol=1e-10)


def test_in_own_eigenbasis_adds_the_scale_to_the_log_determinant():
    rng = np.random.default_rng(3)
    learner = make_covariance("pca", n_components=6)
    learner.prepare(rng.normal(size=(50, 6)))
    g_z = learner.fit(np.cov(rng.normal(size=(80, 6)).T))
    s = np.array([2.0, 0.5, 10.0, 1.0, 3.0, 0.1])
    g_x = in_own_eigenbasis(g_z, s)
    assert g_x.logdet_ == pytest.approx(g_z.logdet_ + 2 * np.log(s).sum(), rel=1e-12)
    Y = rng.normal(size=(10, 6))
    np.testing.assert_allclose(g_x.logpdf(Y * s), g_z.logpdf(Y) - np.log(s).sum(), rtol=1e-10)


def test_feature_scale_treats_a_constant_column_as_unit():
    X = np.column_stack([np.arange(5.0), np.full(5, 7.0), np.full(5, 1e9) + np.array([0, 0, 0, 0, 1e-7])])
    np.testing.assert_allclose(feature_scale(X), [np.sqrt(2.0), 1.0, 1.0])


def test_standardized_state_round_trips_and_refuses_a_mismatch(tmp_path):
    X = mixed_units(np.random.default_rng(4))
    learner = make_covariance("pca", n_components=3, standardize=True)
    learner.prepare(X)
    g = learner.fit(np.cov(X.T, bias=True))
    params = learner.get_params()
    assert params["standardize"] is True
    assert "standardize" not in make_covariance("pca", n_components=3).get_params()   # the paper's saves as before
    np.savez(tmp_path / "pca.npz", **learner.state_arrays())
    restored = make_covariance("pca", **params)
    restored.load_state_arrays(dict(np.load(tmp_path / "pca.npz")))
    np.testing.assert_array_equal(restored.project(X), learner.project(X))
    np.testing.assert_array_equal(restored.fit(np.cov(X.T, bias=True)).logpdf(X), g.logpdf(X))
    with pytest.raises(ValueError, match="lacks array 'scale'"):
        make_covariance("pca", **params).load_state_arrays(
            {k: v for k, v in learner.state_arrays().items() if k != "scale"})
    with pytest.raises(ValueError, match="has array 'scale'"):
        make_covariance("pca", n_components=3).load_state_arrays(learner.state_arrays())
    with pytest.raises(ValueError, match="standardize must be a bool"):
        make_covariance("pca", n_components=3, standardize="yes")


def test_a_standardized_pca_model_saves_and_loads_exactly(tmp_path):
    """The HMM file keeps the scale (``learner__scale``): the loaded model scores and projects as the fitted."""
    from sdtg.model import StyleHMM, load_model

    rng = np.random.default_rng(5)
    seqs, styles = [], [0.0, 1.0]
    for s in styles:
        states = (np.arange(120) // 20) % 2
        seqs.append((4.0 * states[:, None] + s + rng.normal(size=(120, 6)) @ rng.normal(size=(6, 6))) * SCALES)
    model = StyleHMM(n_states=2, n_mix=1, structure="pca", n_iter=4, tol=-np.inf, random_state=0,
                     structure_options={"n_components": 3, "standardize": True,
                                        "variance_floor": 1e-6}).fit(seqs, styles)
    npz, _ = model.save(tmp_path / "m")
    loaded = load_model(npz)
    assert loaded.learner_.standardize
    np.testing.assert_array_equal(loaded.learner_.scale_, model.learner_.scale_)
    np.testing.assert_allclose(loaded.learner_.scale_, np.concatenate(seqs).std(axis=0), rtol=1e-12)
    np.testing.assert_array_equal(loaded.learner_.project(seqs[0]), model.learner_.project(seqs[0]))
    assert loaded.score(seqs[1][:50], 1.0) == model.score(seqs[1][:50], 1.0)


def test_reports_label_a_standardized_pca_run_apart_from_the_papers():
    """``reports.collect.derive``: pca10 (no key, or false: the paper's) and pca10z (structure.standardize = True)."""
    import pandas as pd

    from reports.collect import derive

    rows = [{"run_id": r, "status": "FINISHED", "start_time": pd.Timestamp("2026-01-01", tz="UTC"),
             "params.structure.name": name, "params.structure.n_components": k, **extra}
            for r, name, k, extra in [("a", "pca", "10", {}), ("b", "pca", "10", {"params.structure.standardize": "False"}),
                                      ("c", "pca", "10", {"params.structure.standardize": "True"}),
                                      ("d", "dtg", None, {"params.structure.standardize": "True"})]]
    labels = dict(zip(*derive(pd.DataFrame(rows))[["run_id", "label"]].to_numpy().T))
    assert labels == {"a": "pca10", "b": "pca10", "c": "pca10z", "d": "dtg"}


def test_the_pipeline_passes_standardize_only_when_set():
    """``structure.standardize`` reaches the learner; false leaves the options (and a saved model) as the paper's."""
    from experiments.pipeline import _structure_options

    base = {"name": "pca", "n_components": 10, "variance_floor": 1e-6, "regularization": 0.0, "shrinkage": 0.0}
    assert _structure_options({**base, "standardize": True}) == {"variance_floor": 1e-6, "regularization": 0.0,
                                                                 "n_components": 10, "standardize": True}
    assert "standardize" not in _structure_options({**base, "standardize": False})
    assert make_covariance("pca", **{k: v for k, v in _structure_options({**base, "standardize": True}).items()}).standardize
