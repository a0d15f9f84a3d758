"""The maximum-likelihood trajectory of a StyleHMM along a state sequence, and its likelihood.

:func:`mlpg_trajectory` composes the steps of the solve: the unknowns and their windows
(:mod:`~sdtg.synthesis.mlpg.windows`), each component's blocks of the normal equations
(:mod:`~sdtg.synthesis.mlpg.normal_equations`), the solver and its fixed points
(:mod:`~sdtg.synthesis.mlpg.fixed_point`).
"""
from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

from sdtg.structure.gaussian import LOG_2PI
from sdtg.synthesis.mlpg.fixed_point import (TrajectorySolver, component_log_densities, em_over_components,
                                             mixture_log_likelihood)
from sdtg.synthesis.mlpg.normal_equations import ComponentBlocks
from sdtg.synthesis.mlpg.precisions import marginal_precision, structured_precision
from sdtg.synthesis.mlpg.solvers import SOLVERS
from sdtg.synthesis.mlpg.windows import DifferenceWindows

#: How a state's mixture enters the trajectory: its heaviest component, or EM over the components.
MIXTURE_MODES = ("dominant", "em")


def check_trajectory_inputs(model, theta, states, components):
    """Validated (theta (P,), states (T,) of int, components (T,) of int or None).

    Raises
    ------
    ValueError
        The model is not fitted; theta, states or components do not fit the model.
    """
    if not hasattr(model, "covariances_"):
        raise ValueError("model is not fitted: it has no covariances_")
    N, M, D, P1 = model.means_.shape
    q = np.asarray(states)
    if q.ndim != 1 or q.size < 2 or not np.issubdtype(q.dtype, np.integer):
        raise ValueError(f"states must be a 1-D integer sequence of at least 2 frames; got shape "
                         f"{q.shape}, dtype {q.dtype}")
    theta = np.asarray(theta, dtype=float)
    if theta.ndim == 2:                 # a style per frame
        if theta.shape != (q.size, P1 - 1):
            raise ValueError(f"a per-frame theta must be (T, P) = ({q.size}, {P1 - 1}), one style per frame of "
                             f"states; got shape {theta.shape}")
    else:
        theta = np.atleast_1d(theta).ravel()
        if theta.shape != (P1 - 1,):
            raise ValueError(f"theta must have {P1 - 1} value(s) (the model's style dimension); got {theta.size}")
    if not np.isfinite(theta).all():
        raise ValueError(f"theta must be finite; got {theta.tolist()}")
    if q.min() < 0 or q.max() >= N:
        raise ValueError(f"states must lie in 0..{N - 1}; got values {q.min()}..{q.max()}")
    if components is not None:
        c = np.asarray(components)
        if c.shape != q.shape or not np.issubdtype(c.dtype, np.integer) or c.min() < 0 or c.max() >= M:
            raise ValueError(f"components must be {q.size} integers in 0..{M - 1}, one per frame")
        components = c.astype(int)
    return theta, q.astype(int), components


def _frame0_anchor(anchor, frame0_mean, windows) -> np.ndarray:
    """The free_static dims' values at frame 0: ``anchor``, or the frame-0 component mean."""
    if anchor is None:
        anchor = frame0_mean[windows.free_static]
    anchor = np.asarray(anchor, dtype=float).ravel()
    if anchor.shape != windows.free_static.shape:
        raise ValueError(f"anchor must have one value per free_static dim ({windows.free_static.size}); "
                         f"got {anchor.size}")
    return anchor


def mlpg_trajectory(model, theta, states, static_idx, velocity_idx, frame_time, *, components=None,
                    mixture: str = "dominant", free_static=(), anchor=None, n_em_iter: int = 10,
                    tol: float = 1e-6, solver: str = "auto", exp_maps=None, n_exp_iter: int = 20,
                    penalty=None, prior=None, mean_offsets=None, return_info: bool = False):
    """Maximum-likelihood pose trajectory of a StyleHMM along a state sequence.

    Maximises sum_t log N(y_t; Z_q(t) Omega, Sigma_q(t)) over the non-velocity dims, the
    velocity dims being the forward differences of their static partners (Tokuda et al.'s
    parameter generation; DESIGN section 4): solves (W' P W) x = W' P mu.

    Parameters
    ----------
    model : StyleHMM
        Fitted (``means_`` (N, M, D, P+1), ``weights_``, ``covariances_``).
    theta : array-like (P,) or (T, P)
        Style; or one per frame (a style that changes along the walk): each frame's component
        mean is then Z_jm [theta_t; 1] at its own theta, taken as it is (the objective is the
        same sum over frames, the means differ per frame), so the trajectory follows the style
        smoothly with no seam where it changes.
    states : array of int (T,), T >= 2
        Frame-level state sequence (e.g. :func:`~sdtg.synthesis.state_sequence`).
    static_idx, velocity_idx : array of int
        ``X[:, velocity_idx[i]]`` is d/dt of ``X[:, static_idx[i]]`` per second
        (:meth:`~sdtg.motion.features.PoseEncoder.velocity_pairs`).
    frame_time : float
        Seconds per frame.
    components : array of int (T,), optional
        Component per frame, held fixed (``mixture`` is then ignored).
    mixture : {"dominant", "em"}
        Heaviest component per state, or EM over the component sequence (started from the
        dominant solution).
    free_static : array of int
        Static dims whose own mean is ignored (marginalised out of each frame's Gaussian);
        only their velocity partner constrains them, plus ``anchor`` at frame 0.
    anchor : array (len(free_static),), optional
        Values of ``free_static`` at frame 0; default the frame-0 component mean.
    n_em_iter : int
        Maximum EM iterations (``mixture="em"``).
    tol : float
        EM stops when the log-likelihood gains less than ``tol * T`` nats.
    solver : {"auto", "banded", "sparse"}
        ``"banded"``: LAPACK's banded Cholesky (``solveh_banded``) on the band of half-width
        2 n_free - 1 (wider with a ``prior`` or ``penalty`` that couples frames two apart: as far as
        its farthest nonzero);
        ``"sparse"``: SuperLU on the ``scipy.sparse`` matrix in the same (time-major) order.
        Both are O(T).  Unless every precision is diagonal, the band fills in during the
        factorisation (a DTG's blocks are ~8% dense, its factor's band is full) and the dense
        band is the faster; with diagonal precisions nothing fills
        and SuperLU is.  ``"auto"`` picks accordingly (benchmarks/bench_mlpg.py).
    exp_maps : array of int (n_joints, 3), optional
        Static dims that are exponential maps whose velocity partners hold the encoder's
        body-frame angular velocity w = rotvec(R_t^-1 R_{t+1}) / dt (``<j>.rot`` /
        ``<j>.angvel``), which is d rot/dt only for a fixed axis.  For these the velocity is
        modelled as w_t = J_r(m_t) (r_{t+1} - r_t) / dt, J_r the right Jacobian of SO(3) at
        the step's midpoint m_t, frozen at the previous solution and iterated to a fixed
        point (at most ``n_exp_iter`` solves); the output's angvel dims are the exact
        encoder formula.  None: every pair is a plain forward difference.
    n_exp_iter : int
        Maximum fixed-point solves for ``exp_maps`` (and ``penalty``).
    penalty : callable, optional
        An extra cost on the trajectory, ``penalty(Y, free) -> (H, g)``: its quadratic model
        0.5 x' H x - g' x about the current pose vectors ``Y`` (T, D) in the unknowns
        x = ``Y[:, free]`` flattened row-major (H sparse (T n_free, T n_free), coupling frames
        t and t+1 at most).  It is added to the normal equations and re-linearised after every
        solve, to the same fixed point as ``exp_maps`` (Gauss-Newton); the first solve is
        without it.  E.g. :class:`sdtg.synthesis.PlantedFeet`
        (:mod:`~sdtg.synthesis.mlpg.penalties`).  The returned ``log_likelihood`` is the
        model's alone.
    prior : Prior, optional
        An exact quadratic term of the objective, added to every solve:
        ``prior.normal_equations(T, free) -> (H, g)`` in the same unknowns, ``prior.reach`` the
        frames apart it couples, ``prior.log_density(Y)`` its value (EM climbs the
        log-likelihood plus it).  E.g. the states' accelerations,
        :meth:`sdtg.synthesis.StateAccelerations.prior` (a delta-delta window as a side model).
        The returned ``log_likelihood`` is the model's alone.
    mean_offsets : ndarray (T, D), optional
        Added to every component's mean at each frame (the precisions unchanged): e.g. the states'
        means per part of their hold, :meth:`sdtg.synthesis.PhaseMeans.frame_offsets`, so a state
        that spans a swing observes its rise and fall.  The returned ``log_likelihood`` is then
        under the shifted means.
    return_info : bool
        Also return a dict: ``log_likelihood`` (mixture, sum over frames), ``history`` (one
        log-likelihood per solve), ``solver``, ``components`` (T,) of the most responsible
        component, ``n_exp_solves`` (solves spent on the ``exp_maps`` fixed point).

    Returns
    -------
    Y : ndarray (T, D)
        Full pose vectors, velocity dims recomputed from the solution (self-consistent).
    info : dict (only with ``return_info``)
    """
    theta, q, components = check_trajectory_inputs(model, theta, states, components)
    if mixture not in MIXTURE_MODES:
        raise ValueError(f"mixture must be one of {list(MIXTURE_MODES)}; got {mixture!r}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {list(SOLVERS)}; got {solver!r}")
    N, M, D, _ = model.means_.shape
    windows = DifferenceWindows(D, static_idx, velocity_idx, frame_time, free_static, exp_maps)
    given = components is not None
    if not given:
        components = np.argmax(model.weights_, axis=1)[q]
    if mean_offsets is not None:
        mean_offsets = np.asarray(mean_offsets, dtype=float)
        if mean_offsets.shape != (q.size, D) or not np.isfinite(mean_offsets).all():
            raise ValueError(f"mean_offsets must be finite, (T, D) = ({q.size}, {D}); got shape {mean_offsets.shape}")
    if theta.ndim == 2 or mean_offsets is not None:
        omega = (np.column_stack([theta, np.ones(q.size)]) if theta.ndim == 2
                 else np.broadcast_to(np.append(theta, 1.0), (q.size, theta.size + 1)))       # (T, P+1)
        shift = 0.0 if mean_offsets is None else mean_offsets
        # every component of a state on the path at every frame's style (only its state's frames are used)
        blocks = {(j, m): ComponentBlocks(model.covariances_[j][m], omega @ model.means_[j, m].T + shift, windows)
                  for j in np.unique(q) for m in range(M)}
        frame_means = np.einsum("tdp,tp->td", model.means_[q, components], omega) + shift      # (T, D)
    else:
        mu = model.means_ @ np.append(theta, 1.0)          # (N, M, D)
        blocks = {(j, m): ComponentBlocks(model.covariances_[j][m], mu[j, m], windows)
                  for j in np.unique(q) for m in range(M)}
        frame_means = mu[q, components]
    if solver == "auto":
        diagonal = all(model.covariances_[j][m].is_diagonal for (j, m) in blocks)
        solver = "sparse" if diagonal else "banded"
    anchor = _frame0_anchor(anchor, frame_means[0], windows)
    # Exp-map joints: the Jacobians of the velocity relation, updated after every solve;
    # started at the frames' component means (closer to the solution than the identity).
    jacobians = windows.jacobians(frame_means[:, windows.free]) if windows.triples.size else None
    trajectory_solver = TrajectorySolver(windows, q, blocks, solver, anchor, jacobians, penalty, n_exp_iter,
                                         prior=prior)

    def log_densities(Y):
        return component_log_densities(blocks, model.weights_, q, Y)

    resp = np.zeros((q.size, M))
    resp[np.arange(q.size), components] = 1.0
    Y = trajectory_solver.solve(resp)
    lc = log_densities(Y)
    history = [mixture_log_likelihood(lc)]
    if mixture == "em" and M > 1 and not given:
        Y, lc = em_over_components(trajectory_solver.solve, log_densities, Y, lc, history, n_em_iter, tol,
                                   prior_log_density=None if prior is None else prior.log_density)
    if not np.isfinite(Y).all():
        raise ValueError("MLPG produced non-finite poses (check the model's covariances)")
    if not return_info:
        return Y
    return Y, {"log_likelihood": history[-1], "history": history, "solver": solver,
               "components": np.argmax(lc, axis=1), "n_exp_solves": trajectory_solver.n_solves}


def trajectory_log_likelihood(model, theta, states, Y, free_static=()) -> float:
    """sum_t log sum_m w_jm N(y_t; Z_jm Omega, Sigma_jm), j = q_t (``free_static`` marginalised).

    The quantity :func:`mlpg_trajectory` maximises with ``mixture="em"``; for comparing
    trajectories (MLPG, keypose splines, captures) under the model along one state sequence.

    Parameters
    ----------
    model : StyleHMM
    theta : array-like (P,)
    states : array of int (T,)
    Y : ndarray (T, D)
    free_static : array of int

    Returns
    -------
    float
    """
    theta, q, _ = check_trajectory_inputs(model, theta, states, None)
    Y = np.asarray(Y, dtype=float)
    N, M, D, _ = model.means_.shape
    if Y.shape != (q.size, D):
        raise ValueError(f"Y must have shape {(q.size, D)}; got {Y.shape}")
    mu = model.means_ @ np.append(theta, 1.0)
    fs = np.asarray(free_static, dtype=int).ravel()
    out = np.full((q.size, M), -np.inf)
    with np.errstate(divide="ignore"):
        logw = np.log(model.weights_)
    for j in np.unique(q):
        idx = np.flatnonzero(q == j)
        for m in range(M):
            g = model.covariances_[j][m]
            K, ld = marginal_precision(structured_precision(g), fs)
            R = Y[idx] - mu[j, m]
            quad = np.einsum("nd,nd->n", R, (K @ R.T).T)
            out[idx, m] = logw[j, m] - 0.5 * ((D - fs.size) * LOG_2PI + g.logdet_ + ld + quad)
    return float(logsumexp(out, axis=1).sum())
