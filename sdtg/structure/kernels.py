"""Compiled inner loops of the structure searches and of sparse densities (numba).

Each kernel is a recursion (greedy DTG attachment, Prim's spanning tree) or a loop over
the nonzeros of a sparse precision, where numpy would pay its per-call overhead V or V^2
times.  Every kernel performs the *same floating-point operations in the same order* as
the numpy code it replaces (no fastmath, so no reassociation or fused multiply-add), so the
graphs it finds -- ties included -- are the ones the numpy code finds; the tests compare
the two on random and degenerate matrices.

numba is imported and the kernels compiled on first use (and cached on disk), so importing
:mod:`sdtg` does not pay for it.  Each kernel has one signature (:mod:`sdtg._jit`): the
wrappers below hand it C-contiguous float64 / int64 arrays (no copy when they already are).
"""
from __future__ import annotations

import numpy as np


def _compiled():
    """The jitted kernels module (numba imported, and kernels compiled or loaded from
    numba's disk cache, on first use)."""
    from sdtg.structure import _numba_kernels
    return _numba_kernels


def _f8(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def _i8(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64)


def greedy_scalar(S, var1, ratio, usable, b0, c0):
    """Compiled attachment loop of :meth:`DTGCovariance._greedy_scalar` (see there)."""
    return _compiled().greedy_scalar(_f8(S), _f8(var1), _f8(ratio), np.ascontiguousarray(usable, dtype=bool),
                                     int(b0), int(c0))


def prim_finite(weights):
    """Compiled Prim loop of :func:`~sdtg.structure.tree.maximum_spanning_tree` (finite weights)."""
    return _compiled().prim_finite(_f8(weights))


def tree_bfs(edges, n_vertices, root):
    """Breadth-first order and parents of a tree from ``root`` (neighbours in ascending order).

    ``scipy.sparse.csgraph.breadth_first_order(graph, root, directed=True,
    return_predecessors=True)`` on the symmetric CSR graph of ``edges`` (E, 2) with sorted
    indices -- the same order and parents (the root's parent is -1 here, -9999 there),
    without building a sparse matrix (about 1 ms of scipy overhead per DTG fit).
    """
    return _compiled().tree_bfs(_i8(edges), int(n_vertices), int(root))


def sparse_quadratic_t(Rt, rows, cols, vals, out=None):
    """r_t^T K r_t for every column of ``Rt`` (D, T), K given by its upper-triangle nonzeros.

    ``vals`` holds K_ii on the diagonal and 2 K_ij above it, so that the sum over the upper
    triangle is the full quadratic form.  O(T nnz) instead of O(T D^2).
    """
    Rt = _f8(Rt)
    if out is None:
        out = np.empty(Rt.shape[1])
    return _compiled().sparse_quadratic_t(Rt, _i8(rows), _i8(cols), _f8(vals), out)


def diag_scatters(X, run_id, mu, w):
    """sum_t w_tc (x_td - mu_{c, run(t), d})^2 for all components c at once -> (C, D).

    ``X`` (T, D); ``run_id`` (T,) the run (sequence) of each frame; ``mu`` (C, n_runs, D)
    the component means per run; ``w`` (T, C) the responsibilities (frames with w = 0 add
    nothing and are skipped).  One pass over X instead of C residual buffers.
    """
    C, D = w.shape[1], X.shape[1]
    out = np.zeros((C, D))
    return _compiled().diag_scatters(_f8(X), _i8(run_id), _f8(mu), _f8(w), out)


def diag_quadratics(X, run_id, mu, prec):
    """sum_d (x_td - mu_{c, run(t), d})^2 prec_cd for all frames and components -> (T, C)."""
    out = np.empty((len(X), len(prec)))
    return _compiled().diag_quadratics(_f8(X), _i8(run_id), _f8(mu), _f8(prec), out)


def upper_nonzeros(K: np.ndarray):
    """(rows, cols, vals) of :func:`sparse_quadratic` for a symmetric matrix ``K``."""
    rows, cols = np.nonzero(np.triu(K))
    vals = K[rows, cols] * np.where(rows == cols, 1.0, 2.0)
    return rows.astype(np.int64), cols.astype(np.int64), vals


__all__ = ["greedy_scalar", "prim_finite", "tree_bfs", "sparse_quadratic_t", "diag_scatters", "diag_quadratics",
           "upper_nonzeros"]
