"""Dynamic time warping and the DTW-aligned mean per-joint position error (DESIGN 5 (b)).

Neither numpy, scipy nor scikit-learn (the well-kept libraries in the environment) offer
DTW; the specialised packages (tslearn, dtaidistance, fastdtw) are not dependencies, and
the algorithm is short, so it is written here: the local cost matrix comes from
``scipy.spatial.distance.cdist``, the dynamic programme runs over anti-diagonals (each one
a vectorised step) and a backtrack recovers the path.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from sdtg.metrics.skate import HORIZONTAL_AXES, as_positions, metres_per_unit


def _as_sequence(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] == 0:
        raise ValueError(f"{name} must be a sequence of vectors, shape (T, F) with T >= 1; got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite values (first at frame {np.argwhere(~np.isfinite(a))[0, 0]})")
    return a


def band_mask(n: int, m: int, band: float | None) -> np.ndarray:
    """Sakoe-Chiba band of an (n, m) alignment: cells near the straight diagonal.

    Cell ``(i, j)`` is allowed when ``|i L / (n-1) - j L / (m-1)| <= band`` with
    ``L = min(n, m) - 1``: the distance from the diagonal joining ``(0, 0)`` and
    ``(n-1, m-1)``, measured in frames of the shorter sequence.  Any ``band >= 0.5``
    leaves a connected path; ``None`` allows every cell.
    """
    if band is None:
        return np.ones((n, m), dtype=bool)
    if not (np.isfinite(band) and band >= 0):
        raise ValueError(f"band must be None or a non-negative number of frames; got {band!r}")
    L = min(n, m) - 1
    u = np.arange(n) * (L / (n - 1) if n > 1 else 0.0)
    v = np.arange(m) * (L / (m - 1) if m > 1 else 0.0)
    return np.abs(u[:, None] - v[None, :]) <= band + 1e-9


def dtw_accumulate(cost: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Accumulated DTW cost ``D`` (n+1, m+1) of a local cost matrix (n, m).

    ``D[i+1, j+1] = cost[i, j] + min(D[i, j], D[i, j+1], D[i+1, j])`` with ``D[0, 0] = 0``
    and infinite borders; cells outside ``mask`` stay infinite.  Cells of one
    anti-diagonal ``i + j = k`` depend only on diagonals k-1 and k-2, so each diagonal is
    one vectorised update (n + m - 1 steps instead of n m).
    """
    n, m = cost.shape
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    c = cost if mask is None else np.where(mask, cost, np.inf)
    for k in range(n + m - 1):                # k = i + j over the (n, m) grid
        i = np.arange(max(0, k - m + 1), min(n - 1, k) + 1)
        j = k - i
        best = np.minimum(np.minimum(D[i, j], D[i, j + 1]), D[i + 1, j])
        D[i + 1, j + 1] = c[i, j] + best
    return D


def dtw_backtrack(D: np.ndarray) -> np.ndarray:
    """Warping path (K, 2) of index pairs from an accumulated cost of :func:`dtw_accumulate`.

    Ties prefer the diagonal step, then the step in the first sequence.
    """
    i, j = D.shape[0] - 1, D.shape[1] - 1
    path = [(i - 1, j - 1)]
    while (i, j) != (1, 1):
        # Predecessors in order of preference: diagonal, up (advance A only), left.
        steps = ((i - 1, j - 1), (i - 1, j), (i, j - 1))
        i, j = min(steps, key=lambda ij: D[ij])
        path.append((i - 1, j - 1))
    return np.array(path[::-1], dtype=int)


def dtw(A, B, metric: str = "euclidean", band: float | None = None):
    """Dynamic time warping of two sequences of vectors.

    Parameters
    ----------
    A : array_like, shape (T_a, F) or (T_a,)
    B : array_like, shape (T_b, F) or (T_b,)
    metric : str or callable
        Local distance, any ``scipy.spatial.distance.cdist`` metric (default Euclidean).
    band : float, optional
        Sakoe-Chiba band half-width in frames of the shorter sequence (:func:`band_mask`);
        None for no constraint.

    Returns
    -------
    cost : float
        Sum of local distances along the optimal path, in the unit of the inputs (for the
        Euclidean metric); steps are (1,0), (0,1) and (1,1), all weighted 1.
    path : ndarray of int, shape (K, 2)
        Matched index pairs ``(i, j)`` from ``(0, 0)`` to ``(T_a-1, T_b-1)``, both
        non-decreasing, each step advancing at least one of them by one.
    """
    a = _as_sequence(A, "A")
    b = _as_sequence(B, "B")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"A and B must have the same number of features; got {a.shape[1]} and {b.shape[1]}")
    cost = cdist(a, b, metric=metric)
    mask = band_mask(len(a), len(b), band) if band is not None else None
    D = dtw_accumulate(cost, mask)
    if not np.isfinite(D[-1, -1]):
        raise ValueError(f"band={band} leaves no warping path between {len(a)} and {len(b)} frames; widen it")
    return float(D[-1, -1]), dtw_backtrack(D)


def root_relative(positions, root_index: int = 0) -> np.ndarray:
    """Positions with the root's horizontal (X, Z) position removed in every frame.

    Heights are kept (the body's bob is part of its style); the walk's progress over the
    floor is not, so two walks compare by pose whatever their path.  Heading is *not*
    removed: compare motions that walk the same way.
    """
    p = np.array(positions, dtype=float)
    h = list(HORIZONTAL_AXES)
    p[:, :, h] -= p[:, root_index : root_index + 1, h]
    return p


def dtw_mpjpe(positions_a, positions_b, unit, root_index: int = 0, band: float | None = None,
              return_path: bool = False):
    """Mean per-joint position error (cm) of two motions after DTW alignment.

    Both motions are made root-relative horizontally (:func:`root_relative`), aligned by
    :func:`dtw` on their flattened poses (Euclidean distance between whole poses), then
    the error is the mean, over the matched frame pairs of the path and over joints, of
    the distance between corresponding joints.

    Parameters
    ----------
    positions_a, positions_b : array_like, shape (T_a, J, 3), (T_b, J, 3)
        World joint positions, in ``unit``, of the same skeleton (same joints, same order).
    unit : str
        Length unit of both.
    root_index : int
        The joint whose horizontal position is removed (the hips).
    band : float, optional
        Sakoe-Chiba band for :func:`dtw`.
    return_path : bool
        Also return the warping path.

    Returns
    -------
    float
        Mean per-joint position error in centimetres (and the path if asked).
    """
    a = as_positions(positions_a, "positions_a")
    b = as_positions(positions_b, "positions_b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"positions_a and positions_b must have the same joints; got {a.shape[1]} and {b.shape[1]}")
    if not -a.shape[1] <= root_index < a.shape[1]:
        raise ValueError(f"root_index {root_index} is not a joint index (J = {a.shape[1]})")
    to_cm = metres_per_unit(unit) * 100.0
    ra = root_relative(a, root_index) * to_cm
    rb = root_relative(b, root_index) * to_cm
    _, path = dtw(ra.reshape(len(ra), -1), rb.reshape(len(rb), -1), band=band)
    err = np.linalg.norm(ra[path[:, 0]] - rb[path[:, 1]], axis=-1).mean()
    return (float(err), path) if return_path else float(err)
