"""The unknowns of the ML trajectory and the difference windows that give its velocities.

The unknowns x_t of frame t are its *non-velocity* dims (static dims with a velocity partner,
and unpaired dims such as the heading root's ``hvel.x/z`` and ``yawrate``).  Each velocity dim
is a window over two frames, as the encoder defines it: the forward difference
``(x_{t+1} - x_t) / dt`` of its static partner, the last frame repeating the one before
(DESIGN section 4).  For exp-map joints the encoder's velocity is the body-frame angular
velocity ``w_t = J_r(m_t) (r_{t+1} - r_t) / dt`` to first order, J_r the right Jacobian of
SO(3) at the step's midpoint m_t (:func:`sdtg.motion.rotations.right_jacobian`).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from sdtg.motion.rotations import right_jacobian


class DifferenceWindows:
    """Which dims are unknowns, and the per-frame operators y_t = Ba x_p + Bb x_{p+1}.

    Parameters
    ----------
    D : int
        Pose-vector length.
    static_idx, velocity_idx : array of int, equal length
        ``velocity_idx[i]`` holds d/dt of ``static_idx[i]``.
    frame_time : float
        Seconds per frame.
    free_static : array of int
        Static dims whose own mean is ignored (the trajectory's caller marginalises them).
    exp_maps : array of int (n_joints, 3), optional
        Static dims that are exp maps, their partners the body-frame angular velocity.

    Attributes
    ----------
    free : ndarray of int (nF,)
        The unknown dims of each frame (every dim but the velocities), in order.
    nF : int
    s_pos : ndarray of int
        Position of each static dim among ``free``.
    fs_pos : ndarray of int
        Position of each ``free_static`` dim among ``free``.
    triples : ndarray of int (n_joints, 3)
        Pair indices (into ``static_idx``) of each exp-map joint.
    plain_pairs : ndarray of int
        Pair indices that are plain forward differences.
    op, op_last : sparse (D, 2 nF)
        Frame t's pose vector from [x_t, x_{t+1}] (t < T-1), and the last frame's from
        [x_{T-2}, x_{T-1}].
    """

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
        self.free_static, self.fs_pos = self._free_static(free_static, s, pos)
        self.triples, self.plain_pairs = self._exp_map_triples(exp_maps, s)
        self.op, self.op_last = self._operators(s, v)

    @staticmethod
    def _free_static(free_static, s, pos):
        fs = np.asarray(free_static, dtype=int).ravel()
        bad = [int(d) for d in fs if d not in set(s.tolist())]
        if bad:
            raise ValueError(f"free_static dims {bad} have no velocity partner in static_idx: "
                             f"nothing would constrain them after frame 0")
        return fs, np.array([pos[d] for d in fs], dtype=int)

    @staticmethod
    def _exp_map_triples(exp_maps, s):
        pair_of = {int(d): i for i, d in enumerate(s)}
        em = np.zeros((0, 3), dtype=int) if exp_maps is None else np.asarray(exp_maps, dtype=int)
        if em.size and (em.ndim != 2 or em.shape[1] != 3):
            raise ValueError(f"exp_maps must be an (n_joints, 3) array of static dims; got shape {em.shape}")
        em = em.reshape(-1, 3)
        bad = [int(d) for d in em.ravel() if int(d) not in pair_of]
        if bad:
            raise ValueError(f"exp_maps dims {bad} are not in static_idx: an exp map's velocity partner "
                             f"must hold its angular velocity")
        triples = np.array([[pair_of[int(d)] for d in row] for row in em], dtype=int).reshape(-1, 3)
        return triples, np.setdiff1d(np.arange(s.size), triples.ravel())

    def _operators(self, s, v):
        D, nF, dt = self.D, self.nF, self.dt
        E = sp.csr_matrix((np.ones(nF), (self.free, np.arange(nF))), shape=(D, nF))
        G = sp.csr_matrix((np.ones(s.size), (v, self.s_pos)), shape=(D, nF))
        # Frames t < T-1: v_t = (x_{t+1} - x_t)/dt.  Last frame: v = (x_{T-1} - x_{T-2})/dt.
        op = sp.hstack([E - G / dt, G / dt]).tocsr()          # on [x_t, x_{t+1}]
        op_last = sp.hstack([-G / dt, E + G / dt]).tocsr()    # on [x_{T-2}, x_{T-1}]
        return op, op_last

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
    windows = DifferenceWindows(X.shape[1], static_idx, velocity_idx, frame_time, ())
    return windows.expand(X[:, windows.free])
