"""The states' accelerations: a delta-delta window as a side model of the ML trajectory (issue 21).

Parameter generation in speech synthesis observes static, delta *and delta-delta* windows
(Tokuda et al., "Speech parameter generation algorithms for HMM-based speech synthesis",
ICASSP 2000), so that the trajectory's curvature, not only its slope, follows the states.  With
the static and first-difference windows of the pose vector alone, a coarse HMM's ML trajectory
bends sharply where one state's velocity means give way to the next's: on the shared Bandai
walks, N = 4 states put the ankle's peak vertical acceleration at 2.7-3.8x the captures'.

:class:`StateAccelerations` adds the delta-delta window without touching the pose vector or the
model: per state and part of its hold (:func:`~sdtg.synthesis.contacts.hold_bins`, as
:class:`~sdtg.synthesis.contacts.StateContacts`), a diagonal Gaussian on the second difference
of every MLPG unknown (the static dims and the unpaired rates),

    a_t = (x_{t+1} - 2 x_t + x_{t-1}) / dt^2,          t = 1 .. T-2,

learned from the training takes along their Viterbi paths.  Its log-density joins the MLPG
objective as a second expert (a product of experts: the model's frames, and the states'
accelerations),

    L(x) = sum_t log N(y_t; mu_q(t)(theta), Sigma_q(t)) + sum_t log N(a_t; alpha_(q(t), b(t))(theta), S_(q(t), b(t))),

which is exactly quadratic in x: :meth:`StateAccelerations.prior` gives it to
:func:`~sdtg.synthesis.mlpg.mlpg_trajectory` as a :class:`~sdtg.synthesis.mlpg.penalties.Prior`.
A second difference couples frames t-1 .. t+1, so the normal equations' band grows from two
frames' unknowns to three.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from sdtg.synthesis.contacts import PHASE_BINS, hold_bins
from sdtg.synthesis.phase_statistics import lines_at, phase_regression

#: Fewest samples a (state, part of hold) needs for its own Gaussian; sparser ones take the state's.
MIN_SAMPLES = 5
#: Variance floor of an acceleration (feature unit per s^2, squared), as the structures' variance floor.
VARIANCE_FLOOR = 1e-6


def second_differences(x: np.ndarray, frame_time: float) -> np.ndarray:
    """(x_{t+1} - 2 x_t + x_{t-1}) / dt^2 for t = 1 .. T-2: (T-2, ...)."""
    x = np.asarray(x, dtype=float)
    return (x[2:] - 2.0 * x[1:-1] + x[:-2]) / frame_time ** 2


@dataclass
class StateAccelerations:
    """Diagonal Gaussians on the second differences of the MLPG unknowns, per state and part of hold.

    Attributes
    ----------
    coefficients : ndarray (N, B, d, P + 1)
        The mean acceleration of each unknown is ``coefficients @ [theta, 1]`` (units per s^2):
        linear in the style as the model's means, or constant (zero style columns).
    variances : ndarray (N, B, d)
        Its variance.
    dims : ndarray of int (d,)
        The feature dims the unknowns are (every dim of the pose vector but the velocities).
    frame_time : float
        Seconds per frame of the sequences it was learned on (synthesis must use the same).
    counts : ndarray (N, B)
        Training samples behind each Gaussian before any fall-back (0: never visited).
    min_part_frames : float
        The least frames per part of a hold (:func:`hold_bins`), in learning and in :meth:`prior`
        alike; 0: always B parts.
    """

    coefficients: np.ndarray
    variances: np.ndarray
    dims: np.ndarray
    frame_time: float
    counts: np.ndarray
    min_part_frames: float = 0.0

    def __post_init__(self):
        self.coefficients = np.asarray(self.coefficients, dtype=float)
        self.variances = np.asarray(self.variances, dtype=float)
        self.dims = np.asarray(self.dims, dtype=int).ravel()
        self.counts = np.asarray(self.counts, dtype=float)
        N, B, d, _ = self.coefficients.shape
        if self.variances.shape != (N, B, d) or self.dims.shape != (d,) or self.counts.shape != (N, B):
            raise ValueError(f"StateAccelerations: coefficients {self.coefficients.shape} need variances "
                             f"{(N, B, d)}, dims ({d},) and counts {(N, B)}; got {self.variances.shape}, "
                             f"{self.dims.shape}, {self.counts.shape}")
        if not (np.all(np.isfinite(self.variances)) and self.variances.min(initial=1.0) > 0):
            raise ValueError("StateAccelerations: variances must be finite and > 0")
        if not (np.isfinite(self.frame_time) and self.frame_time > 0):
            raise ValueError(f"frame_time must be a positive number of seconds; got {self.frame_time!r}")

    @property
    def n_bins(self) -> int:
        """B, the parts of each state's hold with their own Gaussians."""
        return self.coefficients.shape[1]

    @classmethod
    def learn(cls, model, encoder, sequences, styles, *, phase_bins: int = PHASE_BINS,
              style_dependent: bool = False, variance_floor: float = VARIANCE_FLOOR,
              min_samples: int = MIN_SAMPLES, min_part_frames: float = 0.0) -> "StateAccelerations":
        """Learn them from training sequences along their Viterbi paths.

        Parameters
        ----------
        model : StyleHMM
            Fitted on ``sequences`` with ``styles``.
        encoder : PoseEncoder
            Fitted: its velocity pairs say which dims are the unknowns, its frame time the dt.
        sequences : list of ndarray (T_k, D)
            The training pose vectors (``encoder.transform`` of the takes).
        styles : array-like (K, P) or (K,)
        phase_bins : int
            Parts of each state's hold with their own Gaussian (:func:`hold_bins`); 1: per state.
        style_dependent : bool
            Mean accelerations linear in the style (as the model's means) instead of constant.
        variance_floor : float
            Least variance of an acceleration (feature unit per s^2, squared).
        min_samples : int
            A part of a hold with fewer samples takes its state's Gaussian (a state with fewer,
            the pooled one of all states).
        min_part_frames : float
            The least frames per part of a hold (:func:`hold_bins`); 0: B parts on every hold.

        Returns
        -------
        StateAccelerations
        """
        sequences = list(sequences)
        S = np.asarray(styles, dtype=float).reshape(len(sequences), -1)
        paths = [np.asarray(model.predict(x, s)) for x, s in zip(sequences, S)]
        _, velocity_idx = encoder.velocity_pairs()
        dims = np.setdiff1d(np.arange(sequences[0].shape[1]), np.asarray(velocity_idx, dtype=int))
        return cls.from_paths(paths, sequences, S, dims, float(encoder.frame_time_), model.n_states,
                              phase_bins=phase_bins, style_dependent=style_dependent,
                              variance_floor=variance_floor, min_samples=min_samples,
                              min_part_frames=min_part_frames)

    @classmethod
    def from_paths(cls, paths, sequences, styles, dims, frame_time: float, n_states: int, *,
                   phase_bins: int = PHASE_BINS, style_dependent: bool = False,
                   variance_floor: float = VARIANCE_FLOOR, min_samples: int = MIN_SAMPLES,
                   min_part_frames: float = 0.0) -> "StateAccelerations":
        """Learn them from given state paths (one per sequence); :meth:`learn`'s parameters.

        Frame t's second difference (t = 1 .. T-2) belongs to its state ``paths[k][t]`` and its part
        of that state's hold.  Sequences shorter than 3 frames contribute nothing.
        """
        if isinstance(phase_bins, bool) or int(phase_bins) != phase_bins or phase_bins < 1:
            raise ValueError(f"phase_bins must be an integer >= 1; got {phase_bins!r}")
        if not (np.isfinite(variance_floor) and variance_floor > 0):
            raise ValueError(f"variance_floor must be > 0; got {variance_floor!r}")
        B, dims = int(phase_bins), np.asarray(dims, dtype=int)
        S = np.asarray(styles, dtype=float).reshape(len(sequences), -1)
        acc, z, groups = [], [], []
        for q, x, s in zip(paths, sequences, S):
            q = np.asarray(q, dtype=int)
            if len(x) != len(q):
                raise ValueError(f"a path has {len(q)} frames, its sequence {len(x)}")
            if len(x) < 3:
                continue
            acc.append(second_differences(x[:, dims], frame_time))
            groups.append((q * B + hold_bins(q, B, min_part_frames))[1:-1])
            z.append(np.broadcast_to(np.append(s if style_dependent else 0.0 * s, 1.0), (len(x) - 2, S.shape[1] + 1)))
        if not acc:
            raise ValueError("no sequence has 3 frames: a second difference needs them")
        a, z, g = np.concatenate(acc), np.concatenate(z), np.concatenate(groups)
        coef, var, counts = phase_regression(a, z, g // B, g % B, n_states, B, min_samples)
        return cls(coef, np.maximum(var, variance_floor), dims, float(frame_time), counts, float(min_part_frames))

    def means(self, theta) -> np.ndarray:
        """(N, B, d): the mean accelerations at style ``theta`` (P,)."""
        return lines_at(self.coefficients, theta)

    def prior(self, states, theta) -> "AccelerationPrior":
        """The term of the MLPG objective along a frame-level state sequence at style ``theta`` (P,), or at
        each frame's own style ``theta`` (T, P) (a style that changes along the walk)."""
        q = np.asarray(states, dtype=int).ravel()
        N = self.coefficients.shape[0]
        if q.size < 3 or q.min() < 0 or q.max() >= N:
            raise ValueError(f"states must be at least 3 frames of states 0..{N - 1}; got {q.size} frames, "
                             f"values {q.min() if q.size else None}..{q.max() if q.size else None}")
        b = hold_bins(q, self.n_bins, self.min_part_frames)
        th = np.asarray(theta, dtype=float)
        if th.ndim == 2:
            P1 = self.coefficients.shape[-1]
            if th.shape != (q.size, P1 - 1):
                raise ValueError(f"a per-frame theta must be (T, P) = ({q.size}, {P1 - 1}); got {th.shape}")
            omega = np.column_stack([th, np.ones(q.size)])
            mean = np.einsum("tdp,tp->td", self.coefficients[q, b], omega)[1:-1]
        else:
            mean = self.means(theta)[q, b][1:-1]
        precision = 1.0 / self.variances[q, b][1:-1]
        return AccelerationPrior(mean, precision, self.dims, self.frame_time)

    def to_dict(self) -> dict:
        """JSON-ready form (nested lists)."""
        return {"dims": self.dims.tolist(), "frame_time": self.frame_time, "counts": self.counts.tolist(),
                "coefficients": self.coefficients.tolist(), "variances": self.variances.tolist(),
                "min_part_frames": self.min_part_frames}


class AccelerationPrior:
    """sum_t log N(a_t; mean_t, diag 1 / precision_t) over t = 1 .. T-2, as an MLPG prior.

    Parameters
    ----------
    mean, precision : ndarray (T - 2, d)
        Per frame t = 1 .. T-2 and unknown.
    dims : ndarray of int (d,)
        The feature dims of the unknowns; must be MLPG's unknowns, in its order.
    frame_time : float
    """

    #: A second difference couples frames t-1, t and t+1: two frames apart.
    reach = 2

    def __init__(self, mean, precision, dims, frame_time):
        self.mean, self.precision = np.asarray(mean, dtype=float), np.asarray(precision, dtype=float)
        self.dims, self.frame_time = np.asarray(dims, dtype=int), float(frame_time)

    def _operator(self, T: int) -> sp.csr_matrix:
        """(T-2) d x T d: the second differences over dt^2 of the row-major unknowns."""
        d = self.dims.size
        rows = np.arange((T - 2) * d)
        t, k = np.divmod(rows, d)
        cols = np.concatenate([t * d + k, (t + 1) * d + k, (t + 2) * d + k])
        vals = np.repeat(np.array([1.0, -2.0, 1.0]) / self.frame_time ** 2, rows.size)
        return sp.csr_matrix((vals, (np.tile(rows, 3), cols)), shape=((T - 2) * d, T * d))

    def normal_equations(self, T: int, free) -> tuple[sp.csc_matrix, np.ndarray]:
        """(H, g) of the term's negative log-density 0.5 x' H x - g' x + const in x = Y[:, free]."""
        free = np.asarray(free, dtype=int)
        if not np.array_equal(free, self.dims):
            raise ValueError(f"the acceleration prior is on dims {self.dims.tolist()[:8]}... ({self.dims.size}); "
                             f"the trajectory's unknowns are {free.tolist()[:8]}... ({free.size}): learn it with "
                             "the encoder whose velocity pairs the trajectory uses")
        if T != len(self.mean) + 2:
            raise ValueError(f"the prior was made for {len(self.mean) + 2} frames; the trajectory has {T}")
        Dd = self._operator(T)
        w = self.precision.ravel()
        H = (Dd.T @ sp.diags(w) @ Dd).tocsc()
        return H, Dd.T @ (w * self.mean.ravel())

    def log_density(self, Y) -> float:
        """sum_t -0.5 (a_t - mean_t)' diag(precision_t) (a_t - mean_t) at pose vectors ``Y`` (T, D)."""
        a = second_differences(np.asarray(Y, dtype=float)[:, self.dims], self.frame_time)
        return float(-0.5 * np.sum(self.precision * (a - self.mean) ** 2))
