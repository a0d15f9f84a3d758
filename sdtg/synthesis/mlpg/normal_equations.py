"""The normal equations (W' P W) x = W' P mu of the ML trajectory, assembled.

P is block-diagonal in time, frame t's block the (marginal) precision of its component,
weighted by the component's responsibility; W maps the unknowns to full pose vectors
(:class:`~sdtg.synthesis.mlpg.windows.DifferenceWindows`).  W couples only frames t and t+1,
so W' P W is block-tridiagonal: it is assembled as a ``scipy.sparse`` matrix, or straight
into LAPACK's lower banded storage of half-width 2 n_free (terms reaching farther, such as a
second-difference prior, widen it: :class:`~sdtg.synthesis.mlpg.fixed_point.TrajectorySolver`).  With exp-map Jacobians the
velocity windows differ per frame and the system is assembled from W itself
(:func:`assemble_relinearised`).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from sdtg.structure.gaussian import LOG_2PI
from sdtg.synthesis.mlpg.precisions import marginal_precision, structured_precision


class ComponentBlocks:
    """One mixture component's pieces: marginal precision, mean, and the per-frame blocks.

    Parameters
    ----------
    g : StructuredGaussian
        The component's covariance.
    mu : ndarray (D,) or (T, D)
        Its mean at the requested style, or at each frame's style (a style that changes along the
        trajectory: the per-frame means Z_jm [theta_t; 1], used as they are).
    windows : DifferenceWindows

    Attributes
    ----------
    K : sparse (D, D)
        Precision of the marginal over all but ``windows.free_static``.
    logdet : float
        log det of that marginal covariance.
    Q, h : sparse (2 nF, 2 nF), ndarray (2 nF,) or (T, 2 nF)
        A frame t < T-1's contribution op' K op and op' K mu to the system on [x_t, x_{t+1}]
        (``h`` per frame for per-frame means).
    Q_last, h_last
        The same for the last frame (on [x_{T-2}, x_{T-1}]).
    """

    def __init__(self, g, mu, windows):
        K = structured_precision(g)
        self.K, logdet_dd = marginal_precision(K, windows.free_static)
        self.logdet = g.logdet_ + logdet_dd        # log det of the (marginal) covariance
        self.n_obs = windows.D - windows.free_static.size
        self.mu = mu
        self.Q = (windows.op.T @ self.K @ windows.op).tocsr()            # (2nF, 2nF)
        self.Q_last = (windows.op_last.T @ self.K @ windows.op_last).tocsr()
        if mu.ndim == 1:
            self.h = windows.op.T @ (self.K @ mu)                           # (2nF,)
            self.h_last = windows.op_last.T @ (self.K @ mu)
        else:
            Kmu = (self.K @ mu.T).T                                          # (T, D)
            self.h = (windows.op.T @ Kmu.T).T                                # (T, 2nF)
            self.h_last = (windows.op_last.T @ Kmu.T).T

    @property
    def per_frame(self) -> bool:
        """Whether the mean differs per frame (``mu`` (T, D))."""
        return self.mu.ndim == 2

    def rows(self, a, frames):
        """``a``'s rows at ``frames`` when it is per frame, else ``a`` as one row (broadcasts)."""
        return a[frames] if self.per_frame else a[None, :]

    def kmu(self, frames):
        """K mu at ``frames`` (n, D), or as one row (1, D) for a mean constant in time."""
        if self.per_frame:
            return (self.K @ self.mu[frames].T).T
        return (self.K @ self.mu)[None, :]

    def logpdf(self, Y, frames=None):
        """log N(y_t; mu, Sigma) of each row of ``Y`` (n, D), free_static marginalised; ``frames`` (n,) are
        the rows' frames (needed for per-frame means; default every frame)."""
        R = Y - (self.mu if not self.per_frame else self.mu[slice(None) if frames is None else frames])
        quad = np.einsum("nd,nd->n", R, (self.K @ R.T).T)
        return -0.5 * (self.n_obs * LOG_2PI + self.logdet + quad)


def frame_pairs(T):
    """Block position p_t of frame t's pair [x_p, x_{p+1}]: t, and T-2 for the last frame."""
    p = np.arange(T)
    p[-1] = T - 2
    return p


def component_frame_weights(blocks, states, resp) -> dict:
    """Per component (j, m), its weight on each frame (T,): ``resp[:, m]`` where the state is j,
    else 0; components with no weight anywhere are left out."""
    cols = {}
    for (j, m) in blocks:
        w = np.where(states == j, resp[:, m], 0.0)
        if w.any():
            cols[(j, m)] = w
    return cols


def _weighted_blocks(blocks, resp_cols, T):
    """(weights, Q, h, frames) per component and frame kind: every frame but the last uses the
    component's pair block (Q, h), the last frame its own (Q_last, h_last); empty sets skipped.
    ``h`` is (len(frames), 2 nF) for per-frame means, else one row (1, 2 nF) that broadcasts."""
    for c, w in resp_cols.items():
        comp = blocks[c]
        for Q, h, frames in ((comp.Q, comp.h, np.flatnonzero(w[:-1])),
                             (comp.Q_last, comp.h_last, np.flatnonzero(w[-1:]) + T - 1)):
            if frames.size:
                yield w, Q, comp.rows(h, frames), frames


def assemble_sparse(blocks, resp_cols, T, nF):
    """W' P W (sparse CSC) and W' P mu from per-frame weights ``resp_cols[c]`` (T,) of component c."""
    p = frame_pairs(T)
    rows, cols, vals = [], [], []
    b = np.zeros((T, nF))
    for w, Q, h, frames in _weighted_blocks(blocks, resp_cols, T):
        Qc = Q.tocoo()
        off = p[frames] * nF
        rows.append((Qc.row[None, :] + off[:, None]).ravel())
        cols.append((Qc.col[None, :] + off[:, None]).ravel())
        vals.append((w[frames][:, None] * Qc.data[None, :]).ravel())
        contrib = w[frames][:, None] * h
        np.add.at(b, p[frames], contrib[:, :nF])
        np.add.at(b, p[frames] + 1, contrib[:, nF:])
    A = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(T * nF, T * nF)).tocsc()
    A.sum_duplicates()
    return A, b.ravel()


def _band_of_block_column(Mx, nF):
    """LAPACK lower band of one block column: out[i, j] = Mx[i + j, j] (rows past Mx are 0)."""
    i = np.arange(2 * nF)[:, None]
    j = np.arange(nF)[None, :]
    r = i + j
    full = np.zeros((2 * nF, nF))
    full[:Mx.shape[0]] = Mx
    return np.where(r < 2 * nF, full[np.minimum(r, 2 * nF - 1), j], 0.0)


def assemble_banded(blocks, resp_cols, T, nF):
    """W' P W in LAPACK lower banded storage (2 nF, T nF) and W' P mu."""
    p = frame_pairs(T)
    ab = np.zeros((2 * nF, T, nF))
    b = np.zeros((T, nF))
    for w, Q, h, frames in _weighted_blocks(blocks, resp_cols, T):
        Qd = Q.toarray()
        left, right = _band_of_block_column(Qd[:, :nF], nF), _band_of_block_column(Qd[nF:, nF:], nF)
        ww = w[frames]
        # Frames are distinct within one call, so p[frames] has no repeats (plain +=).
        ab[:, p[frames], :] += ww[None, :, None] * left[:, None, :]
        ab[:, p[frames] + 1, :] += ww[None, :, None] * right[:, None, :]
        contrib = ww[:, None] * h
        b[p[frames]] += contrib[:, :nF]
        b[p[frames] + 1] += contrib[:, nF:]
    return ab.reshape(2 * nF, T * nF), b.ravel()


def assemble_relinearised(windows, q, resp, blocks, jac):
    """W' P W (sparse CSC) and W' P mu with per-frame velocity operators.

    Frame t's velocity dims are G_t (x_{t'+1} - x_{t'}) / dt, t' = min(t, T-2) (the last frame
    repeats), where G_t is the identity on plain pairs and ``jac[t']`` (nJ, 3, 3) on the
    exp-map triples (body-frame angular velocity w = J_r dr/dt); ``jac`` None: no triples.
    """
    T, D, nF, dt = q.size, windows.D, windows.nF, windows.dt
    tt = np.arange(T)
    tp = np.minimum(tt, T - 2)
    rows = [tt[:, None] * D + windows.free[None, :]]
    cols = [tt[:, None] * nF + np.arange(nF)[None, :]]
    vals = [np.ones((T, nF))]
    plain = windows.plain_pairs
    if plain.size:
        r = tt[:, None] * D + windows.velocity_idx[plain][None, :]
        for shift, sign in ((1, 1.0), (0, -1.0)):
            rows.append(r)
            cols.append((tp[:, None] + shift) * nF + windows.s_pos[plain][None, :])
            vals.append(np.full(r.shape, sign / dt))
    if windows.triples.size:
        tv = windows.velocity_idx[windows.triples]            # (nJ, 3) velocity dims
        ts = windows.s_pos[windows.triples]                   # (nJ, 3) unknown positions
        Jt = jac[tp]                                        # (T, nJ, 3, 3)
        r = np.broadcast_to(tt[:, None, None, None] * D + tv[None, :, :, None], Jt.shape)
        for shift, sign in ((1, 1.0), (0, -1.0)):
            rows.append(r)
            cols.append(np.broadcast_to((tp[:, None, None, None] + shift) * nF + ts[None, :, None, :], Jt.shape))
            vals.append(sign * Jt / dt)
    W = sp.csr_matrix((np.concatenate([v.ravel() for v in vals]),
                       (np.concatenate([v.ravel() for v in rows]), np.concatenate([v.ravel() for v in cols]))),
                      shape=(T * D, T * nF))
    prow, pcol, pval = [], [], []
    kmu = np.zeros((T, D))
    for (j, m), comp in blocks.items():
        frames = np.flatnonzero((q == j) & (resp[:, m] != 0))
        if frames.size == 0:
            continue
        Kc = comp.K.tocoo()
        w = resp[frames, m]
        prow.append((Kc.row[None, :] + frames[:, None] * D).ravel())
        pcol.append((Kc.col[None, :] + frames[:, None] * D).ravel())
        pval.append((w[:, None] * Kc.data[None, :]).ravel())
        kmu[frames] += w[:, None] * comp.kmu(frames)
    P = sp.csr_matrix((np.concatenate(pval), (np.concatenate(prow), np.concatenate(pcol))),
                      shape=(T * D, T * D))
    A = (W.T @ P @ W).tocsc()
    return A, W.T @ kmu.ravel()
