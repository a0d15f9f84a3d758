"""The fixed points of the ML trajectory: relinearisation, and EM over the components.

*Relinearisation.*  The exp-map joints' velocity window w_t = J_r(m_t) (r_{t+1} - r_t) / dt
and any penalty (:mod:`~sdtg.synthesis.mlpg.penalties`) depend on the trajectory; they are
frozen at the previous solution and the normal equations re-solved to a fixed point, each
solve the same kind of banded system.  A prior (an exact quadratic, e.g. the states'
accelerations) enters every solve; the band is as wide as the farthest-reaching term.

*EM over components* (Tokuda et al., ICASSP 2000): alternate the component posteriors
gamma_t(m) given y = W x with the solve of sum_t sum_m gamma_t(m) (y_t - mu_m)' P_m (y_t - mu_m),
which never lowers the mixture log-likelihood sum_t log sum_m w_m N(y_t; mu_m, Sigma_m).
"""
from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

from sdtg.synthesis.mlpg.band import banded_to_sparse, half_bandwidth
from sdtg.synthesis.mlpg.normal_equations import (FramePrecisions, assemble_banded, assemble_relinearised,
                                                  assemble_sparse, component_frame_weights)
from sdtg.synthesis.mlpg.penalties import add_penalty_to_band, frame_reach
from sdtg.synthesis.mlpg.solvers import solve_banded, solve_sparse, sparse_to_banded


class TrajectorySolver:
    """The trajectory along one state sequence for given component responsibilities.

    Parameters
    ----------
    windows : DifferenceWindows
    states : ndarray of int (T,)
    blocks : dict (j, m) -> ComponentBlocks
        Every component of every state on ``states``.
    solver : {"banded", "sparse"}
    anchor : ndarray (len(windows.free_static),)
        Values of the free_static dims at frame 0 (fixed unknowns).
    jacobians : ndarray (T-1, nJ, 3, 3) or None
        The exp-map joints' right Jacobians to start from; None without exp-map joints.
    penalty : Penalty or None
    n_exp_iter : int
        Maximum solves of one relinearised fixed point.
    prior : Prior or None
        An exact quadratic term added to every solve (:class:`~sdtg.synthesis.mlpg.penalties.Prior`).

    Attributes
    ----------
    n_solves : int
        Solves spent on relinearised fixed points so far.
    half_width : int
        Half-bandwidth of the normal equations: ``2 nF - 1`` for the difference windows (frames t
        and t+1), ``(reach + 1) nF - 1`` for a penalty that couples frames ``reach`` apart, and the
        prior's own (a second difference on each unknown alone, the accelerations', reaches 2 nF:
        a band of 2 nF + 1 rows, not 3 nF, is 2.2 times less Cholesky work).
    """

    def __init__(self, windows, states, blocks, solver, anchor, jacobians=None, penalty=None, n_exp_iter=20,
                 prior=None):
        self.windows, self.states, self.blocks = windows, states, blocks
        self.solver, self.anchor = solver, anchor
        self.fixed = windows.fs_pos.astype(int)          # frame 0's unknowns are the first nF
        self.jacobians, self.penalty, self.n_exp_iter = jacobians, penalty, n_exp_iter
        self.n_solves = 0
        self.prior_terms = None if prior is None else prior.normal_equations(states.size, windows.free)
        self.half_width = max((frame_reach(penalty) + 1) * windows.nF - 1,
                              0 if prior is None else half_bandwidth(self.prior_terms[0]))
        self._prior_band_cache = None

    def _with_prior(self, A, b):
        """The sparse system (A, b) with the prior's terms added."""
        if self.prior_terms is None:
            return A, b
        H, g = self.prior_terms
        return (A + H).tocsc(), b + g

    def solve(self, resp: np.ndarray) -> np.ndarray:
        """Pose vectors (T, D) maximising the likelihood weighted by ``resp`` (T, M), the
        responsibilities of each frame's state's components."""
        if self.jacobians is not None or self.penalty is not None:
            return self.solve_relinearised(resp)
        return self.solve_linear(resp)

    def solve_linear(self, resp: np.ndarray) -> np.ndarray:
        """One solve with every velocity window a plain forward difference and no penalty (the prior,
        if any, added)."""
        T, nF = self.states.size, self.windows.nF
        cols = component_frame_weights(self.blocks, self.states, resp)
        if self.solver == "sparse":
            A, b = self._with_prior(*assemble_sparse(self.blocks, cols, T, nF))
            x = solve_sparse(A, b, self.fixed, self.anchor)
        else:
            ab, b = assemble_banded(self.blocks, cols, T, nF)
            if self.prior_terms is not None:
                g = self.prior_terms[1]
                ab = np.vstack([ab, np.zeros((self.half_width + 1 - ab.shape[0], ab.shape[1]))])
                ab += self._prior_band()
                b = b + g
            x = solve_banded(ab, b, self.fixed, self.anchor)
        return self.windows.expand(x.reshape(T, nF))

    def _prior_band(self):
        """The prior's H in the band (the same at every solve: converted once)."""
        if self._prior_band_cache is None:
            self._prior_band_cache = sparse_to_banded(self.prior_terms[0], self.half_width)
        return self._prior_band_cache

    def solve_relinearised(self, resp: np.ndarray) -> np.ndarray:
        """Solves with the Jacobians and the penalty frozen at the previous solution, to a fixed point.

        At least two solves with a penalty (the first is without it), at most ``n_exp_iter``;
        the Jacobians are kept for the next call (EM's next step starts from them).  Each solve's
        system is assembled in the band (:func:`assemble_relinearised`, the penalty's
        :meth:`~sdtg.synthesis.mlpg.band.FrameBlocks.add_to_band`); the sparse solver gets it converted.
        """
        windows, T, nF = self.windows, self.states.size, self.windows.nF
        precisions = FramePrecisions(windows, self.states, resp, self.blocks)   # fixed over the iterations
        x_prev = None
        for _ in range(max(2 if self.penalty is not None else 1, self.n_exp_iter)):
            self.n_solves += 1
            ab, b = assemble_relinearised(windows, precisions, self.jacobians, self.half_width)
            if self.prior_terms is not None:
                ab += self._prior_band()
                b = b + self.prior_terms[1]
            if self.penalty is not None and x_prev is not None:
                b = add_penalty_to_band(ab, b, self.penalty, windows.expand(x_prev), windows.free)
            if self.solver == "sparse":
                x = solve_sparse(banded_to_sparse(ab), b, self.fixed, self.anchor)
            else:
                x = solve_banded(ab, b, self.fixed, self.anchor)
            x = x.reshape(T, nF)
            if self.jacobians is not None:
                self.jacobians = windows.jacobians(x)
            # Linear convergence; 1e-7 of the pose scale is far below the linearisation's error.
            if x_prev is not None and np.abs(x - x_prev).max() <= 1e-7 * (1.0 + np.abs(x).max()):
                break
            x_prev = x
        return windows.expand(x)


def component_log_densities(blocks, weights, states, Y) -> np.ndarray:
    """(T, M): log w_m + log N(y_t; mu_m, Sigma_m) of the components of each frame's state q_t.

    Parameters
    ----------
    blocks : dict (j, m) -> ComponentBlocks
    weights : ndarray (N, M)
        Mixture weights.
    states : ndarray of int (T,)
    Y : ndarray (T, D)
    """
    T, M = states.size, weights.shape[1]
    out = np.full((T, M), -np.inf)
    with np.errstate(divide="ignore"):
        logw = np.log(weights)
    for (j, m), comp in blocks.items():
        idx = np.flatnonzero(states == j)
        out[idx, m] = logw[j, m] + comp.logpdf(Y[idx], idx)
    return out


def mixture_log_likelihood(log_densities: np.ndarray) -> float:
    """sum_t log sum_m of the (T, M) component log densities."""
    return float(logsumexp(log_densities, axis=1).sum())


def em_over_components(solve, log_densities, Y, lc, history: list, n_em_iter: int, tol: float,
                       prior_log_density=None):
    """Refine the trajectory ``Y`` by EM over each frame's component (Tokuda et al.).

    Parameters
    ----------
    solve : callable resp (T, M) -> Y (T, D)
        E.g. :meth:`TrajectorySolver.solve`.
    log_densities : callable Y -> (T, M)
        The components' log densities (:func:`component_log_densities`).
    Y, lc : ndarray
        The starting trajectory and its component log densities.
    history : list of float
        Log-likelihoods so far; each accepted step's is appended.
    n_em_iter : int
        Maximum EM steps.
    tol : float
        Stop when a step gains less than ``tol * T`` nats.
    prior_log_density : callable Y -> float, optional
        A prior's term of the objective (:class:`~sdtg.synthesis.mlpg.penalties.Prior`): EM then climbs
        the mixture log-likelihood plus it (a MAP trajectory), while ``history`` keeps the model's
        log-likelihood alone.

    Returns
    -------
    Y, lc : the best trajectory and its component log densities.
    """
    T = len(Y)

    def objective(Y_, ll_):
        return ll_ + (0.0 if prior_log_density is None else prior_log_density(Y_))

    best = objective(Y, history[-1])
    for _ in range(n_em_iter):
        resp = np.exp(lc - logsumexp(lc, axis=1, keepdims=True))
        Y_new = solve(resp)
        lc_new = log_densities(Y_new)
        ll = mixture_log_likelihood(lc_new)
        value = objective(Y_new, ll)
        if value < best:   # round-off only (EM is monotone); keep the better one
            break
        Y, lc = Y_new, lc_new
        history.append(ll)
        gain, best = value - best, value
        if gain < tol * T:
            break
    return Y, lc
