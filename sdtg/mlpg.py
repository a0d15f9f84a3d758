"""Maximum-likelihood parameter generation: the trajectory a StyleHMM finds most likely.

Given the frame-level state sequence q_1..q_T (and component sequence, or EM over it),
find the pose trajectory that maximises (Tokuda et al., "Speech parameter generation
algorithms for HMM-based speech synthesis", ICASSP 2000; Brand & Hertzmann, "Style
machines", SIGGRAPH 2000)

    L(x) = sum_t log N(y_t; mu_q(t)(theta), Sigma_q(t)),        y = W x,

where x holds every *non-velocity* dimension of every frame (static dimensions with a
velocity partner and unpaired dimensions such as the heading root's ``hvel.x/z`` and
``yawrate``), and W fills in each velocity dimension as the encoder defines it: the forward
difference ``(x_{t+1} - x_t) / dt`` of its static partner, the last frame repeating the one
before (DESIGN section 4).  Setting the gradient to zero gives the normal equations

    (W' P W) x = W' P mu,

with P block-diagonal in time, frame t's block the precision of its component.  Each
precision is built from the structure's junction tree, sum_C pad(S_C^-1) - sum_S pad(S_S^-1),
as a ``scipy.sparse`` matrix (a DTG's is nonzero only on its triangles' edges); PCA's rotated
basis makes it dense.  W couples only frames t and t+1, so W' P W is block-tridiagonal:
solving costs O(T): LAPACK's banded Cholesky on the band of half-width 2 n_free, or SuperLU
on the sparse matrix where nothing fills in (diagonal precisions).

Mixtures (Tokuda et al.'s EM over the hidden component sequence): ``"dominant"`` takes each state's heaviest
component; ``"em"`` alternates the component posteriors gamma_t(m) given y = W x with the
solve of sum_t sum_m gamma_t(m) (y_t - mu_m)' P_m (y_t - mu_m), which never lowers the
mixture log-likelihood sum_t log sum_m w_m N(y_t; mu_m, Sigma_m).

``free_static`` dimensions are marginalised out of every frame's Gaussian (their own mean is
ignored, their velocity partner still constrains them) and pinned at frame 0 by an anchor:
a global root position then integrates its velocity instead of being pulled to the
absolute position means.

``exp_maps``: the encoder's joint velocity is the body-frame angular velocity
w = rotvec(R_t^-1 R_{t+1}) / dt, which is d rot/dt only for a fixed rotation axis (on the shared
Bandai walks the two differ by 1.2 rad/s RMS, 66% of the RMS |w|).  For the listed exp-map triples the
relation is w_t = J_r(m_t) (r_{t+1} - r_t) / dt, J_r the right Jacobian of SO(3) at the step's
midpoint (0.002 rad/s RMS from the encoder's w there), frozen at the previous solution and
iterated to a fixed point; each iteration is the same kind of banded solve.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial.transform import Rotation
from scipy.special import logsumexp

from sdtg.structure.gaussian import LOG_2PI, StructuredGaussian, invert_blocks

MIXTURE_MODES = ("dominant", "em")
SOLVERS = ("auto", "banded", "sparse")


# -- precisions ------------------------------------------------------------------------------
def structured_precision(g: StructuredGaussian) -> sp.csr_matrix:
    """The precision K = Sigma^-1 of a structured Gaussian as a sparse (D, D) matrix.

    K = sum_C pad(Sigma_C^-1) - sum_S pad(Sigma_S^-1) over the junction tree's cliques and
    separators (DESIGN section 2), so only clique-sized blocks are inverted and the sparsity
    is the graph's.  With a rotated basis U (PCA), K = U K_rot U', which is dense.
    Equals ``g.precision_`` up to round-off.
    """
    rows, cols, vals = [], [], []
    for blocks, covs, sign in ((g.cliques, g.clique_covs, 1.0), (g.separators, g.separator_covs, -1.0)):
        if not blocks:
            continue
        inverses, _ = invert_blocks(covs, blocks, g.structure, g.max_condition)
        by_size: dict[int, list[int]] = {}
        for i, b in enumerate(blocks):
            by_size.setdefault(len(b), []).append(i)
        for pos in by_size.values():          # one stacked scatter per block size
            idx = np.stack([blocks[i] for i in pos])                    # (n, k)
            k = idx.shape[1]
            rows.append(np.repeat(idx, k, axis=1).ravel())
            cols.append(np.tile(idx, (1, k)).ravel())
            vals.append(sign * np.stack([inverses[i] for i in pos]).ravel())
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(g.dim, g.dim)).tocsr()
    K.sum_duplicates()
    if g.basis is not None:
        U = np.asarray(g.basis)
        K = sp.csr_matrix(U @ (K @ U.T))
    return 0.5 * (K + K.T).tocsr()


def marginal_precision(K: sp.spmatrix, dropped) -> tuple[sp.csr_matrix, float]:
    """Precision of the marginal over all dims but ``dropped``, padded with zeros, and its log-det term.

    The marginal of a Gaussian with precision K over the kept dims o has precision
    K_oo - K_od K_dd^-1 K_do (Schur complement); it is returned in the full (D, D) layout
    with zero rows and columns at ``dropped``.  The second value is log det K_dd, so that
    log det Sigma_oo = log det Sigma + log det K_dd.
    """
    d = np.asarray(dropped, dtype=int)
    K = sp.csr_matrix(K)
    if d.size == 0:
        return K, 0.0
    D = K.shape[0]
    keep = np.setdiff1d(np.arange(D), d)
    Kdd = K[d][:, d].toarray()
    Kkd = K[keep][:, d]                    # sparse: only the dropped dims' graph neighbours
    sign, logdet_dd = np.linalg.slogdet(Kdd)
    if sign <= 0:
        raise ValueError(f"free_static dims {d.tolist()}: their precision block is not positive definite")
    # The Schur complement fills in only among those neighbours.
    schur = Kkd @ sp.csr_matrix(np.linalg.solve(Kdd, Kkd.T.toarray()))
    Koo = (K[keep][:, keep] - schur).tocoo()
    P = sp.csr_matrix((Koo.data, (keep[Koo.row], keep[Koo.col])), shape=(D, D))
    return 0.5 * (P + P.T).tocsr(), float(logdet_dd)


def difference_velocities(X, static_idx, velocity_idx, frame_time) -> np.ndarray:
    """``X`` with each velocity dim replaced by the forward difference of its static partner.

    The relation MLPG imposes (the last frame repeating the one before, as the encoder's
    differences).  For the heading root's ``hvel.y`` it is what the encoder stores already;
    for a joint's ``angvel`` (body-frame angular velocity) it is not: ``angvel`` equals
    d rot/dt only for a fixed rotation axis.  Features re-encoded with this function make the
    model learn exactly the velocities MLPG generates.

    Parameters
    ----------
    X : ndarray (T, D), or a list of them
    static_idx, velocity_idx : array of int
    frame_time : float

    Returns
    -------
    ndarray (T, D) (or a list), a copy.
    """
    if isinstance(X, (list, tuple)):
        return [difference_velocities(x, static_idx, velocity_idx, frame_time) for x in X]
    X = np.asarray(X, dtype=float)
    if X.ndim != 2:
        raise ValueError(f"X must be a (T, D) array; got shape {X.shape}")
    layout = _Layout(X.shape[1], static_idx, velocity_idx, frame_time, ())
    return layout.expand(X[:, layout.free])


def encoder_exp_maps(encoder) -> np.ndarray:
    """The (n_joints, 3) feature dims of each joint's exp map (``<j>.rot.x/y/z``) of a fitted
    :class:`~sdtg.motion.features.PoseEncoder`: the ``exp_maps`` of :func:`mlpg_trajectory`."""
    spec = getattr(encoder, "feature_spec_", None)
    if spec is None:
        raise ValueError("encoder is not fitted: it has no feature_spec_")
    by_joint: dict[str, dict[str, int]] = {}
    for i, d in enumerate(spec):
        if d.quantity == "rot":
            by_joint.setdefault(d.joint, {})[d.axis] = i
    try:
        return np.array([[axes[a] for a in "xyz"] for axes in by_joint.values()], dtype=int).reshape(-1, 3)
    except KeyError as e:
        raise ValueError(f"a joint's exp map lacks axis {e.args[0]!r} in the encoder's feature spec") from None


# -- durations and state sequences -----------------------------------------------------------
def state_sequence(path, durations) -> np.ndarray:
    """Frame-level state sequence: ``path[k]`` held for ``durations[k]`` frames (floats).

    Boundaries are the cumulative durations rounded to whole frames (the rounding error
    carries over instead of accumulating); every state on the path gets at least one frame,
    so no transition of the path is skipped.

    Parameters
    ----------
    path : sequence of int (K,)
        States in visiting order (e.g. :func:`sdtg.synthesis.best_path`, repeated per cycle).
    durations : array (K,)
        Frames per path entry; for per-state durations ``dur`` (N,) pass ``dur[path]``.

    Returns
    -------
    ndarray of int (T,), T = about ``sum(durations)``.
    """
    path = np.asarray(path, dtype=int).ravel()
    dur = np.asarray(durations, dtype=float).ravel()
    if path.size == 0:
        raise ValueError("path must contain at least one state")
    if dur.shape != path.shape:
        raise ValueError(f"durations must have one entry per path entry ({path.size}); got {dur.size}")
    if not np.isfinite(dur).all() or np.any(dur <= 0):
        raise ValueError(f"durations must be finite and > 0; got {dur.tolist()}")
    ends = np.round(np.cumsum(dur)).astype(int)
    # At least one frame each: ends[k] >= ends[k-1] + 1, i.e. ends - k non-decreasing (>= 1).
    k = np.arange(path.size)
    ends = np.maximum.accumulate(np.maximum(ends - k, 1)) + k
    counts = np.diff(np.concatenate([[0], ends]))
    return np.repeat(path, counts)


def sample_durations(transmat, path, rng=None, max_frames: int = 10_000) -> np.ndarray:
    """Random holds for the states of ``path``: geometric with stay probability a_jj.

    P(d) = a_jj^(d-1) (1 - a_jj), d >= 1 (the HMM's own duration law), capped at
    ``max_frames`` (a state with a_jj = 1 would otherwise never leave).

    Returns
    -------
    ndarray of float (len(path),)
    """
    A = np.asarray(transmat, dtype=float)
    path = np.asarray(path, dtype=int).ravel()
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"transmat must be square (N, N); got shape {A.shape}")
    if path.size and (path.min() < 0 or path.max() >= len(A)):
        raise ValueError(f"path states must lie in 0..{len(A) - 1}; got {path.tolist()}")
    rng = np.random.default_rng(rng)
    leave = np.clip(1.0 - np.diag(A)[path], 1.0 / max_frames, 1.0)
    return np.minimum(rng.geometric(leave), max_frames).astype(float)


# -- the problem ---------------------------------------------------------------------------
class _Layout:
    """Which dims are unknowns, and the per-frame operators y_t = Ba x_p + Bb x_{p+1}."""

    def __init__(self, D, static_idx, velocity_idx, frame_time, free_static, exp_maps=None):
        s = np.asarray(static_idx, dtype=int).ravel()
        v = np.asarray(velocity_idx, dtype=int).ravel()
        if s.shape != v.shape:
            raise ValueError(f"static_idx and velocity_idx must have equal length; got {s.size} and {v.size}")
        both = np.concatenate([s, v])
        if both.size and (both.min() < 0 or both.max() >= D):
            raise ValueError(f"static/velocity indices must lie in 0..{D - 1}")
        if np.unique(both).size != both.size:
            raise ValueError("static_idx and velocity_idx must be distinct dimensions, each used once")
        if not (np.isfinite(frame_time) and frame_time > 0):
            raise ValueError(f"frame_time must be a positive number of seconds; got {frame_time!r}")
        self.D, self.dt = D, float(frame_time)
        self.free = np.setdiff1d(np.arange(D), v)          # the unknowns of each frame
        self.nF = self.free.size
        pos = {d: i for i, d in enumerate(self.free)}
        self.s_pos = np.array([pos[d] for d in s], dtype=int)
        self.static_idx, self.velocity_idx = s, v
        fs = np.asarray(free_static, dtype=int).ravel()
        bad = [int(d) for d in fs if d not in set(s.tolist())]
        if bad:
            raise ValueError(f"free_static dims {bad} have no velocity partner in static_idx: "
                             f"nothing would constrain them after frame 0")
        self.free_static = fs
        self.fs_pos = np.array([pos[d] for d in fs], dtype=int)
        pair_of = {int(d): i for i, d in enumerate(s)}
        em = np.zeros((0, 3), dtype=int) if exp_maps is None else np.asarray(exp_maps, dtype=int)
        if em.size and (em.ndim != 2 or em.shape[1] != 3):
            raise ValueError(f"exp_maps must be an (n_joints, 3) array of static dims; got shape {em.shape}")
        em = em.reshape(-1, 3)
        bad = [int(d) for d in em.ravel() if int(d) not in pair_of]
        if bad:
            raise ValueError(f"exp_maps dims {bad} are not in static_idx: an exp map's velocity partner "
                             f"must hold its angular velocity")
        self.triples = np.array([[pair_of[int(d)] for d in row] for row in em], dtype=int).reshape(-1, 3)
        self.plain_pairs = np.setdiff1d(np.arange(s.size), self.triples.ravel())
        nF, dt = self.nF, self.dt
        E = sp.csr_matrix((np.ones(nF), (self.free, np.arange(nF))), shape=(D, nF))
        G = sp.csr_matrix((np.ones(s.size), (v, self.s_pos)), shape=(D, nF))
        # Frames t < T-1: v_t = (x_{t+1} - x_t)/dt.  Last frame: v = (x_{T-1} - x_{T-2})/dt.
        self.op = sp.hstack([E - G / dt, G / dt]).tocsr()          # on [x_t, x_{t+1}]
        self.op_last = sp.hstack([-G / dt, E + G / dt]).tocsr()    # on [x_{T-2}, x_{T-1}]

    def expand(self, x: np.ndarray) -> np.ndarray:
        """Full pose vectors (T, D) from the unknowns (T, nF): velocities as the encoder's differences."""
        T = len(x)
        Y = np.zeros((T, self.D))
        Y[:, self.free] = x
        st = x[:, self.s_pos]
        vel = np.zeros_like(st)
        if T > 1:
            vel[:-1] = np.diff(st, axis=0) / self.dt
            vel[-1] = vel[-2]
        Y[:, self.velocity_idx] = vel
        if self.triples.size and T > 1:
            # Exp-map joints: the encoder's body-frame angular velocity rotvec(R_t^-1 R_{t+1}) / dt.
            r = x[:, self.s_pos[self.triples]]                       # (T, nJ, 3)
            R0 = Rotation.from_rotvec(r[:-1].reshape(-1, 3))
            R1 = Rotation.from_rotvec(r[1:].reshape(-1, 3))
            w = (R0.inv() * R1).as_rotvec().reshape(T - 1, -1, 3) / self.dt
            w = np.concatenate([w, w[-1:]])
            Y[:, self.velocity_idx[self.triples]] = w
        return Y

    def jacobians(self, x: np.ndarray) -> np.ndarray:
        """J_r at the midpoint of each step of each exp-map joint, (T-1, nJ, 3, 3)."""
        r = x[:, self.s_pos[self.triples]]
        return right_jacobian(0.5 * (r[1:] + r[:-1]))


def _check_inputs(model, theta, states, components):
    if not hasattr(model, "covariances_"):
        raise ValueError("model is not fitted: it has no covariances_")
    N, M, D, P1 = model.means_.shape
    theta = np.atleast_1d(np.asarray(theta, dtype=float)).ravel()
    if theta.shape != (P1 - 1,):
        raise ValueError(f"theta must have {P1 - 1} value(s) (the model's style dimension); got {theta.size}")
    if not np.isfinite(theta).all():
        raise ValueError(f"theta must be finite; got {theta.tolist()}")
    q = np.asarray(states)
    if q.ndim != 1 or q.size < 2 or not np.issubdtype(q.dtype, np.integer):
        raise ValueError(f"states must be a 1-D integer sequence of at least 2 frames; got shape "
                         f"{q.shape}, dtype {q.dtype}")
    if q.min() < 0 or q.max() >= N:
        raise ValueError(f"states must lie in 0..{N - 1}; got values {q.min()}..{q.max()}")
    if components is not None:
        c = np.asarray(components)
        if c.shape != q.shape or not np.issubdtype(c.dtype, np.integer) or c.min() < 0 or c.max() >= M:
            raise ValueError(f"components must be {q.size} integers in 0..{M - 1}, one per frame")
        components = c.astype(int)
    return theta, q.astype(int), components


class _Component:
    """One mixture component's pieces: marginal precision, mean, and the per-frame blocks."""

    def __init__(self, g, mu, layout):
        K = structured_precision(g)
        self.K, logdet_dd = marginal_precision(K, layout.free_static)
        self.logdet = g.logdet_ + logdet_dd        # log det of the (marginal) covariance
        self.n_obs = layout.D - layout.free_static.size
        self.mu = mu
        self.Q = (layout.op.T @ self.K @ layout.op).tocsr()            # (2nF, 2nF)
        self.h = layout.op.T @ (self.K @ mu)                           # (2nF,)
        self.Q_last = (layout.op_last.T @ self.K @ layout.op_last).tocsr()
        self.h_last = layout.op_last.T @ (self.K @ mu)

    def logpdf(self, Y):
        R = Y - self.mu
        quad = np.einsum("nd,nd->n", R, (self.K @ R.T).T)
        return -0.5 * (self.n_obs * LOG_2PI + self.logdet + quad)


def _frame_pairs(T):
    """Block position p_t of frame t's pair [x_p, x_{p+1}]: t, and T-2 for the last frame."""
    p = np.arange(T)
    p[-1] = T - 2
    return p


def _hat(r):
    """Cross-product matrices [r]x, (..., 3) -> (..., 3, 3)."""
    Z = np.zeros(r.shape + (3,))
    Z[..., 0, 1], Z[..., 0, 2] = -r[..., 2], r[..., 1]
    Z[..., 1, 0], Z[..., 1, 2] = r[..., 2], -r[..., 0]
    Z[..., 2, 0], Z[..., 2, 1] = -r[..., 1], r[..., 0]
    return Z


def right_jacobian(rotvec: np.ndarray) -> np.ndarray:
    """Right Jacobian of SO(3) at exponential maps ``rotvec`` (..., 3) -> (..., 3, 3).

    exp(r + d) = exp(r) exp(J_r(r) d) + O(|d|^2), so the body-frame angular velocity is
    w = J_r(r) dr/dt (the inverse of :func:`sdtg.motion.features.exp_map_rate`):
    J_r = I - (1 - cos t)/t^2 [r]x + (t - sin t)/t^3 [r]x^2, t = |r|.
    """
    r = np.asarray(rotvec, dtype=float)
    t = np.linalg.norm(r, axis=-1)[..., None, None]
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    a = np.where(small, 0.5 - t ** 2 / 24.0, (1.0 - np.cos(ts)) / ts ** 2)
    b = np.where(small, 1.0 / 6.0 - t ** 2 / 120.0, (ts - np.sin(ts)) / ts ** 3)
    H = _hat(r)
    return np.eye(3) - a * H + b * (H @ H)


def _global_system(layout, q, resp, comps, jac):
    """W' P W (sparse CSC) and W' P mu with per-frame velocity operators.

    Frame t's velocity dims are G_t (x_{t'+1} - x_{t'}) / dt, t' = min(t, T-2) (the last frame
    repeats), where G_t is the identity on plain pairs and ``jac[t']`` (nJ, 3, 3) on the
    exp-map triples (body-frame angular velocity w = J_r dr/dt).
    """
    T, D, nF, dt = q.size, layout.D, layout.nF, layout.dt
    tt = np.arange(T)
    tp = np.minimum(tt, T - 2)
    rows = [tt[:, None] * D + layout.free[None, :]]
    cols = [tt[:, None] * nF + np.arange(nF)[None, :]]
    vals = [np.ones((T, nF))]
    plain = layout.plain_pairs
    if plain.size:
        r = tt[:, None] * D + layout.velocity_idx[plain][None, :]
        for shift, sign in ((1, 1.0), (0, -1.0)):
            rows.append(r)
            cols.append((tp[:, None] + shift) * nF + layout.s_pos[plain][None, :])
            vals.append(np.full(r.shape, sign / dt))
    if layout.triples.size:
        tv = layout.velocity_idx[layout.triples]            # (nJ, 3) velocity dims
        ts = layout.s_pos[layout.triples]                   # (nJ, 3) unknown positions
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
    for (j, m), comp in comps.items():
        frames = np.flatnonzero((q == j) & (resp[:, m] != 0))
        if frames.size == 0:
            continue
        Kc = comp.K.tocoo()
        w = resp[frames, m]
        prow.append((Kc.row[None, :] + frames[:, None] * D).ravel())
        pcol.append((Kc.col[None, :] + frames[:, None] * D).ravel())
        pval.append((w[:, None] * Kc.data[None, :]).ravel())
        kmu[frames] += w[:, None] * (comp.K @ comp.mu)[None, :]
    P = sp.csr_matrix((np.concatenate(pval), (np.concatenate(prow), np.concatenate(pcol))),
                      shape=(T * D, T * D))
    A = (W.T @ P @ W).tocsc()
    return A, W.T @ kmu.ravel()


def _sparse_to_banded(A, u):
    """Lower banded storage (u + 1, n) of a symmetric sparse matrix of half-bandwidth u."""
    C = A.tocoo()          # a matrix product: no duplicate entries
    low = (C.row >= C.col) & (C.row - C.col <= u)
    ab = np.zeros((u + 1, A.shape[0]))
    ab[C.row[low] - C.col[low], C.col[low]] = C.data[low]
    return ab


def _weighted_blocks(comps, resp_cols, T):
    """(weights, Q, h, frames) per component and frame kind: every frame but the last uses the
    component's pair block (Q, h), the last frame its own (Q_last, h_last); empty sets skipped."""
    for c, w in resp_cols.items():
        comp = comps[c]
        for Q, h, frames in ((comp.Q, comp.h, np.flatnonzero(w[:-1])),
                             (comp.Q_last, comp.h_last, np.flatnonzero(w[-1:]) + T - 1)):
            if frames.size:
                yield w, Q, h, frames


def _assemble_sparse(comps, resp_cols, T, nF):
    """W' P W (sparse CSC) and W' P mu from per-frame weights ``resp_cols[c]`` (T,) of component c."""
    p = _frame_pairs(T)
    rows, cols, vals = [], [], []
    b = np.zeros((T, nF))
    for w, Q, h, frames in _weighted_blocks(comps, resp_cols, T):
        Qc = Q.tocoo()
        off = p[frames] * nF
        rows.append((Qc.row[None, :] + off[:, None]).ravel())
        cols.append((Qc.col[None, :] + off[:, None]).ravel())
        vals.append((w[frames][:, None] * Qc.data[None, :]).ravel())
        contrib = w[frames][:, None] * h[None, :]
        np.add.at(b, p[frames], contrib[:, :nF])
        np.add.at(b, p[frames] + 1, contrib[:, nF:])
    A = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(T * nF, T * nF)).tocsc()
    A.sum_duplicates()
    return A, b.ravel()


def _skew(Mx, nF):
    """LAPACK lower band of one block column: out[i, j] = Mx[i + j, j] (rows past Mx are 0)."""
    i = np.arange(2 * nF)[:, None]
    j = np.arange(nF)[None, :]
    r = i + j
    full = np.zeros((2 * nF, nF))
    full[:Mx.shape[0]] = Mx
    return np.where(r < 2 * nF, full[np.minimum(r, 2 * nF - 1), j], 0.0)


def _assemble_banded(comps, resp_cols, T, nF):
    """W' P W in LAPACK lower banded storage (2 nF, T nF) and W' P mu."""
    p = _frame_pairs(T)
    ab = np.zeros((2 * nF, T, nF))
    b = np.zeros((T, nF))
    for w, Q, h, frames in _weighted_blocks(comps, resp_cols, T):
        Qd = Q.toarray()
        left, right = _skew(Qd[:, :nF], nF), _skew(Qd[nF:, nF:], nF)
        ww = w[frames]
        # Frames are distinct within one call, so p[frames] has no repeats (plain +=).
        ab[:, p[frames], :] += ww[None, :, None] * left[:, None, :]
        ab[:, p[frames] + 1, :] += ww[None, :, None] * right[:, None, :]
        contrib = ww[:, None] * h[None, :]
        b[p[frames]] += contrib[:, :nF]
        b[p[frames] + 1] += contrib[:, nF:]
    return ab.reshape(2 * nF, T * nF), b.ravel()


def _solve_sparse(A, b, fixed, values):
    n = A.shape[0]
    keep = np.setdiff1d(np.arange(n), fixed)
    x = np.zeros(n)
    x[fixed] = values
    rhs = b[keep] - (A[keep][:, fixed] @ values if fixed.size else 0.0)
    Akk = A[keep][:, keep].tocsc()
    # Time-major order already is the band; fill-reducing orderings measured more fill.
    try:
        lu = spla.splu(Akk, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError as e:  # "Factor is exactly singular"
        raise ValueError(f"the MLPG system is singular ({e}): some unknown is unconstrained "
                         "(e.g. a free_static dim without anchor, or zero precision)") from None
    x[keep] = lu.solve(rhs)
    return x


def _solve_banded(ab, b, fixed, values):
    u = ab.shape[0] - 1
    n = ab.shape[1]
    b = b.copy()
    if fixed.size:
        # Column j of the symmetric matrix: rows r >= j in ab[r - j, j], rows r < j in ab[j - r, r].
        cols = np.zeros((n, fixed.size))
        for k, j in enumerate(fixed):
            lo = np.arange(max(0, j - u), j)
            cols[lo, k] = ab[j - lo, lo]
            hi = np.arange(j, min(n, j + u + 1))
            cols[hi, k] = ab[hi - j, j]
        b -= cols @ values
        for j in fixed:
            lo = np.arange(max(0, j - u), j)
            ab[j - lo, lo] = 0.0
            ab[:, j] = 0.0
            ab[0, j] = 1.0
        b[fixed] = values
    try:
        return scipy.linalg.solveh_banded(ab, b, lower=True, overwrite_ab=True, check_finite=False)
    except np.linalg.LinAlgError as e:
        raise ValueError(f"the MLPG system is not positive definite ({e}): some unknown is "
                         "unconstrained (e.g. a free_static dim without anchor, or zero precision)") from None


# -- the public function -------------------------------------------------------------------
def mlpg_trajectory(model, theta, states, static_idx, velocity_idx, frame_time, *, components=None,
                    mixture: str = "dominant", free_static=(), anchor=None, n_em_iter: int = 10,
                    tol: float = 1e-6, solver: str = "auto", exp_maps=None, n_exp_iter: int = 20,
                    penalty=None, return_info: bool = False):
    """Maximum-likelihood pose trajectory of a StyleHMM along a state sequence.

    Maximises sum_t log N(y_t; Z_q(t) Omega, Sigma_q(t)) over the non-velocity dims, the
    velocity dims being the forward differences of their static partners (Tokuda et al.'s
    parameter generation; DESIGN section 4): solves (W' P W) x = W' P mu.

    Parameters
    ----------
    model : StyleHMM
        Fitted (``means_`` (N, M, D, P+1), ``weights_``, ``covariances_``).
    theta : array-like (P,)
        Style.
    states : array of int (T,), T >= 2
        Frame-level state sequence (e.g. :func:`state_sequence`).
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
        2 n_free; ``"sparse"``: SuperLU on the ``scipy.sparse`` matrix in the same
        (time-major) order.  Both are O(T).  Unless every precision is diagonal, the band
        fills in during the factorisation (a DTG's blocks are ~8% dense, its factor's band
        is full) and the dense band is the faster; with diagonal precisions nothing fills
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
        without it.  E.g. :class:`sdtg.planted_feet.PlantedFeet`.  The returned
        ``log_likelihood`` is the model's alone.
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
    theta, q, components = _check_inputs(model, theta, states, components)
    if mixture not in MIXTURE_MODES:
        raise ValueError(f"mixture must be one of {list(MIXTURE_MODES)}; got {mixture!r}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {list(SOLVERS)}; got {solver!r}")
    N, M, D, _ = model.means_.shape
    layout = _Layout(D, static_idx, velocity_idx, frame_time, free_static, exp_maps)
    T, nF = q.size, layout.nF
    mu = model.means_ @ np.append(theta, 1.0)          # (N, M, D)
    used = np.unique(q)
    comps = {(j, m): _Component(model.covariances_[j][m], mu[j, m], layout) for j in used for m in range(M)}

    if solver == "auto":
        diagonal = all(model.covariances_[j][m].is_diagonal for (j, m) in comps)
        solver = "sparse" if diagonal else "banded"
    given = components is not None
    if not given:
        components = np.argmax(model.weights_, axis=1)[q]
    if anchor is None:
        anchor = mu[q[0], components[0]][layout.free_static]
    anchor = np.asarray(anchor, dtype=float).ravel()
    if anchor.shape != layout.free_static.shape:
        raise ValueError(f"anchor must have one value per free_static dim ({layout.free_static.size}); "
                         f"got {anchor.size}")
    fixed = layout.fs_pos.astype(int)          # frame 0's unknowns are the first nF

    # Exp-map joints: the Jacobians of the velocity relation, updated after every solve;
    # started at the frames' component means (closer to the solution than the identity).
    jac = ([layout.jacobians(mu[q, components][:, layout.free])] if layout.triples.size else None)

    def solve(resp):                            # resp (T, M): weights of the state's components
        if jac is not None or penalty is not None:
            return solve_exp_maps(resp)
        cols = {}
        for (j, m) in comps:
            w = np.where(q == j, resp[:, m], 0.0)
            if w.any():
                cols[(j, m)] = w
        if solver == "sparse":
            A, b = _assemble_sparse(comps, cols, T, nF)
            x = _solve_sparse(A, b, fixed, anchor)
        else:
            ab, b = _assemble_banded(comps, cols, T, nF)
            x = _solve_banded(ab, b, fixed, anchor)
        return layout.expand(x.reshape(T, nF))

    n_solves = [0]

    def solve_exp_maps(resp):
        x_prev = None
        for _ in range(max(2 if penalty is not None else 1, n_exp_iter)):
            n_solves[0] += 1
            A, b = _global_system(layout, q, resp, comps, jac[0] if jac is not None else None)
            if penalty is not None and x_prev is not None:
                H, g = penalty(layout.expand(x_prev), layout.free)
                A, b = (A + H).tocsc(), b + g
            if solver == "sparse":
                x = _solve_sparse(A, b, fixed, anchor)
            else:
                x = _solve_banded(_sparse_to_banded(A, 2 * nF - 1), b, fixed, anchor)
            x = x.reshape(T, nF)
            if jac is not None:
                jac[0] = layout.jacobians(x)
            # Linear convergence; 1e-7 of the pose scale is far below the linearisation's error.
            if x_prev is not None and np.abs(x - x_prev).max() <= 1e-7 * (1.0 + np.abs(x).max()):
                break
            x_prev = x
        return layout.expand(x)

    def log_comp(Y):                            # (T, M): log w_m + log N(y_t; mu_m, Sigma_m) of q_t
        out = np.full((T, M), -np.inf)
        with np.errstate(divide="ignore"):
            logw = np.log(model.weights_)
        for (j, m), comp in comps.items():
            idx = np.flatnonzero(q == j)
            out[idx, m] = logw[j, m] + comp.logpdf(Y[idx])
        return out

    resp = np.zeros((T, M))
    resp[np.arange(T), components] = 1.0
    Y = solve(resp)
    lc = log_comp(Y)
    history = [float(logsumexp(lc, axis=1).sum())]
    if mixture == "em" and M > 1 and not given:
        for _ in range(n_em_iter):
            resp = np.exp(lc - logsumexp(lc, axis=1, keepdims=True))
            Y_new = solve(resp)
            lc_new = log_comp(Y_new)
            ll = float(logsumexp(lc_new, axis=1).sum())
            if ll < history[-1]:   # round-off only (EM is monotone); keep the better one
                break
            Y, lc = Y_new, lc_new
            history.append(ll)
            if ll - history[-2] < tol * T:
                break
    if not np.isfinite(Y).all():
        raise ValueError("MLPG produced non-finite poses (check the model's covariances)")
    if not return_info:
        return Y
    return Y, {"log_likelihood": history[-1], "history": history, "solver": solver,
               "components": np.argmax(lc, axis=1), "n_exp_solves": n_solves[0]}


def trajectory_log_likelihood(model, theta, states, Y, free_static=()) -> float:
    """sum_t log sum_m w_jm N(y_t; Z_jm Omega, Sigma_jm), j = q_t (``free_static`` marginalised).

    The quantity :func:`mlpg_trajectory` maximises with ``mixture="em"``; for comparing
    trajectories (MLPG, keypose splines, captures) under the model along one state sequence.
    """
    theta, q, _ = _check_inputs(model, theta, states, None)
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
