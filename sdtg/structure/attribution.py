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
    remaining = Counter(frozenset(int(v) for v in s) for s in g.separators)
    n = len(cliques)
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
    """
    S = np.asarray(S, dtype=float)
    if S.shape != (g.dim, g.dim):
        raise ValueError(f"S must be ({g.dim}, {g.dim}); got shape {S.shape}")
    if g.basis is not None:
        S = g.basis.T @ S @ g.basis
    out = np.empty(g.dim)
    for pos, sep, new in junction_order(g):
        B, L = _conditional(g, pos, sep, new)
        # E[u u^T] for the innovation u = r_new - B r_sep
        M = S[np.ix_(new, new)] - B @ S[np.ix_(sep, new)] - S[np.ix_(new, sep)] @ B.T \
            + B @ S[np.ix_(sep, sep)] @ B.T
        Linv = np.linalg.inv(L)
        quad = np.einsum("ij,jk,ik->i", Linv, M, Linv)
        out[new] = -0.5 * LOG_2PI - np.log(np.diagonal(L)) - 0.5 * quad
    return out


def conditioning_sets(g: StructuredGaussian) -> list[np.ndarray]:
    """For each dimension d, the dimensions its term is conditioned on (its parents), sorted."""
    parents: list = [None] * g.dim
    for pos, sep, new in junction_order(g):
        for k, d in enumerate(new):
            parents[int(d)] = np.sort(np.concatenate([sep, new[:k]])).astype(int)
    return parents
