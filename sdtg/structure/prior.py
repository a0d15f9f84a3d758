"""A conjugate prior on structured covariances: inverse-Wishart toward pooled variances.

Each component's covariance Sigma (zero-mean residuals; the means Z_jm keep their flat prior,
so their M-step is unchanged) gets the inverse-Wishart prior

    p(Sigma) ∝ |Sigma|^(-(nu + D + 1)/2) exp(-tr(Psi Sigma^-1) / 2),
    Psi = kappa T,   nu = kappa - D - 1,

with T = diag(t_1 .. t_D) the pooled variance of each feature over all training frames (at least
the learner's ``variance_floor``: a dimension that never moves has nothing to pool) and kappa > 0
a count of pseudo-frames.  Up to a constant, log p(Sigma) = -kappa/2 (log det Sigma
+ tr(Sigma^-1 T)).  After n (weighted) frames of residual scatter S, the penalised expected
log-likelihood is

    n q(Sigma; S) + log p(Sigma) = (n + kappa) q(Sigma; S'),   q(Sigma; S) = -1/2 (log det Sigma
                                                                      + tr(Sigma^-1 S)),
    S' = (n S + kappa T) / (n + kappa),

so over the covariances a junction tree allows, the posterior mode is that junction tree's
maximum-likelihood fit of S' (its clique and separator marginals of S', which agree with
each other because they are all blocks of one matrix).  For the full structure it is the
inverse-Wishart posterior mode (Psi + n S) / (nu + n + D + 1) = S' in closed form; as
kappa -> infinity every structure's fit tends to the diagonal T.  The pull toward T is
kappa / (n + kappa): strong for a component seen by few frames, weak for one seen by many.

EM with the prior maximises the log posterior log p(X | params) + sum_jm log p(Sigma_jm): each
M-step's covariance fit is the maximiser of the penalised Q (the generalised-EM safeguard
compares candidates on S', see :mod:`sdtg.model.covariance_update`), so that sum, not the
log-likelihood alone, never decreases.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DiagonalWishartPrior:
    """Inverse-Wishart prior with scale ``kappa * diag(target)`` and ``kappa - D - 1`` degrees of freedom.

    Parameters
    ----------
    kappa : float
        Pseudo-frames (> 0): the weight of the prior against a component's effective frames.
    target : ndarray (D,)
        Prior variances T (e.g. the pooled variance of each feature; :meth:`pooled`), >= 0.
    """

    kappa: float
    target: np.ndarray

    def __post_init__(self):
        kappa = float(self.kappa)
        if not (np.isfinite(kappa) and kappa > 0):
            raise ValueError(f"kappa must be a finite number of pseudo-frames > 0; got {self.kappa!r}")
        target = np.asarray(self.target, dtype=float)
        if target.ndim != 1 or not np.isfinite(target).all() or (target < 0).any():
            raise ValueError(f"target must be a (D,) array of finite variances >= 0; got shape "
                             f"{target.shape}" + ("" if target.ndim != 1 else f", min {target.min():.3g}"))
        object.__setattr__(self, "kappa", kappa)
        object.__setattr__(self, "target", target)

    @classmethod
    def pooled(cls, X: np.ndarray, kappa: float, min_variance: float = 0.0) -> "DiagonalWishartPrior":
        """The prior toward the variance of each column of ``X`` (n, D) about its mean (ddof 0), raised to
        ``min_variance`` where it is smaller: a dimension that never moves in the training frames
        (a procedural walker's knee off-axis) has no variance to pool, and a zero target would leave
        its posterior variance at zero."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or len(X) < 2:
            raise ValueError(f"X must be an (n, D) array with n >= 2 frames to pool variances; got shape {X.shape}")
        return cls(kappa, np.maximum(X.var(axis=0), float(min_variance)))

    @property
    def dim(self) -> int:
        return len(self.target)

    def posterior_scatter(self, S: np.ndarray, n_samples: float) -> np.ndarray:
        """S' = (n S + kappa T) / (n + kappa) for a scatter ``S`` (D, D) of ``n_samples`` frames."""
        S = np.asarray(S, dtype=float)
        if S.shape != (self.dim, self.dim):
            raise ValueError(f"scatter is {S.shape}; the prior has dimension {self.dim}")
        n = float(n_samples)
        if not (np.isfinite(n) and n >= 0):
            raise ValueError(f"n_samples must be a finite count >= 0; got {n_samples!r}")
        total = n + self.kappa
        out = S * (n / total)
        out[np.diag_indices(self.dim)] += (self.kappa / total) * self.target
        return out

    def log_density(self, g) -> float:
        """log p(Sigma) + const = -kappa/2 (log det Sigma + tr(Sigma^-1 T)) of a StructuredGaussian."""
        if g.dim != self.dim:
            raise ValueError(f"covariance has dimension {g.dim}; the prior has {self.dim}")
        trace = float(np.diagonal(g.precision_) @ self.target)
        return -0.5 * self.kappa * (g.logdet_ + trace)

    def shrinkage_weight(self, n_samples: float) -> float:
        """kappa / (n + kappa): how far a fit of ``n_samples`` frames moves toward T."""
        return self.kappa / (float(n_samples) + self.kappa)
