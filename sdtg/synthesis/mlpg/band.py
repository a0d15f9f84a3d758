"""LAPACK lower banded storage of the normal equations, filled straight from dense per-frame blocks.

Every term of the ML trajectory's normal equations is a sum of small dense blocks, each on the
unknowns of a few consecutive frames: the likelihood's W_t' P_t W_t on frames (t, t+1), a planted
foot's Gauss-Newton block on a frame pair, a floor term's on one frame.  Written into the band
directly (``ab[r - c, c] = A[r, c]`` for r >= c, the layout of ``scipy.linalg.solveh_banded(lower=True)``)
they need no ``scipy.sparse`` product or conversion.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass
class FrameBlocks:
    """A symmetric matrix that is a sum of dense blocks, each on the unknowns of a window of frames.

    Block n adds ``blocks[n]`` on the unknowns ``starts[n] * n_free + positions`` (rows and columns);
    ``positions`` may reach into the window's later frames (``n_free + i`` is unknown i of the
    next frame).

    Attributes
    ----------
    starts : ndarray of int (n,)
        First frame of each block's window.
    positions : ndarray of int (k,)
        The block's unknowns relative to its first frame's first unknown, distinct.
    blocks : ndarray (n, k, k)
        Symmetric blocks.
    n_free : int
        Unknowns per frame.
    """

    starts: np.ndarray
    positions: np.ndarray
    blocks: np.ndarray
    n_free: int

    def __post_init__(self):
        self.starts = np.asarray(self.starts, dtype=int).ravel()
        self.positions = np.asarray(self.positions, dtype=int).ravel()
        self.blocks = np.asarray(self.blocks, dtype=float)
        k = self.positions.size
        if self.blocks.shape != (self.starts.size, k, k):
            raise ValueError(f"blocks must be (n starts, k positions, k) = ({self.starts.size}, {k}, {k}); "
                             f"got {self.blocks.shape}")
        if np.unique(self.positions).size != k:
            raise ValueError(f"positions must be distinct; got {self.positions.tolist()}")

    def _lower_entries(self):
        """(rows, cols, values) of the blocks' entries on and below the diagonal, in global unknowns."""
        a, c = np.nonzero(self.positions[:, None] >= self.positions[None, :])
        base = self.starts[:, None] * self.n_free
        return base + self.positions[a][None, :], base + self.positions[c][None, :], self.blocks[:, a, c]

    def add_to_band(self, ab: np.ndarray) -> None:
        """Add the matrix to ``ab`` (u + 1, n), lower banded storage, in place.

        Raises
        ------
        ValueError
            An entry lies farther than u from the diagonal: the band would drop it.
        """
        if not ab.flags.c_contiguous:
            raise ValueError("ab must be C-contiguous: it is added to in place through its flat view")
        rows, cols, vals = self._lower_entries()
        u, n = ab.shape[0] - 1, ab.shape[1]
        if rows.size and (rows - cols).max() > u:
            raise ValueError(f"a block reaches {int((rows - cols).max())} unknowns from the diagonal, beyond the "
                             f"half-bandwidth {u}: a term couples frames farther apart than the band was sized for")
        flat = (rows - cols) * n + cols                                  # (n blocks, entries)
        span = int(self.positions.max(initial=0)) // self.n_free + 1     # frames one window covers
        if np.unique(self.starts).size != self.starts.size:
            np.add.at(ab.reshape(-1), flat.ravel(), vals.ravel())
            return
        # Windows whose first frames differ by `span` or more share no entry: add each such group at once.
        for r in range(span):
            group = self.starts % span == r
            ab.reshape(-1)[flat[group].ravel()] += vals[group].ravel()

    def to_sparse(self, n: int) -> sp.csc_matrix:
        """The matrix as ``scipy.sparse`` (n, n), both triangles."""
        a, c = np.meshgrid(self.positions, self.positions, indexing="ij")
        base = self.starts[:, None, None] * self.n_free
        rows = np.broadcast_to(base + a[None], self.blocks.shape)
        cols = np.broadcast_to(base + c[None], self.blocks.shape)
        return sp.csc_matrix((self.blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(n, n))


def banded_to_sparse(ab: np.ndarray) -> sp.csc_matrix:
    """The symmetric matrix (n, n) of lower banded storage ``ab`` (u + 1, n), as ``scipy.sparse`` CSC."""
    u, n = ab.shape[0] - 1, ab.shape[1]
    offsets = [i for i in range(1, u + 1) if np.any(ab[i, :n - i])]
    L = sp.diags([ab[i, :n - i] for i in offsets], [-i for i in offsets], shape=(n, n), format="csc")
    A = (L + L.T + sp.diags(ab[0], 0, shape=(n, n), format="csc")).tocsc()
    A.eliminate_zeros()           # the band holds the zeros a sparse factorisation should not see
    return A


def half_bandwidth(A) -> int:
    """The largest |r - c| of a nonzero entry of the sparse matrix ``A`` (0 when it has none)."""
    C = sp.coo_matrix(A)
    nonzero = C.data != 0
    return int(np.abs(C.row[nonzero] - C.col[nonzero]).max(initial=0))
