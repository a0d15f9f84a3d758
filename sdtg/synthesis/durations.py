"""How long each state on the path is held, and the frame-level state sequence it makes.

A state is held for its expected duration ``1 / (1 - a_jj)`` frames, for the mean duration
seen in training (Viterbi segments), or for a duration drawn from its geometric law
(DESIGN section 4); :class:`StateDurations` holds each state for the mean length of the
training paths' frames in it per pass through it, pooled or as a line in the style (a style that
lingers in its landing state lingers there in the synthesis too; :func:`pass_holds`); :func:`state_sequence`
expands the path and its holds to frames.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def expected_durations(transmat: np.ndarray, frame_cap: float = 1e4) -> np.ndarray:
    """Expected frames spent in each state per visit, 1 / (1 - a_jj) (geometric duration).

    Parameters
    ----------
    transmat : ndarray (N, N)
    frame_cap : float
        Upper bound on a duration (a state with a_jj = 1 would never leave).

    Returns
    -------
    ndarray (N,)
    """
    a = np.clip(np.diag(np.asarray(transmat, dtype=float)), 0.0, 1.0)
    with np.errstate(divide="ignore"):
        d = 1.0 / (1.0 - a)
    return np.minimum(d, frame_cap)


def viterbi_durations(model, sequences, styles) -> np.ndarray:
    """Mean length (frames) of each state's runs in the Viterbi paths of the training data.

    States never visited get their expected duration from the self-transition.

    Parameters
    ----------
    model : StyleHMM
        Fitted.
    sequences : list of ndarray (T_i, D)
    styles : array-like (n_sequences, P)

    Returns
    -------
    ndarray (N,)
    """
    styles = np.asarray(styles, dtype=float).reshape(len(sequences), -1)
    runs: list[list[int]] = [[] for _ in range(model.n_states)]
    for X, th in zip(sequences, styles):
        path = np.asarray(model.predict(X, th))
        change = np.flatnonzero(np.diff(path)) + 1
        bounds = np.concatenate([[0], change, [len(path)]])
        for a, b in zip(bounds[:-1], bounds[1:]):
            runs[path[a]].append(b - a)
    fallback = expected_durations(model.transmat_)
    return np.array([np.mean(r) if r else fallback[j] for j, r in enumerate(runs)])


def sample_durations(transmat, path, rng=None, max_frames: int = 10_000) -> np.ndarray:
    """Random holds for the states of ``path``: geometric with stay probability a_jj.

    P(d) = a_jj^(d-1) (1 - a_jj), d >= 1 (the HMM's own duration law), capped at
    ``max_frames`` (a state with a_jj = 1 would otherwise never leave).

    Parameters
    ----------
    transmat : ndarray (N, N)
    path : sequence of int
    rng : int, Generator or None
        Seed or generator (``numpy.random.default_rng``).
    max_frames : int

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


def pass_runs(states) -> tuple[np.ndarray, np.ndarray]:
    """The whole passes of a state sequence: each pass's state and length (frames).

    A pass is a run (consecutive frames of one state) with a run of another state before it and
    one of a third state after it (:func:`~sdtg.synthesis.contacts.passing_frames`): the first and
    last run are cut by the sequence's ends and a return j, k, j is a Viterbi path falling back
    for a few frames, so neither is how long the gait holds the state.  In a two-state sequence
    every inner run counts.

    Parameters
    ----------
    states : array-like of int (T,)

    Returns
    -------
    labels : ndarray of int (R,)
    lengths : ndarray of int (R,)
    """
    q = np.asarray(states).ravel()
    if q.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    starts = np.r_[0, np.flatnonzero(np.diff(q)) + 1]
    lengths = np.diff(np.r_[starts, q.size])
    labels = q[starts]
    ok = np.zeros(starts.size, dtype=bool)
    if starts.size >= 3:
        ok[1:-1] = (labels[:-2] != labels[2:]) | (np.unique(labels).size <= 2)
    return labels[ok].astype(int), lengths[ok].astype(int)


def pass_holds(states, n_states: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames a sequence spends in each state per pass through it, and its passes.

    The frames of every run of state j but the sequence's first and last (cut by its ends) over
    j's whole passes (:func:`pass_runs`).  A Viterbi path that shuffles at a state boundary
    (2 3 2 3) makes one pass through each state plus returns; the synthesis visits each state
    once per cycle, so the returns' frames belong to its hold: without them the holds of a
    shuffling take sum to less than its gait cycle (sad_001, DTG N = 4: 44 frames a cycle from
    the passes alone, 56 with the returns, the take's cycle 55).

    Parameters
    ----------
    states : array-like of int (T,)
    n_states : int

    Returns
    -------
    holds : ndarray (N,)
        Frames per pass (0 where the sequence never passes through the state).
    passes : ndarray of int (N,)
    """
    q = np.asarray(states).ravel()
    starts = np.r_[0, np.flatnonzero(np.diff(q)) + 1] if q.size else np.zeros(0, dtype=int)
    lengths = np.diff(np.r_[starts, q.size])
    inner = np.bincount(q[starts][1:-1], weights=lengths[1:-1], minlength=n_states)
    passes = np.bincount(pass_runs(q)[0], minlength=n_states)
    return np.where(passes > 0, inner / np.maximum(passes, 1), 0.0), passes


@dataclass(frozen=True)
class StateDurations:
    """Each state's hold (frames) as a line in the style: ``d_j(theta) = c_j + s_j . theta``.

    Learned (:meth:`learn`) from the training takes' Viterbi paths: each take's frames in the state
    per pass through it (:func:`pass_holds`: the take-end runs left out, the returns of a shuffle
    kept), fitted against the takes' styles by least squares weighted by the takes' passes, so with
    two styles the line goes through the two takes' holds; pooled (``by_style=False``), the slopes
    are zero and ``c_j`` is all takes' frames over all their passes.  A state no take passes through
    keeps its expected hold ``1 / (1 - a_jj)``.  :meth:`at` clips the line to
    ``[min_frames, max_frames]``.

    Why: ``1 / (1 - a_jj)`` is one hold for every style, and shorter than the Viterbi paths' (the
    DTG N = 4 fit of sad_001/proud_002 cycles in 45 frames where both takes cycle in 55-56), so the
    synthesis' swings are pressed into less time than the captures' (an acceleration grows as
    1 / time squared).

    Attributes
    ----------
    intercepts : ndarray (N,)
    slopes : ndarray (N, P)
    n_passes : ndarray of int (N,)
        Passes each state's line was fitted on (0: the expected hold).
    min_frames, max_frames : float
        Bounds of a hold (a line may go negative outside the training styles; a state with
        ``a_jj = 1`` would never leave).
    """

    intercepts: np.ndarray
    slopes: np.ndarray
    n_passes: np.ndarray
    min_frames: float = 1.0
    max_frames: float = np.inf

    @classmethod
    def learn(cls, model, sequences, styles, *, by_style: bool = True, min_frames: float = 1.0,
              max_frames: float = np.inf) -> "StateDurations":
        """Lines (or pooled holds) of the training takes' Viterbi paths.

        Parameters
        ----------
        model : StyleHMM
            Fitted (``predict(X, style)``, ``transmat_``, ``n_states``).
        sequences : list of ndarray (T_i, D)
            The training takes' features.
        styles : array-like (n_sequences, P)
        by_style : bool
            Lines in the style (True) or one pooled hold per state (False).
        min_frames, max_frames : float
            See the class.

        Returns
        -------
        StateDurations
        """
        styles = np.asarray(styles, dtype=float).reshape(len(sequences), -1)
        paths = [np.asarray(model.predict(X, th)) for X, th in zip(sequences, styles)]
        return cls.from_paths(paths, styles, model.transmat_, by_style=by_style, min_frames=min_frames,
                              max_frames=max_frames)

    @classmethod
    def from_paths(cls, paths, styles, transmat, *, by_style: bool = True, min_frames: float = 1.0,
                   max_frames: float = np.inf) -> "StateDurations":
        """:meth:`learn` on given state paths (one per take, with its style)."""
        A = np.asarray(transmat, dtype=float)
        N = A.shape[0]
        styles = np.asarray(styles, dtype=float).reshape(len(paths), -1)
        P = styles.shape[1]
        per_take = [pass_holds(q, N) for q in paths]
        y = np.array([h for h, _ in per_take]).reshape(len(paths), N)                  # (K, N) holds
        w = np.array([n for _, n in per_take], dtype=float).reshape(len(paths), N)     # (K, N) passes
        count = w.sum(axis=0)
        safe = np.maximum(count, 1.0)
        mean_y = (w * y).sum(axis=0) / safe                                               # (N,)
        mean_th = w.T @ styles / safe[:, None]                                            # (N, P)
        slopes = np.zeros((N, P))
        if by_style and len(paths):
            # per state, weighted least squares on the centred styles; the pseudo-inverse gives no slope
            # along a style direction its takes do not vary in (one style only: the pooled hold)
            dth = styles[:, None, :] - mean_th[None]                                      # (K, N, P)
            S = np.einsum("kn,knp,knq->npq", w, dth, dth)
            b = np.einsum("kn,knp,kn->np", w, dth, y - mean_y)
            slopes = np.einsum("npq,nq->np", np.linalg.pinv(S, rcond=1e-10, hermitian=True), b)
        intercepts = mean_y - np.einsum("np,np->n", slopes, mean_th)
        unseen = count == 0
        intercepts = np.where(unseen, expected_durations(A), intercepts)
        slopes[unseen] = 0.0
        return cls(intercepts, slopes, count.astype(int), float(min_frames), float(max_frames))

    @property
    def n_states(self) -> int:
        return self.intercepts.size

    def at(self, style) -> np.ndarray:
        """Holds at ``style``: (P,) -> (N,); (K, P) -> (K, N) (one row per style, e.g. per visit)."""
        th = np.asarray(style, dtype=float)
        P = self.slopes.shape[1]
        rows = th.reshape(1, -1) if th.ndim <= 1 else th
        if rows.ndim != 2 or rows.shape[1] != P:
            raise ValueError(f"style must have {P} value(s) per row; got shape {th.shape}")
        d = np.clip(self.intercepts + rows @ self.slopes.T, self.min_frames, self.max_frames)
        return d[0] if th.ndim <= 1 else d

    def along(self, path, visit_styles) -> np.ndarray:
        """Hold of each path entry at its own style: ``path`` (K,), ``visit_styles`` (K, P) -> (K,)."""
        path = np.asarray(path, dtype=int).ravel()
        return self.at(np.asarray(visit_styles, dtype=float).reshape(path.size, -1))[np.arange(path.size), path]

    def capped(self, max_frames: float) -> "StateDurations":
        """The same lines with holds capped at ``max_frames``."""
        return StateDurations(self.intercepts, self.slopes, self.n_passes, self.min_frames,
                              min(self.max_frames, float(max_frames)))

    def to_dict(self) -> dict:
        return {"intercepts": self.intercepts.tolist(), "slopes": self.slopes.tolist(),
                "n_passes": self.n_passes.tolist(), "min_frames": self.min_frames,
                "max_frames": None if not np.isfinite(self.max_frames) else self.max_frames}
