"""Decomposable triangulated graph (DTG): greedy entropy search (DESIGN section 2, paper eq. 6).

Song, Goncalves & Perona (2001/2003).  A DTG is built by elimination order: a first pair
(B, C), then vertices attached one at a time to an existing edge, each new vertex A with
its edge (B, C) forming a triangle.  Its density (paper eq. 6)

    p(x) = p(x_B0, x_C0) prod_i p(x_Ai | x_Bi, x_Ci)

has expected log-likelihood -[h(B0, C0) + sum_i h(A_i | B_i, C_i)] on the scatter it is
fitted to, so maximum likelihood is minimum total entropy.  The greedy search, on
Gaussian entropies h(X_A) = 0.5(|A| log(2 pi e) + log det S_AA):

1. start from the pair (B, C) of lowest joint entropy h(B, C);
2. attach the free vertex A to the existing edge (B, C) minimising
   h(A | B, C) = h(ABC) - h(BC); the first attachment makes the first triangle, and each
   triangle adds the edges AB and AC;
3. each free vertex keeps its best edge so far; after an attachment it is compared only
   against the two new edges.

Cost in conditional entropies (vertices V >= 3): V - 2 against the first pair, then
2 * (number of free vertices) after each of the V - 2 attachments,

    (V - 2) + 2 * sum_{f=0}^{V-3} f = (V - 2) + (V - 3)(V - 2) = (V - 2)^2,

plus V (V - 1) / 2 pair entropies for step 1 -- O(V^2), against O(V^3) for re-scoring
every (vertex, edge) pair at every step.

As a junction tree: cliques are the triangles, each triangle after the first has the edge
it attached to as separator.

Never worse than the Chow-Liu tree.  The greedy search alone can end with a larger total
entropy than the Chow-Liu tree (seen on walker data and in about 5% of random
covariances), which would break the ordering full >= DTG >= tree >= diag of DESIGN
section 2.  Any spanning tree embeds in a DTG: walk the tree from one end of its
strongest edge and attach every vertex A to the edge (parent(A), parent(parent(A)));
since conditioning never raises entropy, h(A | p, q) <= h(A | p), so that DTG's total
entropy is at most the tree's.  The search computes this tree-embedded DTG as well
(O(V^2) pairwise mutual informations, which the pair search already has, plus V - 2
conditional entropies) and keeps whichever has the lower total entropy, recording which
in ``origin_``.  Maximum likelihood equals minimum entropy, so the DTG then fits at
least as well as the tree on the data it is learned from.
"""
from __future__ import annotations

import numpy as np
from sdtg.structure import kernels
from sdtg.structure.base import CovarianceLearner
from sdtg.structure.entropy import (LOG_2PI_E, ScalarVertices, block_logdets, conditional_entropies,
                                    entropy, pair_logdets, scalar_dims, scalar_submatrix, size_classes)
from sdtg.structure.tree import maximum_spanning_tree, mutual_information


def dtg_entropy_evaluations(n_vertices: int) -> int:
    """Conditional entropies the greedy search evaluates for ``n_vertices``: (V - 2)^2, 0 if V < 3."""
    return (n_vertices - 2) ** 2 if n_vertices >= 3 else 0


class DTGCovariance(CovarianceLearner):
    """Gaussian whose graph is a greedy DTG over vertices (structure ``"dtg"``).

    Parameters
    ----------
    search : {"best", "greedy", "tree"}, default "best"
        Which graph the search returns: the lower-entropy one of the greedy DTG and the
        tree-embedded DTG (DESIGN section 2), or one of them only (to measure what each adds).
    **options
        Those of :class:`~sdtg.structure.base.CovarianceLearner`.

    Attributes
    ----------
    triangles_ : ndarray (V - 2, 3) of int
        Triangles of the last fit in attachment order, each as ``(A, B, C)``: vertex A
        attached to edge (B, C); the first row is the first triangle.  Empty for V < 3.
    n_entropy_evals_ : int
        Conditional entropies h(A | B, C) evaluated by the greedy search in the last fit
        (equals :func:`dtg_entropy_evaluations`); the tree embedding adds V - 2 more.
    total_entropy_ : float
        h(B0, C0) + sum_i h(A_i | B_i, C_i) of the graph kept by the last search (nats), on
        the scatter it was learned from (the scatter plus ``variance_floor * I``).
    greedy_entropy_, tree_entropy_ : float
        Total entropy of the greedy DTG and of the tree-embedded DTG of the last search.
    origin_ : {"greedy", "tree"}
        Which of the two the last search kept.
    """

    name = "dtg"
    learns_graph = True
    SEARCHES = ("best", "greedy", "tree")

    def __init__(self, variance_floor=None, search: str = "best", **options):
        if search not in self.SEARCHES:
            raise ValueError(f"search must be one of {self.SEARCHES}; got {search!r}")
        if variance_floor is not None:
            options["variance_floor"] = variance_floor
        super().__init__(**options)
        self.search = search

    def get_params(self) -> dict:
        """Constructor arguments, with ``search`` when it is not the default."""
        params = super().get_params()
        if self.search != "best":
            params["search"] = self.search
        return params

    def learn_tree(self, S, vertices):
        """Cliques (triangles) and separators (the edge each later triangle attached to)."""
        V = len(vertices)
        self.n_entropy_evals_ = 0
        self.triangles_ = np.zeros((0, 3), dtype=int)
        if V < 3:
            self.total_entropy_ = self.greedy_entropy_ = self.tree_entropy_ = np.nan
            self.origin_ = "greedy"
            return [tuple(range(V))], []
        sizes = (np.ones(V, dtype=int) if isinstance(vertices, ScalarVertices)
                 else np.array([len(v) for v in vertices]))
        pair_ld = pair_logdets(S, vertices)
        h_pair = entropy(pair_ld, sizes[:, None] + sizes[None, :])
        h_pair = np.where(np.isnan(h_pair), np.inf, h_pair)
        np.fill_diagonal(h_pair, np.inf)

        if self.groups is None:
            greedy, g_total = self._greedy_scalar(scalar_submatrix(S, vertices), h_pair)
        else:
            greedy, g_total = self._greedy(S, vertices, sizes, pair_ld, h_pair)
        tree, t_total = self._tree_embedding(S, vertices, sizes, h_pair)
        self.greedy_entropy_, self.tree_entropy_ = g_total, t_total
        if self.search == "best":
            self.origin_ = "greedy" if not (t_total < g_total) else "tree"
        else:
            self.origin_ = self.search
        triangles, total = (greedy, g_total) if self.origin_ == "greedy" else (tree, t_total)
        self.triangles_ = np.array(triangles, dtype=int).reshape(-1, 3)
        self.total_entropy_ = total
        # As (n, k) index arrays (no tuples to build and stack again in the fit).
        return self.triangles_.copy(), self.triangles_[1:, 1:].copy()

    def _greedy(self, S, vertices, sizes, pair_ld, h_pair):
        """The greedy search of Song et al.: triangles (A, B, C) in order and total entropy."""
        V = len(vertices)
        classes = size_classes(vertices)
        # Step 1: the pair of lowest joint entropy.
        b, c = np.unravel_index(int(np.argmin(h_pair)), h_pair.shape)
        total = float(h_pair[b, c])
        free = np.ones(V, dtype=bool)
        free[[b, c]] = False
        best_edge = np.tile([b, c], (V, 1))
        best_h = self._score(S, vertices, classes, free, [(b, c)], pair_ld)[0]

        triangles = []
        while free.any():
            candidates = np.flatnonzero(free)
            a = int(candidates[np.argmin(best_h[candidates])])
            b, c = (int(v) for v in best_edge[a])
            total += float(best_h[a])
            triangles.append((a, b, c))
            free[a] = False
            if not free.any():
                break
            # Step 3: only the two new edges can improve a free vertex's best edge
            # (ties keep the older edge, then AB over AC).
            h = self._score(S, vertices, classes, free, [(a, b), (a, c)], pair_ld)
            pick = np.argmin(h, axis=0)
            h_new = h[pick, np.arange(V)]
            better = h_new < best_h
            best_h[better] = h_new[better]
            best_edge[better, 0] = a
            best_edge[better, 1] = np.where(pick == 0, b, c)[better]
        return triangles, total

    def _greedy_scalar(self, S, h_pair):
        """:meth:`_greedy` for scalar vertices (``S`` indexed by vertex), on variances.

        h(A | u, v) = 0.5 (log(2 pi e) + log var(A | u, v)) is monotone in the conditional
        variance, so the search compares variances and takes logarithms only of the chosen
        ones.  With var(A | u) precomputed for every pair, an edge (a, b) gives

            var(A | a, b) = var(A | a) - cov(A, b | a)^2 / var(b | a),
            cov(A, b | a) = S_Ab - S_Aa S_ab / S_aa,

        a few operations per vertex and new edge.  The loop is the greedy recursion itself
        (each attachment depends on the last), so it is compiled
        (:func:`sdtg.structure.kernels.greedy_scalar`: O(V^2) scalar operations, no numpy
        calls per step); it records only the attachment step that last improved each
        vertex, and which of that step's two edges it was is recomputed for the chosen
        vertex alone, with the same floating-point operations (so the same ties).  The
        numpy loop it replaced is kept in the tests as the reference it must equal.
        """
        V = len(S)
        d = np.diagonal(S).copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            var1 = d[None, :] - S * S / d[:, None]          # var1[u, A] = var(A | u)
            ratio = S / d[:, None]                          # ratio[u, A] = S_uA / S_uu
            # Edge (a, b) conditions properly only if var(b | a) > 0 and S_aa > 0.
            usable = (var1 > 0) & (d[:, None] > 0)

        b, c = np.unravel_index(int(np.argmin(h_pair)), h_pair.shape)
        first = (int(b), int(c))
        total = float(h_pair[first])
        # The recursion itself, compiled.
        triangles, chosen = kernels.greedy_scalar(np.ascontiguousarray(S), var1, ratio, usable, *first)
        self.n_entropy_evals_ += dtg_entropy_evaluations(V)
        # A degenerate block (var <= 0) is perfect dependence: entropy -inf; the fit
        # that follows floors it or reports it as singular.
        with np.errstate(divide="ignore", invalid="ignore"):
            h = 0.5 * (LOG_2PI_E + np.log(chosen))
        h[~(chosen > 0)] = -np.inf
        for value in h.tolist():
            total += value
        return triangles, total

    def _tree_embedding(self, S, vertices, sizes, h_pair):
        """The DTG containing the Chow-Liu tree: triangles in order and total entropy."""
        V = len(vertices)
        # The same tree the Chow-Liu learner builds from this scatter.
        mi = mutual_information(S, vertices)
        edges = maximum_spanning_tree(mi)
        # Start from the strongest edge (r, s); breadth-first from r, neighbours in
        # ascending order (the CSR order of the sorted, symmetrised edge list).
        strongest = edges[np.argmax(mi[edges[:, 0], edges[:, 1]])]
        r, s0 = int(strongest[0]), int(strongest[1])
        order, parent = kernels.tree_bfs(edges, V, r)
        order = order[(order != r) & (order != s0)]
        p = parent[order]
        q = np.where(p == r, s0, parent[p])
        tri = np.stack([order, p, q], axis=1).astype(int)
        scalar = scalar_dims(vertices)
        if scalar is not None:
            dims = scalar[tri]
        else:
            dims = [np.concatenate([vertices[a], vertices[b], vertices[c]]) for a, b, c in tri]
        if isinstance(dims, np.ndarray):  # scalar vertices: one (V - 2, 3) batch
            joint = block_logdets(S, dims)
        else:
            joint = np.empty(len(tri))
            for k in {len(d) for d in dims}:
                pos = [i for i, d in enumerate(dims) if len(d) == k]
                joint[pos] = block_logdets(S, np.stack([dims[i] for i in pos]))
        with np.errstate(invalid="ignore"):
            h_cond = entropy(joint, sizes[tri].sum(axis=1)) - h_pair[tri[:, 1], tri[:, 2]]
        h_cond = np.where(np.isnan(h_cond), np.inf, h_cond)
        return tri, float(h_pair[r, s0] + h_cond.sum())

    def _score(self, S, vertices, classes, free, edges, pair_ld):
        """h(A | u, v) for every free A and each edge (u, v) -> (len(edges), V); counted."""
        self.n_entropy_evals_ += len(edges) * int(free.sum())
        given = [np.concatenate([vertices[u], vertices[v]]) for u, v in edges]
        logdets = [pair_ld[u, v] for u, v in edges]
        if len({len(g) for g in given}) == 1:  # equal-size edges go in one batch
            return conditional_entropies(S, classes, free, np.stack(given), logdets)
        return np.concatenate([conditional_entropies(S, classes, free, g, ld)
                               for g, ld in zip(given, logdets)])


