"""Solving the normal equations with some unknowns fixed (the anchor of free_static dims).

Both solvers are O(T) on the block-banded system: LAPACK's banded Cholesky
(``solveh_banded``) on the band of half-width 2 n_free - 1 (wider when a term couples frames
farther apart: 2 n_free for a second-difference prior on each unknown), or SuperLU on the ``scipy.sparse``
matrix in the same (time-major) order.  Unless every precision is diagonal, the band fills in
during the factorisation and the dense band is the faster; with diagonal precisions nothing
fills and SuperLU is (benchmarks/bench_mlpg.py).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: The solvers :func:`~sdtg.synthesis.mlpg.mlpg_trajectory` offers.
SOLVERS = ("auto", "banded", "sparse")


def solve_sparse(A, b, fixed, values):
    """x with ``x[fixed] = values`` and the other rows of A x = b (A sparse, symmetric).

    Raises
    ------
    ValueError
        The system is singular: some unknown is unconstrained.
    """
    n = A.shape[0]
    keep = np.setdiff1d(np.arange(n), fixed)
    x = np.zeros(n)
    x[fixed] = values
    rhs = b[keep] - (A[keep][:, fixed] @ values if fixed.size else 0.0)
    Akk = A[keep][:, keep].tocsc()
    # Time-major order already is the band; fill-reducing orderings measured more fill.
    try:
        lu = spla.splu(Akk, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError as e:  # "Factor is exactly singular"
        raise ValueError(f"the MLPG system is singular ({e}): some unknown is unconstrained "
                         "(e.g. a free_static dim without anchor, or zero precision)") from None
    x[keep] = lu.solve(rhs)
    return x


def solve_banded(ab, b, fixed, values):
    """x with ``x[fixed] = values`` and the other rows of A x = b, A in LAPACK lower banded
    storage ``ab`` (overwritten).

    Raises
    ------
    ValueError
        The system is not positive definite: some unknown is unconstrained.
    """
    u = ab.shape[0] - 1
    n = ab.shape[1]
    b = b.copy()
    if fixed.size:
        # Column j of the symmetric matrix: rows r >= j in ab[r - j, j], rows r < j in ab[j - r, r].
        cols = np.zeros((n, fixed.size))
        for k, j in enumerate(fixed):
            lo = np.arange(max(0, j - u), j)
            cols[lo, k] = ab[j - lo, lo]
            hi = np.arange(j, min(n, j + u + 1))
            cols[hi, k] = ab[hi - j, j]
        b -= cols @ values
        for j in fixed:
            lo = np.arange(max(0, j - u), j)
            ab[j - lo, lo] = 0.0
            ab[:, j] = 0.0
            ab[0, j] = 1.0
        b[fixed] = values
    try:
        return scipy.linalg.solveh_banded(ab, b, lower=True, overwrite_ab=True, check_finite=False)
    except np.linalg.LinAlgError as e:
        raise ValueError(f"the MLPG system is not positive definite ({e}): some unknown is "
                         "unconstrained (e.g. a free_static dim without anchor, or zero precision)") from None


def sparse_to_banded(A, u):
    """Lower banded storage (u + 1, n) of a symmetric sparse matrix of half-bandwidth u.

    Raises
    ------
    ValueError
        A nonzero entry lies farther than ``u`` from the diagonal: the band would drop it.
    """
    C = sp.csr_matrix(A)          # a copy; summing duplicates is free when already canonical
    C.sum_duplicates()
    C = C.tocoo()
    outside = (np.abs(C.row - C.col) > u) & (C.data != 0)
    if outside.any():
        k = int(np.argmax(outside))
        raise ValueError(f"the matrix has a nonzero entry at ({C.row[k]}, {C.col[k]}), "
                         f"{abs(int(C.row[k]) - int(C.col[k]))} from the diagonal, beyond the half-bandwidth "
                         f"{u}: a term couples frames farther apart than the band was sized for")
    low = (C.row >= C.col) & (C.row - C.col <= u)
    ab = np.zeros((u + 1, A.shape[0]))
    ab[C.row[low] - C.col[low], C.col[low]] = C.data[low]
    return ab
