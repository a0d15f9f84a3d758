"""A junction-tree log density split into one term per dimension (DESIGN section 2).

For a decomposable graph, log p(x) = sum_C log N(x_C) - sum_S log N(x_S).  Visiting the
cliques in a running-intersection order C_1, C_2, ..., each clique after the first meets the
ones before it in exactly one separator S_i, so the sum telescopes into conditionals,

    log p(x) = sum_i log p(x_{C_i \\ S_i} | x_{S_i}),

and the chain rule inside each clique's new dimensions (in index order) gives one term per
dimension: log p(x_d | x_{parents(d)}).  For a DTG every clique after the first adds one
dimension conditioned on the edge it was attached to; for a Chow-Liu tree one dimension
conditioned on its tree parent; for diag each dimension on nothing.  The terms of one
dimension under two structures are then comparable: how much each structure's way of
predicting that dimension gains or loses, e.g. on held-out takes.

:func:`expected_dimension_log_densities` needs only second moments: the expected term of each
dimension under residuals with scatter ``S`` (what a held-out set's responsibilities give per
component), so no frame is evaluated twice.  A Gaussian in a rotated basis (PCA) is split over
its rotated coordinates (principal directions), not over features.
"""
from __future__ import annotations

from collections import Counter

import numpy as np

from sdtg.structure.gaussian import LOG_2PI, StructuredGaussian


def junction_order(g: StructuredGaussian) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The cliques of ``g`` in a running-intersection order.

    Returns
    -------
    list of (clique position, separator dims, new dims)
        Every clique once.  ``separator dims`` (sorted) are the clique's dimensions seen in
        earlier cliques -- one of ``g``'s separators, each used as often as it is listed, or
        empty where a new connected part of the graph starts; ``new dims`` are the rest of the
        clique, in the clique's own order.

    Raises
    ------
    ValueError
        If the cliques and separators do not form a junction tree (no running-intersection
        order uses each separator as listed).
    """
    cliques = [np.asarray(c, dtype=int) for c in g.cliques]
    n = len(cliques)
    if not len(g.separators):
        # No separators (diag, PCA): the cliques must be disjoint, and any order will do.
        flat = np.concatenate(cliques) if n else np.zeros(0, dtype=int)
        if len(np.unique(flat)) == len(flat):
            return [(pos, c[:0], c) for pos, c in enumerate(cliques)]
    remaining = Counter(frozenset(int(v) for v in s) for s in g.separators)
    order, seen, visited = [], np.zeros(g.dim, dtype=bool), np.zeros(n, dtype=bool)
    # A DTG's cliques come in attachment order with their separators in the same order, so the
    # scan below usually takes the next clique at once; for other graphs it searches.
    start = 0
    while len(order) < n:
        pick = None
        for pos in list(range(start, n)) + list(range(start)):
            if visited[pos]:
                continue
            c = cliques[pos]
            inter = c[seen[c]]
            if inter.size and remaining[frozenset(inter.tolist())] > 0:
                pick = (pos, inter)
                break
        if pick is None:           # a new connected part: a clique that meets no earlier one
            for pos in range(n):
                if not visited[pos] and not seen[cliques[pos]].any():
                    pick = (pos, cliques[pos][:0])
                    break
        if pick is None:
            raise ValueError(f"the {n} cliques and {len(g.separators)} separators of this "
                             f"{g.structure!r} Gaussian admit no running-intersection order")
        pos, inter = pick
        if inter.size:
            remaining[frozenset(inter.tolist())] -= 1
        c = cliques[pos]
        order.append((pos, np.sort(inter), c[~seen[c]]))
        seen[c] = True
        visited[pos] = True
        start = pos + 1
    if sum(remaining.values()):
        raise ValueError(f"separators of this {g.structure!r} Gaussian are not all used by its cliques' "
                         f"running-intersection order")
    return order


def _conditional(g: StructuredGaussian, pos: int, sep: np.ndarray, new: np.ndarray):
    """Regression B of the new dims on the separator, and the Cholesky factor L of their conditional
    covariance, from clique ``pos``'s covariance."""
    c = np.asarray(g.cliques[pos], dtype=int)
    where = {int(d): i for i, d in enumerate(c)}
    a = np.array([where[int(d)] for d in new], dtype=int)
    s = np.array([where[int(d)] for d in sep], dtype=int)
    cov = np.asarray(g.clique_covs[pos], dtype=float)
    Saa = cov[np.ix_(a, a)]
    if s.size:
        Sas, Sss = cov[np.ix_(a, s)], cov[np.ix_(s, s)]
        B = np.linalg.solve(Sss, Sas.T).T
        C = Saa - B @ Sas.T
    else:
        B, C = np.zeros((len(a), 0)), Saa
    return B, np.linalg.cholesky(0.5 * (C + C.T))


def dimension_log_densities(g: StructuredGaussian, residuals: np.ndarray) -> np.ndarray:
    """log p(r_d | r_parents(d)) for every frame and dimension: (n, D), rows summing to ``g.logpdf``.

    Parameters
    ----------
    g : StructuredGaussian
    residuals : ndarray (n, D)
        Residuals about the component mean (rotated into ``g.basis`` first, if it has one).
    """
    R = np.asarray(residuals, dtype=float)
    if R.ndim != 2 or R.shape[1] != g.dim:
        raise ValueError(f"residuals must be (n, {g.dim}); got shape {R.shape}")
    if g.basis is not None:
        R = R @ g.basis
    out = np.empty_like(R)
    for pos, sep, new in junction_order(g):
        B, L = _conditional(g, pos, sep, new)
        u = R[:, new] - R[:, sep] @ B.T
        e = np.linalg.solve(L, u.T).T                      # standardised innovations
        out[:, new] = -0.5 * LOG_2PI - np.log(np.diagonal(L)) - 0.5 * e * e
    return out


def expected_dimension_log_densities(g: StructuredGaussian, S: np.ndarray) -> np.ndarray:
    """E[log p(r_d | r_parents(d))] under residuals of second moment ``S``: (D,), summing to
    -1/2 (D log 2 pi + log det Sigma + tr(Sigma^-1 S)).

    Parameters
    ----------
    g : StructuredGaussian
    S : ndarray (D, D)
        E[r r^T] of the residuals about the component mean (a weighted scatter), in feature
        coordinates (rotated into ``g.basis`` here when it has one).

    Notes
    -----
    The steps of the running-intersection order with equal separator and new-dimension counts
    (for a DTG: all but the first, two and one) are evaluated as one batch.
    """
    S = np.asarray(S, dtype=float)
    if S.shape != (g.dim, g.dim):
        raise ValueError(f"S must be ({g.dim}, {g.dim}); got shape {S.shape}")
    if g.basis is not None:
        S = g.basis.T @ S @ g.basis
    out = np.empty(g.dim)
    batches: dict = {}
    for pos, sep, new in junction_order(g):
        batches.setdefault((len(sep), len(new)), []).append((pos, sep, new))
    for (ns, na), steps in batches.items():
        pos = np.array([p for p, _, _ in steps], dtype=int)
        dims = np.concatenate([np.array([new for _, _, new in steps], dtype=int).reshape(len(steps), na),
                               np.array([sep for _, sep, _ in steps], dtype=int).reshape(len(steps), ns)],
                              axis=1)                                        # (n, na + ns)
        cl = np.stack([np.asarray(g.cliques[p], dtype=int) for p in pos])          # (n, k)
        cc = np.stack([np.asarray(g.clique_covs[p], dtype=float) for p in pos])    # (n, k, k)
        local = np.argmax(cl[:, None, :] == dims[:, :, None], axis=2)               # dims' places in their clique
        rows = np.arange(len(pos))[:, None, None]
        cov = cc[rows, local[:, :, None], local[:, None, :]]
        mom = S[dims[:, :, None], dims[:, None, :]]
        Caa, Cas, Css = cov[:, :na, :na], cov[:, :na, na:], cov[:, na:, na:]
        Maa, Mas, Mss = mom[:, :na, :na], mom[:, :na, na:], mom[:, na:, na:]
        if ns:
            B = Cas @ _inverse_spd(Css)                                           # (n, na, ns)
            C = Caa - B @ np.swapaxes(Cas, 1, 2)
            Bt = np.swapaxes(B, 1, 2)
            # E[u u^T] for the innovation u = r_new - B r_sep
            M = Maa - B @ np.swapaxes(Mas, 1, 2) - Mas @ Bt + B @ Mss @ Bt
        else:
            C, M = Caa, Maa
        if na == 1:            # one new dimension per step (DTG, tree, diag): scalars
            var = C[:, 0, 0]
            terms = (-0.5 * (LOG_2PI + np.log(var) + M[:, 0, 0] / var))[:, None]
        else:
            L = np.linalg.cholesky(0.5 * (C + np.swapaxes(C, 1, 2)))
            W = np.linalg.solve(L, M)                                   # L^-1 M
            quad = np.diagonal(np.linalg.solve(L, np.swapaxes(W, 1, 2)), axis1=1, axis2=2)
            terms = -0.5 * LOG_2PI - np.log(np.diagonal(L, axis1=1, axis2=2)) - 0.5 * quad
        out[dims[:, :na]] = terms
    return out


def _inverse_spd(A: np.ndarray) -> np.ndarray:
    """Inverses of a stack (n, k, k) of symmetric blocks: by cofactors for k <= 2 (a separator of a
    tree or DTG), else by LAPACK."""
    k = A.shape[-1]
    if k == 1:
        return 1.0 / A
    if k == 2:
        a, b, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 1]
        det = a * d - b * b
        inv = np.empty_like(A)
        inv[:, 0, 0], inv[:, 1, 1] = d / det, a / det
        inv[:, 0, 1] = inv[:, 1, 0] = -b / det
        return inv
    return np.linalg.inv(A)


def conditioning_sets(g: StructuredGaussian) -> list[np.ndarray]:
    """For each dimension d, the dimensions its term is conditioned on (its parents), sorted."""
    parents: list = [None] * g.dim
    for pos, sep, new in junction_order(g):
        for k, d in enumerate(new):
            parents[int(d)] = np.sort(np.concatenate([sep, new[:k]])).astype(int)
    return parents
