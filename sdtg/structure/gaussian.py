"""A zero-mean Gaussian whose precision factors over a junction tree (DESIGN section 2).

Every covariance structure of the project -- full, diagonal, Chow-Liu tree, DTG and the
PCA baseline -- is one :class:`StructuredGaussian`: cliques and separators (with
multiplicity) over the dimensions, a covariance for each, and optionally an orthonormal
basis in which the junction tree lives (PCA).  For a decomposable graph with consistent
clique marginals,

    K          = sum_C pad(Sigma_C^-1) - sum_S pad(Sigma_S^-1)
    log det    = sum_C log det Sigma_C - sum_S log det Sigma_S

so only clique-sized blocks are ever inverted.  Every block inversion checks positive
definiteness and the condition number and raises :class:`SingularCovarianceError`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack as _lapack

from sdtg.exceptions import SingularCovarianceError

LOG_2PI = float(np.log(2.0 * np.pi))
DEFAULT_MAX_CONDITION = 1e12

#: Small blocks are inverted by cofactors only when their condition number is certified
#: below this; worse-conditioned ones go through ``eigh`` as before, so that where the
#: inverse's round-off (about cond * eps) matters, the numbers are those of the eigenbasis.
COFACTOR_MAX_CONDITION = 1e6


class BlockList(list):
    """A list of equal-shape blocks that also holds them stacked, ``stacked[i] is`` (a view
    equal to) ``self[i]``.

    A DTG fit hands a few hundred cliques and separators through several batched steps;
    re-stacking them from Python lists at every step was a large part of its cost.  Only
    the structure fits build these (from one array, never modified afterwards); any other
    list is stacked as before.
    """

    def __init__(self, stacked: np.ndarray):
        super().__init__(stacked)
        self.stacked = stacked


def stack_blocks(blocks: list[np.ndarray], pos=None) -> np.ndarray:
    """``np.stack([blocks[i] for i in pos])`` (all of them by default), reusing a
    :class:`BlockList`'s stacked array when ``pos`` is all of it in order."""
    n = len(blocks)
    if isinstance(blocks, BlockList) and n and (pos is None or (len(pos) == n and pos[0] == 0
                                                                and pos[-1] == n - 1)):
        return blocks.stacked
    return np.stack([blocks[i] for i in (range(n) if pos is None else pos)])


def gather_blocks(S: np.ndarray, blocks: list[np.ndarray]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Group ``blocks`` by size: size -> (positions in ``blocks``, stacked sub-matrices (n, k, k))."""
    if isinstance(blocks, BlockList) and len(blocks):
        # One block size, stacked already: no per-block loop.
        idx = blocks.stacked
        return {idx.shape[1]: (np.arange(len(idx)), S[idx[:, :, None], idx[:, None, :]])}
    by_size: dict[int, list[int]] = {}
    for i, b in enumerate(blocks):
        by_size.setdefault(len(b), []).append(i)
    out = {}
    for k, pos in by_size.items():
        idx = stack_blocks(blocks, pos)
        out[k] = (np.asarray(pos), S[idx[:, :, None], idx[:, None, :]])
    return out


def invert_blocks(covs: list[np.ndarray], blocks: list[np.ndarray], structure: str,
                  max_condition: float = DEFAULT_MAX_CONDITION, kind: str = "clique"):
    """Inverse and log-determinant of each block, checking positive definiteness.

    Parameters
    ----------
    covs : list of ndarray (k, k)
        Block covariances.
    blocks : list of ndarray of int
        The dimensions each block covers (for the error message).
    structure : str
        Structure name, for the error message.
    max_condition : float
        Largest acceptable ratio of largest to smallest eigenvalue.

    Returns
    -------
    inverses : list of ndarray (k, k)
    logdets : ndarray (n_blocks,)

    Raises
    ------
    SingularCovarianceError
        For the first block whose smallest eigenvalue is <= 0 or whose condition number
        exceeds ``max_condition``.
    """
    n = len(covs)
    inverses: list[np.ndarray | None] = [None] * n
    logdets = np.zeros(n)
    by_size: dict[int, list[int]] = {}
    for i, c in enumerate(covs):
        by_size.setdefault(c.shape[0], []).append(i)
    for k, pos in by_size.items():
        stack = np.stack([covs[i] for i in pos])
        if k <= 3:
            inv, ld = _invert_small(stack, [blocks[i] for i in pos], structure, max_condition, kind)
        else:
            inv, ld = _invert_chol(stack, [blocks[i] for i in pos], structure, max_condition, kind)
        for j, i in enumerate(pos):
            inverses[i] = inv[j]
            logdets[i] = ld[j]
    return inverses, logdets


def _eig_check(w, blocks, structure, max_condition, kind, stack=None):
    """Raise for the first block whose eigenvalues ``w`` (n, k) fail the checks.

    The error carries which test failed (rank, indefinite, condition) and the block's rank
    deficiency and correlation condition number (:mod:`sdtg.structure.diagnostics`) when the
    blocks themselves, ``stack`` (n, k, k), are given.
    """
    wmin, wmax = w[:, 0], w[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.where(wmin > 0, wmax / wmin, np.inf)
    bad = ~(np.isfinite(w).all(axis=1)) | (wmin <= 0) | (cond > max_condition)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        diagnosis = {}
        if stack is not None and np.isfinite(w[j]).all() and np.isfinite(stack[j]).all():
            from sdtg.structure.diagnostics import covariance_diagnostics

            d = covariance_diagnostics(stack[j], w[j])
            diagnosis = {"rank_deficiency": d.rank_deficiency,
                         "correlation_condition_number": d.correlation_condition_number,
                         "test": d.failed_test(max_condition) or "condition"}
        raise SingularCovarianceError(structure, blocks[j], wmin[j], cond[j], context=kind, **diagnosis)


def _invert_eigh(stack, blocks, structure, max_condition, kind):
    """Inverse and log-determinant of (n, k, k) blocks through their eigendecomposition."""
    w, V = np.linalg.eigh(stack)
    _eig_check(w, blocks, structure, max_condition, kind, stack)
    # V diag(1/w) V^T as a batched matmul (BLAS), not einsum's unblocked loops.
    return (V / w[:, None, :]) @ np.swapaxes(V, 1, 2), np.log(w).sum(axis=1)


def _invert_chol(stack, blocks, structure, max_condition, kind):
    """:func:`_invert_eigh` by Cholesky factors; eigenvalues only where a check could fail.

    Each block A = L L^T (LAPACK ``potrf`` reading the lower triangle, as ``eigh`` does)
    gives A^-1 (``potri``) and log det A = 2 sum log L_ii.  A block is accepted without
    eigenvalues when its factorisation succeeds and the bound

        cond(A) = ||A||_2 ||A^-1||_2 <= ||A||_F ||A^-1||_F

    is at most ``max_condition``: then the exact check of :func:`_invert_eigh` would pass
    too.  Otherwise (a failed factorisation or a bound over the threshold -- the only
    blocks that can fail) the whole stack goes through :func:`_invert_eigh`, so the same
    blocks raise :class:`SingularCovarianceError` with the same smallest eigenvalue and
    condition number as before.
    """
    n, k, _ = stack.shape
    inv = np.empty_like(stack)
    ld = np.empty(n)
    for i in range(n):
        c, info = _lapack.dpotrf(stack[i], lower=1, clean=1)
        if info != 0:
            return _invert_eigh(stack, blocks, structure, max_condition, kind)
        diag = np.diagonal(c)
        ld[i] = 2.0 * np.log(diag).sum()
        ci, info = _lapack.dpotri(c, lower=1)
        if info != 0:
            return _invert_eigh(stack, blocks, structure, max_condition, kind)
        low = np.tril(ci)
        inv[i] = low + np.tril(low, -1).T
    with np.errstate(over="ignore", invalid="ignore"):
        bound = np.sqrt(np.einsum("nij,nij->n", stack, stack) * np.einsum("nij,nij->n", inv, inv))
    if not (np.isfinite(ld).all() and (bound <= max_condition).all()):
        return _invert_eigh(stack, blocks, structure, max_condition, kind)
    return inv, ld


def _invert_small(stack, blocks, structure, max_condition, kind):
    """:func:`_invert_eigh` for k <= 3 by cofactors: no eigendecomposition when it is not needed.

    Like ``eigh`` this reads the lower triangle.  A block is accepted without eigenvalues
    when its leading minors are positive (Sylvester: positive definite) and a bound on its
    condition number is at most half of ``max_condition`` (and at most
    :data:`COFACTOR_MAX_CONDITION`): for eigenvalues
    l1 <= ... <= lk with trace t and determinant det, lk <= t and l1 >= det / (t/2)^2
    (k = 3) or det / t (k = 2), so cond <= t^3 / (4 det) resp. t^2 / det.  The other blocks
    -- the only ones that can fail -- get their eigenvalues and the exact checks of
    :func:`_invert_eigh`, so the same blocks raise, with the same numbers.
    """
    n, k, _ = stack.shape
    if k == 1:
        a = stack[:, 0, 0]
        _eig_check(a[:, None], blocks, structure, max_condition, kind, stack)
        return (1.0 / a)[:, None, None], np.log(a)
    a, b, d = stack[:, 0, 0], stack[:, 1, 0], stack[:, 1, 1]
    if k == 2:
        m2 = a * d - b * b
        det = m2
        trace = a + d
        cof = np.empty_like(stack)
        cof[:, 0, 0], cof[:, 1, 1] = d, a
        cof[:, 0, 1] = cof[:, 1, 0] = -b
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            bound = trace * trace / det
    else:
        c, e, f = stack[:, 2, 0], stack[:, 2, 1], stack[:, 2, 2]
        m2 = a * d - b * b
        cof = np.empty_like(stack)
        cof[:, 0, 0] = d * f - e * e
        cof[:, 0, 1] = cof[:, 1, 0] = c * e - b * f
        cof[:, 0, 2] = cof[:, 2, 0] = b * e - c * d
        cof[:, 1, 1] = a * f - c * c
        cof[:, 1, 2] = cof[:, 2, 1] = b * c - a * e
        cof[:, 2, 2] = m2
        det = a * cof[:, 0, 0] + b * cof[:, 0, 1] + c * cof[:, 0, 2]
        trace = a + d + f
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            bound = trace * trace * trace / (4.0 * det)
    with np.errstate(invalid="ignore"):
        safe = (a > 0) & (m2 > 0) & (det > 0) & (bound <= min(0.5 * max_condition, COFACTOR_MAX_CONDITION))
    if safe.all():
        return cof / det[:, None, None], np.log(det)
    # Blocks the bound cannot clear: exact eigenvalue checks and inverses, as before.
    idx = np.flatnonzero(~safe)
    inv_u, ld_u = _invert_eigh(stack[idx], [blocks[i] for i in idx], structure, max_condition, kind)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = cof / det[:, None, None]
        ld = np.log(det)
    inv[idx], ld[idx] = inv_u, ld_u
    return inv, ld


def _as_index(b) -> np.ndarray:
    """``np.asarray(b, dtype=int)``, returning an int array as it is (a few hundred per fit)."""
    if type(b) is np.ndarray and b.dtype == np.int_:
        return b
    return np.asarray(b, dtype=int)


def _as_matrix(c) -> np.ndarray:
    """``np.atleast_2d(np.asarray(c, dtype=float))``, returning a 2-D float array as it is."""
    if type(c) is np.ndarray and c.dtype == np.float64 and c.ndim == 2:
        return c
    return np.atleast_2d(np.asarray(c, dtype=float))


def _index_list(blocks) -> list:
    """Index arrays of ``blocks``; a BlockList of int rows is kept as it is."""
    if isinstance(blocks, BlockList) and blocks.stacked.dtype == np.int_ and blocks.stacked.ndim == 2:
        return blocks
    return [_as_index(b) for b in blocks]


def _matrix_list(covs) -> list:
    """2-D float arrays of ``covs``; a BlockList of float matrices is kept as it is."""
    if isinstance(covs, BlockList) and covs.stacked.dtype == np.float64 and covs.stacked.ndim == 3:
        return covs
    return [_as_matrix(c) for c in covs]


@dataclass
class StructuredGaussian:
    """Zero-mean Gaussian with a junction-tree precision, optionally in a rotated basis.

    Parameters
    ----------
    structure : str
        Name of the structure that produced it.
    dim : int
        Dimension D.
    cliques, separators : list of ndarray of int
        Junction tree over the (rotated) dimensions; separators repeated by multiplicity.
    clique_covs, separator_covs : list of ndarray
        Covariance of each clique / separator; separator covariances must equal the
        corresponding sub-blocks of the clique covariances (consistency).
    basis : ndarray (D, D) or None
        Orthonormal basis U: the tree is over ``U.T @ x``. None means the identity.
    max_condition : float
        Condition-number threshold used when inverting blocks.
    """

    structure: str
    dim: int
    cliques: list
    separators: list
    clique_covs: list
    separator_covs: list
    basis: np.ndarray | None = None
    max_condition: float = DEFAULT_MAX_CONDITION

    def __post_init__(self):
        self.cliques = _index_list(self.cliques)
        self.separators = _index_list(self.separators)
        self.clique_covs = _matrix_list(self.clique_covs)
        self.separator_covs = _matrix_list(self.separator_covs)
        # The blocks' inverses padded and summed straight from the batched inversions
        # (no unstacking into lists and stacking again).
        K_c, ld_c = self._padded_inverses(self.cliques, self.clique_covs, "clique")
        K_s, ld_s = self._padded_inverses(self.separators, self.separator_covs, "separator")
        K = (K_c - K_s).reshape(self.dim, self.dim)
        if self.basis is not None:
            K = self.basis @ K @ self.basis.T
        self.precision_ = 0.5 * (K + K.T)
        self.logdet_ = float(ld_c.sum() - ld_s.sum())

    def _padded_inverses(self, blocks, covs, kind):
        """sum_i pad(covs[i]^-1) flattened (dim * dim,) and the log-determinants (n,)."""
        dim = self.dim
        out = np.zeros(dim * dim)
        logdets = np.zeros(len(blocks))
        by_size: dict[int, list[int]] = {}
        if isinstance(covs, BlockList) and len(covs):
            by_size[covs.stacked.shape[1]] = range(len(covs))   # one size: no per-block loop
        else:
            for i, c in enumerate(covs):
                by_size.setdefault(c.shape[0], []).append(i)
        for k, pos in by_size.items():
            # (the blocks only name a failing one in an error message)
            members = blocks if isinstance(pos, range) else [blocks[i] for i in pos]
            stack = stack_blocks(covs, pos)
            invert = _invert_small if k <= 3 else _invert_chol
            inv, ld = invert(stack, members, self.structure, self.max_condition, kind)
            logdets[pos] = ld
            idx = stack_blocks(blocks, pos)
            flat = (idx[:, :, None] * dim + idx[:, None, :]).ravel()
            out += np.bincount(flat, weights=inv.ravel(), minlength=dim * dim)
        return out, logdets

    # -- constructors ------------------------------------------------------
    @classmethod
    def from_dense(cls, covariance: np.ndarray, structure: str = "full",
                   max_condition: float = DEFAULT_MAX_CONDITION) -> "StructuredGaussian":
        """A full-covariance Gaussian (one clique over all dimensions)."""
        C = np.asarray(covariance, dtype=float)
        if C.ndim != 2 or C.shape[0] != C.shape[1]:
            raise ValueError(f"covariance must be a square matrix; got shape {C.shape}")
        if not np.allclose(C, C.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(C).max())):
            raise ValueError("covariance must be symmetric")
        D = C.shape[0]
        return cls(structure, D, [np.arange(D)], [], [C], [], None, max_condition)

    # -- evaluation --------------------------------------------------------
    def logpdf(self, residuals: np.ndarray) -> np.ndarray:
        """log N(r; 0, Sigma) for each row r of ``residuals`` (n, D) -> (n,).

        Equals sum_C log N(r_C) - sum_S log N(r_S) (DESIGN section 2).  The quadratic form
        uses the structure's own precision: for a tree or DTG only its nonzeros (about 5D
        of them, O(n D) instead of O(n D^2)); for a rotated basis (PCA) the junction-tree
        precision in that basis after one rotation of the residuals; for a dense
        precision one triangular product with its Cholesky factor (half a general one).
        """
        R = np.asarray(residuals, dtype=float)
        if self.basis is not None:
            R = R @ self.basis
        return self.logpdf_rotated(R)

    def logpdf_rotated(self, Y: np.ndarray, overwrite: bool = False) -> np.ndarray:
        """:meth:`logpdf` of residuals already in the tree's basis, ``Y = R @ basis`` (n, D).

        Lets a caller with many Gaussians that share one basis (PCA components) rotate the
        data once.  ``overwrite=True`` allows ``Y`` to be used as scratch space.
        """
        quad = self._quadratic(np.asarray(Y, dtype=float), overwrite)
        return -0.5 * (self.dim * LOG_2PI + self.logdet_ + quad)

    @property
    def prefers_columns(self) -> bool:
        """True if :meth:`logpdf_columns` (residuals as (D, n) columns) is the fast layout."""
        return self._quadratic_plan()[0] == "sparse"

    def logpdf_columns(self, Yt: np.ndarray) -> np.ndarray:
        """:meth:`logpdf_rotated` of residuals given as columns, ``Yt`` (D, n) C-contiguous.

        The layout of the sparse (tree, DTG, PCA) quadratic form: its compiled loop runs
        over contiguous frames for each nonzero of the precision.
        """
        kind, data = self._quadratic_plan()
        if kind == "sparse":
            from sdtg.structure.kernels import sparse_quadratic_t
            quad = sparse_quadratic_t(Yt, *data)
        else:
            quad = self._quadratic(np.asarray(Yt, dtype=float).T)
        return -0.5 * (self.dim * LOG_2PI + self.logdet_ + quad)

    # Sparse quadratic forms win while the precision has at most this fraction of nonzeros
    # in its upper triangle (a compiled loop over nonzeros against a BLAS-3 product).
    SPARSE_FRACTION = 1.0 / 16.0

    def _quadratic(self, Y: np.ndarray, overwrite: bool = False) -> np.ndarray:
        """y^T K_tree y for each row, K_tree the precision in the tree's basis."""
        kind, data = self._quadratic_plan()
        if kind == "diag":
            return np.square(Y, out=Y if overwrite else None) @ data
        if kind == "sparse":
            from sdtg.structure.kernels import sparse_quadratic_t
            return sparse_quadratic_t(np.ascontiguousarray(Y.T), *data)
        if kind == "chol":
            # ||L^T y||^2 with K = L L^T: Y (n, D) in C order is Y^T in Fortran order, so
            # trmm computes L^T Y^T in place without a copy.
            from scipy.linalg import blas
            copied = not Y.flags.c_contiguous
            Yt = np.asfortranarray(Y.T) if copied else Y.T
            P = blas.dtrmm(1.0, data, Yt, side=0, lower=1, trans_a=1,
                           overwrite_b=int(overwrite or copied))
            return np.einsum("ij,ij->j", P, P)
        return np.einsum("ni,ij,nj->n", Y, data, Y, optimize=True)

    def _quadratic_plan(self):
        """How :meth:`_quadratic` evaluates, cached until ``precision_`` is replaced."""
        cache = getattr(self, "_plan", None)
        if cache is not None and cache[0] is self.precision_:
            return cache[1]
        if self.basis is None:
            K = self.precision_
        else:
            # The junction-tree precision in its own basis, from the blocks (U^T K U up to
            # round-off, with exact zeros off the graph).
            K_c, _ = self._padded_inverses(self.cliques, self.clique_covs, "clique")
            K_s, _ = self._padded_inverses(self.separators, self.separator_covs, "separator")
            K = (K_c - K_s).reshape(self.dim, self.dim)
            K = 0.5 * (K + K.T)
        off = K - np.diag(np.diagonal(K))
        if not off.any():
            plan = ("diag", np.diagonal(K).copy())
        else:
            from sdtg.structure.kernels import upper_nonzeros
            rows, cols, vals = upper_nonzeros(K)
            if len(rows) <= self.SPARSE_FRACTION * self.dim * self.dim:
                plan = ("sparse", (rows, cols, vals))
            else:
                try:
                    plan = ("chol", np.linalg.cholesky(K))
                except np.linalg.LinAlgError:
                    plan = ("dense", K)
        self._plan = (self.precision_, plan)
        return plan

    @property
    def is_diagonal(self) -> bool:
        """True when the precision is diagonal: singleton cliques, no separators, no basis."""
        return (self.basis is None and not self.separators
                and all(len(c) == 1 for c in self.cliques))

    def covariance(self) -> np.ndarray:
        """Dense covariance Sigma = K^-1 (D, D)."""
        return np.linalg.inv(self.precision_)

    def sample(self, n: int, random_state=None) -> np.ndarray:
        """``n`` draws of the zero-mean residual (n, D)."""
        rng = np.random.default_rng(random_state)
        L = np.linalg.cholesky(self.precision_)
        z = rng.standard_normal((n, self.dim))
        # If K = L L^T then x = L^-T z has covariance K^-1.
        return np.linalg.solve(L.T, z.T).T

    @property
    def n_edges(self) -> int:
        """Number of off-diagonal precision entries allowed by the graph (upper triangle)."""
        pairs = set()
        for c in self.cliques:
            for a in range(len(c)):
                for b in range(a + 1, len(c)):
                    pairs.add((min(c[a], c[b]), max(c[a], c[b])))
        return len(pairs)

    # -- persistence (npz-friendly arrays, no pickle) ---------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Flat arrays that :meth:`from_arrays` turns back into the same Gaussian."""
        def pack(blocks, covs):
            sizes = np.array([len(b) for b in blocks], dtype=int)
            idx = np.concatenate(blocks) if blocks else np.zeros(0, dtype=int)
            vals = np.concatenate([c.ravel() for c in covs]) if covs else np.zeros(0)
            return sizes, idx, vals

        cs, ci, cv = pack(self.cliques, self.clique_covs)
        ss, si, sv = pack(self.separators, self.separator_covs)
        out = {"dim": np.array(self.dim), "clique_sizes": cs, "clique_index": ci, "clique_values": cv,
               "sep_sizes": ss, "sep_index": si, "sep_values": sv,
               "max_condition": np.array(self.max_condition)}
        if self.basis is not None:
            out["basis"] = self.basis
        return out

    @classmethod
    def from_arrays(cls, structure: str, arrays: dict) -> "StructuredGaussian":
        def unpack(sizes, idx, vals):
            blocks, covs, i, v = [], [], 0, 0
            for k in np.asarray(sizes, dtype=int):
                blocks.append(np.asarray(idx[i:i + k], dtype=int))
                covs.append(np.asarray(vals[v:v + k * k]).reshape(k, k))
                i += k
                v += k * k
            return blocks, covs

        cl, cc = unpack(arrays["clique_sizes"], arrays["clique_index"], arrays["clique_values"])
        sp, sc = unpack(arrays["sep_sizes"], arrays["sep_index"], arrays["sep_values"])
        basis = arrays.get("basis")
        return cls(structure, int(arrays["dim"]), cl, sp, cc, sc,
                   None if basis is None else np.asarray(basis), float(arrays["max_condition"]))
