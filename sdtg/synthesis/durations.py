"""How long each state on the path is held, and the frame-level state sequence it makes.

A state is held for its expected duration ``1 / (1 - a_jj)`` frames, for the mean duration
seen in training (Viterbi segments), or for a duration drawn from its geometric law
(DESIGN section 4); :func:`state_sequence` expands the path and its holds to frames.
"""
from __future__ import annotations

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
