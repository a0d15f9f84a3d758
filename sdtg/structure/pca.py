"""PCA + Gaussian: the paper's baseline (section I), made comparable (DESIGN section 2).

The paper notes that Gaussian HMMs of motion usually need PCA first, and that choosing the
number of kept dimensions is ad hoc.  To compare that baseline with the graph structures
on one likelihood scale, the density stays in all D dimensions (probabilistic-PCA style,
with the subspace fixed in advance):

* :meth:`PCACovariance.prepare` computes the principal subspace ONCE from all training
  frames -- what a PCA preprocessing step would do -- as an orthonormal basis U (D x D,
  eigenvectors of the frame covariance, eigenvalues descending); the first k columns span
  the kept subspace.
* :meth:`PCACovariance.fit` rotates each scatter, S_rot = U^T S U, and fits a full
  Gaussian on the top-k block S_rot[:k, :k] plus one isotropic residual variance

      sigma^2 = trace(S_rot[k:, k:]) / (D - k)

  on the other D - k rotated dimensions (the maximum-likelihood isotropic variance there).
  As a :class:`~sdtg.structure.gaussian.StructuredGaussian` this is ``basis=U``, one
  clique of the first k rotated dims and D - k singleton cliques of variance sigma^2.

Flooring.  The k-dim block is never floored: a singular subspace block is a result and
raises :class:`~sdtg.exceptions.SingularCovarianceError`.  The residual variance is the
one small block: when sigma^2 < ``variance_floor`` (e.g. 0 when a component's residuals
lie inside the subspace) it is raised to ``variance_floor`` and counted once in
``floor_uses_`` (one shared parameter, one use).  With ``variance_floor=0`` a zero
residual variance raises instead.  With a prior (``shrinkage > 0``) the scatter is the
posterior one and no floor is applied (see :mod:`sdtg.structure.prior`).

Standardised features (``standardize=True``, not the paper's).  The paper's PCA is on the
features as they are, whose units differ (the heading root's velocities in cm/s hold 96 % of the
shared walks' variance, so "99.6 % of the variance" at k = 10 is mostly root speed).  With
``standardize`` the subspace is that of the z-scored frames, z = (x - c) / s with s the training
frames' standard deviations (1 for a constant feature): U are the eigenvectors of their
correlation matrix, and each state's Gaussian is the same model in z, a full block on the top k
directions and one isotropic variance on the rest, mapped back to x:

    Sigma_x = S U diag(C_k, sigma^2 I) U^T S,  S = diag(s),

so the residual variance of feature i is sigma^2 s_i^2 (a share of its own spread, not a share of
the root speed's).  That covariance has no shared orthonormal basis, so each state's Gaussian is
stored in its own eigenbasis (D singleton cliques, the eigenvalues of Sigma_x): exact, and the
k-dim block is checked for conditioning in z as in the unscaled model.
"""
from __future__ import annotations

import numbers

import numpy as np

from sdtg.structure.base import CovarianceLearner
from sdtg.structure.gaussian import StructuredGaussian


class PCACovariance(CovarianceLearner):
    """Full Gaussian on a fixed principal subspace + isotropic residual (structure ``"pca"``).

    Parameters
    ----------
    n_components : int or float
        An int k >= 1: keep the top k principal directions.  A float in (0, 1): keep the
        fewest directions whose explained-variance ratios sum to at least that fraction.
    standardize : bool
        False (the paper's PCA): the subspace of the features as they are.  True: the
        subspace of the z-scored features (module docstring); the fraction and the explained
        variances are then of the z-scored frames' total variance (the count of non-constant
        features).
    **options
        ``variance_floor``, ``regularization``, ``max_condition``, ``groups`` of
        :class:`~sdtg.structure.base.CovarianceLearner`.  Vertex groups do not apply to a
        rotated basis and are only checked against the data.

    Attributes
    ----------
    center_ : ndarray (D,)
        Mean training frame.
    scale_ : ndarray (D,)
        The features' scale s: ones, or with ``standardize`` the training frames' standard
        deviations (1 where a feature is constant).
    basis_ : ndarray (D, D)
        Orthonormal principal directions (of ``(x - center_) / scale_``) as columns, by
        decreasing variance; each column's largest-magnitude entry is positive (a
        deterministic sign).
    explained_variance_ : ndarray (D,)
        Eigenvalues of the (scaled) frames' covariance (descending, clipped at 0).
    explained_variance_ratio_ : ndarray (D,)
        ``explained_variance_ / explained_variance_.sum()``.
    n_components_ : int
        The resolved k.
    """

    name = "pca"
    floored = False  # the subspace block; the residual variance is floored in _fit

    def __init__(self, n_components=0.95, standardize: bool = False, **options):
        super().__init__(**options)
        self.n_components = self._check_n_components(n_components)
        if not isinstance(standardize, (bool, np.bool_)):
            raise ValueError(f"standardize must be a bool; got {standardize!r}")
        self.standardize = bool(standardize)

    @staticmethod
    def _check_n_components(n):
        if isinstance(n, (bool, np.bool_)):
            raise ValueError(f"n_components must be an int >= 1 or a float in (0, 1); got {n!r}")
        if isinstance(n, numbers.Integral):
            if n < 1:
                raise ValueError(f"n_components must be >= 1 when an int; got {n}")
            return int(n)
        if isinstance(n, numbers.Real):
            if not 0.0 < float(n) < 1.0:
                raise ValueError(f"n_components as a float is an explained-variance fraction and "
                                 f"must lie in (0, 1); got {n}")
            return float(n)
        raise ValueError(f"n_components must be an int >= 1 or a float in (0, 1); got {n!r}")

    # -- the subspace ------------------------------------------------------
    def prepare(self, X: np.ndarray) -> None:
        """Principal subspace of the training frames ``X`` (n, D), computed once.

        Raises
        ------
        ValueError
            If ``X`` is not a finite (n, D) array with n >= 2, if an int ``n_components``
            exceeds D, or if a fraction is asked of data with zero total variance.
        """
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[0] < 2:
            raise ValueError(f"X must be an (n, D) array with n >= 2 frames; got shape {X.shape}")
        if not np.isfinite(X).all():
            raise ValueError("X contains NaN or inf")
        super().prepare(X)
        D = X.shape[1]
        center = X.mean(axis=0)
        scale = feature_scale(X) if self.standardize else np.ones(D)
        Xc = (X - center) / scale
        w, U = np.linalg.eigh(Xc.T @ Xc / len(X))
        order = np.argsort(w)[::-1]
        w, U = np.maximum(w[order], 0.0), U[:, order]
        # Fix each eigenvector's sign so the same data always gives the same basis.
        flip = np.sign(U[np.argmax(np.abs(U), axis=0), np.arange(D)])
        U = U * np.where(flip == 0, 1.0, flip)
        total = w.sum()
        if isinstance(self.n_components, int):
            if self.n_components > D:
                raise ValueError(f"n_components={self.n_components} exceeds the data dimension D={D}")
            k = self.n_components
            ratio = w / total if total > 0 else np.full(D, np.nan)
        else:
            if not total > 0:
                raise ValueError(f"n_components={self.n_components} is a variance fraction, but X "
                                 f"has zero total variance")
            ratio = w / total
            # The fewest leading directions reaching the fraction (a relative slack absorbs
            # the round-off of the cumulative sum, so an exact fraction is not missed).
            cum = np.cumsum(ratio)
            k = int(min(np.searchsorted(cum, self.n_components * (1 - 1e-12)) + 1, D))
        self.center_, self.scale_, self.basis_ = center, scale, U
        self.explained_variance_, self.explained_variance_ratio_ = w, ratio
        self.n_components_ = k

    def _check_prepared(self):
        if not hasattr(self, "basis_"):
            raise RuntimeError("PCACovariance needs its subspace: call prepare(X) (or "
                               "load_state_arrays) before fit/project")

    def project(self, X: np.ndarray) -> np.ndarray:
        """Rows of ``X`` (n, D) reconstructed through the subspace: c + S U_k U_k^T S^-1 (x - c).

        ``S = diag(scale_)`` (the identity for the paper's PCA).
        """
        self._check_prepared()
        X = np.asarray(X, dtype=float)
        if X.shape[-1] != len(self.center_):
            raise ValueError(f"X has {X.shape[-1]} columns; the subspace was prepared on "
                             f"{len(self.center_)}")
        Uk = self.basis_[:, :self.n_components_]
        return self.center_ + (((X - self.center_) / self.scale_) @ Uk) @ Uk.T * self.scale_

    # -- the fit -----------------------------------------------------------
    def _fit(self, S, vertices) -> StructuredGaussian:
        self._check_prepared()
        D, k = len(S), self.n_components_
        if D != len(self.basis_):
            raise ValueError(f"scatter is {D} x {D}; the subspace was prepared on "
                             f"{len(self.basis_)} dimensions")
        U = self.basis_
        if self.standardize:
            S = S / np.outer(self.scale_, self.scale_)     # the scatter of z = (x - c) / s
        S_rot = U.T @ S @ U
        S_rot = 0.5 * (S_rot + S_rot.T)
        cliques, covs = [np.arange(k)], [S_rot[:k, :k]]
        if k < D:
            sigma2 = float(np.trace(S_rot[k:, k:])) / (D - k)
            if self.variance_floor > 0 and self.shrinkage == 0 and sigma2 < self.variance_floor:
                sigma2 = self.variance_floor
                self.floor_uses_ += 1
            self.residual_variance_ = sigma2
            cliques += [np.array([j]) for j in range(k, D)]
            covs += [np.array([[sigma2]])] * (D - k)
        else:
            self.residual_variance_ = 0.0
        # (in z for standardize: a singular k-dim block raises here, as for the paper's PCA)
        g = StructuredGaussian(self.name, D, cliques, [], covs, [], U, self.max_condition)
        return in_own_eigenbasis(g, self.scale_) if self.standardize else g

    # -- persistence -------------------------------------------------------
    def get_params(self) -> dict:
        """Constructor arguments, including ``n_components`` (and ``standardize`` when set, so
        the paper's PCA saves as before)."""
        params = {**super().get_params(), "n_components": self.n_components}
        if self.standardize:
            params["standardize"] = True
        return params

    def state_arrays(self) -> dict[str, np.ndarray]:
        """The fitted subspace as npz-friendly arrays (for :meth:`load_state_arrays`); ``scale``
        only with ``standardize``."""
        self._check_prepared()
        arrays = {"center": self.center_, "basis": self.basis_,
                  "explained_variance": self.explained_variance_,
                  "n_components": np.array(self.n_components_)}
        if self.standardize:
            arrays["scale"] = self.scale_
        return arrays

    def load_state_arrays(self, arrays: dict) -> None:
        """Restore a subspace saved by :meth:`state_arrays` (no data needed)."""
        try:
            center = np.asarray(arrays["center"], dtype=float)
            basis = np.asarray(arrays["basis"], dtype=float)
            ev = np.asarray(arrays["explained_variance"], dtype=float)
            k = int(arrays["n_components"])
        except KeyError as e:
            raise ValueError(f"PCA state is missing array {e.args[0]!r}; expected center, basis, "
                             f"explained_variance, n_components") from None
        D = len(center)
        if basis.shape != (D, D) or ev.shape != (D,) or not 1 <= k <= D:
            raise ValueError(f"inconsistent PCA state: center {center.shape}, basis {basis.shape}, "
                             f"explained_variance {ev.shape}, n_components {k}")
        if not np.allclose(basis.T @ basis, np.eye(D), atol=1e-8):
            raise ValueError("PCA state basis is not orthonormal")
        if self.standardize != ("scale" in arrays):
            raise ValueError(f"PCA state {'lacks' if self.standardize else 'has'} array 'scale', but the "
                             f"learner has standardize={self.standardize}")
        scale = np.asarray(arrays["scale"], dtype=float) if self.standardize else np.ones(D)
        if scale.shape != (D,) or not (np.isfinite(scale).all() and (scale > 0).all()):
            raise ValueError(f"PCA state scale must be ({D},) positive finite values; got shape {scale.shape}")
        total = ev.sum()
        self.center_, self.scale_, self.basis_, self.explained_variance_ = center, scale, basis, ev
        self.explained_variance_ratio_ = ev / total if total > 0 else np.full(D, np.nan)
        self.n_components_ = k


def feature_scale(X: np.ndarray) -> np.ndarray:
    """Each column's standard deviation (1/n), 1 where a column is constant (its z-score is 0).

    A column counts as constant when its deviation is under 1e-12 of its largest magnitude
    (round-off of a constant, not a small but real spread).
    """
    X = np.asarray(X, dtype=float)
    sd = X.std(axis=0)
    tiny = sd <= 1e-12 * np.maximum(np.abs(X).max(axis=0), 1e-300)
    return np.where(tiny, 1.0, sd)


def in_own_eigenbasis(g_z: StructuredGaussian, scale: np.ndarray) -> StructuredGaussian:
    """The Gaussian of x = S z for z ~ ``g_z``, as D singleton cliques in Sigma_x's eigenbasis.

    Parameters
    ----------
    g_z : StructuredGaussian
        A Gaussian of the scaled residuals z (any structure or basis).
    scale : ndarray (D,)
        The positive scale s, S = diag(s).

    Returns
    -------
    StructuredGaussian
        Covariance ``S Sigma_z S`` (``Sigma_z = inv(g_z.precision_)``) with the orthonormal
        eigenvectors of it as ``basis`` and its eigenvalues as 1 x 1 clique covariances, so its
        log-determinant is ``g_z.logdet_ + 2 sum(log s)``.
    """
    s = np.asarray(scale, dtype=float)
    K_x = g_z.precision_ / np.outer(s, s)          # (S Sigma_z S)^-1 = S^-1 K_z S^-1
    k, V = np.linalg.eigh(0.5 * (K_x + K_x.T))
    lam = 1.0 / k[::-1]                            # covariance eigenvalues, descending
    V = V[:, ::-1]
    V = V * np.where(np.sign(V[np.argmax(np.abs(V), axis=0), np.arange(len(s))]) < 0, -1.0, 1.0)
    D = len(s)
    return StructuredGaussian(g_z.structure, D, [np.array([i]) for i in range(D)], [],
                              [np.array([[v]]) for v in lam], [], V, g_z.max_condition)
