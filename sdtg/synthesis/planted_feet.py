"""Planted feet as a soft constraint of the maximum-likelihood trajectory (issue 12, item 2).

The HMM states know when a foot is down (:class:`~sdtg.synthesis.contacts.StateContacts`).
:class:`PlantedFeet` turns that into a term of the MLPG objective: on every frame pair (t, t+1)
whose two states both put foot f down (probability >= ``threshold``), the foot's horizontal
world displacement d_tf is penalised as a Gaussian of standard deviation ``sigma`` (a sliding
speed, m/s, times the frame time),

    L(x) = sum_t log N(y_t; mu_q(t), Sigma_q(t))  -  sum_{t,f} c_tf |d_tf(x)|^2 / (2 (sigma dt)^2).

d is forward kinematics of the frame pair, so it is nonlinear in x; it is linearised at the
previous solution (Gauss-Newton), which :func:`sdtg.synthesis.mlpg_trajectory` re-solves to a fixed
point.  The model still decides how the foot is kept still: which joints bend and how much the
root's velocity changes are weighed by the components' precisions.  The penalty only couples
frames t and t+1, so the system stays banded.

Root encodings (:class:`~sdtg.motion.features.PoseEncoder`):

* ``root="heading"``: the root's planar position is integrated from ``hvel`` in the frame's
  heading, so d_tf = hvel_t dt + R_y(yawrate_t dt) p_f(x_{t+1}) - p_f(x_t), with p_f the foot's
  position relative to the root in the heading frame (exact for the decoder's integration);
* ``root="global"``: d_tf = P_f(x_{t+1}) - P_f(x_t), P_f the world position.

Only horizontal displacement is penalised: the contact height is the decoder's, and the
skate metric (:mod:`sdtg.metrics.skate`) is horizontal slide too.
"""
from __future__ import annotations

import numpy as np

from sdtg.motion.motion import metres_per_unit
from sdtg.synthesis.mlpg.band import FrameBlocks
from sdtg.synthesis.foot_kinematics import ancestor_rotation_dims, foot_indices, foot_positions

#: Default sliding speed (m/s) a planted foot is allowed, as a Gaussian's standard deviation:
#: the shared Bandai walks' own median contact-foot speed is 0.7-5 cm/s (docs/contacts.md).
SIGMA_M_S = 0.02


class PlantedFeet:
    """The planted-feet penalty's Gauss-Newton model, for ``mlpg_trajectory(penalty=...)``.

    Parameters
    ----------
    encoder : PoseEncoder
        Fitted; decodes frames (its ``root`` picks the displacement formula, module docstring).
    weights : ndarray (T - 1, F)
        c_tf >= 0 per frame pair and foot (e.g. :meth:`~sdtg.synthesis.contacts.StateContacts.frame_weights`).
    feet : sequence of str
        Joint names of the encoder's skeleton, one per column of ``weights``.
    sigma : float
        Standard deviation of a planted foot's horizontal speed, m/s (:data:`SIGMA_M_S`).
    """

    def __init__(self, encoder, weights, feet, sigma: float = SIGMA_M_S):
        self.encoder = encoder
        self.weights = np.asarray(weights, dtype=float)
        self.feet = list(feet)
        if not (np.isfinite(sigma) and sigma > 0):
            raise ValueError(f"sigma must be a positive speed in m/s; got {sigma!r}")
        if self.weights.ndim != 2 or self.weights.shape[1] != len(self.feet):
            raise ValueError(f"weights must be (T - 1, {len(self.feet)}); got shape {self.weights.shape}")
        if not np.all(np.isfinite(self.weights)) or self.weights.min(initial=0.0) < 0:
            raise ValueError("weights must be finite and >= 0")
        self.foot_idx = foot_indices(encoder, self.feet)
        dims = ancestor_rotation_dims(encoder, self.foot_idx)
        self.heading = encoder.root == "heading"
        if self.heading:
            self.hvel = encoder._dims("hvel")[[0, 2]]
            self.yawrate = int(encoder._dims("yawrate")[0])
        else:
            dims.update(int(i) for i in encoder._dims("pos")[[0, 2]])
        self.dims = np.array(sorted(dims), dtype=int)
        dt = float(encoder.frame_time_)
        self.dt = dt
        self.sigma_disp = sigma * dt / metres_per_unit(encoder.unit_)   # per frame, encoder unit

    def _positions(self, Y, jacobian: bool = True):
        """Foot positions (T, F, 3) and their Jacobian (T, F, 3, K) w.r.t. ``self.dims`` (None
        without ``jacobian``); heading root: at the root (:func:`~sdtg.synthesis.foot_kinematics.foot_positions`)."""
        return foot_positions(self.encoder, Y, self.foot_idx, self.dims, jacobian)

    def displacements(self, Y) -> np.ndarray:
        """Horizontal displacement (T - 1, F, 2) of each foot over each frame pair, encoder unit."""
        return self._linearise(Y, jacobian=False)[0]

    def _linearise(self, Y, jacobian: bool = True):
        """Displacements d (T-1, F, 2) and, with ``jacobian``, dd/dx_t, dd/dx_(t+1) (T-1, F, 2, K)
        and dd/d yawrate_t (T-1, F, 2; heading root)."""
        Y = np.asarray(Y, dtype=float)
        p, J = self._positions(Y, jacobian)
        dt = self.dt
        if self.heading:
            a = Y[:-1, self.yawrate] * dt                       # yaw turned over each step
            c, s = np.cos(a)[:, None], np.sin(a)[:, None]

            def turned(vx, vz, c=c, s=s):                       # R_y(a) on (x, z)
                return c * vx + s * vz, -s * vx + c * vz

            rx, rz = turned(p[1:, ..., 0], p[1:, ..., 2])
            step = Y[:-1][:, self.hvel] * dt                    # (T-1, 2)
            d = np.stack([rx, rz], axis=-1) + step[:, None, :] - p[:-1][..., [0, 2]]
            if not jacobian:
                return d, None, None, None
            J_next = np.stack(turned(J[1:, :, 0, :], J[1:, :, 2, :], c[..., None], s[..., None]), axis=2)
            dyaw = np.stack([rz, -rx], axis=-1) * dt            # d/d yawrate of R_y(a) p
        else:
            d = p[1:][..., [0, 2]] - p[:-1][..., [0, 2]]
            if not jacobian:
                return d, None, None, None
            J_next = J[1:][:, :, [0, 2], :]
            dyaw = None
        J_this = -J[:-1][:, :, [0, 2], :]
        return d, J_this, J_next, dyaw

    def __call__(self, Y, free):
        """Quadratic model (H, g) of the penalty on the unknowns x = Y[:, free] (row-major).

        The penalty is 0.5 x' H x - g' x + const to first order in x about Y, i.e. H = J' C J,
        g = J' C (J x0 - d0), C the weights over (sigma dt)^2.  H is :meth:`frame_blocks`' as
        ``scipy.sparse``.
        """
        (blocks,), g = self.frame_blocks(Y, free)
        return blocks.to_sparse(g.size), g

    def frame_blocks(self, Y, free):
        """The quadratic model of :meth:`__call__` as ([FrameBlocks], g): one dense block
        J_t' C_t J_t per frame pair (t, t+1), on the unknowns that move the feet over that pair."""
        Y = np.asarray(Y, dtype=float)
        free = np.asarray(free, dtype=int)
        T = Y.shape[0]
        nF = free.size
        pos = np.full(Y.shape[1], -1)
        pos[free] = np.arange(nF)
        if np.any(pos[self.dims] < 0) or (self.heading and np.any(pos[np.r_[self.hvel, self.yawrate]] < 0)):
            raise ValueError("the planted-feet penalty needs its dims among the unknowns (static dims)")
        d, J_this, J_next, dyaw = self._linearise(Y)
        n_pairs, F = d.shape[:2]
        w = self.weights[:n_pairs] / self.sigma_disp ** 2                 # (T-1, F)
        # Each pair's unknowns: the feet's dims at t (and the heading root's step), then at t+1.
        if self.heading:
            step = np.broadcast_to(np.eye(2) * self.dt, (n_pairs, F, 2, 2))
            local = np.concatenate([J_this, step, dyaw[..., None], J_next], axis=-1)
            positions = np.r_[pos[self.dims], pos[self.hvel], pos[self.yawrate], nF + pos[self.dims]]
        else:
            local = np.concatenate([J_this, J_next], axis=-1)
            positions = np.r_[pos[self.dims], nF + pos[self.dims]]
        blocks = np.einsum("tfck,tf,tfcl->tkl", local, w, local)
        x0 = Y[:, free].ravel()
        at = np.arange(n_pairs)[:, None] * nF + positions[None, :]           # (T-1, k) global unknowns
        residual = np.einsum("tfck,tk->tfc", local, x0[at]) - d             # J x0 - d0
        g = np.bincount(at.ravel(), weights=np.einsum("tfck,tf,tfc->tk", local, w, residual).ravel(),
                        minlength=T * nF)
        return [FrameBlocks(np.arange(n_pairs), positions, blocks, nF)], g

    def cost(self, Y) -> float:
        """The penalty's value sum c |d|^2 / (2 (sigma dt)^2) at ``Y``."""
        d = self.displacements(Y)
        return float(0.5 * np.sum(self.weights[:len(d), :, None] * d ** 2) / self.sigma_disp ** 2)
