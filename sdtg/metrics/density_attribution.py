"""Where a model's held-out log-likelihood is won or lost: per dimension, and per covariance choice.

A StyleHMM's log-likelihood of a sequence is its expected emission log density under the
posterior responsibilities gamma_t(j, m), plus what the mixture weights, the transitions and
the posterior's entropy add.  The emission part of component (j, m) depends on the frames only
through their responsibility n_jm and the second moment S_jm of their residuals about the
component mean, and splits over dimensions by the junction tree
(:func:`sdtg.structure.attribution.expected_dimension_log_densities`):

    emission per frame = sum_d a_d,   a_d = sum_jm n_jm E_{S_jm}[log p_jm(r_d | r_parents(d))] / T.

:func:`attribute_log_likelihood` gives a_d for the model's own covariances -- or for any other
covariances put in their place at the model's own responsibilities and means, which is how
:func:`covariance_variants` isolates the covariance (structure, search, estimation, floor, prior)
while everything else stays fixed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sdtg.model import emissions as em
from sdtg.model.forward_backward import forward_backward
from sdtg.structure.attribution import expected_dimension_log_densities


@dataclass
class ComponentMoments:
    """Responsibility-weighted second moments of residuals about a model's component means.

    Attributes
    ----------
    totals : ndarray (N, M)
        n_jm = sum_t gamma_t(j, m), effective frames of each component.
    scatters : ndarray (N, M, D, D)
        S_jm = sum_t gamma_t(j, m) r r^T / n_jm, r = x_t - Z_jm Omega (zero for an empty component).
    log_likelihood : float
        The model's total log-likelihood of the sequences (forward algorithm).
    n_frames : int
    """

    totals: np.ndarray
    scatters: np.ndarray
    log_likelihood: float
    n_frames: int


def component_moments(model, sequences, styles) -> ComponentMoments:
    """:class:`ComponentMoments` of ``sequences`` (list of (T_k, D)) at their ``styles`` (K, P) under ``model``.

    Raises
    ------
    ValueError
        If a sequence has zero likelihood under the model (its responsibilities are undefined).
    """
    seqs = [np.asarray(x, dtype=float) for x in sequences]
    styles = np.asarray(styles, dtype=float).reshape(len(seqs), -1)
    log_pi, log_A = model._log_params()
    resp, omegas, total = [], [], 0.0
    for k, (x, theta) in enumerate(zip(seqs, styles)):
        omega = np.broadcast_to(np.append(theta, 1.0), (len(x), len(theta) + 1))
        log_b, terms = model._compute_log_likelihood(x, omega)
        ll, gamma, _ = forward_backward(log_pi, log_A, log_b)
        if not np.isfinite(ll):
            raise ValueError(f"sequence {k} has log-likelihood {ll} under the model; its responsibilities "
                             f"are undefined")
        resp.append(em.component_responsibilities(gamma, terms, log_b))
        omegas.append(omega)
        total += float(ll)
    resp, X, omega = np.concatenate(resp), np.concatenate(seqs), np.concatenate(omegas)
    with np.errstate(invalid="ignore", divide="ignore"):
        S, totals = em.residual_scatters(resp, X, omega, model.means_)
    S[~np.isfinite(S)] = 0.0
    return ComponentMoments(totals, S, total, len(X))


@dataclass
class DensityAttribution:
    """Expected emission log density per frame, split over dimensions.

    Attributes
    ----------
    per_dimension : ndarray (D,)
        a_d (nats per frame); over principal directions, not features, when ``rotated``.
    emission : float
        sum_d a_d.
    log_likelihood : float
        The model's log-likelihood per frame (its own covariances; NaN for replaced ones).
    n_frames : int
    rotated : bool
        True when a covariance lives in a rotated basis (PCA): ``per_dimension`` then indexes
        its principal directions.
    failed : list of str
        Components whose covariance could not be evaluated (left out of the sums).
    """

    per_dimension: np.ndarray
    emission: float
    log_likelihood: float
    n_frames: int
    rotated: bool = False
    failed: list = field(default_factory=list)

    @property
    def other(self) -> float:
        """Log-likelihood per frame not in the emission densities: weights, transitions, entropy."""
        return self.log_likelihood - self.emission


def attribute_log_likelihood(model, moments: ComponentMoments, covariances=None) -> DensityAttribution:
    """Per-dimension split of the expected emission log density per frame.

    Parameters
    ----------
    model : StyleHMM
        Fitted; gives the covariances unless ``covariances`` replaces them.
    moments : ComponentMoments
        Of the sequences to attribute (:func:`component_moments` under ``model``).
    covariances : list of list of StructuredGaussian or None, optional
        Covariances evaluated in place of the model's, at the model's responsibilities and means.
        An entry None counts as failed.

    Returns
    -------
    DensityAttribution
    """
    covs = model.covariances_ if covariances is None else covariances
    N, M = moments.totals.shape
    D = moments.scatters.shape[-1]
    a = np.zeros(D)
    rotated, failed = False, []
    for j in range(N):
        for m in range(M):
            n = float(moments.totals[j, m])
            if n <= 0:
                continue
            g = covs[j][m]
            if g is None:
                failed.append(f"state {j} component {m}")
                continue
            rotated |= g.basis is not None
            a += n * expected_dimension_log_densities(g, moments.scatters[j, m])
    a /= moments.n_frames
    ll = moments.log_likelihood / moments.n_frames if covariances is None else float("nan")
    return DensityAttribution(a, float(a.sum()), ll, moments.n_frames, rotated, failed)


def refit_covariances(learner, moments: ComponentMoments, like=None, skip_singular: bool = True):
    """Each component's covariance refitted by ``learner`` to ``moments``' scatters.

    Parameters
    ----------
    learner : CovarianceLearner
        Prepared (PCA, a prior) on the training frames when it needs to be.
    moments : ComponentMoments
        Scatters and effective frames to fit.
    like : list of list of StructuredGaussian, optional
        Keep these graphs (``learner.refit``) instead of learning new ones.
    skip_singular : bool
        A singular fit gives None (counted as failed by :func:`attribute_log_likelihood`) instead
        of raising.

    Returns
    -------
    list of list of StructuredGaussian or None
    """
    from sdtg.exceptions import SingularCovarianceError

    N, M = moments.totals.shape
    out = []
    for j in range(N):
        row = []
        for m in range(M):
            n = float(moments.totals[j, m])
            try:
                if like is None:
                    row.append(learner.fit(moments.scatters[j, m], n_samples=n))
                else:
                    row.append(learner.refit(moments.scatters[j, m], like[j][m], n_samples=n))
            except SingularCovarianceError:
                if not skip_singular:
                    raise
                row.append(None)
        out.append(row)
    return out


def covariance_variants(model, train: ComponentMoments, heldout: ComponentMoments, train_frames,
                        variance_floor: float = 1e-6, shrinkages=(10.0, 100.0)) -> dict[str, DensityAttribution]:
    """The held-out emission of covariances that differ in one respect, at the model's own
    responsibilities and means, so the covariance alone decides the difference.

    Parameters
    ----------
    model : StyleHMM
        Fitted; its means and (through ``train`` / ``heldout``) responsibilities are used.
    train, heldout : ComponentMoments
        Of the training and held-out sequences under ``model``.
    train_frames : ndarray (T, D)
        All training frames (the priors' pooled variances).
    variance_floor : float
        The floor of the maximum-likelihood variants.
    shrinkages : sequence of float
        kappa of the prior variants.

    Returns
    -------
    dict of str to DensityAttribution
        ``fitted`` (the model's own covariances), and refitted to the training scatters:
        ``diag``, ``tree``, ``dtg`` (the learner's choice), ``dtg_greedy`` and
        ``dtg_tree_embedded`` (one search each), ``dtg_no_floor`` (floor 0; components that
        are then singular are left out and named), ``dtg_oracle_graph`` (graphs learned on the
        held-out scatters, blocks estimated on the training ones: the search's best case),
        ``dtg_oracle_blocks`` (the training graphs, blocks estimated on the held-out scatters:
        the estimation's best case), ``full_prior_<kappa>``, ``diag_prior_<kappa>`` and
        ``dtg_prior_<kappa>`` (the inverse-Wishart prior of :mod:`sdtg.structure.prior`).
    """
    from sdtg.structure import ChowLiuCovariance, DiagonalCovariance, DTGCovariance, FullCovariance

    def prepared(learner):
        learner.prepare(np.asarray(train_frames, dtype=float))
        return learner

    out = {"fitted": attribute_log_likelihood(model, heldout)}
    plain = {"diag": DiagonalCovariance(variance_floor), "tree": ChowLiuCovariance(variance_floor),
             "dtg": DTGCovariance(variance_floor), "dtg_greedy": DTGCovariance(variance_floor, search="greedy"),
             "dtg_tree_embedded": DTGCovariance(variance_floor, search="tree"),
             "dtg_no_floor": DTGCovariance(0.0)}
    fits = {}
    for name, learner in plain.items():
        fits[name] = refit_covariances(prepared(learner), train)
        out[name] = attribute_log_likelihood(model, heldout, fits[name])
    dtg = prepared(DTGCovariance(variance_floor))
    oracle_graphs = refit_covariances(dtg, heldout)
    out["dtg_oracle_graph"] = attribute_log_likelihood(
        model, heldout, _refit_where(dtg, train, oracle_graphs))
    out["dtg_oracle_blocks"] = attribute_log_likelihood(model, heldout, _refit_where(dtg, heldout, fits["dtg"]))
    for kappa in shrinkages:
        for name, cls in (("full", FullCovariance), ("diag", DiagonalCovariance), ("dtg", DTGCovariance)):
            learner = prepared(cls(variance_floor, shrinkage=float(kappa)))
            out[f"{name}_prior_{kappa:g}"] = attribute_log_likelihood(model, heldout,
                                                                    refit_covariances(learner, train))
    return out


def _refit_where(learner, moments: ComponentMoments, graphs):
    """``refit_covariances(learner, moments, like=graphs)`` for the components whose graph exists."""
    from sdtg.exceptions import SingularCovarianceError

    out = []
    for j, row in enumerate(graphs):
        new = []
        for m, g in enumerate(row):
            if g is None or moments.totals[j, m] <= 0:
                new.append(None)
                continue
            try:
                new.append(learner.refit(moments.scatters[j, m], g, n_samples=float(moments.totals[j, m])))
            except SingularCovarianceError:
                new.append(None)
        out.append(new)
    return out
