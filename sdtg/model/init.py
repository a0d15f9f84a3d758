"""Initial hard labels of a StyleHMM fit: states and mixture components of every frame.

Three methods (:data:`INIT_METHODS`, ``StyleHMM(init=...)``), all on the *style residuals*
x - B Omega (B: one least-squares fit of all frames on Omega = [theta; 1]) in standardised
units, so that components are not split by style (a component that sees one style only has an
unidentified style slope):

- ``"kmeans"``: states by k-means (k-means++ seeding) over all frames, components by k-means
  within each state;
- ``"phase"``: states by the phase angle of each frame on the first two principal axes (a
  gait cycle is a loop there), cut into equal arcs; components are the sub-arcs of each arc;
- ``"uniform"``: each sequence cut into equal consecutive segments, components by k-means.
"""
from __future__ import annotations

import numpy as np

from sdtg.choices import INIT_METHODS  # noqa: F401  (defined there: checked without numpy)

#: Lloyd iterations of the k-means initialisation.
KMEANS_ITERATIONS = 25


def initial_labels(X, omega, lengths, n_states, n_mix, method, rng):
    """State and component label of every frame, each state with at least ``n_mix`` frames.

    Parameters
    ----------
    X : ndarray (T, D)
        All training frames, sequences concatenated.
    omega : ndarray (T, P+1)
        [theta_k; 1] of each frame's sequence.
    lengths : ndarray of int (K,)
        Sequence lengths (sum T).
    n_states, n_mix : int
    method : {"kmeans", "uniform", "phase"}
    rng : numpy Generator
        Draws the k-means seeds (``"kmeans"``, components of ``"uniform"``) or the start of the
        arcs (``"phase"``).

    Returns
    -------
    states : ndarray of int (T,)
    comps : ndarray of int (T,)
        Component within the frame's state; every (state, component) has a frame.

    Raises
    ------
    ValueError
        ``"uniform"`` on sequences too short to give every state ``n_mix`` frames.
    """
    N, M = int(n_states), int(n_mix)
    Xs = standardised_residuals(X, omega)
    if method == "kmeans":
        states = kmeans(Xs, N, rng, min_size=M)
    elif method == "phase":
        offset = rng.uniform()
        states = phase_states(Xs, N, min_size=M, offset=offset)
    else:
        states = np.concatenate([np.arange(T) * N // T for T in lengths])
        present = np.bincount(states, minlength=N)
        if (present < M).any():
            j = int(np.argmin(present))
            raise ValueError(f"init='uniform' gives state {j} only {present[j]} frame(s) "
                             f"(sequences too short for n_states={N}); it needs n_mix={M}")
    comps = np.zeros(len(X), dtype=int)
    if method == "phase":
        # components: the M sub-arcs of each state's arc, so they too start with every take
        arcs = phase_states(Xs, N * M, min_size=1, offset=offset * M)
    for j in range(N):
        idx = np.flatnonzero(states == j)
        if method == "phase":
            comps[idx] = subarcs(arcs[idx], M)
        else:
            comps[idx] = kmeans(Xs[idx], M, rng, min_size=1)
    return states, comps


def standardised_residuals(X, omega) -> np.ndarray:
    """Style residuals x - B Omega of one least-squares fit, per dimension in units of their spread."""
    # Cluster the style residuals, not the frames: the style's linear effect is W's job,
    # and clustering raw frames of differently styled sequences splits them by style,
    # leaving components that see one style only (their W is then not identified).
    B = np.linalg.lstsq(omega, X, rcond=None)[0]
    Xs = X - omega @ B
    # k-means distances in standardised units; a dimension whose residual spread is at
    # round-off level (a joint that never moves) is left out rather than blown up to O(1).
    scale = Xs.std(axis=0)
    moving = scale > 1e-9 * (np.abs(X).max(axis=0) + np.finfo(float).tiny)
    return np.where(moving, Xs / np.where(moving, scale, 1.0), 0.0)


def phase_states(Xs, n_states, min_size=1, offset=0.0) -> np.ndarray:
    """States from the phase angle of each frame on the first two principal axes of ``Xs``.

    A periodic motion (a gait cycle) traces a loop in its top principal plane; cutting the
    angle into ``n_states`` equal arcs gives every take's frames of one phase the same state,
    because the axes are those of all takes pooled.  ``offset`` (a fraction of one arc, the
    seed's choice) rotates where the arcs start; under-filled arcs then take their nearest frames.
    """
    centred = Xs - Xs.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    pc = centred @ vt[:2].T if vt.shape[0] >= 2 else np.column_stack([centred @ vt[0], np.zeros(len(Xs))])
    phase = np.mod(np.arctan2(pc[:, 1], pc[:, 0]), 2 * np.pi)
    shift = 2 * np.pi * float(offset) / n_states
    best = (np.mod(phase + shift, 2 * np.pi) * n_states / (2 * np.pi)).astype(int) % n_states
    best_min = np.bincount(best, minlength=n_states).min()
    if best_min < min_size:
        centre = np.array([np.angle(np.exp(1j * phase[best == j]).mean()) if np.any(best == j) else
                           2 * np.pi * (j + 0.5) / n_states for j in range(n_states)])
        dist = np.abs(np.angle(np.exp(1j * (phase[:, None] - centre[None]))))
        best = enforce_min_size(best, dist, n_states, min_size)
    return best


def subarcs(arcs: np.ndarray, n: int) -> np.ndarray:
    """Relabel the fine arcs that fall in one state as ``n`` components (0..n-1), in arc order;
    every component gets at least one frame."""
    present = np.unique(arcs)
    comp_of = {a: min(i * n // max(len(present), 1), n - 1) for i, a in enumerate(present)}
    comps = np.array([comp_of[a] for a in arcs], dtype=int)
    for c in range(n):          # a state spanning fewer fine arcs than components
        if not np.any(comps == c):
            biggest = np.argmax(np.bincount(comps, minlength=n))
            idx = np.flatnonzero(comps == biggest)
            comps[idx[len(idx) // 2:]] = c
    return comps


def kmeans(X, k, rng, min_size=1, n_iter=KMEANS_ITERATIONS) -> np.ndarray:
    """k-means labels (n,) with k-means++ seeding; every cluster keeps >= ``min_size`` points.

    Requires ``len(X) >= k * min_size``.  A cluster that falls short takes the points
    nearest its centre from clusters that can spare them (no empty clusters, no warnings).
    """
    n = len(X)
    if k == 1:
        return np.zeros(n, dtype=int)
    sq = (X * X).sum(axis=1)

    def sqdist(C):
        return np.maximum(sq[:, None] - 2.0 * X @ C.T + (C * C).sum(axis=1)[None, :], 0.0)

    centers = [X[rng.integers(n)]]
    d2 = sqdist(centers[0][None])[:, 0]
    for _ in range(1, k):
        total = d2.sum()
        i = rng.integers(n) if total <= 0 else rng.choice(n, p=d2 / total)
        centers.append(X[i])
        d2 = np.minimum(d2, sqdist(X[i][None])[:, 0])
    C = np.array(centers)
    labels = None
    for _ in range(n_iter):
        dist = sqdist(C)
        new = enforce_min_size(dist.argmin(axis=1), dist, k, min_size)
        if labels is not None and np.array_equal(new, labels):
            break
        labels = new
        onehot = np.zeros((n, k))
        onehot[np.arange(n), labels] = 1.0
        C = (onehot.T @ X) / onehot.sum(axis=0)[:, None]
    return labels


def enforce_min_size(labels, dist, k, min_size):
    """Give every cluster at least ``min_size`` members, in place on ``labels``.

    A short cluster c takes, one at a time, the point nearest to it (smallest ``dist[:, c]``)
    among the clusters that can spare one.

    Parameters
    ----------
    labels : ndarray of int (n,)
    dist : ndarray (n, k)
        Distance of every point to every cluster.
    k, min_size : int

    Returns
    -------
    labels : ndarray of int (n,)
    """
    counts = np.bincount(labels, minlength=k)
    for c in range(k):
        while counts[c] < min_size:
            spare = counts[labels] > min_size
            spare &= labels != c
            i = np.flatnonzero(spare)[np.argmin(dist[spare, c])]
            counts[labels[i]] -= 1
            labels[i] = c
            counts[c] += 1
    return labels
