"""Chow-Liu tree: the maximum-likelihood tree-structured Gaussian (DESIGN section 2).

The tree maximising the likelihood is the maximum spanning tree of the pairwise mutual
information (Chow & Liu 1968).  For Gaussian vertices

    scalar vertices : MI(i, j) = -0.5 log(1 - rho_ij^2)
    vertex groups   : MI(A, B) = h(A) + h(B) - h(AB)
                               = 0.5 (log det S_AA + log det S_BB - log det S_{AB,AB})

As a junction tree the cliques are the edges and each vertex of degree d is a separator
d - 1 times, so log p(x) = sum_edges log N(x_uv) - sum_v (deg v - 1) log N(x_v).
"""
from __future__ import annotations

import numpy as np

from sdtg.structure import kernels
from sdtg.structure.base import CovarianceLearner
from sdtg.structure.entropy import pair_logdets, scalar_submatrix, vertex_logdets


def mutual_information(S: np.ndarray, vertices: list[np.ndarray]) -> np.ndarray:
    """Gaussian mutual information of every vertex pair -> (V, V), symmetric, zero diagonal.

    Parameters
    ----------
    S : ndarray (D, D)
        Scatter (covariance) matrix.
    vertices : list of ndarray of int
        Dimensions of each vertex.

    Notes
    -----
    Scalar vertices use the closed form from the correlation matrix (``log1p`` keeps weak
    correlations accurate); groups use batched log-determinants.  A pair involving a
    zero-variance vertex gets MI 0 (undefined, and that vertex carries no information);
    round-off negatives are clipped to 0.
    """
    C = scalar_submatrix(S, vertices)
    if C is not None:
        var = np.diag(C)
        with np.errstate(divide="ignore", invalid="ignore"):
            rho2 = C ** 2 / np.outer(var, var)
            mi = -0.5 * np.log1p(-np.minimum(rho2, 1.0))
    else:
        ld = vertex_logdets(S, vertices)
        with np.errstate(invalid="ignore"):
            mi = 0.5 * (ld[:, None] + ld[None, :] - pair_logdets(S, vertices))
    mi = np.where(np.isnan(mi), 0.0, np.maximum(mi, 0.0))
    finite = mi[np.isfinite(mi)]
    # A perfectly dependent pair (MI = inf) must stay the strongest edge but keep the
    # spanning-tree weights finite.
    mi = np.where(np.isinf(mi), (finite.max() if finite.size else 0.0) + 1.0, mi)
    np.fill_diagonal(mi, 0.0)
    return mi


def maximum_spanning_tree(weights: np.ndarray) -> np.ndarray:
    """Edges (V - 1, 2) of a maximum spanning tree of the complete graph with ``weights``.

    Dense Prim's algorithm, O(V^2): every pair is an edge, so the dense form needs no
    sparse graph (whose convention reads a weight of 0 as "no edge") and is several times
    faster than ``scipy.sparse.csgraph.minimum_spanning_tree`` here.  The loop over
    vertices is the greedy recursion itself; each step is vectorised.  Ties go to the
    lowest vertex index.  Edges are returned with ``u < v``, sorted.  Finite weights take
    a compiled loop (:func:`sdtg.structure.kernels.prim_finite`).
    """
    V = len(weights)
    if V < 2:
        return np.zeros((0, 2), dtype=int)
    weights = np.asarray(weights, dtype=float)
    if not np.isfinite(weights).all():
        return _prim_masked(weights)
    # Finite weights: the O(V^2) loop compiled (the same operations as the numpy loop
    # it replaced: a tree vertex's ``best`` is -inf and every later row gets ``closed``
    # (0 / -inf) added, so the first-maximum rule picks the same vertices, ties included).
    edges = kernels.prim_finite(weights).astype(int)
    return _sorted_edges(edges)


def _prim_masked(weights: np.ndarray) -> np.ndarray:
    """Dense Prim with explicit masks, for weights that contain inf or NaN."""
    V = len(weights)
    in_tree = np.zeros(V, dtype=bool)
    in_tree[0] = True
    best = weights[0].astype(float).copy()
    parent = np.zeros(V, dtype=int)
    edges = np.empty((V - 1, 2), dtype=int)
    for i in range(V - 1):
        v = int(np.argmax(np.where(in_tree, -np.inf, best)))
        edges[i] = parent[v], v
        in_tree[v] = True
        closer = ~in_tree & (weights[v] > best)
        best[closer] = weights[v, closer]
        parent[closer] = v
    return _sorted_edges(edges)


def _sorted_edges(edges: np.ndarray) -> np.ndarray:
    edges.sort(axis=1)
    return edges[np.lexsort((edges[:, 1], edges[:, 0]))]


class ChowLiuCovariance(CovarianceLearner):
    """Tree-structured Gaussian over vertices, learned by Chow-Liu (structure ``"tree"``).

    Parameters are those of :class:`~sdtg.structure.base.CovarianceLearner`.

    Attributes
    ----------
    edges_ : ndarray (V - 1, 2) of int
        Vertex pairs of the tree of the last fit (``u < v``).
    mutual_information_ : ndarray (V, V)
        Pairwise mutual information of the last fit (nats), on the scatter the tree was
        learned from (the scatter plus ``variance_floor * I``).
    """

    name = "tree"
    learns_graph = True

    def learn_tree(self, S, vertices):
        """Cliques (the tree's edges) and separators (vertex v repeated deg(v) - 1 times)."""
        V = len(vertices)
        self.mutual_information_ = mutual_information(S, vertices)
        self.edges_ = maximum_spanning_tree(self.mutual_information_)
        if V == 1:
            return [(0,)], []
        degree = np.bincount(self.edges_.ravel(), minlength=V)
        separators = [(v,) for v in range(V) for _ in range(degree[v] - 1)]
        return [tuple(e) for e in self.edges_], separators
