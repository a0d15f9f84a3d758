"""Fast EM statistics (issue 15) against the dense formulas they replace.

References: the residual scatter sum_t gamma r r^T / sum gamma and the log-density from the
dense precision, -0.5 (D log 2 pi + log det Sigma + r^T K r), written out here per
component on random SPD models and on real Bandai residuals.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.model import StyleHMM
from sdtg.model import emissions as em
from sdtg.structure import StructuredGaussian, make_covariance


def reference_scatters(resp, X, omega, Z):
    _, N, M = resp.shape
    D = X.shape[1]
    totals = resp.sum(axis=0)
    S = np.empty((N, M, D, D))
    for j in range(N):
        for m in range(M):
            R = X - omega @ Z[j, m].T
            Sjm = (R * resp[:, j, m, None]).T @ R / totals[j, m]
            S[j, m] = 0.5 * (Sjm + Sjm.T)
    return S, totals


def reference_log_likelihoods(X, omega, weights, means, covariances):
    N, M = weights.shape
    out = np.empty((len(X), N, M))
    for j in range(N):
        for m in range(M):
            g = covariances[j][m]
            R = X - omega @ means[j, m].T
            quad = np.einsum("ni,ij,nj->n", R, g.precision_, R)
            out[:, j, m] = np.log(weights[j, m]) - 0.5 * (g.dim * np.log(2 * np.pi) + g.logdet_ + quad)
    return out


def _problem(rng, T=300, D=30, N=3, M=2, zeros=True, per_frame=False):
    X = rng.normal(size=(T, D)) * rng.uniform(0.5, 3.0, D) + 40.0      # large means, small spread
    # Two sequences of one style each (the run fast path), or a style per frame (general).
    theta = rng.random(T) if per_frame else np.repeat([0.0, 1.0], [T // 2, T - T // 2])
    omega = np.c_[theta, np.ones(T)]
    Z = rng.normal(size=(N, M, D, 2)) + np.r_[0.0, 40.0]
    resp = rng.dirichlet(np.ones(N * M), size=T).reshape(T, N, M)
    if zeros:                                   # hard responsibilities, as in 120-D EM
        resp[rng.random((T, N, M)) < 0.6] = 0.0
        resp[:, 0, 0] += 1e-300 * (resp.sum(axis=(1, 2)) == 0)
    return X, omega, Z, resp


@pytest.mark.parametrize("zeros, per_frame", [(False, False), (True, False), (True, True)])
def test_residual_scatters_equal_the_dense_formula(zeros, per_frame):
    X, omega, Z, resp = _problem(np.random.default_rng(0), zeros=zeros, per_frame=per_frame)
    assert (em.style_runs(omega) is None) == per_frame
    S, totals = em.residual_scatters(resp, X, omega, Z)
    S_ref, t_ref = reference_scatters(resp, X, omega, Z)
    np.testing.assert_array_equal(totals, t_ref)
    np.testing.assert_allclose(S, S_ref, rtol=0, atol=1e-13 * np.abs(S_ref).max())
    assert (S == np.swapaxes(S, -1, -2)).all()                              # exactly symmetric
    Sd, _ = em.residual_scatters(resp, X, omega, Z, diagonal=True)
    diag = np.einsum("nmii->nmi", S_ref)
    np.testing.assert_allclose(np.einsum("nmii->nmi", Sd), diag, rtol=1e-13)
    off = Sd - np.einsum("nmi,ij->nmij", np.einsum("nmii->nmi", Sd), np.eye(X.shape[1]))
    assert not off.any()                                                   # exact zeros off the diagonal


def _fitted_covariances(name, S, X, rng, groups=None):
    learner = make_covariance(name, groups=groups, **({"n_components": 5} if name == "pca" else {}))
    if name == "pca":
        learner.prepare(X)
    return [[learner.fit(S[j, m]) for m in range(S.shape[1])] for j in range(S.shape[0])]


@pytest.mark.parametrize("per_frame", [False, True])
@pytest.mark.parametrize("name", ["full", "diag", "tree", "dtg", "pca"])
def test_component_log_likelihoods_equal_the_dense_precision(name, per_frame):
    rng = np.random.default_rng(1)
    X, omega, Z, resp = _problem(rng, zeros=False, per_frame=per_frame)
    S, _ = em.residual_scatters(resp, X, omega, Z)
    covs = _fitted_covariances(name, S, X, rng)
    weights = rng.dirichlet(np.ones(2), size=3)
    got = em.component_log_likelihoods(X, omega, weights, Z, covs)
    ref = reference_log_likelihoods(X, omega, weights, Z, covs)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11 * np.abs(ref).max())
    if name == "pca":
        # Bases that are equal copies (a loaded model) take the shared rotation as well
        # (the same numbers up to BLAS's alignment-dependent round-off).
        copies = [[StructuredGaussian(g.structure, g.dim, g.cliques, g.separators, g.clique_covs,
                                      g.separator_covs, g.basis.copy(), g.max_condition) for g in row]
                  for row in covs]
        np.testing.assert_allclose(em.component_log_likelihoods(X, omega, weights, Z, copies), got,
                                   rtol=0, atol=1e-13 * np.abs(got).max())


@pytest.fixture(scope="module")
def real_features(bandai):
    from sdtg.motion.features import PoseEncoder
    names = sorted(bandai)[:2]
    motions = [bandai[n] for n in names]
    enc = PoseEncoder(joints="paper19").fit(motions)
    return [enc.transform(m) for m in motions]


@pytest.mark.parametrize("name", ["full", "diag", "tree", "dtg", "pca"])
def test_fast_statistics_on_real_residuals(name, real_features):
    """A model fitted on two real Bandai walks: its emissions and scatters by the fast paths
    equal the dense formulas on the real (style-regressed) residuals."""
    seqs = real_features
    options = {"pca": {"n_components": 12}, "full": {"regularization": 1e-6}}.get(name)
    model = StyleHMM(n_states=2, n_mix=2, structure=name, n_iter=2, random_state=0,
                     structure_options=options).fit(seqs, [0.0, 1.0])
    X = np.concatenate(seqs)
    omega = np.repeat(em.style_design(np.array([[0.0], [1.0]])), [len(s) for s in seqs], axis=0)
    got = em.component_log_likelihoods(X, omega, model.weights_, model.means_, model.covariances_)
    ref = reference_log_likelihoods(X, omega, model.weights_, model.means_, model.covariances_)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    resp = np.exp(got - got.max(axis=(1, 2), keepdims=True))
    resp /= resp.sum(axis=(1, 2), keepdims=True)
    S, _ = em.residual_scatters(resp, X, omega, model.means_)
    S_ref, _ = reference_scatters(resp, X, omega, model.means_)
    for j in range(2):
        for m in range(2):
            scale = np.abs(S_ref[j, m]).max()
            np.testing.assert_allclose(S[j, m], S_ref[j, m], rtol=0, atol=1e-12 * scale)


def test_mixture_log_likelihoods_equal_scipy_logsumexp_with_infinities():
    from scipy.special import logsumexp
    rng = np.random.default_rng(5)
    lc = rng.normal(size=(200, 3, 4)) * 400.0                 # gaps of hundreds of nats
    lc[:5, 0, :] = -np.inf                                     # every component impossible
    lc[5:9, 1, 2] = -np.inf                                    # one zero weight
    lc[9, 2, 1] = np.inf
    lc[10, 2, 0] = np.nan
    got, ref = em.mixture_log_likelihoods(lc), logsumexp(lc, axis=2)
    same = np.isfinite(ref)
    np.testing.assert_allclose(got[same], ref[same], rtol=1e-15, atol=0)
    np.testing.assert_array_equal(got[~same], ref[~same])       # -inf, +inf and NaN alike
    assert (got[:5, 0] == -np.inf).all() and got[9, 2] == np.inf and np.isnan(got[10, 2])
