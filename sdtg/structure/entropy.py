"""Gaussian differential entropies of vertex sets, batched (DESIGN section 2).

The structure searches (Chow-Liu, DTG) only ever compare entropies of small vertex sets:

    h(X_A) = 0.5 (|A| log(2 pi e) + log det S_AA)

A *vertex* is a group of dimensions (one dimension for ``block="dim"``, e.g. a joint's
3-D exponential map for ``block="joint"``).  Vertices of equal size are stacked into an
index matrix so that each batch of set entropies is one fancy-indexing gather plus one
batched ``slogdet``; vertices of unequal size (e.g. a 1-D root height beside 3-D joints)
form separate size classes.

A block that is not positive definite gets log-determinant ``-inf`` (zero volume): the
searches never fail on it, and the fit that follows either floors it or raises
:class:`~sdtg.exceptions.SingularCovarianceError`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LOG_2PI_E = float(np.log(2.0 * np.pi * np.e))


@dataclass(frozen=True)
class SizeClass:
    """Vertices of one size: their ids and their dimensions as an index matrix.

    Attributes
    ----------
    size : int
        Dimensions per vertex.
    ids : ndarray (n,) of int
        Vertex ids (positions in the vertex list).
    dims : ndarray (n, size) of int
        ``dims[i]`` are the dimensions of vertex ``ids[i]``.
    """

    size: int
    ids: np.ndarray
    dims: np.ndarray


class ScalarVertices(list):
    """Vertices ``0 .. D-1`` of one dimension each (``block="dim"``), with ``dims = arange(D)``.

    The list of one-element index rows the searches expect; the searches recognise it
    and skip their per-vertex Python loops (a few hundred ``len`` and indexing calls per
    fit), computing the same numbers as for any list of one-element vertices.
    """

    def __init__(self, D: int):
        self.dims = np.arange(D)
        super().__init__(self.dims[:, None])


def scalar_dims(vertices) -> np.ndarray | None:
    """The dimension of each vertex (V,) if every vertex has one dimension, else None."""
    if isinstance(vertices, ScalarVertices):
        return vertices.dims
    if all(len(v) == 1 for v in vertices):
        return np.array([v[0] for v in vertices], dtype=int)
    return None


def scalar_submatrix(S: np.ndarray, vertices) -> np.ndarray | None:
    """``S[np.ix_(d, d)]`` for the dimensions ``d`` of scalar vertices (None if they are not).

    ``S`` itself when the vertices are all of its dimensions in order (the same entries;
    callers only read it).
    """
    d = scalar_dims(vertices)
    if d is None:
        return None
    if isinstance(vertices, ScalarVertices) and len(d) == len(S):
        return S
    return S[np.ix_(d, d)]


def size_classes(vertices: list[np.ndarray]) -> list[SizeClass]:
    """Group ``vertices`` (list of dimension-index arrays) by size, in increasing size."""
    sizes = np.array([len(v) for v in vertices], dtype=int)
    if (sizes < 1).any():
        raise ValueError(f"vertex {int(np.flatnonzero(sizes < 1)[0])} has no dimensions")
    out = []
    for k in np.unique(sizes):
        ids = np.flatnonzero(sizes == k)
        out.append(SizeClass(int(k), ids, np.stack([np.asarray(vertices[i], dtype=int) for i in ids])))
    return out


def block_logdets(S: np.ndarray, index: np.ndarray) -> np.ndarray:
    """log det S[index[i], index[i]] for every row of ``index`` (n, k) -> (n,).

    Non-positive-definite blocks give ``-inf``.  k = 1 and k = 2 use the closed forms
    (they are the bulk of the pair searches); larger blocks use a batched ``slogdet``.
    """
    index = np.asarray(index, dtype=int)
    n, k = index.shape
    if n == 0:
        return np.zeros(0)
    if k == 1:
        det = S[index[:, 0], index[:, 0]]
    elif k == 2:
        i, j = index[:, 0], index[:, 1]
        det = S[i, i] * S[j, j] - S[i, j] * S[j, i]
    else:
        sign, ld = np.linalg.slogdet(S[index[:, :, None], index[:, None, :]])
        return np.where(sign > 0, ld, -np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(det > 0, np.log(np.where(det > 0, det, 1.0)), -np.inf)


def vertex_logdets(S: np.ndarray, vertices: list[np.ndarray]) -> np.ndarray:
    """log det S_AA of every vertex A -> (V,)."""
    out = np.empty(len(vertices))
    for cls in size_classes(vertices):
        out[cls.ids] = block_logdets(S, cls.dims)
    return out


def pair_logdets(S: np.ndarray, vertices: list[np.ndarray]) -> np.ndarray:
    """log det S_{AB,AB} of every vertex pair -> (V, V), symmetric, diagonal NaN."""
    V = len(vertices)
    C = scalar_submatrix(S, vertices)
    if C is not None:
        # Scalar vertices: S_ii S_jj - S_ij S_ji for all pairs as whole-matrix operations,
        # the same floating-point operations per pair as the gathered form below.
        var = np.diagonal(C)
        det = var[:, None] * var[None, :] - C * C.T
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(det > 0, np.log(np.where(det > 0, det, 1.0)), -np.inf)
        np.fill_diagonal(out, np.nan)
        return out
    out = np.full((V, V), np.nan)
    classes = size_classes(vertices)
    for a, ca in enumerate(classes):
        for cb in classes[a:]:
            # Each unordered pair once (upper triangle within a class), so the result is
            # exactly symmetric and no work is spent on the diagonal.
            if cb is ca:
                i, j = np.triu_indices(len(ca.ids), k=1)
            else:
                i, j = (m.ravel() for m in np.meshgrid(np.arange(len(ca.ids)), np.arange(len(cb.ids)),
                                                       indexing="ij"))
            ld = block_logdets(S, np.concatenate([ca.dims[i], cb.dims[j]], axis=1))
            out[ca.ids[i], cb.ids[j]] = ld
            out[cb.ids[j], ca.ids[i]] = ld
    return out


def entropy(logdet, n_dims):
    """Gaussian differential entropy 0.5 (n log(2 pi e) + log det), elementwise."""
    return 0.5 * (np.asarray(n_dims) * LOG_2PI_E + np.asarray(logdet))


def conditional_entropies(S: np.ndarray, classes: list[SizeClass], free: np.ndarray,
                          given: np.ndarray, given_logdet: np.ndarray) -> np.ndarray:
    """h(A | G) = h(A, G) - h(G) for every free vertex A and each conditioning set G.

    One DTG search step: the conditioning sets are the (one or two) newest edges.

    Parameters
    ----------
    S : ndarray (D, D)
        Scatter matrix.
    classes : list of SizeClass
        The vertices, grouped by size (:func:`size_classes`).
    free : ndarray (V,) of bool
        Which vertices to evaluate.
    given : ndarray (m, g) of int
        Dimensions of each of the m conditioning sets (an edge: two vertices' dims).
    given_logdet : ndarray (m,)
        log det S_GG of each set (already known to the caller from the pair search).

    Returns
    -------
    ndarray (m, V)
        Conditional entropies at free vertices; ``inf`` at the others and where the value
        is undefined (a singular conditioning block).
    """
    given = np.atleast_2d(np.asarray(given, dtype=int))
    given_logdet = np.atleast_1d(np.asarray(given_logdet, dtype=float))
    m, g = given.shape
    out = np.full((m, len(free)), np.inf)
    for cls in classes:
        keep = free[cls.ids]
        ids = cls.ids[keep]
        if len(ids) == 0:
            continue
        dims = cls.dims[keep]
        if cls.size == 1 and g == 2:
            h = _scalar_given_pair(S, dims[:, 0], given)
        else:
            n = len(ids)
            index = np.concatenate([np.broadcast_to(dims[None], (m, n, cls.size)),
                                    np.broadcast_to(given[:, None, :], (m, n, g))], axis=2)
            ld = block_logdets(S, index.reshape(m * n, cls.size + g)).reshape(m, n)
            with np.errstate(invalid="ignore"):
                h = 0.5 * (cls.size * LOG_2PI_E + ld - given_logdet[:, None])
            h = np.where(np.isnan(h), np.inf, h)
        out[:, ids] = h
    return out


def _scalar_given_pair(S: np.ndarray, v: np.ndarray, given: np.ndarray) -> np.ndarray:
    """h(v | p, q) for scalar vertices v (n,) and scalar edges ``given`` (m, 2) -> (m, n).

    The bulk of the block="dim" search.  det S_vpq / det S_pq is the Schur complement
    S_vv - s^T S_pq^-1 s, written out: no 3x3 gathers, no cancellation inside a 3x3
    determinant.  The regular case (positive definite, what the variance floor ensures)
    takes no error-state or masking detours; they are kept for the degenerate one.
    """
    p, q = given[:, :1], given[:, 1:]
    spp, sqq, spq = S[p, p], S[q, q], S[p, q]
    det2 = spp * sqq - spq ** 2
    sp, sq = S[p, v], S[q, v]
    if (det2 > 0).all():
        var = S[v, v] - (sqq * sp ** 2 - 2 * spq * sp * sq + spp * sq ** 2) / det2
        if (var > 0).all():
            return 0.5 * (LOG_2PI_E + np.log(var))
    with np.errstate(divide="ignore", invalid="ignore"):
        var = S[v, v] - (sqq * sp ** 2 - 2 * spq * sp * sq + spp * sq ** 2) / det2
        logvar = np.where(var > 0, np.log(np.where(var > 0, var, 1.0)), -np.inf)
    return np.where(det2 > 0, 0.5 * (LOG_2PI_E + logvar), np.inf)
