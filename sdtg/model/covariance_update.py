"""The M-step for Sigma_jm: each component's structured fit, kept only if it does not lower Q.

Figure 4's covariance update is the structure learner's fit of the weighted residual scatter
S_jm about the new means.  The learners are not always exact maximisers (the DTG search is
greedy; graphs are chosen on the floored scatter), so each new fit passes the generalised-EM
safeguard of :func:`safeguard` (see :class:`sdtg.model.StyleHMM` Notes): together with the exact
updates of pi, A, w and Z, every iteration then cannot lower the likelihood beyond round-off.

With a prior on the covariances (the learner's ``shrinkage``, :mod:`sdtg.structure.prior`) the
penalised Q of a component is proportional to its Q on the posterior scatter S' = (n S + kappa T)
/ (n + kappa), so the safeguard compares candidates there: EM then never lowers the log
posterior (log-likelihood plus :func:`log_prior`).
"""
from __future__ import annotations

import numpy as np

from sdtg.exceptions import SingularCovarianceError
from sdtg.model import emissions as em
from sdtg.structure import StructuredGaussian


def fit_covariances(learner, resp, X, omega, Z, previous, tied: bool, diagonal: bool, iteration: int):
    """Sigma_jm of every component (or one per state when ``tied``) from the residual scatters.

    Parameters
    ----------
    learner : CovarianceLearner
        The fit's structure learner (prepared).
    resp : ndarray (T, N, M)
        Component responsibilities.
    X : ndarray (T, D)
    omega : ndarray (T, P+1)
    Z : ndarray (N, M, D, P+1)
        The means the residuals are taken about.
    previous : list of list of StructuredGaussian or None
        The current covariances (the safeguard's alternatives); None at initialisation.
    tied : bool
        One covariance per state, fitted to its components' pooled scatter.
    diagonal : bool
        The structure reads only the scatters' diagonals (squares, not D x D products).
    iteration : int
        EM iteration, for the error message of a singular fit.

    Returns
    -------
    covariances : list of list of StructuredGaussian
    keeps : int
        Components for which the safeguard kept a previous covariance or graph.
    """
    N, M = resp.shape[1:]
    S, totals = em.residual_scatters(resp, X, omega, Z, diagonal=diagonal)
    covs, keeps = [], 0
    for j in range(N):
        if tied:
            # one covariance per state, on the components' pooled residual scatter
            share = totals[j] / max(float(totals[j].sum()), np.finfo(float).tiny)
            Sj = np.tensordot(share, S[j], axes=1)
            g = fit_component(learner, Sj, totals[j].sum(), j, 0, iteration)
            if previous is not None:
                g, kept = safeguard(learner, previous[j][0], g, Sj, totals[j].sum())
                keeps += kept
            covs.append([g] * M)
            continue
        row = []
        for m in range(M):
            g = fit_component(learner, S[j, m], totals[j, m], j, m, iteration)
            if previous is not None:
                g, kept = safeguard(learner, previous[j][m], g, S[j, m], totals[j, m])
                keeps += kept
            row.append(g)
        covs.append(row)
    return covs, keeps


def fit_component(learner, S, n_samples, j, m, iteration) -> StructuredGaussian:
    """``learner.fit(S)``; a singular fit re-raised with its state, component and iteration."""
    try:
        return learner.fit(S, n_samples=float(n_samples))
    except SingularCovarianceError as e:
        where = f"state {j}, component {m}, EM iteration {iteration}, {n_samples:.4g} effective frames"
        err = SingularCovarianceError(e.structure, e.block, e.min_eigenvalue, e.condition_number,
                                      context=f"{e.context}; {where}" if e.context else where,
                                      **e.diagnostics())
        err.state, err.component, err.iteration, err.n_samples = j, m, iteration, float(n_samples)
        raise err from e


def safeguard(learner, old, new, S, n_samples=None):
    """GEM safeguard: the candidate with the highest (penalised) Q term on scatter ``S``.

    The new fit is kept unless the previous covariance explains ``S`` better; then the
    better of the previous covariance and (for the structures whose graph is learned
    from the data, tree and dtg) the previous graph refitted to ``S`` -- which lets EM
    keep improving inside a graph the greedy search did not find again -- is used.
    With a prior (``learner.shrinkage > 0``) the candidates are compared on the posterior
    scatter ``learner.posterior_scatter(S, n_samples)`` (the penalised Q up to a positive
    factor), and the refit is the posterior mode on the old graph.
    Returns (chosen, 1 if it is not the new fit else 0).
    """
    S_q = learner.posterior_scatter(S, n_samples)
    q_new = expected_loglik(new, S_q)
    margin = 1e-12 * (abs(q_new) + len(S_q))     # round-off ties go to the new fit
    q_old = expected_loglik(old, S_q)
    if q_old <= q_new + margin:
        return new, 0
    # The new fit lost: the previous graph refitted to S may do better than either.
    best, q_best = old, q_old
    if learner.learns_graph and old.basis is None:
        try:
            refit = learner.refit(S, old, n_samples=n_samples)
        except SingularCovarianceError:
            refit = None  # the old graph no longer fits: not a candidate
        if refit is not None and expected_loglik(refit, S_q) > q_best:
            best = refit
    return best, 1


def log_prior(learner, covariances, tied: bool) -> float | None:
    """sum_jm log p(Sigma_jm) under the learner's prior (one term per state when ``tied``);
    None when the learner has no prior (``shrinkage == 0``)."""
    if not getattr(learner, "shrinkage", 0):
        return None
    rows = [row[:1] if tied else row for row in covariances]
    return float(sum(learner.log_prior(g) for row in rows for g in row))


def expected_loglik(g: StructuredGaussian, S: np.ndarray) -> float:
    """Per-frame expected log N(r; 0, Sigma) under residual scatter S, less the 2 pi term."""
    return -0.5 * (g.logdet_ + float(np.sum(g.precision_ * S)))
