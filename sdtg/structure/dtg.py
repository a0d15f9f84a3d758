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
"""
from __future__ import annotations

import numpy as np

from sdtg.structure.base import CovarianceLearner
from sdtg.structure.entropy import conditional_entropies, entropy, pair_logdets, size_classes


def dtg_entropy_evaluations(n_vertices: int) -> int:
    """Conditional entropies the greedy search evaluates for ``n_vertices``: (V - 2)^2, 0 if V < 3."""
    return (n_vertices - 2) ** 2 if n_vertices >= 3 else 0


class DTGCovariance(CovarianceLearner):
    """Gaussian whose graph is a greedy DTG over vertices (structure ``"dtg"``).

    Parameters are those of :class:`~sdtg.structure.base.CovarianceLearner`.

    Attributes
    ----------
    triangles_ : ndarray (V - 2, 3) of int
        Triangles of the last fit in attachment order, each as ``(A, B, C)``: vertex A
        attached to edge (B, C); the first row is the first triangle.  Empty for V < 3.
    n_entropy_evals_ : int
        Conditional entropies h(A | B, C) evaluated in the last fit (equals
        :func:`dtg_entropy_evaluations`).
    total_entropy_ : float
        h(B0, C0) + sum_i h(A_i | B_i, C_i) of the last search (nats), on the scatter the
        graph was learned from (the scatter plus ``variance_floor * I``).
    """

    name = "dtg"

    def learn_tree(self, S, vertices):
        """Cliques (triangles) and separators (the edge each later triangle attached to)."""
        V = len(vertices)
        self.n_entropy_evals_ = 0
        self.triangles_ = np.zeros((0, 3), dtype=int)
        if V < 3:
            self.total_entropy_ = np.nan
            return [tuple(range(V))], []
        classes = size_classes(vertices)
        sizes = np.array([len(v) for v in vertices])

        # Step 1: the pair of lowest joint entropy.
        pair_ld = pair_logdets(S, vertices)
        h_pair = entropy(pair_ld, sizes[:, None] + sizes[None, :])
        h_pair = np.where(np.isnan(h_pair), np.inf, h_pair)
        np.fill_diagonal(h_pair, np.inf)
        b, c = np.unravel_index(int(np.argmin(h_pair)), h_pair.shape)
        total = float(h_pair[b, c])

        free = np.ones(V, dtype=bool)
        free[[b, c]] = False
        best_edge = np.tile([b, c], (V, 1))
        best_h = self._score(S, vertices, classes, free, [(b, c)], pair_ld)[0]

        triangles, separators = [], []
        while free.any():
            candidates = np.flatnonzero(free)
            a = int(candidates[np.argmin(best_h[candidates])])
            b, c = (int(v) for v in best_edge[a])
            total += float(best_h[a])
            if triangles:
                separators.append((b, c))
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

        self.triangles_ = np.array(triangles, dtype=int)
        self.total_entropy_ = total
        return triangles, separators

    def _score(self, S, vertices, classes, free, edges, pair_ld):
        """h(A | u, v) for every free A and each edge (u, v) -> (len(edges), V); counted."""
        self.n_entropy_evals_ += len(edges) * int(free.sum())
        given = [np.concatenate([vertices[u], vertices[v]]) for u, v in edges]
        logdets = [pair_ld[u, v] for u, v in edges]
        if len({len(g) for g in given}) == 1:  # equal-size edges go in one batch
            return conditional_entropies(S, classes, free, np.stack(given), logdets)
        return np.concatenate([conditional_entropies(S, classes, free, g, ld)
                               for g, ld in zip(given, logdets)])
