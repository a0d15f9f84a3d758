"""The junction-tree log density split per dimension, and a model's held-out log-likelihood by
dimension and by covariance choice.

References: scipy's multivariate normal for the sum of the terms; the conditional Gaussian
closed form (from the dense covariance) for each DTG / tree term; the per-frame terms averaged
for the expected ones; the forward log-likelihood for emission + the rest.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal, norm

from sdtg.metrics.density_attribution import (attribute_log_likelihood, component_moments,
                                              covariance_variants)
from sdtg.model import StyleHMM
from sdtg.structure import make_covariance
from sdtg.structure.attribution import (conditioning_sets, dimension_log_densities,
                                        expected_dimension_log_densities, junction_order)
from sdtg.structure.gaussian import StructuredGaussian


def _data(n=300, D=7, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(D, D)) * np.linspace(0.3, 2.0, D)
    return rng.normal(size=(n, D)) @ A


def _fitted(name, X):
    learner = make_covariance(name, **({"n_components": 3} if name == "pca" else {}))
    learner.prepare(X)
    R = X - X.mean(axis=0)
    return learner.fit(R.T @ R / len(R)), R


@pytest.mark.parametrize("name", ["diag", "tree", "dtg", "full", "pca"])
def test_terms_sum_to_the_density(name):
    X = _data()
    g, R = _fitted(name, X)
    terms = dimension_log_densities(g, R[:50])
    ref = multivariate_normal(np.zeros(g.dim), g.covariance()).logpdf(R[:50])
    assert np.allclose(terms.sum(axis=1), ref, rtol=1e-10)
    S = R[:50].T @ R[:50] / 50
    assert np.allclose(expected_dimension_log_densities(g, S), terms.mean(axis=0), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", ["tree", "dtg"])
def test_each_term_is_the_conditional_given_its_parents(name):
    X = _data(D=6, seed=1)
    g, R = _fitted(name, X)
    C = g.covariance()
    terms = dimension_log_densities(g, R[:20])
    parents = conditioning_sets(g)
    assert sum(len(p) for p in parents) == (2 * g.dim - 3 if name == "dtg" else g.dim - 1)
    for d, pa in enumerate(parents):
        if len(pa):
            w = np.linalg.solve(C[np.ix_(pa, pa)], C[pa, d])
            mu, var = R[:20, pa] @ w, C[d, d] - C[d, pa] @ w
        else:
            mu, var = 0.0, C[d, d]
        assert np.allclose(terms[:, d], norm(mu, np.sqrt(var)).logpdf(R[:20, d]), rtol=1e-9)


def test_junction_order_refuses_a_graph_that_is_not_a_junction_tree():
    covs = [np.eye(2), np.eye(2)]
    bad = StructuredGaussian("dtg", 4, [np.array([0, 1]), np.array([2, 3])], [np.array([1])], covs,
                             [np.eye(1)])
    with pytest.raises(ValueError, match="running-intersection"):
        junction_order(bad)


def _walk_data(seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(150) / 30.0
    seqs = []
    for s in (0.0, 1.0):
        base = np.stack([np.sin(2 * np.pi * t + p) for p in np.linspace(0, 2.5, 5)], axis=1)
        seqs.append((1 + s) * base + 0.1 * rng.normal(size=base.shape))
    return seqs, np.array([0.0, 1.0])


def test_model_attribution_splits_the_log_likelihood():
    seqs, styles = _walk_data()
    model = StyleHMM(n_states=3, n_mix=2, structure="dtg", random_state=0, n_iter=10, init="kmeans")
    model.fit(seqs, styles)
    held, held_styles = _walk_data(seed=5)
    moments = component_moments(model, held, held_styles)
    att = attribute_log_likelihood(model, moments)
    n = sum(len(x) for x in held)
    assert att.log_likelihood == pytest.approx(model.score(held, held_styles) / n, rel=1e-12)
    # the emission part, frame by frame from the model's own densities and responsibilities
    direct = 0.0
    for x, th in zip(held, held_styles):
        omega = np.tile([th, 1.0], (len(x), 1))
        log_b, terms = model._compute_log_likelihood(x, omega)
        gamma = model.predict_proba(x, th)
        resp = gamma[:, :, None] * np.exp(terms - log_b[:, :, None])
        log_w = np.log(model.weights_)
        direct += float(np.sum(resp * (terms - log_w)))
    assert att.emission == pytest.approx(direct / n, rel=1e-9)
    assert att.per_dimension.shape == (5,) and att.emission == pytest.approx(att.per_dimension.sum())
    # the rest (weights, transitions, posterior entropy) is small next to five dimensions' densities
    assert abs(att.other) < abs(att.emission)


def test_variants_at_the_models_responsibilities():
    seqs, styles = _walk_data()
    model = StyleHMM(n_states=2, n_mix=1, structure="dtg", random_state=0, n_iter=10, init="kmeans")
    model.fit(seqs, styles)
    train = component_moments(model, seqs, styles)
    held = component_moments(model, *_walk_data(seed=7))
    out = covariance_variants(model, train, held, np.concatenate(seqs), shrinkages=(10.0,))
    assert {"fitted", "diag", "tree", "dtg", "dtg_greedy", "dtg_tree_embedded", "dtg_no_floor",
            "dtg_oracle_graph", "dtg_oracle_blocks", "dtg_prior_10", "diag_prior_10",
            "full_prior_10"} <= set(out)
    # refitting the model's own structure to its own converged scatters gives its covariances back
    assert out["dtg"].emission == pytest.approx(out["fitted"].emission, abs=0.05 * abs(out["fitted"].emission))
    # blocks estimated on the held-out scatters are the best these graphs can do there
    assert out["dtg_oracle_blocks"].emission >= out["dtg"].emission
