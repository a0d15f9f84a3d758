"""The normal equations (W' P W) x = W' P mu of the ML trajectory, assembled.

P is block-diagonal in time, frame t's block the (marginal) precision of its component,
weighted by the component's responsibility; W maps the unknowns to full pose vectors
(:class:`~sdtg.synthesis.mlpg.windows.DifferenceWindows`).  W couples only frames t and t+1,
so W' P W is block-tridiagonal: it is assembled as a ``scipy.sparse`` matrix, or straight
into LAPACK's lower banded storage of half-width 2 n_free - 1 (terms reaching farther, such as a
second-difference prior, widen it: :class:`~sdtg.synthesis.mlpg.fixed_point.TrajectorySolver`).  With exp-map Jacobians the
velocity windows differ per frame: :func:`assemble_relinearised` forms each frame's block
W_t' P_t W_t from the frame's precision (:class:`FramePrecisions`, built once per fixed point) and
its Jacobians, and writes the block-tridiagonal sum into the band.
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


class FramePrecisions:
    """Each frame's precision P_t = sum_m resp_tm K_(q_t, m) and P_t mu_t, in the order the
    relinearised assembly works in.

    The unknowns are reordered as [the pairs' static unknowns, exp-map triples first; the unpaired
    unknowns] and the velocity dims as their pairs, so that every exp-map joint's dims are three
    adjacent columns and its Jacobian applies to a slice.  They change with the responsibilities
    only, not with the relinearisation: built once per :meth:`TrajectorySolver.solve_relinearised`.

    Parameters
    ----------
    windows : DifferenceWindows
    q : ndarray of int (T,)
        States.
    resp : ndarray (T, M)
        Responsibilities of each frame's state's components.
    blocks : dict (j, m) -> ComponentBlocks

    Attributes
    ----------
    pairs : ndarray of int (nV,)
        The pair order: ``windows.triples`` flattened, then ``windows.plain_pairs``.
    unknowns : ndarray of int (nF,)
        The unknowns' order, as positions among ``windows.free``: the pairs' static partners, then the rest.
    free_free : ndarray (T, nF, nF)
    free_vel : ndarray (T, nF, nV)
    vel_vel : ndarray (T, nV, nV)
    k_free, k_vel : ndarray (T, nF), (T, nV)
        P_t mu_t on the unknowns and on the velocity dims.
    """

    def __init__(self, windows, q, resp, blocks):
        self.pairs = np.concatenate([windows.triples.ravel(), windows.plain_pairs]).astype(int)
        paired = windows.s_pos[self.pairs]
        self.unknowns = np.concatenate([paired, np.setdiff1d(np.arange(windows.nF), paired)])
        order = np.concatenate([windows.free[self.unknowns], windows.velocity_idx[self.pairs]])
        T, D, nF = q.size, windows.D, windows.nF
        P = np.zeros((T, D, D))
        kmu = np.zeros((T, D))
        for (j, m), comp in blocks.items():
            frames = np.flatnonzero((q == j) & (resp[:, m] != 0))
            if frames.size == 0:
                continue
            K = comp.K.toarray()[np.ix_(order, order)]
            w = resp[frames, m]
            P[frames] += w[:, None, None] * K[None]
            kmu[frames] += w[:, None] * comp.kmu(frames)[:, order]      # one row, or one per frame
        # Contiguous copies: the kernel of assemble_relinearised takes C-contiguous arrays only.
        self.free_free, self.free_vel, self.vel_vel = (np.ascontiguousarray(B) for B in
                                                       (P[:, :nF, :nF], P[:, :nF, nF:], P[:, nF:, nF:]))
        self.k_free, self.k_vel = np.ascontiguousarray(kmu[:, :nF]), np.ascontiguousarray(kmu[:, nF:])


def assemble_relinearised(windows, precisions: FramePrecisions, jac, half_width: int):
    """W' P W in LAPACK lower banded storage (half_width + 1, T nF) and W' P mu, with per-frame
    velocity operators.

    Frame t's pose is y_t = E f_t + V' v_t: its unknowns f_t = x_t' (x_(T-1) for the last frame) and
    its velocities v_t = G_t S (x_(t'+1) - x_t') / dt, t' = min(t, T-2), where S picks each pair's
    static unknown and G_t is the identity on plain pairs and ``jac[t']`` (nJ, 3, 3) on the exp-map
    triples (body-frame angular velocity w = J_r dr/dt); ``jac`` None: no triples.  With
    X_t = P_FV G_t S / dt and Z_t = S' G_t' P_VV G_t S / dt^2, frame t's quadratic form on
    (x_t', x_(t'+1)) is

        [[P_FF - X - X' + Z,  X - Z], [X' - Z, Z]]              (t < T-1; f = x_t')
        [[Z,  -X' - Z], [-X - Z, P_FF + X + X' + Z]]           (t = T-1; f = x_(T-1))

    summed per frame pair into block-tridiagonal form and written straight into the band, frame by
    frame in one compiled loop (:mod:`sdtg.synthesis.mlpg._band_kernel`).  In :class:`FramePrecisions`'
    order S = [I, 0] and G_t acts on adjacent column triples.

    Raises
    ------
    ValueError
        ``half_width`` is below 2 nF - 1, the reach of the frame pairs.
    """
    from sdtg.synthesis.mlpg._band_kernel import relinearised_band_into

    T, nF = precisions.free_free.shape[:2]
    if half_width < 2 * nF - 1:
        raise ValueError(f"the relinearised system needs a half-bandwidth of at least 2 nF - 1 = {2 * nF - 1}; "
                         f"got {half_width}")
    n_triples = windows.triples.size
    jac = (np.zeros((max(T - 1, 1), 0, 3, 3)) if jac is None or n_triples == 0
           else np.ascontiguousarray(jac, dtype=float))
    ab = np.zeros((half_width + 1, T * nF))
    b = np.zeros(T * nF)
    relinearised_band_into(precisions.free_free, precisions.free_vel, precisions.vel_vel, precisions.k_free,
                           precisions.k_vel, jac, precisions.unknowns.astype(np.int64), n_triples,
                           float(windows.dt), ab, b)
    return ab, b
