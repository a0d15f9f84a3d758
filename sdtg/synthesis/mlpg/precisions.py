"""Each mixture component's precision as a sparse matrix, and its marginal over kept dims.

Each precision is built from the structure's junction tree,
sum_C pad(S_C^-1) - sum_S pad(S_S^-1), as a ``scipy.sparse`` matrix (a DTG's is nonzero only
on its triangles' edges); PCA's rotated basis makes it dense.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from sdtg.structure.gaussian import StructuredGaussian, invert_blocks


def structured_precision(g: StructuredGaussian) -> sp.csr_matrix:
    """The precision K = Sigma^-1 of a structured Gaussian as a sparse (D, D) matrix.

    K = sum_C pad(Sigma_C^-1) - sum_S pad(Sigma_S^-1) over the junction tree's cliques and
    separators (DESIGN section 2), so only clique-sized blocks are inverted and the sparsity
    is the graph's.  With a rotated basis U (PCA), K = U K_rot U', which is dense.
    Equals ``g.precision_`` up to round-off.

    Parameters
    ----------
    g : StructuredGaussian
        Fitted.

    Returns
    -------
    scipy.sparse.csr_matrix (D, D), symmetric
    """
    rows, cols, vals = [], [], []
    for blocks, covs, sign in ((g.cliques, g.clique_covs, 1.0), (g.separators, g.separator_covs, -1.0)):
        if not blocks:
            continue
        inverses, _ = invert_blocks(covs, blocks, g.structure, g.max_condition)
        by_size: dict[int, list[int]] = {}
        for i, b in enumerate(blocks):
            by_size.setdefault(len(b), []).append(i)
        for pos in by_size.values():          # one stacked scatter per block size
            idx = np.stack([blocks[i] for i in pos])                    # (n, k)
            k = idx.shape[1]
            rows.append(np.repeat(idx, k, axis=1).ravel())
            cols.append(np.tile(idx, (1, k)).ravel())
            vals.append(sign * np.stack([inverses[i] for i in pos]).ravel())
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(g.dim, g.dim)).tocsr()
    K.sum_duplicates()
    if g.basis is not None:
        U = np.asarray(g.basis)
        K = sp.csr_matrix(U @ (K @ U.T))
    return 0.5 * (K + K.T).tocsr()


def marginal_precision(K: sp.spmatrix, dropped) -> tuple[sp.csr_matrix, float]:
    """Precision of the marginal over all dims but ``dropped``, padded with zeros, and its log-det term.

    The marginal of a Gaussian with precision K over the kept dims o has precision
    K_oo - K_od K_dd^-1 K_do (Schur complement); it is returned in the full (D, D) layout
    with zero rows and columns at ``dropped``.  The second value is log det K_dd, so that
    log det Sigma_oo = log det Sigma + log det K_dd.

    Parameters
    ----------
    K : sparse (D, D)
        A precision.
    dropped : array of int
        Dims to marginalise out.

    Returns
    -------
    P : scipy.sparse.csr_matrix (D, D)
    logdet_dd : float

    Raises
    ------
    ValueError
        The dropped dims' block is not positive definite.
    """
    d = np.asarray(dropped, dtype=int)
    K = sp.csr_matrix(K)
    if d.size == 0:
        return K, 0.0
    D = K.shape[0]
    keep = np.setdiff1d(np.arange(D), d)
    Kdd = K[d][:, d].toarray()
    Kkd = K[keep][:, d]                    # sparse: only the dropped dims' graph neighbours
    sign, logdet_dd = np.linalg.slogdet(Kdd)
    if sign <= 0:
        raise ValueError(f"free_static dims {d.tolist()}: their precision block is not positive definite")
    # The Schur complement fills in only among those neighbours.
    schur = Kkd @ sp.csr_matrix(np.linalg.solve(Kdd, Kkd.T.toarray()))
    Koo = (K[keep][:, keep] - schur).tocoo()
    P = sp.csr_matrix((Koo.data, (keep[Koo.row], keep[Koo.col])), shape=(D, D))
    return 0.5 * (P + P.T).tocsr(), float(logdet_dd)
