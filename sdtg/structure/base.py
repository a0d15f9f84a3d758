"""Covariance structure learners: from a weighted scatter matrix to a StructuredGaussian.

A learner is configured once (structure name, vertex blocks, variance floor, ...) and then
fitted many times -- once per mixture component per EM iteration -- on that component's
scatter matrix of style residuals (DESIGN section 1, the M-step for Sigma_jm).

Vertices.  ``block="dim"`` makes every scalar dimension a vertex of the graph;
``block="joint"`` takes vertex groups (e.g. a joint's 3-D exponential map) from the
caller, so a clique over three vertices covers up to nine dimensions.

Variance floor.  Blocks of the graph structures (diag, tree, dtg: cliques of at most three
vertices) are floored: while a clique's smallest eigenvalue is below ``variance_floor``,
``variance_floor - lambda_min`` is added to the diagonal of the scatter at that clique's
dimensions.  The addition is made to the shared scatter matrix, so clique and separator
marginals stay consistent and the junction-tree formulas stay exact.  Each floored clique
is counted in ``floor_uses_``.  ``full`` and the PCA subspace are never floored: their
singularity is the result the experiments measure.  ``regularization`` (default 0) adds
``regularization * I`` to every scatter before fitting, for every structure, explicitly.

Prior.  ``shrinkage`` kappa > 0 (default 0: none, the maximum-likelihood fit) puts a conjugate
inverse-Wishart prior on every fitted covariance (:mod:`sdtg.structure.prior`): its scale is
kappa times the pooled per-dimension variance of the training frames (seen once in
:meth:`CovarianceLearner.prepare`), so kappa counts pseudo-frames.  Each fit is then the posterior
mode among the graph's covariances, which is the graph's maximum-likelihood fit of the
posterior scatter (n S + kappa T) / (n + kappa), n the component's effective frames: a
component seen by few frames is pulled toward the pooled variances, one seen by many keeps its
own.  The prior gives every dimension a variance of at least kappa T_d / (n + kappa) in its
own unit, which is what the variance floor was for: with a prior the floor is not applied to the
fits; it is the least prior variance T_d of a dimension (one that never moves pools none).
"""
from __future__ import annotations

import numpy as np

from sdtg.structure.entropy import ScalarVertices
from sdtg.structure.gaussian import (DEFAULT_MAX_CONDITION, BlockList, StructuredGaussian,
                                     gather_blocks, stack_blocks)
from sdtg.structure.prior import DiagonalWishartPrior

DEFAULT_VARIANCE_FLOOR = 1e-6


def _index_rows(blocks) -> list[np.ndarray]:
    """Vertex tuples as int index arrays: the rows of one array when all have one size."""
    if isinstance(blocks, np.ndarray):                 # (n, k) already
        return BlockList(np.array(blocks, dtype=int).reshape(len(blocks), -1)) if len(blocks) else []
    if blocks and len({len(b) for b in blocks}) == 1:
        return BlockList(np.array(blocks, dtype=int).reshape(len(blocks), -1))
    return [np.array(b, dtype=int) for b in blocks]


def sub_blocks(S: np.ndarray, blocks: list[np.ndarray]) -> list[np.ndarray]:
    """[S[b, b] for b in blocks], gathered one block size at a time."""
    groups = gather_blocks(S, blocks)
    if len(groups) == 1:
        # One block size: the rows of the gathered stack, in order (views, no copies).
        return BlockList(next(iter(groups.values()))[1])
    out: list[np.ndarray | None] = [None] * len(blocks)
    for pos, stack in groups.values():
        for p, m in zip(pos, stack):
            out[p] = m
    return out


class CovarianceLearner:
    """Base class: learns a junction tree over vertex groups and fits it to a scatter.

    Parameters
    ----------
    variance_floor : float
        Floor on the eigenvalues of small (<= 3 vertex) cliques, in squared feature units, of
        maximum-likelihood fits; not applied with a prior (``shrinkage > 0``), which keeps every
        variance above kappa T_d / (n + kappa) in the dimension's own unit instead.
    regularization : float
        Ridge added to every scatter matrix before fitting (default 0: none).
    max_condition : float
        Largest condition number accepted for any inverted block.
    groups : list of array of int or None
        Vertex groups (``block="joint"``); None makes each dimension its own vertex.
    shrinkage : float
        Pseudo-frame count kappa >= 0 of the inverse-Wishart prior toward the pooled
        variances (module docstring; :class:`~sdtg.structure.prior.DiagonalWishartPrior`).
        0 (default): no prior, every fit exactly the maximum-likelihood one.

    Attributes
    ----------
    floor_uses_ : int
        Number of cliques floored so far (accumulates over fits).
    n_fits_ : int
        Number of fits so far.
    prior_ : DiagonalWishartPrior or None
        The prior, set by :meth:`prepare` when ``shrinkage > 0``.
    """

    name = "base"
    floored = True  # graph structures floor their small cliques
    #: True when the graph is learned from the scatter (tree, dtg), so that :meth:`refit` on
    #: a previous graph is a candidate distinct from :meth:`fit`.
    learns_graph = False

    def __init__(self, variance_floor: float = DEFAULT_VARIANCE_FLOOR, regularization: float = 0.0,
                 max_condition: float = DEFAULT_MAX_CONDITION, groups=None, shrinkage: float = 0.0):
        if variance_floor < 0 or not np.isfinite(variance_floor):
            raise ValueError(f"variance_floor must be a finite number >= 0; got {variance_floor}")
        if regularization < 0 or not np.isfinite(regularization):
            raise ValueError(f"regularization must be a finite number >= 0; got {regularization}")
        if isinstance(shrinkage, (bool, np.bool_)) or not isinstance(shrinkage, (int, float, np.number)) \
                or not np.isfinite(shrinkage) or shrinkage < 0:
            raise ValueError(f"shrinkage must be a finite number of pseudo-frames >= 0; got {shrinkage!r}")
        self.variance_floor = float(variance_floor)
        self.regularization = float(regularization)
        self.max_condition = float(max_condition)
        self.groups = None if groups is None else [np.asarray(g, dtype=int) for g in groups]
        self.shrinkage = float(shrinkage)
        self.prior_ = None
        self.floor_uses_ = 0
        self.n_fits_ = 0

    # -- hooks for subclasses ---------------------------------------------
    def prepare(self, X: np.ndarray) -> None:
        """See all training frames once before EM (PCA computes its subspace here; with
        ``shrinkage > 0`` the prior's pooled variances are taken from ``X``)."""
        if self.groups is not None:
            dims = np.sort(np.concatenate(self.groups))
            if not np.array_equal(dims, np.arange(X.shape[1])):
                raise ValueError(
                    f"groups must partition the {X.shape[1]} feature dimensions exactly once; "
                    f"they cover {len(dims)} entries")
        if self.shrinkage > 0:
            self.prior_ = DiagonalWishartPrior.pooled(X, self.shrinkage, min_variance=self.variance_floor)

    # -- the prior -----------------------------------------------------------
    def posterior_scatter(self, S: np.ndarray, n_samples: float | None) -> np.ndarray:
        """The scatter whose graph fit is the posterior mode: ``S`` itself without a prior.

        Parameters
        ----------
        S : ndarray (D, D)
            Weighted residual scatter (normalised by its weight ``n_samples``).
        n_samples : float or None
            Effective frame count n of the scatter; required with a prior.

        Returns
        -------
        ndarray (D, D)
            ``S`` (the same object) when ``shrinkage == 0``, else
            :meth:`DiagonalWishartPrior.posterior_scatter`.

        Raises
        ------
        ValueError
            With a prior, if ``n_samples`` is missing or the learner was not prepared.
        """
        if self.shrinkage == 0:
            return S
        if self.prior_ is None:
            raise ValueError(f"structure {self.name!r} has shrinkage={self.shrinkage:g}: call prepare(X) "
                             f"on the training frames before fitting, so the prior's pooled variances exist")
        if n_samples is None:
            raise ValueError(f"structure {self.name!r} has shrinkage={self.shrinkage:g}: fit/refit need the "
                             f"scatter's effective frame count n_samples")
        return self.prior_.posterior_scatter(S, n_samples)

    def log_prior(self, g: StructuredGaussian) -> float:
        """log p(Sigma) of a fitted covariance under the prior, up to its constant; 0 without one."""
        if self.shrinkage == 0 or self.prior_ is None:
            return 0.0
        return self.prior_.log_density(g)

    def learn_tree(self, S: np.ndarray, vertices: list[np.ndarray]):
        """Return (cliques, separators) as lists of vertex-index tuples, or (n, k) int arrays of them."""
        raise NotImplementedError

    # -- the fit -----------------------------------------------------------
    def vertices(self, D: int) -> list[np.ndarray]:
        if self.groups is not None:
            return self.groups
        cached = getattr(self, "_scalar_vertices", None)
        if cached is None or len(cached) != D:
            cached = self._scalar_vertices = ScalarVertices(D)
        return cached

    def fit(self, S: np.ndarray, n_samples: float | None = None) -> StructuredGaussian:
        """Maximum-likelihood structured Gaussian for scatter ``S`` (D, D).

        Parameters
        ----------
        S : ndarray (D, D)
            Weighted scatter of residuals, sum gamma (x - Z Omega)(x - Z Omega)^T / sum gamma.
        n_samples : float, optional
            Effective sample count (sum of weights); required with a prior (``shrinkage``),
            informative only without one.
        """
        S = self.posterior_scatter(self._check_scatter(S), n_samples)
        if self.regularization:
            S = S + self.regularization * np.eye(len(S))
        vertices = self.vertices(len(S))
        self.n_fits_ += 1
        return self._fit(S, vertices)

    def _fit(self, S, vertices) -> StructuredGaussian:
        S_learn = S + self.variance_floor * np.eye(len(S)) if self._floors() else S
        cl_v, sep_v = self.learn_tree(S_learn, vertices)
        if self.groups is None:
            # One vertex per dimension (vertex v is dimension v): no concatenations.
            cliques, separators = _index_rows(cl_v), _index_rows(sep_v)
        else:
            cliques = [np.concatenate([vertices[v] for v in c]) for c in cl_v]
            separators = [np.concatenate([vertices[v] for v in s]) for s in sep_v]
        if self._floors():
            S = self.apply_floor(S, cliques)
        return self._gaussian(self.name, S, cliques, separators)

    def refit(self, S: np.ndarray, like: StructuredGaussian,
              n_samples: float | None = None) -> StructuredGaussian:
        """Fit scatter ``S`` on the junction tree of ``like`` (no structure search).

        The fixed-graph counterpart of :meth:`fit`, for EM's generalised-EM safeguard
        (``StyleHMM`` Notes): the same ``regularization`` ridge, then the same variance floor
        on ``like``'s cliques, each floored clique counted in :attr:`floor_uses_` like those
        of :meth:`fit` (a floor moves the fit whichever candidate is kept).  Not counted in
        :attr:`n_fits_` (no graph is learned).

        Parameters
        ----------
        S : ndarray (D, D)
            Weighted scatter of residuals, as for :meth:`fit`.
        like : StructuredGaussian
            The Gaussian whose cliques and separators are kept; its structure name is kept too.
        n_samples : float, optional
            Effective sample count (sum of weights); required with a prior, as for :meth:`fit`.

        Returns
        -------
        StructuredGaussian

        Raises
        ------
        ValueError
            If ``S`` is not a finite square matrix of ``like``'s dimension, or ``like`` lives in
            a subspace (PCA: its graph is not a junction tree over the features).
        SingularCovarianceError
            If a block of the refitted Gaussian is not positive definite.
        """
        S = self._check_scatter(S)
        if len(S) != like.dim:
            raise ValueError(f"scatter is {len(S)} x {len(S)}; the graph to refit has dimension {like.dim}")
        if like.basis is not None:
            raise ValueError(f"cannot refit a {like.structure!r} Gaussian with a subspace basis on its "
                             f"graph: its cliques are not over the feature dimensions")
        S = self.posterior_scatter(S, n_samples)
        if self.regularization:
            S = S + self.regularization * np.eye(len(S))
        if self._floors():
            S = self.apply_floor(S, like.cliques)
        return self._gaussian(like.structure, S, like.cliques, like.separators)

    def _floors(self) -> bool:
        """Whether fits are floored: graph structures without a prior (a prior bounds the variances)."""
        return self.floored and self.shrinkage == 0

    def _gaussian(self, name: str, S: np.ndarray, cliques, separators) -> StructuredGaussian:
        """The junction-tree Gaussian of ``S``'s clique and separator marginals."""
        # One gather per block size, not one np.ix_ per block (the same sub-matrices).
        return StructuredGaussian(name, len(S), cliques, separators, sub_blocks(S, cliques),
                                  sub_blocks(S, separators), None, self.max_condition)

    def apply_floor(self, S: np.ndarray, cliques: list[np.ndarray]) -> np.ndarray:
        """Raise small-clique eigenvalues to the floor by adding to the shared diagonal."""
        if self.variance_floor == 0:
            return S
        S = S.copy()
        floored = np.zeros(len(cliques), dtype=bool)
        # Cliques by size, gathered once: (positions, index matrix, diagonal flat indices).
        D = len(S)
        groups = []
        if isinstance(cliques, BlockList) and len(cliques):
            # One clique size, stacked already: no per-clique loop.
            sizes, stacked = [], [(np.arange(len(cliques)), cliques.stacked)]
        else:
            sizes, stacked = sorted({len(c) for c in cliques}), []
        for k in sizes:
            pos = [i for i, c in enumerate(cliques) if len(c) == k]
            stacked.append((np.array(pos), stack_blocks(cliques, pos)))
        for pos, idx in stacked:
            groups.append((pos, idx, (idx * (D + 1)).ravel()))
        flat = S.reshape(-1)
        for _ in range(10):
            pos_low, add = [], []
            for pos, idx, diag in groups:
                wmin = np.linalg.eigvalsh(S[idx[:, :, None], idx[:, None, :]])[:, 0]
                low = wmin < self.variance_floor * (1 - 1e-9)
                if low.any():
                    pos_low.append(pos[low])
                    add.append((diag.reshape(idx.shape)[low], self.variance_floor - wmin[low]))
            if not pos_low:
                break
            # Size by size, clique by clique, as the one-clique-at-a-time loop added them
            # (np.add.at is unbuffered and sequential: the same sums in the same order).
            where = np.concatenate([d.ravel() for d, _ in add])
            amount = np.concatenate([np.repeat(a, d.shape[1]) for d, a in add])
            np.add.at(flat, where, amount)
            floored[np.concatenate(pos_low)] = True
        self.floor_uses_ += int(floored.sum())
        return S

    def _check_scatter(self, S) -> np.ndarray:
        S = np.asarray(S, dtype=float)
        if S.ndim != 2 or S.shape[0] != S.shape[1]:
            raise ValueError(f"scatter must be a square (D, D) matrix; got shape {S.shape}")
        if not np.isfinite(S).all():
            raise ValueError("scatter matrix contains NaN or inf")
        return 0.5 * (S + S.T)

    def restore_counts(self, floor_uses: int, n_fits: int) -> None:
        """Continue the counters :attr:`floor_uses_` and :attr:`n_fits_` from a saved fit."""
        self.floor_uses_, self.n_fits_ = int(floor_uses), int(n_fits)

    def get_params(self) -> dict:
        """Constructor arguments (for saving alongside a model)."""
        params = {"variance_floor": self.variance_floor, "regularization": self.regularization,
                  "max_condition": self.max_condition}
        if self.shrinkage:
            params["shrinkage"] = self.shrinkage
        return params


class FullCovariance(CovarianceLearner):
    """One clique over all dimensions: the ordinary Gaussian. Never floored."""

    name = "full"
    floored = False

    def learn_tree(self, S, vertices):
        return [tuple(range(len(vertices)))], []


class DiagonalCovariance(CovarianceLearner):
    """Each vertex its own clique, no separators: ignores all correlation between vertices."""

    name = "diag"

    def learn_tree(self, S, vertices):
        return [(v,) for v in range(len(vertices))], []
