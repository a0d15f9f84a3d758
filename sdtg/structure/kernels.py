"""Compiled inner loops of the structure searches and of sparse densities (numba).

Each kernel is a recursion (greedy DTG attachment, Prim's spanning tree) or a loop over
the nonzeros of a sparse precision, where numpy would pay its per-call overhead V or V^2
times.  Every kernel performs the *same floating-point operations in the same order* as
the numpy code it replaces (no fastmath, so no reassociation or fused multiply-add), so the
graphs it finds -- ties included -- are the ones the numpy code finds; the tests compare
the two on random and degenerate matrices.

numba is imported and the kernels compiled on first use (and cached on disk), so importing
:mod:`sdtg` does not pay for it.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np


@lru_cache(maxsize=None)
def _compiled():
    """The jitted kernels, compiled once per process (numba's disk cache makes later
    processes load them instead of compiling)."""
    import numba

    jit = numba.njit(cache=True, fastmath=False, nogil=True)

    @jit
    def np_minimum(a, b):
        # np.minimum: NaN if either is NaN.
        if a != a:
            return a
        if b != b:
            return b
        return a if a <= b else b

    @jit
    def argmin_first(x):
        # np.argmin: the first NaN if there is one, else the first minimum.
        best = 0
        for i in range(x.shape[0]):
            if x[i] != x[i]:
                return i
            if x[i] < x[best]:
                best = i
        return best

    @jit
    def argmax_first(x):
        best = 0
        for i in range(x.shape[0]):
            if x[i] != x[i]:
                return i
            if x[i] > x[best]:
                best = i
        return best

    @jit
    def edge_variance(S, var1, ratio, usable, a, b, A):
        if not usable[a, b]:
            return np.inf
        cov = S[b, A] - ratio[a, A] * S[a, b]
        return var1[a, A] - cov * cov / var1[a, b]

    @jit
    def greedy_scalar(S, var1, ratio, usable, b0, c0):
        """The attachment loop of DTGCovariance._greedy_scalar: triangles (V-2, 3), chosen (V-2,)."""
        V = S.shape[0]
        triangles = np.empty((V - 2, 3), dtype=np.int64)
        chosen = np.empty(V - 2)
        best_var = np.empty(V)
        for A in range(V):
            best_var[A] = edge_variance(S, var1, ratio, usable, b0, c0, A)
        best_step = np.full(V, -1, dtype=np.int64)
        placed = np.zeros(V)
        placed[b0] = np.inf
        placed[c0] = np.inf
        best_var[b0] = np.inf
        best_var[c0] = np.inf
        for step in range(V - 2):
            A = argmin_first(best_var)
            chosen[step] = best_var[A]
            k = best_step[A]
            if k < 0:
                b, c = b0, c0
            else:
                a, p, q = triangles[k, 0], triangles[k, 1], triangles[k, 2]
                if edge_variance(S, var1, ratio, usable, a, q, A) < \
                        edge_variance(S, var1, ratio, usable, a, p, A):
                    b, c = a, q
                else:
                    b, c = a, p
            triangles[step, 0], triangles[step, 1], triangles[step, 2] = A, b, c
            best_var[A] = np.inf
            placed[A] = np.inf
            if V - 3 - step == 0:
                break
            for F in range(V):
                vb = edge_variance(S, var1, ratio, usable, A, b, F)
                vc = edge_variance(S, var1, ratio, usable, A, c, F)
                v = np_minimum(vb, vc) + placed[F]
                if v < best_var[F]:
                    best_step[F] = step
                best_var[F] = np_minimum(best_var[F], v)
        return triangles, chosen

    @jit
    def prim_finite(weights):
        """maximum_spanning_tree's loop for finite weights: unsorted edges (V-1, 2)."""
        V = weights.shape[0]
        best = weights[0].copy()
        closed = np.zeros(V)
        best[0] = -np.inf
        closed[0] = -np.inf
        parent = np.zeros(V, dtype=np.int64)
        edges = np.empty((V - 1, 2), dtype=np.int64)
        for i in range(V - 1):
            v = argmax_first(best)
            edges[i, 0], edges[i, 1] = parent[v], v
            best[v] = -np.inf
            closed[v] = -np.inf
            for u in range(V):
                row = weights[v, u] + closed[u]
                if row > best[u]:
                    best[u] = row
                    parent[u] = v
        return edges

    @jit
    def sparse_quadratic(R, rows, cols, vals, out):
        """out[t] = sum_e vals[e] R[t, rows[e]] R[t, cols[e]]: r^T K r over K's nonzeros."""
        T = R.shape[0]
        E = rows.shape[0]
        for t in range(T):
            s = 0.0
            for e in range(E):
                s += vals[e] * R[t, rows[e]] * R[t, cols[e]]
            out[t] = s
        return out

    return {"greedy_scalar": greedy_scalar, "prim_finite": prim_finite,
            "sparse_quadratic": sparse_quadratic}


def greedy_scalar(S, var1, ratio, usable, b0, c0):
    """Compiled attachment loop of :meth:`DTGCovariance._greedy_scalar` (see there)."""
    return _compiled()["greedy_scalar"](S, var1, ratio, usable, int(b0), int(c0))


def prim_finite(weights):
    """Compiled Prim loop of :func:`~sdtg.structure.tree.maximum_spanning_tree` (finite weights)."""
    return _compiled()["prim_finite"](np.ascontiguousarray(weights, dtype=float))


def sparse_quadratic(R, rows, cols, vals, out=None):
    """r_t^T K r_t for every row of ``R`` (T, D), K given by its upper-triangle nonzeros.

    ``vals`` holds K_ii on the diagonal and 2 K_ij above it, so that the sum over the upper
    triangle is the full quadratic form.  O(T nnz) instead of O(T D^2).
    """
    R = np.ascontiguousarray(R, dtype=float)
    if out is None:
        out = np.empty(len(R))
    return _compiled()["sparse_quadratic"](R, rows, cols, vals, out)


def upper_nonzeros(K: np.ndarray):
    """(rows, cols, vals) of :func:`sparse_quadratic` for a symmetric matrix ``K``."""
    rows, cols = np.nonzero(np.triu(K))
    vals = K[rows, cols] * np.where(rows == cols, 1.0, 2.0)
    return rows.astype(np.int64), cols.astype(np.int64), vals


__all__ = ["greedy_scalar", "prim_finite", "sparse_quadratic", "upper_nonzeros"]
