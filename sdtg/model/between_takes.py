"""Style estimation that counts a take once: a between-take spread of the component means (beyond the paper).

:func:`sdtg.model.style_estimation.estimate_style` maximises the HMM likelihood of a take over theta.
That likelihood treats every frame as an independent draw about ``Z_jm [theta; 1]``, so a take's own
way of walking -- a bent spine, a hand held higher, none of which theta explains -- is counted once per
frame: over a few hundred frames a pose offset in the many dimensions that carry no style outweighs the
few that do (on the shared Bandai walks the spine and arm rotations pull the held-out takes' speed
estimates away from their forward velocity's, docs/style_control.md).

Here a take's deviation from the linear means is a take-level effect: for the frames of component
(j, m),

    xbar_jm = W_jm theta + mu_jm + b_jm + e_jm,   b_jm ~ N(0, Psi_jm),   e_jm ~ N(0, Sigma_jm / G_jm),

with ``G_jm`` the take's expected frames in the component and ``xbar_jm`` their posterior-weighted
mean.  ``Psi_jm`` is the spread of the training takes' own component means about their fitted line
(:class:`TakeSpread`, learnt from the training takes at their known theta).  The take's evidence about
theta is then the generalised least squares of its component means,

    theta = [sum_jm W^T C_jm^-1 W]^-1 sum_jm W^T C_jm^-1 (xbar_jm - mu_jm),   C_jm = Psi_jm + Sigma_jm / G_jm,

with the posteriors of the HMM at the current theta (a fixed point: posteriors, then the closed form,
until theta settles).  A dimension in which training takes stray far from their line relative to its
style slope gets little weight; one that follows theta closely (the forward velocity for speed) decides.
The log-likelihood of the component means, ``-1/2 (theta - theta_hat)^T A (theta - theta_hat)`` +
const with ``A = sum W^T C^-1 W``, is the profile whose range says whether a take is placeable.
"""
from __future__ import annotations

import dataclasses
import numbers
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sdtg.model.style_estimation import StyleEstimationWarning, _posteriors, style_box

#: A take counts towards a component's spread when it spends at least this many expected frames there.
MIN_COMPONENT_FRAMES = 5.0
#: Default weight of the identity in the pooled correlation of the take deviations (0: as measured).
DEFAULT_SHRINKAGE = 0.2
#: How a training take's deviation from the line is taken (:meth:`TakeSpread.learn`): from the line fitted to
#: every take, itself included, with the line's degrees of freedom; or from the line fitted without it.
RESIDUALS = ("in_sample", "leave_one_out")


def component_statistics(model, X, theta) -> tuple[np.ndarray, np.ndarray]:
    """The take's expected frames ``G`` (N, M) and posterior-weighted mean ``xbar`` (N, M, D) per component.

    The posteriors are the HMM's at style ``theta``; a component the take never visits has ``G = 0``
    and ``xbar = 0``.

    Raises
    ------
    ValueError
        When ``X`` has zero likelihood at ``theta``.
    """
    ll, resp = _posteriors(model, X, np.atleast_1d(np.asarray(theta, dtype=float)))
    if resp is None:
        raise ValueError(f"the sequence has zero likelihood under the model at theta = "
                         f"{np.atleast_1d(theta).tolist()}")
    G = resp.sum(axis=0)
    S = np.einsum("tnm,td->nmd", resp, X)
    xbar = np.divide(S, G[..., None], out=np.zeros_like(S), where=G[..., None] > 0)
    return G, xbar


@dataclass(frozen=True)
class TakeSpread:
    """How far takes' component means stray from the model's line ``Z_jm [theta; 1]``: Psi_jm of the module.

    ``Psi_jm = diag(s_jm) R diag(s_jm)``: per component and dimension the standard deviation ``s_jm``
    of the training takes' component means about the line, and one correlation ``R`` of those
    deviations pooled over every component and take, shrunk towards the identity (fifteen takes do not
    determine a D x D correlation).

    Attributes
    ----------
    scales : ndarray (N, M, D)
        ``s_jm``, the model's units.
    correlation : ndarray (D, D)
        ``R``, unit diagonal.
    shrinkage : float
        The identity's weight in ``R``.
    n_takes : int
        Training takes it was learnt from.
    residuals : str
        How the deviations were taken (:data:`RESIDUALS`).
    directions : ndarray (N, M, Q, D), optional
        Per component, the Q directions of feature space the estimate reads (:meth:`reading`,
        :func:`measure_directions`); None: every dimension.
    quadratic : QuadraticMeasures, optional
        The style measures to second order about each component's pose on the line
        (:meth:`reading_curved`, :func:`measure_curvatures`): the estimate reads a component mean by
        the measures' difference from the model's pose at theta, not along fixed directions.
    """

    scales: np.ndarray
    correlation: np.ndarray
    shrinkage: float
    n_takes: int
    residuals: str = "in_sample"
    directions: np.ndarray | None = None
    quadratic: "QuadraticMeasures | None" = None

    def covariance(self, j: int, m: int) -> np.ndarray:
        """``Psi_jm`` (D, D)."""
        s = self.scales[j, m]
        return self.correlation * np.outer(s, s)

    def reading(self, directions) -> "TakeSpread":
        """The same spread, the estimate reading only ``directions`` (N, M, Q, D) of each component's mean.

        With directions ``U_jm`` the take's evidence is ``U_jm xbar_jm ~ N(U_jm (W_jm theta + mu_jm),
        U_jm C_jm U_jm^T)``: the generalised least squares of the projections.  With the gradients of
        the style measures (:func:`measure_directions`), a pose offset the measures do not see (a bent
        spine for hand height) carries no weight at all, where the full estimate weighs it by how far
        the training takes stray in it.  Only the rows' span matters (any invertible mix of the rows
        gives the same estimate), so the gradients' units do not.

        Raises
        ------
        ValueError
            ``directions`` is not (N, M, Q, D) for this spread's components and dimensions, or not finite.
        """
        U = np.asarray(directions, dtype=float)
        N, M, D = self.scales.shape
        if U.ndim != 4 or U.shape[:2] != (N, M) or U.shape[3] != D or U.shape[2] < 1 or not np.isfinite(U).all():
            raise ValueError(f"directions must be finite, (N, M, Q, D) = ({N}, {M}, Q >= 1, {D}); got {U.shape}")
        return dataclasses.replace(self, directions=U, quadratic=None)

    def reading_curved(self, quadratic: "QuadraticMeasures") -> "TakeSpread":
        """The same spread, the estimate reading each component's mean through ``quadratic`` (curvature-aware).

        With ``q_jm`` the measures' second-order model about the component's pose on the line
        (:func:`measure_curvatures`) and ``c_jm(theta) = W_jm theta + mu_jm`` the model's mean pose at
        theta, the take's evidence is the measures' difference between its component mean and the
        model's pose,

            q_jm(xbar_jm) - q_jm(c_jm(theta)) ~ N(0, J_jm C_jm J_jm^T),   J_jm = grad q_jm(c_jm(theta)),

        solved for theta by Gauss-Newton (each step inside the posteriors' fixed point).  For a
        quadratic ``q`` the difference is exactly ``grad q((xbar + c) / 2) . (xbar - c)``: the linear
        reading with the gradient taken half-way between the take's component mean and the model's
        pose, where :meth:`reading` takes it at the training range's centre.  A hand raised far from
        the centre pose is read where the arm is, not along a tangent that has turned away.

        Raises
        ------
        ValueError
            ``quadratic`` is not for this spread's components and dimensions.
        """
        N, M, D = self.scales.shape
        if not isinstance(quadratic, QuadraticMeasures) or quadratic.centres.shape != (N, M, D):
            raise ValueError(f"quadratic must be QuadraticMeasures of (N, M, D) = ({N}, {M}, {D}) components x "
                             f"dimensions; got {getattr(getattr(quadratic, 'centres', None), 'shape', quadratic)}")
        return dataclasses.replace(self, directions=quadratic.gradients, quadratic=quadratic)

    @classmethod
    def learn(cls, model, X, thetas, shrinkage: float = DEFAULT_SHRINKAGE,
              min_frames: float = MIN_COMPONENT_FRAMES, residuals: str = "in_sample") -> "TakeSpread":
        """The spread of the training takes' component means about the fitted line.

        Each training take's posteriors at its own theta give its component means; their deviation
        from ``Z_jm [theta_k; 1]`` is one draw of ``b_jm`` (plus the mean's own noise).  The variance
        per component and dimension is the takes' mean square deviation times ``K / (K - P - 1)``
        (the line's P + 1 coefficients were fitted to the same takes); a component fewer than
        P + 2 takes visit takes every component's median variance of that dimension.

        With ``residuals="leave_one_out"`` each take's deviation is from the line fitted without it,
        as a held-out take's is: the EM's line of a component is the least squares of the takes'
        component means on ``[theta_k; 1]`` weighted by their frames ``G_k`` (its M-step, the frames of
        a take sharing one theta), so the take's deviation without it is the closed form
        ``e_k / (1 - h_k)``, ``h_k = G_k z_k^T (sum_i G_i z_i z_i^T)^-1 z_k``, and the variance is the
        plain mean of their squares (no degrees of freedom are spent on the take's own line).  A take
        at the training range's end (the one raised hand that sets the top of hand height) pulls the
        line towards itself; in sample its deviation looks small, left out it does not.

        Parameters
        ----------
        model : StyleHMM
            Fitted on ``X``.
        X : list of ndarray (T_k, D)
            The training takes, encoded as the model was trained.
        thetas : array-like (K, P)
            Their styles.
        shrinkage : float
            In [0, 1]: the identity's weight in the pooled correlation.
        min_frames : float
            A take counts for a component when it spends at least this many expected frames there.
        residuals : {"in_sample", "leave_one_out"}
            The deviation from the line through every take, or from the line without the take.

        Raises
        ------
        ValueError
            Fewer than P + 2 takes (the spread about a line of P + 1 coefficients needs at least one
            degree of freedom), or bad arguments.
        """
        model._check_fitted()
        P = model.n_style_
        X = [model._check_sequence(x) for x in X]
        thetas = np.asarray(thetas, dtype=float).reshape(len(X), -1) if len(X) else np.zeros((0, P))
        if thetas.shape != (len(X), P):
            raise ValueError(f"thetas must be one style of {P} value(s) per take ({len(X)}, {P}); "
                             f"got shape {np.shape(thetas)}")
        if len(X) < P + 2:
            raise ValueError(f"the between-take spread needs at least P + 2 = {P + 2} training takes "
                             f"(a line of P + 1 coefficients per dimension is fitted to them); got {len(X)}")
        if not isinstance(shrinkage, numbers.Real) or not 0.0 <= float(shrinkage) <= 1.0:
            raise ValueError(f"shrinkage must be a number in [0, 1]; got {shrinkage!r}")
        if not isinstance(min_frames, numbers.Real) or not np.isfinite(min_frames) or min_frames < 0:
            raise ValueError(f"min_frames must be a finite number >= 0; got {min_frames!r}")
        if residuals not in RESIDUALS:
            raise ValueError(f"residuals must be one of {RESIDUALS}; got {residuals!r}")
        deviations, counted, frames = [], [], []
        for x, theta in zip(X, thetas):
            G, xbar = component_statistics(model, x, theta)
            line = np.einsum("nmdp,p->nmd", model.means_, np.append(theta, 1.0))
            deviations.append(xbar - line)
            counted.append(G >= min_frames)
            frames.append(G)
        dev = np.stack(deviations)                          # (K, N, M, D)
        ok = np.stack(counted)                              # (K, N, M)
        n = ok.sum(axis=0)                                  # (N, M)
        if residuals == "leave_one_out":
            dev = dev / (1.0 - _leverages(np.stack(frames), thetas))[..., None]
            dof = np.maximum(n, 1)
        else:
            dof = np.maximum(n - P - 1, 1)
        var = np.einsum("knm,knmd->nmd", ok.astype(float), dev ** 2) / dof[..., None]
        enough = n >= P + 2
        if not enough.any():
            raise ValueError(f"no component is visited by {P + 2} or more training takes for "
                             f"{min_frames:g} expected frames: the between-take spread is not determined")
        fallback = np.median(var[enough], axis=0)          # (D,)
        var = np.where(enough[..., None], var, fallback)
        # a dimension no take strays in (a constant one) would get infinite weight: floor it far below the rest
        floor = 1e-9 * max(float(np.mean(var)), np.finfo(float).tiny)
        scales = np.sqrt(np.maximum(var, floor))
        z = (dev / scales)[ok & enough[None]]              # (rows, D): standardised deviations
        R = z.T @ z / max(len(z), 1)
        d = np.sqrt(np.maximum(np.diag(R), np.finfo(float).tiny))
        R = R / np.outer(d, d)
        R = (1.0 - float(shrinkage)) * R + float(shrinkage) * np.eye(len(R))
        return cls(scales, R, float(shrinkage), len(X), residuals)


def _leverages(G: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """(K, N, M): each take's leverage ``h_k = G_k z_k^T (sum_i G_i z_i z_i^T)^-1 z_k`` in each component's
    frame-weighted line, ``z_k = [theta_k; 1]``; a component whose takes do not determine its line (fewer
    distinct thetas than coefficients with frames) gets 0 (its in-sample deviation is kept)."""
    Z = np.column_stack([thetas, np.ones(len(thetas))])                 # (K, P + 1)
    H = np.einsum("knm,kp,kq->nmpq", G, Z, Z)                          # (N, M, P + 1, P + 1)
    cond = np.linalg.cond(H)
    solvable = np.isfinite(cond) & (cond < 1e12)
    Hi = np.zeros_like(H)
    Hi[solvable] = np.linalg.inv(H[solvable])
    out = G * np.einsum("kp,nmpq,kq->knm", Z, Hi, Z)
    # a take that alone determines the line (h = 1) has no out-of-sample deviation: keep its own
    return np.where(out < 1.0 - 1e-9, out, 0.0)


def _normal_equations(model, G, xbar, spread: TakeSpread, theta) -> tuple[np.ndarray, np.ndarray]:
    """``A = sum_jm W^T C^-1 W`` and ``b = sum_jm W^T C^-1 (xbar - mu)`` over the components visited.

    With a curvature-aware reading (``spread.quadratic``) the same sums of the Gauss-Newton step at
    ``theta``: ``W`` becomes ``J W`` and ``xbar - mu`` becomes ``q(xbar) - q(c(theta)) + J W theta``, so that
    ``A^-1 b`` is the step's new theta (:meth:`TakeSpread.reading_curved`).
    """
    P = model.n_style_
    N, M = model.weights_.shape
    A, b = np.zeros((P, P)), np.zeros(P)
    quadratic = spread.quadratic
    if quadratic is not None:
        pose = np.einsum("nmdp,p->nmd", model.means_, np.append(theta, 1.0))      # the model's c_jm(theta)
        difference = quadratic.value(xbar) - quadratic.value(pose)               # (N, M, Q)
        jacobian = quadratic.gradient(pose)                                      # (N, M, Q, D)
    for j in range(N):
        for m in range(M):
            if G[j, m] < 1.0:        # under a frame: its mean says nothing (and Sigma / G would overflow)
                continue
            sigma = np.linalg.inv(model.covariances_[j][m].precision_)
            C = spread.covariance(j, m) + sigma / G[j, m]
            W = model.means_[j, m, :, :P]
            r = xbar[j, m] - model.means_[j, m, :, P]
            if quadratic is not None:                  # the measures' difference, to second order
                J = jacobian[j, m]
                W, C = J @ W, J @ C @ J.T
                r = difference[j, m] + W @ theta
            elif spread.directions is not None:        # read only what the measures see (TakeSpread.reading)
                U = spread.directions[j, m]
                W, r, C = U @ W, U @ r, U @ C @ U.T
            CiW = np.linalg.solve(C, W)
            A += W.T @ CiW
            b += CiW.T @ r
    return A, b


def _poses_on_line(model, theta=None) -> np.ndarray:
    """Each component's pose ``Z_jm [theta; 1]`` (N, M, D); theta defaults to the training range's centre."""
    P = model.n_style_
    theta = 0.5 * (model.style_min_ + model.style_max_) if theta is None else np.atleast_1d(
        np.asarray(theta, dtype=float))
    if theta.shape != (P,) or not np.isfinite(theta).all():
        raise ValueError(f"theta must be {P} finite value(s); got {np.asarray(theta).tolist()}")
    return np.einsum("nmdp,p->nmd", model.means_, np.append(theta, 1.0))


def measure_directions(model, pose_measures: Callable, steps, theta=None) -> np.ndarray:
    """Per component, the gradient of each style measure at the component's pose on the line.

    ``pose_measures`` maps poses (n, D) to their measures (n, Q), each row on its own (e.g. the
    style measure of a walk that holds the pose: its hand height, its speed).  The gradient is
    taken by central differences at ``Z_jm [theta; 1]`` (default the training range's centre), one
    step ``steps[d]`` per dimension: through the encoder's forward kinematics for hand height, so
    the estimate reads a take's arm pose as the model's means do, not the take's measured height.

    Parameters
    ----------
    model : StyleHMM
        Fitted.
    pose_measures : callable
        (n, D) -> (n, Q).
    steps : array_like (D,)
        Positive finite difference steps (the model's units).
    theta : array_like (P,), optional

    Returns
    -------
    ndarray (N, M, Q, D)

    Raises
    ------
    ValueError
        Bad steps or theta, or ``pose_measures`` does not return (n, Q) finite values.
    """
    model._check_fitted()
    D = model.means_.shape[2]
    h = np.asarray(steps, dtype=float)
    if h.shape != (D,) or not np.isfinite(h).all() or np.any(h <= 0):
        raise ValueError(f"steps must be {D} positive finite values; got shape {h.shape}")
    N, M = model.weights_.shape
    centres = _poses_on_line(model, theta).reshape(N * M, D)
    # every component's 2 D perturbed poses in one call: (N M, 2, D, D) -> (2 N M D, D)
    poses = centres[:, None, None, :] + np.array([1.0, -1.0])[None, :, None, None] * np.diag(h)[None, None]
    values = np.asarray(pose_measures(poses.reshape(-1, D)), dtype=float)
    if values.ndim != 2 or values.shape[0] != poses.reshape(-1, D).shape[0] or not np.isfinite(values).all():
        raise ValueError(f"pose_measures must return finite (n, Q) values for n = {poses.reshape(-1, D).shape[0]} "
                         f"poses; got shape {values.shape}")
    values = values.reshape(N * M, 2, D, -1)
    grad = (values[:, 0] - values[:, 1]) / (2.0 * h[None, :, None])       # (N M, D, Q)
    return np.moveaxis(grad, 1, 2).reshape(N, M, -1, D)


@dataclass(frozen=True)
class QuadraticMeasures:
    """The style measures to second order about each component's pose on the line (:func:`measure_curvatures`).

    ``q_jm(x) = f_jm + g_jm . (x - c_jm) + 1/2 (x - c_jm)^T H_jm (x - c_jm)`` per measure, ``c_jm`` the
    component's pose ``Z_jm [theta_0; 1]`` at the theta the model was expanded at.

    Attributes
    ----------
    centres : ndarray (N, M, D)
        ``c_jm``.
    values : ndarray (N, M, Q)
        ``f_jm``: the measures at ``c_jm``.
    gradients : ndarray (N, M, Q, D)
        ``g_jm``.
    hessians : ndarray (N, M, Q, D, D)
        ``H_jm``, symmetric; zero outside the dimensions some measure's gradient depends on.
    """

    centres: np.ndarray
    values: np.ndarray
    gradients: np.ndarray
    hessians: np.ndarray

    def value(self, x) -> np.ndarray:
        """``q_jm(x_jm)`` (N, M, Q) of one pose ``x_jm`` (N, M, D) per component."""
        d = np.asarray(x, dtype=float) - self.centres
        return (self.values + np.einsum("nmqd,nmd->nmq", self.gradients, d)
                + 0.5 * np.einsum("nmd,nmqde,nme->nmq", d, self.hessians, d))

    def gradient(self, x) -> np.ndarray:
        """``grad q_jm(x_jm)`` (N, M, Q, D)."""
        d = np.asarray(x, dtype=float) - self.centres
        return self.gradients + np.einsum("nmqde,nme->nmqd", self.hessians, d)


#: Second differences step, in multiples of the gradient's steps: second differences lose twice the digits.
CURVATURE_STEP_FACTOR = 10.0


def measure_curvatures(model, pose_measures: Callable, steps, theta=None) -> QuadraticMeasures:
    """Per component, the style measures' value, gradient and Hessian at the component's pose on the line.

    As :func:`measure_directions` (central differences at ``Z_jm [theta; 1]``, default the training
    range's centre), and the Hessian by second central differences with steps
    ``CURVATURE_STEP_FACTOR * steps``, over the dimensions some measure's gradient depends on (for hand
    height the rotations of the joints from the hips to the hand: the other dimensions' curvature is
    zero and costs nothing).  Every perturbed pose of every component goes to ``pose_measures`` in one call.

    Parameters
    ----------
    model : StyleHMM
        Fitted.
    pose_measures : callable
        (n, D) -> (n, Q).
    steps : array_like (D,)
        Positive finite difference steps of the gradient (the model's units).
    theta : array_like (P,), optional

    Returns
    -------
    QuadraticMeasures

    Raises
    ------
    ValueError
        As :func:`measure_directions`.
    """
    gradients = measure_directions(model, pose_measures, steps, theta)      # (N, M, Q, D), checks the arguments
    N, M, Q, D = gradients.shape
    centres = _poses_on_line(model, theta)
    scale = np.abs(gradients).max()
    support = np.flatnonzero(np.abs(gradients).max(axis=(0, 1, 2)) > 1e-9 * max(scale, np.finfo(float).tiny))
    h = CURVATURE_STEP_FACTOR * np.asarray(steps, dtype=float)[support]
    K = support.size
    a, b = np.triu_indices(K, k=1)
    E = np.zeros((K, D))
    E[np.arange(K), support] = h
    # per component: the pose, its K single steps each way, and its K (K - 1) / 2 pairs' four corners
    offsets = np.concatenate([np.zeros((1, D)), E, -E,
                              E[a] + E[b], E[a] - E[b], -E[a] + E[b], -E[a] - E[b]])       # (S, D)
    poses = (centres.reshape(N * M, 1, D) + offsets[None]).reshape(-1, D)
    values = np.asarray(pose_measures(poses), dtype=float)
    if values.shape != (poses.shape[0], Q) or not np.isfinite(values).all():
        raise ValueError(f"pose_measures must return finite ({poses.shape[0]}, {Q}) values; got {values.shape}")
    values = values.reshape(N * M, -1, Q)
    f0 = values[:, 0]
    plus, minus = values[:, 1:1 + K], values[:, 1 + K:1 + 2 * K]                         # (NM, K, Q)
    n_pairs = a.size
    corners = values[:, 1 + 2 * K:].reshape(N * M, 4, n_pairs, Q)
    Hs = np.zeros((N * M, Q, K, K))
    Hs[:, :, np.arange(K), np.arange(K)] = np.moveaxis((plus - 2.0 * f0[:, None] + minus) / (h ** 2)[None, :, None],
                                                       1, 2)
    cross = (corners[:, 0] - corners[:, 1] - corners[:, 2] + corners[:, 3]) / (4.0 * h[a] * h[b])[None, :, None]
    Hs[:, :, a, b] = np.moveaxis(cross, 1, 2)
    Hs[:, :, b, a] = Hs[:, :, a, b]
    hessians = np.zeros((N * M, Q, D, D))
    hessians[:, :, support[:, None], support[None, :]] = Hs
    return QuadraticMeasures(centres, f0.reshape(N, M, Q), gradients, hessians.reshape(N, M, Q, D, D))


@dataclass
class BetweenTakeEstimate:
    """A take's style by :func:`estimate_style_between_takes`.

    Attributes
    ----------
    theta : ndarray (P,)
    information : ndarray (P, P)
        ``A``: the curvature of the component means' log-likelihood in theta (its inverse is the
        estimate's covariance).
    profile_range_nats : ndarray (P,)
        Range of that log-likelihood along each axis through theta over the search box.
    n_iter : int
        Fixed-point iterations made.
    converged : bool
    """

    theta: np.ndarray
    information: np.ndarray
    profile_range_nats: np.ndarray
    n_iter: int
    converged: bool


def estimate_style_between_takes(model, X, spread: TakeSpread, init=None, n_iter: int = 100, tol: float = 1e-4,
                                 bound: float = 1.0) -> BetweenTakeEstimate:
    """The style of ``X`` from its component means, with the training takes' spread about the line.

    See the module docstring.  The posteriors start at ``init`` (default the centre of the training
    range); each step solves the generalised least squares at the current posteriors and clips the
    answer to the search box (``bound`` training spans beyond the training range, as
    :func:`~sdtg.model.style_estimation.estimate_style`), until theta moves less than ``tol`` training
    spans.

    Parameters
    ----------
    model : StyleHMM
        Fitted, P >= 1.
    X : ndarray (T, D)
    spread : TakeSpread
        Learnt on the model's training takes.
    init : array-like (P,), optional
    n_iter : int
        Most fixed-point steps (>= 1).
    tol : float
        Convergence, in training spans.
    bound : float
        Half-width of the box beyond the training range, in training spans (>= 0).

    Returns
    -------
    BetweenTakeEstimate

    Warns
    -----
    StyleEstimationWarning
        When the steps do not settle within ``n_iter`` or theta lies on the box's edge.
    """
    model._check_fitted()
    X = model._check_sequence(X)
    P = model.n_style_
    if spread.scales.shape[:2] != model.weights_.shape or spread.scales.shape[2] != X.shape[1]:
        raise ValueError(f"spread was learnt for {spread.scales.shape} components x dimensions; the model has "
                         f"{model.weights_.shape} x {X.shape[1]}")
    if isinstance(n_iter, bool) or not isinstance(n_iter, numbers.Integral) or n_iter < 1:
        raise ValueError(f"n_iter must be an integer >= 1; got {n_iter!r}")
    if not isinstance(bound, numbers.Real) or not np.isfinite(bound) or bound < 0:
        raise ValueError(f"bound must be a finite number >= 0 (training spans); got {bound!r}")
    lo, hi = style_box(model, float(bound))
    span = (hi - lo) / (1.0 + 2.0 * float(bound))          # the training span per dimension
    theta = 0.5 * (lo + hi) if init is None else np.clip(np.atleast_1d(np.asarray(init, dtype=float)), lo, hi)
    if theta.shape != (P,) or not np.isfinite(theta).all():
        raise ValueError(f"init must be {P} finite value(s); got {init!r}")
    converged, steps, A, damping, last = False, 0, np.zeros((P, P)), 1.0, np.inf
    for steps in range(1, int(n_iter) + 1):
        G, xbar = component_statistics(model, X, theta)
        A, b = _normal_equations(model, G, xbar, spread, theta)
        ridge = 1e-12 * max(np.trace(A) / P, np.finfo(float).tiny)   # a flat direction stays where it is
        target = np.clip(np.linalg.solve(A + ridge * np.eye(P), b + ridge * theta), lo, hi)
        moved = np.max(np.abs(target - theta) / span)
        # two posteriors can send theta back and forth between them (no fixed point between): a move that
        # does not shrink halves the steps after it, so theta settles at the boundary of the two
        if moved >= last:
            damping *= 0.5
        last = moved
        theta = theta + damping * (target - theta)
        if damping * moved < tol:
            converged = True
            break
    if not converged:
        warnings.warn(f"the between-take style estimate did not settle in {n_iter} steps (last move "
                      f"{moved:.3g} training spans); kept {theta.tolist()}", StyleEstimationWarning, stacklevel=2)
    if np.any(np.abs(theta - lo) <= 1e-9 * span) or np.any(np.abs(theta - hi) <= 1e-9 * span):
        warnings.warn(f"the between-take style estimate {theta.tolist()} lies on the search bound "
                      f"[{lo.tolist()}, {hi.tolist()}]", StyleEstimationWarning, stacklevel=2)
    # the quadratic's range along axis p through theta over [lo_p, hi_p]: its farthest end
    far = np.maximum(theta - lo, hi - theta)
    ranges = 0.5 * np.diag(A) * far ** 2
    return BetweenTakeEstimate(theta, A, ranges, steps, converged)


def spread_distance(model, X, spread: TakeSpread, theta) -> np.ndarray:
    """How far a take's component means stray from the line, in units of the training takes' spread: (Q,).

    Per direction q the estimate reads (every dimension when ``spread.directions`` is None; else
    the dimensions the q-th measure's gradient depends on, e.g. the rotations from the hips to the
    right hand), the frame-weighted mean over the components the take visits of

        d_jm^T C_jm^-1 d_jm / K_q,   d_jm = (xbar_jm - W_jm theta - mu_jm) on those K_q dimensions,

    with ``C_jm = Psi_jm + Sigma_jm / G_jm`` the estimate's own covariance.  A take that strays as
    the training takes do scores about 1; a take holding a pose no training take holds (an arm
    behind the back where the training takes raise it forwards) scores far above: there the
    estimate extrapolates the model's line, whatever reading it uses.  It is a check of the
    estimate's own assumption, read through the model, not a measurement of the take's style.

    Parameters
    ----------
    model : StyleHMM
    X : ndarray (T, D)
    spread : TakeSpread
    theta : array-like (P,)
        Where the posteriors are taken (the take's estimate).

    Returns
    -------
    ndarray (Q,)
        NaN when the take visits no component for a frame.
    """
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    G, xbar = component_statistics(model, model._check_sequence(X), theta)
    N, M, D = xbar.shape
    if spread.directions is None:
        supports = [np.arange(D)]
    else:
        U = np.abs(spread.directions)                                        # (N, M, Q, D)
        scale = max(float(U.max()), np.finfo(float).tiny)
        supports = [np.flatnonzero(U[:, :, q].max(axis=(0, 1)) > 1e-9 * scale) for q in range(U.shape[2])]
    line = np.einsum("nmdp,p->nmd", model.means_, np.append(theta, 1.0))
    out = np.full(len(supports), np.nan)
    visited = [(j, m) for j in range(N) for m in range(M) if G[j, m] >= 1.0]
    if not visited:
        return out
    for q, dims in enumerate(supports):
        total = 0.0
        for j, m in visited:
            sigma = np.linalg.inv(model.covariances_[j][m].precision_)
            C = (spread.covariance(j, m) + sigma / G[j, m])[np.ix_(dims, dims)]
            d = (xbar[j, m] - line[j, m])[dims]
            total += G[j, m] * float(d @ np.linalg.solve(C, d)) / max(dims.size, 1)
        out[q] = total / sum(G[j, m] for j, m in visited)
    return out


#: Frames of the walk that holds one pose (:func:`held_pose_measures`): a speed needs two frames' travel.
HOLD_FRAMES = 3


def held_pose_measures(encoder, measures, n_frames: int = HOLD_FRAMES) -> Callable:
    """``pose_measures`` of :func:`measure_directions`: each pose's style measures on a walk that holds it.

    Each pose (a row of ``X``) is decoded by the encoder as ``n_frames`` identical frames (the root
    moving at the pose's velocity), and measured by :data:`sdtg.motion.styles.STYLE_MEASURES`: its
    hand height above the hips through forward kinematics, its speed from the root's travel.

    Parameters
    ----------
    encoder : PoseEncoder
        Fitted (the encoder the model was trained through).
    measures : sequence of str
        Names in :data:`~sdtg.motion.styles.STYLE_MEASURES`, one per style dimension.
    n_frames : int
        Frames of each held walk (>= 2).

    Raises
    ------
    ValueError
        An unknown measure name or ``n_frames`` below 2.
    """
    from sdtg.motion.styles import STYLE_MEASURES

    unknown = [m for m in measures if m not in STYLE_MEASURES]
    if unknown or not measures:
        raise ValueError(f"measures must be names in STYLE_MEASURES {sorted(STYLE_MEASURES)}; got {list(measures)}")
    if isinstance(n_frames, bool) or not isinstance(n_frames, numbers.Integral) or n_frames < 2:
        raise ValueError(f"n_frames must be an integer >= 2; got {n_frames!r}")
    functions = [STYLE_MEASURES[m] for m in measures]

    def pose_measures(X):
        X = np.asarray(X, dtype=float)
        # one short walk per pose: the encoder integrates the root (and smooths the heading) over a walk's
        # frames, so poses sharing one sequence would move one another's speed
        walks = encoder.inverse_transform([np.repeat(x[None, :], n_frames, axis=0) for x in X])
        return np.array([[f(w) for f in functions] for w in walks])

    return pose_measures
