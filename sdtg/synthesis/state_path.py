"""Step 1 of synthesis: the state path (paper section II.D, DESIGN section 4).

The path maximises the product of transition probabilities -- a shortest path on
``-log a_ij`` -- from a start state to an end state, or is the best cycle from the start
state back to itself (a gait cycle): the paper's most probable one, the one of the best
mean log-probability per transition (the maximum cycle mean, Karp 1978), or that of the jump
chain (the transitions between distinct states, each row's self-loop removed).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import shortest_path

#: How a cycle is chosen: the paper's most probable one, the best mean log-probability per transition, or
#: the best mean of the jump chain's (self-loops removed, each row renormalised).
CYCLES = ("probable", "mean", "jump")


def best_path(transmat: np.ndarray, start: int, end: int | None = None, cycle: str = "probable") -> list[int]:
    """States of the most probable path from ``start`` to ``end`` (self-loops excluded).

    With ``end=None`` the path is a cycle from ``start`` back to itself; the returned list
    then starts at ``start`` and ends just before returning to it.  ``cycle`` says which:

    * ``"probable"`` (the paper, DESIGN section 4): the largest product of transition
      probabilities.  Every transition multiplies by a number < 1, so this favours short
      cycles: where a state can step back to its predecessor, a two-state back-and-forth
      (a shuffle) beats the whole gait cycle.  On the shared Bandai walks it skipped states
      in 17 of 45 fits (docs/mlpg.md).
    * ``"mean"``: the cycle of the largest *mean* log transition probability per transition
      (the maximum cycle mean, Karp 1978, exact in O(N^3)): the cycle the chain follows most
      readily per step, whatever its length.  It begins at ``start`` when ``start`` lies on
      it, else at its state nearest to ``start`` (least -log probability path).
    * ``"jump"``: the same maximum cycle mean on the jump chain, a_jk / (1 - a_jj) for k != j:
      the probability that state j, once it is left, is left for k.  A state's self-loop sets
      how long it is held, not where the walk goes next, but it scales every exit of the state
      by 1 - a_jj: ``"mean"`` then skips a state held long (its entry and exit both cheap only
      relative to a short-held neighbour), e.g. the landing state of a 16-state walk, whose
      8 -> 9 -> 10 (0.21, 0.09) lost to the 8 -> 10 shortcut (0.09) and left the foot to drop
      3 cm in a frame (docs/long_walks.md).  The jump chain's 0.62 and 0.50 beat its 0.25.

    Parameters
    ----------
    transmat : ndarray (N, N)
        Transition probabilities a_ij.
    start : int
        First state of the path.
    end : int, optional
        Last state; None: a cycle back to ``start``.
    cycle : {"probable", "mean", "jump"}
        Which cycle, without ``end``.

    Returns
    -------
    list of int

    Raises
    ------
    ValueError
        When ``end`` (or, for a cycle, ``start`` itself) cannot be reached, or ``cycle`` is
        not one of :data:`CYCLES`.
    """
    A = np.asarray(transmat, dtype=float)
    N = len(A)
    if cycle not in CYCLES:
        raise ValueError(f"cycle must be one of {CYCLES}; got {cycle!r}")
    for name, s in (("start", start), ("end", end)):
        if s is not None and not (0 <= s < N):
            raise ValueError(f"{name} state must be in 0..{N - 1}; got {s}")
    with np.errstate(divide="ignore"):
        cost = -np.log(A)
    np.fill_diagonal(cost, np.inf)
    dist, pred = shortest_path(_graph(cost), method="D", directed=True, return_predecessors=True)

    if end is not None:
        if start == end:
            return [start]
        if not np.isfinite(dist[start, end]):
            raise ValueError(f"end state {end} is unreachable from start state {start} "
                             "(no path of non-zero transition probabilities)")
        return _walk_predecessors(pred, start, end)
    # Best cycle: start -> k (shortest path) then k -> start (one transition).
    back = cost[:, start]
    total = dist[start] + back
    total[start] = np.inf
    if not np.isfinite(total).any():
        if np.isfinite(-np.log(A[start, start])) and A[start, start] > 0:
            return [start]
        raise ValueError(f"no cycle returns to start state {start}")
    k = int(np.argmin(total))
    probable = _walk_predecessors(pred, start, k)
    if cycle == "mean":
        return _mean_cycle(cost, dist[start], start, probable)
    if cycle == "jump":
        # the whole choice on the jump chain: its cycle, and the state it begins at when start is off it
        with np.errstate(divide="ignore"):
            jump_cost = -np.log(jump_chain(A))
        np.fill_diagonal(jump_cost, np.inf)
        jump_dist = shortest_path(_graph(jump_cost), method="D", directed=True)
        return _mean_cycle(jump_cost, jump_dist[start], start, probable)
    return probable


def _graph(cost: np.ndarray) -> sp.csr_matrix:
    """The finite costs as a sparse csgraph, each an edge even at cost 0 (a transition of probability 1).

    A dense csgraph reads values within 1e-8 of 0 as "no edge" (``np.ma.masked_values``), which
    dropped every certain transition -- the jump chain of a ring is all of them -- and a constant
    shift of the costs would change which paths are shortest; a sparse matrix's explicit zeros are edges.
    """
    rows, cols = np.nonzero(np.isfinite(cost))
    return sp.csr_matrix((np.maximum(cost[rows, cols], 0.0), (rows, cols)), shape=cost.shape)


def jump_chain(transmat: np.ndarray) -> np.ndarray:
    """The jump chain of a Markov chain: a_jk / (1 - a_jj) for k != j, 0 on the diagonal (a row of a
    state that is never left is 0): where the chain goes when it leaves each state."""
    A = np.asarray(transmat, dtype=float)
    leave = 1.0 - np.diag(A)
    with np.errstate(divide="ignore", invalid="ignore"):
        J = np.where(leave[:, None] > 0, A / np.where(leave > 0, leave, 1.0)[:, None], 0.0)
    np.fill_diagonal(J, 0.0)
    return J


def _walk_predecessors(pred: np.ndarray, a: int, b: int) -> list[int] | None:
    """The shortest path a -> b read backwards off csgraph's predecessor matrix (None: no path)."""
    path = [b]
    while path[-1] != a:
        p = pred[a, path[-1]]
        if p < 0:
            return None
        path.append(int(p))
    return path[::-1]


def _cycle_cost(cost: np.ndarray, states: list[int]) -> float:
    """Summed -log a_ij around the closed cycle ``states``."""
    return float(sum(cost[a, b] for a, b in zip(states, states[1:] + states[:1])))


def _mean_cycle(cost: np.ndarray, dist_from_start: np.ndarray, start: int, fallback: list[int]) -> list[int]:
    """The maximum mean cycle (least mean cost -log a_ij per transition; Karp 1978), begun at ``start``
    if it lies on it, else at its state nearest to ``start``; ``fallback`` when the chain has no cycle."""
    N = len(cost)
    D = np.full((N + 1, N), np.inf)        # D[k, v]: least cost of a k-step walk ending at v, from anywhere
    D[0] = 0.0
    P = np.zeros((N + 1, N), dtype=int)
    for k in range(1, N + 1):
        cand = D[k - 1][:, None] + cost
        P[k] = np.argmin(cand, axis=0)
        D[k] = cand[P[k], np.arange(N)]
    with np.errstate(invalid="ignore"):
        ratios = (D[N][None, :] - D[:N]) / (N - np.arange(N))[:, None]
    ratios = np.where(np.isfinite(D[:N]), ratios, -np.inf)
    worst = np.where(np.isfinite(D[N]), ratios.max(axis=0), np.inf)
    if not np.isfinite(worst).any():
        return fallback
    walk = [int(np.argmin(worst))]
    for k in range(N, 0, -1):              # the N-step walk to v: it must contain a cycle
        walk.append(int(P[k][walk[-1]]))
    walk = walk[::-1]
    best, best_mean, seen = None, np.inf, {}
    for i, v in enumerate(walk):           # every cycle on the walk; Karp's theorem: one has the mean
        if v in seen:
            c = walk[seen[v]:i]
            m = _cycle_cost(cost, c) / len(c)
            if m < best_mean:
                best, best_mean = c, m
        seen[v] = i
    first = start if start in best else min(best, key=lambda v: dist_from_start[v])
    k = best.index(first)
    return best[k:] + best[:k]
