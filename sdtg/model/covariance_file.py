"""One component's junction-tree covariance read back from a model file, and proved consistent.

The junction-tree formulas (DESIGN section 2),

    K = sum_C pad(Sigma_C^-1) - sum_S pad(Sigma_S^-1),
    log det Sigma = sum_C log det Sigma_C - sum_S log det Sigma_S,

hold only if every separator's covariance is the sub-block of the cliques it joins.  A file
whose separators were scaled (x1.2, x2) still gives a positive definite K and a precision
and log-determinant that agree with *that formula* -- but not with each other: the Gaussian
it scores with is not normalised.  So besides rebuilding the blocks and comparing, the stored
covariance is checked against its own precision:

1. the blocks: finite, symmetric, positive definite (rebuilt by :class:`StructuredGaussian`);
2. the tree: every clique's indices distinct and in range, cliques agree where they overlap,
   every separator lies in at least two cliques and equals their sub-block there;
3. the stored precision: finite, symmetric, positive definite, and equal (to round-off) to the
   one rebuilt from the blocks;
4. the stored log-determinant: equal to the blocks' and to -log det K of the stored precision
   itself (from its Cholesky factor).
"""
from __future__ import annotations

import numpy as np

from sdtg.exceptions import SingularCovarianceError
from sdtg.model.file_schema import ModelFileError
from sdtg.structure import StructuredGaussian

#: A stored precision / log-determinant must match the one rebuilt from its blocks to this
#: relative tolerance (round-off of the inversion; a tampered array is off by O(1)).
REBUILD_TOLERANCE = 1e-6
#: Cliques and separators are sub-blocks of one scatter matrix, so they agree exactly; this
#: relative slack only admits round-off in covariances built by hand.
CONSISTENCY_TOLERANCE = 1e-9
#: The stored log det Sigma must equal -log det K of the stored precision within this times
#: (|log det| + D) nats: the fitted models of the tracked runs agree to 1e-12 relative.
LOGDET_TOLERANCE = 1e-8


def read_covariance(archive, j: int, m: int, structure: str, D: int) -> StructuredGaussian:
    """Component (j, m)'s Gaussian from ``cov_<j>_<m>__*``, every part predicted and checked.

    Parameters
    ----------
    archive : sdtg.model.npz_reader.NpzArchive
    j, m : int
    structure : str
        The component's structure name (from the json).
    D : int
        The model's feature dimension (``shapes.n_features``).

    Raises
    ------
    ModelFileError
        Naming the npz and the member at fault.
    """
    prefix, where, path = f"cov_{j}_{m}__", f"covariance of state {j}, component {m}", archive.path
    dim = int(archive.read(prefix + "dim", (), "i"))
    if dim != D:
        raise ModelFileError(path, prefix + "dim", f"{where}: covariance has dimension {dim}, "
                             f"expected {D} (shapes.n_features)")
    part = {"dim": np.array(dim)}
    part["max_condition"] = archive.read(prefix + "max_condition", (), "f")
    if not (np.isfinite(part["max_condition"]) and part["max_condition"] > 0):
        raise ModelFileError(path, prefix + "max_condition", f"{where}: max_condition "
                             f"{float(part['max_condition'])!r}, expected a finite number > 0")
    n_cliques = None
    for kind, most in (("clique", D), ("sep", None)):
        high = most if most is not None else max(n_cliques - 1, 0)   # a tree joins n cliques by n - 1
        sizes = archive.read(f"{prefix}{kind}_sizes", (None, 1 if kind == "clique" else 0, high), "i")
        if ((sizes < 1) | (sizes > D)).any():
            raise ModelFileError(path, f"{prefix}{kind}_sizes", f"{where}: {kind} sizes must lie in "
                                 f"[1, {D}]; found {sizes.min()} to {sizes.max()}")
        sizes = sizes.astype(np.int64)
        index = archive.read(f"{prefix}{kind}_index", (int(sizes.sum()),), "i")
        if len(index) and (index.min() < 0 or index.max() >= D):
            raise ModelFileError(path, f"{prefix}{kind}_index", f"{where}: {kind} indices must lie "
                                 f"in [0, {D}); found {index.min()} to {index.max()}")
        values = archive.read(f"{prefix}{kind}_values", (int((sizes * sizes).sum()),), "f")
        if not np.isfinite(values).all():
            raise ModelFileError(path, f"{prefix}{kind}_values", f"{where}: array "
                                 f"{prefix + kind + '_values'!r} contains NaN or inf")
        part[f"{kind}_sizes"], part[f"{kind}_index"], part[f"{kind}_values"] = sizes, index, values
        n_cliques = len(sizes)
    if prefix + "basis" in archive:
        part["basis"] = archive.read(prefix + "basis", (D, D), "f")
    part["precision"] = archive.read(prefix + "precision", (D, D), "f")
    part["logdet"] = archive.read(prefix + "logdet", (), "f")
    return rebuild_covariance(structure, part, prefix, D, where, path)


def rebuild_covariance(structure: str, part: dict, prefix: str, D: int, where: str,
                       npz_path) -> StructuredGaussian:
    """The StructuredGaussian of checked arrays ``part``, proved consistent (module docstring)."""
    try:
        g = StructuredGaussian.from_arrays(structure, part)
    except SingularCovarianceError as e:
        raise ModelFileError(npz_path, prefix + "clique_values",
                             f"{where}: a covariance block is not positive definite ({e})") from None
    except (KeyError, IndexError, ValueError, TypeError) as e:
        raise ModelFileError(npz_path, prefix + "*", f"{where}: covariance cannot be rebuilt "
                             f"({type(e).__name__}: {e})") from None
    for kind, covs in (("clique", g.clique_covs), ("separator", g.separator_covs)):
        for i, c in enumerate(covs):
            scale = float(np.abs(c).max())
            if not np.allclose(c, c.T, rtol=0.0, atol=1e-10 * max(scale, np.finfo(float).tiny)):
                key = prefix + ("clique_values" if kind == "clique" else "sep_values")
                raise ModelFileError(npz_path, key, f"{where}: {kind} {i} covariance is not symmetric")
    if g.basis is not None and not np.allclose(g.basis.T @ g.basis, np.eye(D), atol=1e-8):
        raise ModelFileError(npz_path, prefix + "basis", f"{where}: basis is not orthonormal")
    check_junction_tree(part, prefix, D, where, npz_path)
    K = np.asarray(part["precision"], dtype=float)
    chol = _check_symmetric_pd(K, prefix + "precision", f"{where}: precision", npz_path)
    scale = float(np.abs(g.precision_).max())
    if not np.allclose(K, g.precision_, rtol=0.0, atol=REBUILD_TOLERANCE * scale):
        raise ModelFileError(npz_path, prefix + "precision", f"{where}: stored precision differs from "
                             f"the inverse of its covariance blocks (max |difference| "
                             f"{float(np.abs(K - g.precision_).max()):.6g})")
    logdet = np.asarray(part["logdet"], dtype=float)
    if logdet.shape != () or not np.isfinite(logdet) or \
            abs(float(logdet) - g.logdet_) > REBUILD_TOLERANCE * (1.0 + abs(g.logdet_)):
        raise ModelFileError(npz_path, prefix + "logdet", f"{where}: stored log-determinant "
                             f"{logdet!r} differs from that of its covariance blocks ({g.logdet_:.12g})")
    of_precision = -2.0 * float(np.log(np.diagonal(chol)).sum())     # log det K^-1
    if abs(float(logdet) - of_precision) > LOGDET_TOLERANCE * (abs(of_precision) + D):
        raise ModelFileError(npz_path, prefix + "logdet", f"{where}: stored log-determinant "
                             f"{float(logdet):.12g} is not that of the stored precision "
                             f"(-log det K = {of_precision:.12g}): the junction tree is inconsistent")
    # Restore the stored inverse verbatim so scores are bit-identical after loading.
    g.precision_ = K.copy()
    g.logdet_ = float(logdet)
    return g


def _block_entries(sizes, index):
    """Row and column of every value of blocks packed as ``to_arrays`` packs them (row-major per
    block), and whether it lies on its block's diagonal."""
    sizes = np.asarray(sizes, dtype=np.int64)
    area = sizes * sizes
    block = np.repeat(np.arange(len(sizes)), area)
    local = np.arange(int(area.sum())) - np.repeat(np.cumsum(area) - area, area)
    k = sizes[block]
    start = (np.cumsum(sizes) - sizes)[block]
    r, c = local // k, local % k
    return index[start + r], index[start + c], r == c


def check_junction_tree(part: dict, prefix: str, D: int, where: str, npz_path) -> None:
    """Distinct indices per block, cliques that agree on overlaps, separators equal to their cliques'
    sub-blocks and shared by at least two cliques (module docstring, check 2)."""
    rows, cols, diagonal = _block_entries(part["clique_sizes"], part["clique_index"])
    if (rows[~diagonal] == cols[~diagonal]).any():
        raise ModelFileError(npz_path, prefix + "clique_index", f"{where}: a clique lists a "
                             f"dimension twice")
    values = np.asarray(part["clique_values"], dtype=float)
    tol = CONSISTENCY_TOLERANCE * max(float(np.abs(values).max(initial=0.0)), np.finfo(float).tiny)
    flat = rows * D + cols
    assembled = np.full(D * D, np.nan)
    assembled[flat] = values                      # one clique's value per entry (the last written)
    gap = np.abs(assembled[flat] - values)
    if (gap > tol).any():
        raise ModelFileError(npz_path, prefix + "clique_values", f"{where}: two cliques disagree on "
                             f"a shared entry (by {float(gap.max()):.6g})")
    cover = np.bincount(rows[diagonal], minlength=D)       # how many cliques hold each dimension
    srows, scols, sdiagonal = _block_entries(part["sep_sizes"], part["sep_index"])
    if (srows[~sdiagonal] == scols[~sdiagonal]).any():
        raise ModelFileError(npz_path, prefix + "sep_index", f"{where}: a separator lists a "
                             f"dimension twice")
    if (cover[srows[sdiagonal]] < 2).any():
        raise ModelFileError(npz_path, prefix + "sep_index", f"{where}: a separator holds a "
                             f"dimension that fewer than two cliques share")
    with np.errstate(invalid="ignore"):
        sgap = np.abs(assembled[srows * D + scols] - np.asarray(part["sep_values"], dtype=float))
    if np.isnan(sgap).any() or (sgap > tol).any():
        held = sgap[~np.isnan(sgap)]
        raise ModelFileError(npz_path, prefix + "sep_values", f"{where}: a separator covariance is "
                             f"not the sub-block of its cliques (max |difference| "
                             f"{float(held.max(initial=0.0)):.6g}"
                             + (f", {int(np.isnan(sgap).sum())} entries no clique holds" if len(held) <
                                len(sgap) else "") + "): the junction tree is inconsistent")


def _check_symmetric_pd(A: np.ndarray, field: str, what: str, npz_path) -> np.ndarray:
    """Finite, symmetric (to round-off) and positive definite; returns the Cholesky factor."""
    if not np.isfinite(A).all():
        raise ModelFileError(npz_path, field, f"{what} contains NaN or inf")
    scale = float(np.abs(A).max()) if A.size else 0.0
    if not np.allclose(A, A.T, rtol=0.0, atol=1e-10 * max(scale, np.finfo(float).tiny)):
        raise ModelFileError(npz_path, field, f"{what} is not symmetric")
    try:
        return np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        wmin = float(np.linalg.eigvalsh(0.5 * (A + A.T))[0])
        raise ModelFileError(npz_path, field, f"{what} is not positive definite (smallest "
                             f"eigenvalue {wmin:.6g})") from None
