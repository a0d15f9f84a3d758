"""Structured covariances (DESIGN section 2): densities, ML fits, structure recovery, failures.

References used: scipy.stats.multivariate_normal on the dense covariance; the junction-tree
formulas recomputed here from the clique blocks; brute-force spanning-tree enumeration;
ground-truth DTGs and trees built from structural equations; closed-form counts and
eigenvalues.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree
from scipy.stats import multivariate_normal

import sdtg.structure.dtg as dtg_module
from sdtg.exceptions import SingularCovarianceError
from sdtg.structure import STRUCTURES, StructuredGaussian, make_covariance
from sdtg.structure.dtg import dtg_entropy_evaluations
from sdtg.structure.entropy import (LOG_2PI_E, conditional_entropies, pair_logdets, size_classes,
                                    vertex_logdets)
from sdtg.structure.tree import mutual_information

GRAPH_STRUCTURES = ["full", "diag", "tree", "dtg"]
# Unequal vertex groups (1, 2 and 3 dims), as the heading-relative root encoding produces.
UNEQUAL_GROUPS = [np.array([0]), np.array([1, 2]), np.array([3, 4, 5]), np.array([6]),
                  np.array([7, 8, 9]), np.array([10, 11]), np.array([12, 13, 14]), np.array([15])]
D_GROUPED = 16


# --------------------------------------------------------------------------- helpers
def random_covariance(D, rng, ridge=0.1):
    A = rng.normal(size=(D, D))
    return A @ A.T / D + ridge * np.eye(D)


def gaussian_data(D, n, rng):
    X = rng.multivariate_normal(np.zeros(D), random_covariance(D, rng), size=n)
    return X, X.T @ X / n


def mean_loglik(g, S):
    """E log N(x; 0, Sigma) under the scatter S: -0.5 (D log 2 pi + log det Sigma + tr(K S))."""
    return -0.5 * (g.dim * np.log(2 * np.pi) + g.logdet_ + np.trace(g.precision_ @ S))


def junction_tree_logpdf(g, R):
    """sum_C log N(x_C) - sum_S log N(x_S), each block evaluated by scipy."""
    Rt = R if g.basis is None else R @ g.basis
    out = np.zeros(len(R))
    for idx, cov in zip(g.cliques, g.clique_covs):
        out += multivariate_normal(np.zeros(len(idx)), cov).logpdf(Rt[:, idx]).reshape(len(R))
    for idx, cov in zip(g.separators, g.separator_covs):
        out -= multivariate_normal(np.zeros(len(idx)), cov).logpdf(Rt[:, idx]).reshape(len(R))
    return out


def junction_tree_precision(C, cliques, separators):
    """K = sum_C pad(C_C^-1) - sum_S pad(C_S^-1), written out independently of the library."""
    K = np.zeros_like(C)
    for c in cliques:
        c = list(c)
        K[np.ix_(c, c)] += np.linalg.inv(C[np.ix_(c, c)])
    for s in separators:
        s = list(s)
        K[np.ix_(s, s)] -= np.linalg.inv(C[np.ix_(s, s)])
    return K


def fit(name, S, X=None, **options):
    learner = make_covariance(name, **options)
    learner.prepare(X if X is not None else np.zeros((2, len(S))))
    return learner, learner.fit(S)


def random_dtg(V, rng):
    """A random DTG on V vertices: triangles (A, B, C) in attachment order and separators."""
    order = rng.permutation(V)
    triangles = [tuple(int(v) for v in order[:3])]
    edges = [(order[0], order[1]), (order[0], order[2]), (order[1], order[2])]
    separators = []
    for a in order[3:]:
        b, c = edges[rng.integers(len(edges))]
        triangles.append((int(a), int(b), int(c)))
        separators.append((int(b), int(c)))
        edges += [(a, b), (a, c)]
    return triangles, separators


def dtg_covariance(triangles, V, rng, explained=0.8):
    """Unit-variance covariance of x_A = beta_B x_B + beta_C x_C + e along the triangles.

    Each attached vertex has ``explained`` of its variance explained by its edge (the first
    triangle is built as a -> b -> c), so every vertex is equally well predicted by its
    true separator and worse by any other edge: the greedy search then provably has a
    correct move at each step and, at this dependence strength, takes it.
    """
    a0, b0, c0 = triangles[0]
    parents = {b0: [a0], c0: [a0, b0], **{t[0]: [t[1], t[2]] for t in triangles[1:]}}
    C = np.eye(V)
    done = [a0]
    for v in [b0, c0] + [t[0] for t in triangles[1:]]:
        ps = parents[v]
        signs = rng.choice([-1.0, 1.0], size=len(ps))
        beta = signs * np.sqrt(explained / (signs @ C[np.ix_(ps, ps)] @ signs))
        C[v, done] = C[done, v] = beta @ C[np.ix_(ps, done)]
        done.append(v)
    return C


# --------------------------------------------------------------------------- densities
@pytest.mark.parametrize("block", ["dim", "joint"])
@pytest.mark.parametrize("name", ["full", "diag", "tree", "dtg", "pca"])
def test_logpdf_matches_scipy_and_junction_tree_formula(name, block):
    rng = np.random.default_rng(1)
    X, S = gaussian_data(D_GROUPED, 400, rng)
    opts = {"groups": UNEQUAL_GROUPS} if block == "joint" else {}
    if name == "pca":
        opts["n_components"] = 5
    _, g = fit(name, S, X, **opts)
    R = rng.normal(size=(50, D_GROUPED))
    dense = np.linalg.inv(g.precision_)
    ref = multivariate_normal(np.zeros(D_GROUPED), dense).logpdf(R)
    np.testing.assert_allclose(g.logpdf(R), ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(g.logpdf(R), junction_tree_logpdf(g, R), rtol=0, atol=1e-9)
    sign, logdet = np.linalg.slogdet(dense)
    assert sign == 1
    assert g.logdet_ == pytest.approx(logdet, abs=1e-10)


@pytest.mark.parametrize("V", [1, 2, 3])
def test_dtg_and_tree_on_tiny_graphs(V):
    rng = np.random.default_rng(V)
    X, S = gaussian_data(V, 200, rng)
    learner, g = fit("dtg", S)
    assert len(g.cliques) == 1 and sorted(g.cliques[0]) == list(range(V)) and g.separators == []
    assert learner.triangles_.shape == ((1, 3) if V == 3 else (0, 3))
    np.testing.assert_allclose(g.precision_, np.linalg.inv(S), rtol=1e-10)  # one clique = full
    _, t = fit("tree", S)
    assert len(t.cliques) == max(V - 1, 1)
    ref = multivariate_normal(np.zeros(V), np.linalg.inv(t.precision_)).logpdf(X).reshape(-1)
    np.testing.assert_allclose(t.logpdf(X), ref, atol=1e-10)


# --------------------------------------------------------------------------- ML property
@pytest.mark.parametrize("block", ["dim", "joint"])
@pytest.mark.parametrize("name", GRAPH_STRUCTURES)
def test_ml_fit_matches_scatter_on_cliques_and_is_zero_off_graph(name, block):
    rng = np.random.default_rng(2)
    _, S = gaussian_data(D_GROUPED, 500, rng)
    opts = {"groups": UNEQUAL_GROUPS} if block == "joint" else {}
    learner, g = fit(name, S, **opts)
    assert learner.floor_uses_ == 0
    Sigma = np.linalg.inv(g.precision_)
    covered = np.zeros((D_GROUPED, D_GROUPED), dtype=bool)
    for c in g.cliques:
        np.testing.assert_allclose(Sigma[np.ix_(c, c)], S[np.ix_(c, c)], rtol=1e-9, atol=1e-12)
        covered[np.ix_(c, c)] = True
    assert np.all(g.precision_[~covered] == 0.0)
    # The ML fit of a decomposable model has tr(K S) = sum |C| - sum |S| = D.
    assert np.trace(g.precision_ @ S) == pytest.approx(D_GROUPED, rel=1e-10)
    V = len(UNEQUAL_GROUPS) if block == "joint" else D_GROUPED
    n_cliques = {"full": 1, "diag": V, "tree": V - 1, "dtg": V - 2}[name]
    assert len(g.cliques) == n_cliques
    assert len(g.separators) == {"full": 0, "diag": 0, "tree": V - 2, "dtg": V - 3}[name]


@pytest.mark.parametrize("block", ["dim", "joint"])
def test_likelihood_order_on_training_data(block):
    """full >= dtg >= tree >= diag on the training scatter (DESIGN section 2).

    full >= each and each >= diag are theorems (nested ML).  dtg >= tree is not a theorem
    for the *greedy* DTG: scanning random covariances it failed in about 1 case in 20
    (mostly low-rank or sparse ones, once in 200 dense ones), so it is asserted here on the
    brief's setting (dense random PD, n >> D) for several draws.
    """
    for seed in range(3):
        rng = np.random.default_rng(100 + seed)
        D = D_GROUPED if block == "joint" else 20
        X, S = gaussian_data(D, 40 * D, rng)
        opts = {"groups": UNEQUAL_GROUPS} if block == "joint" else {}
        ll = {n: fit(n, S, **opts)[1].logpdf(X).mean() for n in GRAPH_STRUCTURES}
        assert ll["full"] >= ll["dtg"] >= ll["tree"] >= ll["diag"], ll
        assert ll["full"] > ll["diag"] + 0.1  # the data are genuinely correlated


def test_search_entropies_equal_fitted_likelihoods():
    """The DTG total entropy is minus its mean log-likelihood; tree - diag = sum of edge MI."""
    rng = np.random.default_rng(3)
    _, S = gaussian_data(15, 300, rng)
    learner, g = fit("dtg", S, variance_floor=0.0)
    assert mean_loglik(g, S) == pytest.approx(-learner.total_entropy_, rel=1e-12)
    tree, t = fit("tree", S, variance_floor=0.0)
    _, d = fit("diag", S, variance_floor=0.0)
    edge_mi = sum(-0.5 * np.log(1 - S[u, v] ** 2 / (S[u, u] * S[v, v])) for u, v in tree.edges_)
    assert mean_loglik(t, S) - mean_loglik(d, S) == pytest.approx(edge_mi, rel=1e-10)


def test_entropy_helpers_against_direct_slogdet():
    rng = np.random.default_rng(4)
    S = random_covariance(D_GROUPED, rng)
    V = len(UNEQUAL_GROUPS)
    ld = lambda idx: np.linalg.slogdet(S[np.ix_(idx, idx)])[1]  # noqa: E731
    np.testing.assert_allclose(vertex_logdets(S, UNEQUAL_GROUPS), [ld(v) for v in UNEQUAL_GROUPS])
    pairs = pair_logdets(S, UNEQUAL_GROUPS)
    for a, b in itertools.combinations(range(V), 2):
        assert pairs[a, b] == pytest.approx(ld(np.r_[UNEQUAL_GROUPS[a], UNEQUAL_GROUPS[b]]), abs=1e-12)
        assert pairs[b, a] == pairs[a, b]
    free = np.ones(V, dtype=bool)
    free[[2, 5]] = False
    edge = np.r_[UNEQUAL_GROUPS[2], UNEQUAL_GROUPS[5]]
    h = conditional_entropies(S, size_classes(UNEQUAL_GROUPS), free, edge, ld(edge))[0]
    for a in range(V):
        va = UNEQUAL_GROUPS[a]
        want = 0.5 * (len(va) * LOG_2PI_E + ld(np.r_[va, edge]) - ld(edge)) if free[a] else np.inf
        assert h[a] == pytest.approx(want, abs=1e-12)
    # Scalar vertices given a scalar edge take the Schur-complement closed form.
    scalars = [np.array([i]) for i in range(D_GROUPED)]
    free = np.ones(D_GROUPED, dtype=bool)
    free[[3, 9, 12]] = False  # the conditioning vertices are never free in the search
    edges = np.array([[3, 9], [9, 12]])
    h = conditional_entropies(S, size_classes(scalars), free, edges, [ld(e) for e in edges])
    for e, row in zip(edges, h):
        want = [0.5 * (LOG_2PI_E + ld([a, *e]) - ld(e)) if free[a] else np.inf for a in range(D_GROUPED)]
        np.testing.assert_allclose(row, want, rtol=0, atol=1e-12)
    # Degenerate scatter (a constant dimension 5, no floor): conditioning on it is undefined
    # (inf: never chosen), while the constant vertex itself has conditional entropy -inf.
    S0 = S.copy()
    S0[5, :] = S0[:, 5] = 0.0
    h = conditional_entropies(S0, size_classes(scalars), free, np.array([[5, 7], [3, 9]]),
                              [-np.inf, ld([3, 9])])
    assert np.all(h[0] == np.inf) and h[1, 5] == -np.inf
    assert np.isfinite(h[1, free & (np.arange(D_GROUPED) != 5)]).all()
    # Scalar closed form -0.5 log(1 - rho^2) == the log-det form, and groups of one dim agree.
    Sd = S[:6, :6]
    rho = Sd / np.sqrt(np.outer(np.diag(Sd), np.diag(Sd)))
    np.fill_diagonal(rho, 0)
    want = -0.5 * np.log(1 - rho ** 2)
    np.testing.assert_allclose(mutual_information(Sd, [np.array([i]) for i in range(6)]), want, atol=1e-13)
    grouped = [np.array([0, 1]), np.array([2]), np.array([3, 4, 5])]
    mi = mutual_information(Sd, grouped)
    assert mi[0, 2] == pytest.approx(0.5 * (ld([0, 1]) + ld([3, 4, 5]) - ld([0, 1, 3, 4, 5])), abs=1e-12)


# --------------------------------------------------------------------------- structure recovery
@pytest.mark.parametrize("block", ["dim", "joint"])
def test_dtg_recovers_a_known_dtg(block):
    rng = np.random.default_rng(5)
    V = 12
    triangles, separators = random_dtg(V, rng)
    C = dtg_covariance(triangles, V, rng)
    K = junction_tree_precision(C, triangles, separators)
    # The junction-tree precision of a DTG-Markov covariance is its inverse, zero off the graph.
    np.testing.assert_allclose(np.linalg.inv(K), C, atol=1e-9)
    if block == "joint":
        # Vertices of 2 dims: Cov = C kron M keeps every entropy ordering of the scalar case.
        M = np.array([[1.0, 0.4], [0.4, 0.7]])
        cov, groups = np.kron(C, M), [np.array([2 * v, 2 * v + 1]) for v in range(V)]
    else:
        cov, groups = np.linalg.inv(K), None
    X = rng.multivariate_normal(np.zeros(len(cov)), cov, size=20000)
    learner, _ = fit("dtg", X.T @ X / len(X), groups=groups)
    assert {frozenset(t) for t in learner.triangles_.tolist()} == {frozenset(t) for t in triangles}


def test_chow_liu_recovers_a_known_tree():
    rng = np.random.default_rng(6)
    D = 14
    order = rng.permutation(D)
    parent = {int(order[i]): int(order[rng.integers(i)]) for i in range(1, D)}
    # x_child = r x_parent + sqrt(1 - r^2) e: unit variances, correlation r on each edge.
    C = np.eye(D)
    done = [int(order[0])]
    for v in order[1:]:
        v = int(v)
        r = rng.choice([-1, 1]) * rng.uniform(0.5, 0.9)
        C[v, done] = C[done, v] = r * C[parent[v], done]
        done.append(v)
    X = rng.multivariate_normal(np.zeros(D), C, size=20000)
    learner, g = fit("tree", X.T @ X / len(X))
    truth = {frozenset((v, p)) for v, p in parent.items()}
    assert {frozenset(e) for e in learner.edges_.tolist()} == truth
    # The precision of a tree-structured Gaussian is zero off the tree.
    covered = np.eye(D, dtype=bool)
    for u, v in learner.edges_:
        covered[u, v] = covered[v, u] = True
    assert np.all(g.precision_[~covered] == 0.0)


def test_chow_liu_tree_is_the_brute_force_maximum_spanning_tree():
    """All 6^4 = 1296 labelled trees on 6 vertices (Pruefer sequences) against the MST."""
    D = 6
    for seed in range(3):
        rng = np.random.default_rng(60 + seed)
        _, S = gaussian_data(D, 200, rng)
        learner, _ = fit("tree", S, variance_floor=0.0)
        mi = learner.mutual_information_
        best, best_edges = -np.inf, None
        for seq in itertools.product(range(D), repeat=D - 2):
            degree = np.ones(D, dtype=int)
            for s in seq:
                degree[s] += 1
            edges = []
            for s in seq:
                leaf = int(np.flatnonzero(degree == 1)[0])
                edges.append(frozenset((leaf, s)))
                degree[leaf] -= 1
                degree[s] -= 1
            edges.append(frozenset(np.flatnonzero(degree == 1).tolist()))
            total = sum(mi[tuple(e)] for e in edges)
            if total > best:
                best, best_edges = total, set(edges)
        assert {frozenset(e) for e in learner.edges_.tolist()} == best_edges
        assert sum(mi[u, v] for u, v in learner.edges_) == pytest.approx(best, rel=1e-12)


def test_chow_liu_tree_weight_equals_scipy_minimum_spanning_tree():
    """Larger D: the total MI of the tree equals scipy's MST on the cost (max MI + 1) - MI."""
    _, S = gaussian_data(40, 400, np.random.default_rng(61))
    learner, _ = fit("tree", S)
    mi = learner.mutual_information_
    cost = (mi.max() + 1.0) - mi
    np.fill_diagonal(cost, 0.0)  # csgraph reads 0 as "no edge": only the diagonal
    scipy_cost = minimum_spanning_tree(cost).sum()
    ours = sum(cost[u, v] for u, v in learner.edges_)
    assert ours == pytest.approx(scipy_cost, rel=1e-13)
    adjacency = np.zeros((40, 40))
    adjacency[tuple(learner.edges_.T)] = 1
    assert len(learner.edges_) == 39 and connected_components(adjacency, directed=False)[0] == 1


@pytest.mark.parametrize("V", [1, 2, 3, 4, 7, 25])
@pytest.mark.parametrize("grouped", [False, True])
def test_dtg_search_evaluates_exactly_v_minus_2_squared_conditional_entropies(V, grouped, monkeypatch):
    """(V-2) + 2 sum_{f=0}^{V-3} f = (V-2)^2 for V >= 3, counted independently by a wrapper.

    Scalar vertices take the variance fast path; 1-D groups take the batched path through
    conditional_entropies, whose calls the wrapper counts.  The counts must agree.
    """
    calls = []
    real = dtg_module.conditional_entropies

    def counting(S, classes, free, given, given_logdet):
        out = real(S, classes, free, given, given_logdet)
        calls.append(int(np.isfinite(out).sum()))  # entropies actually produced
        return out

    monkeypatch.setattr(dtg_module, "conditional_entropies", counting)
    _, S = gaussian_data(V, 10 * V + 10, np.random.default_rng(V))
    learner = make_covariance("dtg", groups=[[v] for v in range(V)] if grouped else None)
    learner.fit(S)
    expected = (V - 2) ** 2 if V >= 3 else 0
    assert learner.n_entropy_evals_ == expected == dtg_entropy_evaluations(V)
    if grouped:
        assert sum(calls) == expected
        # One batch against the first pair, then one (the two new edges) per attachment but the last.
        assert len(calls) == max(V - 2, 0)


def test_scalar_fast_path_and_grouped_search_find_the_same_graph():
    _, S = gaussian_data(30, 400, np.random.default_rng(5))
    a = make_covariance("dtg")
    b = make_covariance("dtg", groups=[[v] for v in range(30)])
    ga, gb = a.fit(S), b.fit(S)
    assert a.greedy_entropy_ == pytest.approx(b.greedy_entropy_, rel=1e-12)
    np.testing.assert_allclose(ga.precision_, gb.precision_, rtol=1e-9, atol=1e-12)


def test_dtg_never_fits_worse_than_the_chow_liu_tree():
    """The tree-embedded DTG bounds the search: h(A | p, q) <= h(A | p) for every vertex."""
    rng = np.random.default_rng(11)
    origins = set()
    for _ in range(60):
        D = 10
        A = rng.standard_normal((D, D)) * (rng.random((D, D)) < 0.3)
        X = rng.multivariate_normal(np.zeros(D), A @ A.T + 0.1 * np.eye(D), size=200)
        X -= X.mean(axis=0)
        S = X.T @ X / len(X)
        dtg = make_covariance("dtg", variance_floor=0.0)
        tree = make_covariance("tree", variance_floor=0.0)
        ll_dtg, ll_tree = dtg.fit(S).logpdf(X).mean(), tree.fit(S).logpdf(X).mean()
        assert ll_dtg >= ll_tree - 1e-9
        assert dtg.total_entropy_ == min(dtg.greedy_entropy_, dtg.tree_entropy_)
        # Maximum likelihood is minimum entropy: the mean log-likelihood is -total entropy.
        assert ll_dtg == pytest.approx(-dtg.total_entropy_, rel=1e-9)
        origins.add(dtg.origin_)
    assert origins == {"greedy", "tree"}  # both candidates win somewhere on such data


# --------------------------------------------------------------------------- singularity
def test_full_on_fewer_frames_than_dimensions_raises_naming_the_structure():
    rng = np.random.default_rng(7)
    X = rng.normal(size=(8, 15))
    S = X.T @ X / len(X)  # rank 8 < 15
    with pytest.raises(SingularCovarianceError) as info:
        fit("full", S)
    err = info.value
    assert err.structure == "full" and "full" in str(err)
    assert err.min_eigenvalue <= 1e-12 * np.trace(S)
    assert err.condition_number > 1e12
    assert err.block == tuple(range(15))


def test_constant_dimension_breaks_full_but_graph_structures_floor_it():
    rng = np.random.default_rng(8)
    X, _ = gaussian_data(10, 300, rng)
    X[:, 4] = 0.0  # a joint that never moves: zero residual variance
    S = X.T @ X / len(X)
    with pytest.raises(SingularCovarianceError) as info:
        fit("full", S)
    assert info.value.min_eigenvalue <= 1e-12 and info.value.condition_number > 1e12
    floor = 1e-6
    for name in ["dtg", "tree", "diag"]:
        learner, g = fit(name, S, variance_floor=floor)
        assert learner.floor_uses_ > 0, name
        assert np.isfinite(g.logpdf(X)).all(), name
        # Every clique now has its smallest eigenvalue at (or above) the floor.
        assert min(np.linalg.eigvalsh(c)[0] for c in g.clique_covs) >= floor * (1 - 1e-6), name
        with pytest.raises(SingularCovarianceError) as info:
            fit(name, S, variance_floor=0.0)
        assert info.value.structure == name and 4 in info.value.block
    # Explicit regularisation makes full fit: Sigma = S + r I, smallest eigenvalue exactly r.
    r = 1e-3
    _, g = fit("full", S, regularization=r)
    assert np.isfinite(g.logpdf(X)).all()
    assert np.linalg.eigvalsh(np.linalg.inv(g.precision_))[0] == pytest.approx(r, rel=1e-6)


# --------------------------------------------------------------------------- PCA
def pca_data(eigenvalues, rng, n=500):
    """Frames whose covariance (1/n) is exactly Q diag(eigenvalues) Q^T, and Q."""
    D = len(eigenvalues)
    Z = rng.normal(size=(n, D))
    Z -= Z.mean(axis=0)
    Z = Z @ np.linalg.inv(np.linalg.cholesky(Z.T @ Z / n)).T  # sample covariance exactly I
    Q, _ = np.linalg.qr(rng.normal(size=(D, D)))
    return Z * np.sqrt(eigenvalues) @ Q.T + rng.normal(size=D), Q


LAMBDAS = np.array([5.0, 3.0, 1.0, 0.5, 0.3, 0.2])  # ratios .5 .3 .1 .05 .03 .02


@pytest.mark.parametrize("n_components, k", [(2, 2), (0.85, 3), (0.9, 3), (0.91, 4), (0.999, 6)])
def test_pca_resolves_k_from_count_or_fraction(n_components, k):
    X, Q = pca_data(LAMBDAS, np.random.default_rng(9))
    learner = make_covariance("pca", n_components=n_components)
    learner.prepare(X)
    assert learner.n_components_ == k
    np.testing.assert_allclose(learner.explained_variance_ratio_, LAMBDAS / LAMBDAS.sum(), atol=1e-12)
    np.testing.assert_allclose(np.abs(learner.basis_.T @ Q), np.eye(6), atol=1e-10)
    np.testing.assert_allclose(learner.center_, X.mean(axis=0))


def test_pca_density_is_a_proper_gaussian_in_d_dims():
    rng = np.random.default_rng(10)
    X, _ = pca_data(LAMBDAS, rng)
    R = X - X.mean(axis=0)
    S = R.T @ R / len(R) + 0.05 * random_covariance(6, rng)  # a component scatter, not the frame one
    learner, g = fit("pca", S, X, n_components=2)
    U = learner.basis_
    Uk = U[:, :2]
    sigma2 = (np.trace(S) - np.trace(Uk.T @ S @ Uk)) / 4
    assert learner.residual_variance_ == pytest.approx(sigma2, rel=1e-12)
    inner = np.zeros((6, 6))
    inner[:2, :2] = Uk.T @ S @ Uk
    inner[2:, 2:] = sigma2 * np.eye(4)
    cov = U @ inner @ U.T
    Y = rng.normal(size=(40, 6))
    np.testing.assert_allclose(g.logpdf(Y), multivariate_normal(np.zeros(6), cov).logpdf(Y), atol=1e-10)
    np.testing.assert_allclose(g.logpdf(Y), junction_tree_logpdf(g, Y), atol=1e-10)


def test_pca_project_is_idempotent_and_exact_at_full_rank():
    rng = np.random.default_rng(11)
    X, _ = pca_data(LAMBDAS, rng)
    learner = make_covariance("pca", n_components=3)
    learner.prepare(X)
    P = learner.project(X)
    np.testing.assert_allclose(learner.project(P), P, atol=1e-12)
    # The reconstruction error is the discarded variance: 0.5 + 0.3 + 0.2 per frame.
    assert np.mean(np.sum((X - P) ** 2, axis=1)) == pytest.approx(LAMBDAS[3:].sum(), rel=1e-10)
    full = make_covariance("pca", n_components=6)
    full.prepare(X)
    np.testing.assert_allclose(full.project(X), X, atol=1e-12)


def test_pca_residual_floor_and_singular_subspace():
    rng = np.random.default_rng(12)
    X, _ = pca_data(np.array([5.0, 3.0, 1.0, 0.0, 0.0, 0.0]), rng)  # frames in a 3-D subspace
    S = np.cov(X.T, bias=True)
    learner, g = fit("pca", S, X, n_components=3, variance_floor=1e-4)
    assert learner.floor_uses_ == 1 and learner.residual_variance_ == 1e-4
    assert np.isfinite(g.logpdf(X)).all()
    with pytest.raises(SingularCovarianceError) as info:  # the subspace block is never floored
        fit("pca", S, X, n_components=4)
    assert info.value.structure == "pca" and info.value.block == (0, 1, 2, 3)


def test_pca_bad_configuration_raises_clear_errors():
    X, _ = pca_data(LAMBDAS, np.random.default_rng(13))
    with pytest.raises(RuntimeError, match="prepare"):
        make_covariance("pca", n_components=2).fit(np.eye(6))
    with pytest.raises(ValueError, match="n_components=7 exceeds the data dimension D=6"):
        make_covariance("pca", n_components=7).prepare(X)
    for bad in [0, -1, 1.0, 1.5, 0.0, True, "3"]:
        with pytest.raises(ValueError, match="n_components"):
            make_covariance("pca", n_components=bad)
    learner = make_covariance("pca", n_components=2)
    learner.prepare(X)
    with pytest.raises(ValueError, match="prepared on 6"):
        learner.fit(np.eye(5))


def test_pca_state_round_trip(tmp_path):
    rng = np.random.default_rng(14)
    X, _ = pca_data(LAMBDAS, rng)
    learner, g = fit("pca", np.cov(X.T, bias=True), X, n_components=0.85, regularization=1e-3)
    params = learner.get_params()
    assert params["n_components"] == 0.85 and params["regularization"] == 1e-3
    np.savez(tmp_path / "pca.npz", **learner.state_arrays())
    restored = make_covariance("pca", **params)
    restored.load_state_arrays(np.load(tmp_path / "pca.npz"))
    assert restored.n_components_ == 3
    g2 = restored.fit(np.cov(X.T, bias=True))
    np.testing.assert_array_equal(g2.logpdf(X), g.logpdf(X))
    np.testing.assert_array_equal(restored.project(X), learner.project(X))


# --------------------------------------------------------------------------- persistence, sampling
@pytest.mark.parametrize("name", sorted(STRUCTURES))
def test_to_arrays_from_arrays_round_trip(name, tmp_path):
    rng = np.random.default_rng(15)
    X, S = gaussian_data(9, 200, rng)
    _, g = fit(name, S, X, **({"n_components": 4} if name == "pca" else {}))
    np.savez(tmp_path / "g.npz", **g.to_arrays())
    g2 = StructuredGaussian.from_arrays(name, np.load(tmp_path / "g.npz"))
    np.testing.assert_array_equal(g2.logpdf(X), g.logpdf(X))
    assert g2.logdet_ == g.logdet_


@pytest.mark.parametrize("name", ["dtg", "tree", "pca"])
def test_sample_covariance_matches_model_covariance(name):
    rng = np.random.default_rng(16)
    D = 6
    X, S = gaussian_data(D, 300, rng)
    _, g = fit(name, S, X, **({"n_components": 3} if name == "pca" else {}))
    n = 200_000
    Y = g.sample(n, random_state=17)
    Sigma = g.covariance()
    # Zero-mean Gaussian: Var(y_i y_j) = S_ii S_jj + S_ij^2, so the standard error of an
    # entry of Y^T Y / n is sqrt((S_ii S_jj + S_ij^2) / n).  5 standard errors per entry
    # bound the family-wise false alarm over 21 entries at ~1e-5.
    se = np.sqrt((np.outer(np.diag(Sigma), np.diag(Sigma)) + Sigma ** 2) / n)
    assert np.all(np.abs(Y.T @ Y / n - Sigma) <= 5 * se)
    assert np.abs(Y.mean(axis=0)).max() <= 5 * np.sqrt(np.diag(Sigma).max() / n)


def test_make_covariance_names_and_unknown_name():
    for name, cls in STRUCTURES.items():
        assert isinstance(make_covariance(name), cls) and cls.name == name
    with pytest.raises(ValueError, match="unknown structure 'gauss'"):
        make_covariance("gauss")


# --------------------------------------------------------------------------- compiled / fast paths
# Each fast path against the numpy code it replaced (kept here as the reference), exactly
# where the operations are the same, to round-off where only the summation order changed.
def _greedy_scalar_numpy(S, first):
    """The numpy attachment loop DTGCovariance._greedy_scalar used before it was compiled."""
    V = len(S)
    d = np.diagonal(S).copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        var1 = d[None, :] - S * S / d[:, None]
        ratio = S / d[:, None]
        usable = (var1 > 0) & (d[:, None] > 0)

    def edge_variances(a, b, out):
        if not usable[a, b]:
            out.fill(np.inf)
            return out
        np.multiply(ratio[a], S[a, b], out=out)
        np.subtract(S[b], out, out=out)
        np.multiply(out, out, out=out)
        np.divide(out, var1[a, b], out=out)
        return np.subtract(var1[a], out, out=out)

    def edge_variance(a, b, A):
        if not usable[a, b]:
            return np.inf
        cov = S[b, A] - ratio[a, A] * S[a, b]
        return var1[a, A] - cov * cov / var1[a, b]

    with np.errstate(invalid="ignore"):
        best_var = edge_variances(*first, np.empty(V))
        best_step = np.full(V, -1, dtype=np.intp)
        placed = np.zeros(V)
        placed[list(first)] = np.inf
        best_var[list(first)] = np.inf
        vb, vc, better = np.empty(V), np.empty(V), np.empty(V, dtype=bool)
        triangles, chosen = [], np.empty(V - 2)
        for step in range(V - 2):
            A = int(best_var.argmin())
            chosen[step] = best_var[A]
            k = int(best_step[A])
            if k < 0:
                b, c = first
            else:
                a, p, q = triangles[k]
                b, c = (a, q) if edge_variance(a, q, A) < edge_variance(a, p, A) else (a, p)
            triangles.append((A, b, c))
            best_var[A] = placed[A] = np.inf
            if V - 3 - step == 0:
                break
            edge_variances(A, b, vb)
            edge_variances(A, c, vc)
            np.minimum(vb, vc, out=vb)
            np.add(vb, placed, out=vb)
            np.less(vb, best_var, out=better)
            np.minimum(best_var, vb, out=best_var)
            np.copyto(best_step, step, where=better)
    return triangles, chosen


def _prim_numpy(weights):
    """The numpy Prim loop maximum_spanning_tree used before it was compiled (unsorted)."""
    V = len(weights)
    best = weights[0].copy()
    closed = np.zeros(V)
    best[0] = closed[0] = -np.inf
    parent = np.zeros(V, dtype=np.intp)
    row, closer = np.empty(V), np.empty(V, dtype=bool)
    edges = np.empty((V - 1, 2), dtype=int)
    for i in range(V - 1):
        v = int(best.argmax())
        edges[i] = parent[v], v
        best[v] = closed[v] = -np.inf
        np.add(weights[v], closed, out=row)
        np.greater(row, best, out=closer)
        np.copyto(best, row, where=closer)
        np.copyto(parent, v, where=closer)
    return edges


def _floor_numpy(S, cliques, floor):
    """The one-clique-at-a-time floor loop of CovarianceLearner.apply_floor (before)."""
    S = S.copy()
    floored = np.zeros(len(cliques), dtype=bool)
    for _ in range(10):
        low = []
        for k in sorted({len(c) for c in cliques}):
            pos = [i for i, c in enumerate(cliques) if len(c) == k]
            idx = np.stack([cliques[i] for i in pos])
            wmin = np.linalg.eigvalsh(S[idx[:, :, None], idx[:, None, :]])[:, 0]
            low += [(p, w) for p, w in zip(pos, wmin) if w < floor * (1 - 1e-9)]
        if not low:
            break
        for p, w in low:
            S[cliques[p], cliques[p]] += floor - w
            floored[p] = True
    return S, int(floored.sum())


def _tied_covariance(V, rng):
    """Integer-valued SPD matrix: many exactly equal conditional variances (ties)."""
    A = rng.integers(-1, 2, size=(V, V)).astype(float)
    return A @ A.T + V * np.eye(V)


@pytest.mark.parametrize("seed", range(12))
def test_compiled_greedy_dtg_equals_the_numpy_loop(seed):
    from sdtg.structure import kernels
    rng = np.random.default_rng(seed)
    V = [3, 4, 9, 40, 120, 61][seed % 6]
    S = _tied_covariance(V, rng) if seed % 2 else random_covariance(V, rng, ridge=1e-3)
    if seed % 4 == 3:                       # a constant dimension: unusable edges
        S[5 % V] = S[:, 5 % V] = 0.0
    first = (int(rng.integers(V)), None)
    first = (first[0], (first[0] + 1 + int(rng.integers(V - 1))) % V)
    ref_tri, ref_chosen = _greedy_scalar_numpy(S, first)
    d = np.diagonal(S).copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        var1 = d[None, :] - S * S / d[:, None]
        ratio = S / d[:, None]
        usable = (var1 > 0) & (d[:, None] > 0)
    tri, chosen = kernels.greedy_scalar(S, var1, ratio, usable, *first)
    assert [tuple(t) for t in tri.tolist()] == ref_tri
    np.testing.assert_array_equal(chosen[:len(ref_tri)], ref_chosen[:len(ref_tri)])


@pytest.mark.parametrize("seed", range(6))
def test_compiled_prim_equals_the_numpy_loop_ties_included(seed):
    from sdtg.structure import kernels
    rng = np.random.default_rng(seed)
    V = [2, 3, 10, 50, 120, 33][seed]
    W = rng.integers(0, 3, size=(V, V)).astype(float) if seed % 2 else rng.random((V, V))
    W = W + W.T
    np.testing.assert_array_equal(kernels.prim_finite(W), _prim_numpy(W))


@pytest.mark.parametrize("seed", range(8))
def test_compiled_tree_bfs_equals_scipy_breadth_first_order(seed):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    from sdtg.structure import kernels
    rng = np.random.default_rng(seed)
    V = [2, 3, 5, 17, 60, 120, 8, 33][seed]
    # A random tree (each vertex joins an earlier one), relabelled at random.
    perm = rng.permutation(V)
    edges = np.array([(perm[rng.integers(v)], perm[v]) for v in range(1, V)], dtype=int).reshape(-1, 2)
    root = int(rng.integers(V))
    graph = csr_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]],
                                                  np.r_[edges[:, 1], edges[:, 0]])), shape=(V, V))
    graph.sort_indices()
    ref_order, ref_parent = breadth_first_order(graph, root, directed=True, return_predecessors=True)
    order, parent = kernels.tree_bfs(edges, V, root)
    np.testing.assert_array_equal(order, ref_order)
    np.testing.assert_array_equal(np.where(parent < 0, -9999, parent), ref_parent)


@pytest.mark.parametrize("grouped", [False, True])
def test_vectorised_floor_equals_the_clique_loop(grouped):
    rng = np.random.default_rng(11)
    D = D_GROUPED
    X = rng.normal(size=(30, D))
    X[:, 3] = X[:, 4]                       # an exactly dependent pair, and a constant:
    X[:, 7] = 0.0                           # both push cliques below the floor
    S = X.T @ X / 30
    learner = make_covariance("dtg", variance_floor=0.05, groups=UNEQUAL_GROUPS if grouped else None)
    g = learner.fit(S)
    cliques = g.cliques
    learner2 = make_covariance("dtg", variance_floor=0.05)
    got = learner2.apply_floor(S, cliques)
    ref, n = _floor_numpy(S, cliques, 0.05)
    np.testing.assert_array_equal(got, ref)
    assert learner2.floor_uses_ == n > 0


def _dense_logpdf(g, R):
    """log N(r; 0, Sigma) from the dense precision: the reference the fast paths must equal."""
    quad = np.einsum("ni,ij,nj->n", R, g.precision_, R)
    return -0.5 * (g.dim * np.log(2 * np.pi) + g.logdet_ + quad)


@pytest.mark.parametrize("name", ["full", "diag", "tree", "dtg", "pca"])
@pytest.mark.parametrize("block", ["dim", "joint"])
def test_fast_logpdf_equals_the_dense_precision_on_random_spd(name, block):
    rng = np.random.default_rng(21)
    D = 40 if block == "dim" else D_GROUPED
    X, S = gaussian_data(D, 500, rng)
    opts = {"groups": UNEQUAL_GROUPS} if block == "joint" else {}
    learner = make_covariance(name, **opts, **({"n_components": 6} if name == "pca" else {}))
    if name == "pca":
        learner.prepare(X)
    g = learner.fit(S)
    R = rng.normal(size=(300, D)) * 3.0
    ref = _dense_logpdf(g, R)
    atol = 1e-12 * np.abs(ref).max()
    # Every evaluation plan this Gaussian can take: forced sparse, forced Cholesky.
    plans = set()
    for fraction in (1.0, 0.0):
        g.SPARSE_FRACTION = fraction
        g._plan = None
        plans.add(g._quadratic_plan()[0])
        np.testing.assert_allclose(g.logpdf(R), ref, rtol=0, atol=atol)
        Yt = np.ascontiguousarray((R if g.basis is None else R @ g.basis).T)
        np.testing.assert_allclose(g.logpdf_columns(Yt), ref, rtol=0, atol=atol)
    assert plans == ({"diag"} if (name, block) == ("diag", "dim") else {"sparse", "chol"})


@pytest.mark.parametrize("name, plan", [("full", "chol"), ("diag", "diag"), ("tree", "sparse"),
                                        ("dtg", "sparse"), ("pca", "sparse")])
def test_paper_size_plans(name, plan):
    """At D = 120 (the paper's pose vector) each structure takes its intended fast path."""
    rng = np.random.default_rng(2)
    X, S = gaussian_data(120, 600, rng)
    learner = make_covariance(name, **({"n_components": 10} if name == "pca" else {}))
    if name == "pca":
        learner.prepare(X)
    assert learner.fit(S)._quadratic_plan()[0] == plan


def test_cholesky_inverse_raises_as_eigh_did():
    """Singular and ill-conditioned blocks: the same error numbers as the eigh path."""
    from sdtg.structure.gaussian import _invert_chol, _invert_eigh
    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 12, 30))
    good = A @ np.swapaxes(A, 1, 2) / 30 + 1e-3 * np.eye(12)
    inv_c, ld_c = _invert_chol(good, [np.arange(12)] * 3, "full", 1e12, "clique")
    inv_e, ld_e = _invert_eigh(good, [np.arange(12)] * 3, "full", 1e12, "clique")
    np.testing.assert_allclose(inv_c, inv_e, rtol=0, atol=1e-11 * np.abs(inv_e).max())
    np.testing.assert_allclose(ld_c, np.linalg.slogdet(good)[1], rtol=0, atol=1e-11)
    singular = good.copy()
    singular[1] = A[1, :, :5] @ A[1, :, :5].T                       # rank 5 < 12
    V, w = np.linalg.eigh(np.diag(np.logspace(0, 10, 12)))[1], np.logspace(0, 10, 12)
    ill = good.copy()
    ill[2] = (V * w) @ V.T                                           # PD, cond 1e10
    for stack, thr in ((singular, 1e12), (ill, 1e8)):
        errs = []
        for invert in (_invert_chol, _invert_eigh):
            with pytest.raises(SingularCovarianceError) as info:
                invert(stack, [np.arange(12)] * 3, "full", thr, "clique")
            errs.append(info.value)
        assert (errs[0].min_eigenvalue, errs[0].condition_number, errs[0].block) == \
            (errs[1].min_eigenvalue, errs[1].condition_number, errs[1].block)
    assert errs[0].condition_number == pytest.approx(1e10, rel=1e-6)


def test_refit_counts_its_floors():
    """Floors applied while refitting a fixed graph are counted (issue 11 item 2).

    Ground truth by hand: dimension 2 has variance 1e-6 < floor 0.01 and lies in both
    cliques, so both are floored once (first pass); the result is the floored scatter's
    blocks: S_22 = 1e-6 + 2 * (0.01 - 1e-6).  A refit learns no graph: ``n_fits_`` stays 0.
    """
    learner = make_covariance("dtg", variance_floor=0.01)
    S = np.diag([1.0, 2.0, 1e-6, 3.0])
    like = StructuredGaussian("dtg", 4, [np.array([0, 1, 2]), np.array([3, 1, 2])],
                              [np.array([1, 2])],
                              [np.diag([1.0, 2.0, 1.0]), np.diag([3.0, 2.0, 1.0])], [np.diag([2.0, 1.0])])
    assert learner.floor_uses_ == 0
    g = learner.refit(S, like)
    assert learner.floor_uses_ == 2 and learner.n_fits_ == 0
    assert g.clique_covs[0][2, 2] == pytest.approx(1e-6 + 2 * (0.01 - 1e-6), rel=1e-12)
    assert g.separator_covs[0][1, 1] == g.clique_covs[1][2, 2]
    assert [c.tolist() for c in g.cliques] == [[0, 1, 2], [3, 1, 2]]


@pytest.mark.parametrize("name", ["tree", "dtg"])
def test_refit_on_a_new_scatter_keeps_the_graph_and_matches_its_marginals(name):
    """Refitting graph G (learned on S1) to S2: the cliques are G's, and every clique and
    separator block is S2's marginal there plus the learner's ridge (read off S2 directly)."""
    rng = np.random.default_rng(4)
    A, B = rng.normal(size=(7, 7)), rng.normal(size=(7, 7))
    S1, S2 = A @ A.T + 7 * np.eye(7), B @ B.T + 7 * np.eye(7)
    learner = make_covariance(name, regularization=0.25)
    like = learner.fit(S1)
    g = learner.refit(S2, like)
    assert [c.tolist() for c in g.cliques] == [c.tolist() for c in like.cliques]
    S2r = S2 + 0.25 * np.eye(7)   # well above the floor: no floor applies
    for c, C in zip(g.cliques, g.clique_covs):
        np.testing.assert_allclose(C, S2r[np.ix_(c, c)], rtol=1e-14)
    for s, C in zip(g.separators, g.separator_covs):
        np.testing.assert_allclose(C, S2r[np.ix_(s, s)], rtol=1e-14)
    assert learner.floor_uses_ == 0 and learner.n_fits_ == 1
    assert STRUCTURES[name].learns_graph and not STRUCTURES["full"].learns_graph


def test_refit_refuses_a_subspace_gaussian_and_a_wrong_dimension():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(60, 6))
    pca = make_covariance("pca", n_components=2)
    pca.prepare(X)
    g = pca.fit(np.cov(X.T))
    with pytest.raises(ValueError, match="subspace basis"):
        make_covariance("dtg").refit(np.cov(X.T), g)
    like = make_covariance("tree").fit(np.eye(4))
    with pytest.raises(ValueError, match="dimension 4"):
        make_covariance("tree").refit(np.eye(5), like)
