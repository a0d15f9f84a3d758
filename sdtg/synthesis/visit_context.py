"""Which visit of a state a frame is in: the states before and after its run (issue 21, PCA-10).

A first-order HMM may use one state for two different parts of a gait cycle.  On the shared
Bandai walks a PCA-10 fit of sad_001/proud_002 (N = 8, seed 0) walks its training takes along
``... 3 4 5 4 5 6 ...``: state 4 holds the end of the left swing (ankle 20 cm up) on its first
visit and double support (13 cm) on its second, and the synthesis' most probable cycle
``3 4 5 6`` visits it once.  A side model averaged over every training frame of a state and
part of its hold (:class:`~sdtg.synthesis.phase_means.PhaseMeans`) then blends the two visits
into a half-lifted pose.  The run's neighbours tell the visits apart (``3 -> 4 -> 5`` against
``5 -> 4 -> 5``); :func:`run_contexts` gives each frame its run's predecessor and successor state,
``UNKNOWN`` where a sequence begins or ends.
"""
from __future__ import annotations

import numpy as np

#: The neighbour of a run at a sequence's start (no predecessor) or end (no successor).
UNKNOWN = -1


def run_contexts(states) -> np.ndarray:
    """(T, 3) of int: each frame's (state before its run, its state, state after its run).

    Parameters
    ----------
    states : array-like of int (T,)
        A state path (consecutive frames of one state are one run).

    Returns
    -------
    ndarray (T, 3)
        ``UNKNOWN`` for the first run's predecessor and the last run's successor.
    """
    q = np.asarray(states, dtype=int).ravel()
    if q.size == 0:
        return np.zeros((0, 3), dtype=int)
    starts = np.r_[0, np.flatnonzero(np.diff(q)) + 1]
    run_state = q[starts]
    before = np.r_[UNKNOWN, run_state[:-1]]
    after = np.r_[run_state[1:], UNKNOWN]
    run = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, q.size]))
    return np.column_stack([before[run], q, after[run]])


def context_lookup_keys(contexts: np.ndarray) -> np.ndarray:
    """(T, 3, 3): for each frame the contexts to look up, most specific first:
    (before, state, after), (before, state, UNKNOWN), (UNKNOWN, state, after).

    A side model learned per :func:`pooled_contexts` key answers the first of them it has seen
    often enough, else falls back on its state's own figure.
    """
    c = np.asarray(contexts, dtype=int)
    left = c.copy()
    left[:, 2] = UNKNOWN
    right = c.copy()
    right[:, 0] = UNKNOWN
    return np.stack([c, left, right], axis=1)


def pooled_contexts(contexts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every training frame under each context key it belongs to.

    A frame with both neighbours known counts under (before, state, after), (before, state, ?)
    and (?, state, after); with one neighbour unknown (a take's first or last run) only under the
    key that does not need it; with neither under none (its state's figure still has it).

    Parameters
    ----------
    contexts : ndarray (T, 3)
        :func:`run_contexts` of the training paths (concatenated).

    Returns
    -------
    frames : ndarray of int (n,)
        Index of the training frame of each membership.
    keys : ndarray of int (n, 3)
        Its key.
    """
    c = np.asarray(contexts, dtype=int)
    keys = context_lookup_keys(c)                                   # (T, 3, 3)
    known_before, known_after = c[:, 0] != UNKNOWN, c[:, 2] != UNKNOWN
    valid = np.column_stack([known_before & known_after, known_before, known_after])   # (T, 3)
    frames, which = np.nonzero(valid)
    return frames, keys[frames, which]


def context_lines(a: np.ndarray, z: np.ndarray, contexts: np.ndarray, bins: np.ndarray, n_bins: int):
    """Least-squares lines of ``a`` on ``z`` per context key (:func:`pooled_contexts`) and part of hold.

    Parameters
    ----------
    a, z : ndarray (T, d), (T, P + 1)
        Training samples and regressors (the last column 1).
    contexts : ndarray (T, 3)
        :func:`run_contexts` of each sample's take (computed per take, so a take's ends are unknown).
    bins : ndarray of int (T,)
        Each sample's part of its hold.
    n_bins : int

    Returns
    -------
    keys : ndarray of int (G, 3)
        The keys seen, sorted.
    coefficients : ndarray (G, n_bins, d, P + 1)
    counts : ndarray (G, n_bins)
        Samples behind each key's part.
    """
    from sdtg.synthesis.phase_statistics import group_regression

    frames, keys = pooled_contexts(contexts)
    B, d, P1 = int(n_bins), a.shape[1], z.shape[1]
    if frames.size == 0:
        return np.zeros((0, 3), dtype=int), np.zeros((0, B, d, P1)), np.zeros((0, B))
    unique, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.ravel()
    coef, _, counts = group_regression(a[frames], z[frames], group * B + bins[frames], len(unique) * B)
    return unique, coef.reshape(len(unique), B, d, P1), counts.reshape(len(unique), B)


def context_groups(keys: np.ndarray, counts: np.ndarray, min_frames: float, n_states: int, states,
                   bins) -> np.ndarray:
    """(T,) index into ``keys`` of each frame's most specific context (:func:`context_lookup_keys` of its
    run) seen in at least ``min_frames`` training samples of its part, -1 where none is.

    Parameters
    ----------
    keys : ndarray of int (G, 3)
        :func:`context_lines`' keys.
    counts : ndarray (G, B)
        Their samples per part.
    min_frames : float
    n_states : int
    states : array-like of int (T,)
        The path whose frames are looked up (its runs' neighbours are its contexts).
    bins : array-like of int (T,)
        Each frame's part of its hold.
    """
    q, b = np.asarray(states, dtype=int).ravel(), np.asarray(bins, dtype=int).ravel()
    keys = np.asarray(keys, dtype=int).reshape(-1, 3)
    if len(keys) == 0 or q.size == 0:
        return np.full(q.size, -1)
    N = int(n_states)

    def code(k):      # one integer per (before, state, after), UNKNOWN = -1 shifted to 0
        k = np.asarray(k, dtype=np.int64) + 1
        return (k[..., 0] * (N + 1) + k[..., 1]) * (N + 1) + k[..., 2]

    known = code(keys)
    order = np.argsort(known)
    wanted = code(context_lookup_keys(run_contexts(q)))                  # (T, 3), most specific first
    found = order[np.clip(np.searchsorted(known[order], wanted), 0, known.size - 1)]
    ok = (known[found] == wanted) & (np.asarray(counts)[found, b[:, None]] >= min_frames)
    first = np.argmax(ok, axis=1)
    return np.where(ok.any(axis=1), found[np.arange(q.size), first], -1)
