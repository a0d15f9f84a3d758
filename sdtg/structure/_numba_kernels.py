"""numba kernels of :mod:`sdtg.structure.kernels` (imported on first use; see there).

Each kernel has one explicit signature (:mod:`sdtg._jit`): importing this module compiles them
all once, or loads them from numba's on-disk cache.
"""
import time

_STARTED = time.perf_counter()   # numba's import and the compilation below: sdtg.compiled

import numba  # noqa: E402
import numpy as np  # noqa: E402

from sdtg._jit import b1, f8, i8, inp, out  # noqa: E402


def _jit(*signature):
    return numba.njit(signature, cache=True, fastmath=False, nogil=True)



@_jit(f8, f8)
def np_minimum(a, b):
    # np.minimum: NaN if either is NaN.
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b

@_jit(inp(f8, 1))
def argmin_first(x):
    # np.argmin: the first NaN if there is one, else the first minimum.
    best = 0
    for i in range(x.shape[0]):
        if x[i] != x[i]:
            return i
        if x[i] < x[best]:
            best = i
    return best

@_jit(inp(f8, 1))
def argmax_first(x):
    best = 0
    for i in range(x.shape[0]):
        if x[i] != x[i]:
            return i
        if x[i] > x[best]:
            best = i
    return best

@_jit(inp(f8, 2), inp(f8, 2), inp(f8, 2), inp(b1, 2), i8, i8, i8)
def edge_variance(S, var1, ratio, usable, a, b, A):
    if not usable[a, b]:
        return np.inf
    cov = S[b, A] - ratio[a, A] * S[a, b]
    return var1[a, A] - cov * cov / var1[a, b]

@_jit(inp(f8, 2), inp(f8, 2), inp(f8, 2), inp(b1, 2), i8, i8)
def greedy_scalar(S, var1, ratio, usable, b0, c0):
    """The attachment loop of DTGCovariance._greedy_scalar: triangles (V-2, 3), chosen (V-2,)."""
    V = S.shape[0]
    triangles = np.empty((V - 2, 3), dtype=np.int64)
    chosen = np.empty(V - 2)
    best_var = np.empty(V)
    for A in range(V):
        best_var[A] = edge_variance(S, var1, ratio, usable, b0, c0, A)
    best_step = np.full(V, -1, dtype=np.int64)
    placed = np.zeros(V)
    placed[b0] = np.inf
    placed[c0] = np.inf
    best_var[b0] = np.inf
    best_var[c0] = np.inf
    for step in range(V - 2):
        A = argmin_first(best_var)
        chosen[step] = best_var[A]
        k = best_step[A]
        if k < 0:
            b, c = b0, c0
        else:
            a, p, q = triangles[k, 0], triangles[k, 1], triangles[k, 2]
            if edge_variance(S, var1, ratio, usable, a, q, A) < \
                    edge_variance(S, var1, ratio, usable, a, p, A):
                b, c = a, q
            else:
                b, c = a, p
        triangles[step, 0], triangles[step, 1], triangles[step, 2] = A, b, c
        best_var[A] = np.inf
        placed[A] = np.inf
        if V - 3 - step == 0:
            break
        for F in range(V):
            vb = edge_variance(S, var1, ratio, usable, A, b, F)
            vc = edge_variance(S, var1, ratio, usable, A, c, F)
            v = np_minimum(vb, vc) + placed[F]
            if v < best_var[F]:
                best_step[F] = step
            best_var[F] = np_minimum(best_var[F], v)
    return triangles, chosen

@_jit(inp(f8, 2))
def prim_finite(weights):
    """maximum_spanning_tree's loop for finite weights: unsorted edges (V-1, 2)."""
    V = weights.shape[0]
    best = weights[0].copy()
    closed = np.zeros(V)
    best[0] = -np.inf
    closed[0] = -np.inf
    parent = np.zeros(V, dtype=np.int64)
    edges = np.empty((V - 1, 2), dtype=np.int64)
    for i in range(V - 1):
        v = argmax_first(best)
        edges[i, 0], edges[i, 1] = parent[v], v
        best[v] = -np.inf
        closed[v] = -np.inf
        for u in range(V):
            row = weights[v, u] + closed[u]
            if row > best[u]:
                best[u] = row
                parent[u] = v
    return edges

@_jit(inp(i8, 2), i8, i8)
def tree_bfs(edges, V, root):
    """scipy's breadth_first_order(directed) from ``root`` on the symmetrised ``edges`` with
    neighbours in ascending order: (order (V,), parent (V,), parent -1 for the root)."""
    E = edges.shape[0]
    degree = np.zeros(V + 1, dtype=np.int64)
    for e in range(E):
        degree[edges[e, 0] + 1] += 1
        degree[edges[e, 1] + 1] += 1
    start = degree                   # prefix sums in place (no np.cumsum: one less overload to compile)
    for u in range(V):
        start[u + 1] += start[u]
    fill = start[:V].copy()
    nbr = np.empty(2 * E, dtype=np.int64)
    for e in range(E):
        u, v = edges[e, 0], edges[e, 1]
        nbr[fill[u]] = v
        fill[u] += 1
        nbr[fill[v]] = u
        fill[v] += 1
    # each vertex's neighbours in ascending order by insertion sort: at most V - 1 of them
    # (microseconds at V ~ 120), while ndarray.sort would compile numba's quicksort (2.5 s of
    # CPU on a fresh cache, more than all the other kernels of this module together)
    for u in range(V):
        for i in range(start[u] + 1, start[u + 1]):
            v = nbr[i]
            k = i - 1
            while k >= start[u] and nbr[k] > v:
                nbr[k + 1] = nbr[k]
                k -= 1
            nbr[k + 1] = v
    parent = np.full(V, -1, dtype=np.int64)
    seen = np.zeros(V, dtype=np.bool_)
    order = np.empty(V, dtype=np.int64)
    order[0] = root
    seen[root] = True
    head, tail = 0, 1
    while head < tail:
        p = order[head]
        for i in range(start[p], start[p + 1]):
            c = nbr[i]
            if not seen[c]:
                seen[c] = True
                parent[c] = p
                order[tail] = c
                tail += 1
        head += 1
    return order[:tail], parent

@_jit(inp(f8, 2), inp(i8, 1), inp(i8, 1), inp(f8, 1), out(f8, 1))
def sparse_quadratic_t(Rt, rows, cols, vals, out):
    """out[t] = sum_e vals[e] Rt[rows[e], t] Rt[cols[e], t]: r^T K r over K's nonzeros.

    ``Rt`` is (D, T): the inner loop runs over contiguous frames (SIMD, no reduction).
    """
    T = Rt.shape[1]
    E = rows.shape[0]
    for t in range(T):
        out[t] = 0.0
    for e in range(E):
        a = Rt[rows[e]]
        b = Rt[cols[e]]
        v = vals[e]
        for t in range(T):
            out[t] += v * a[t] * b[t]
    return out



@_jit(inp(f8, 2), inp(i8, 1), inp(f8, 3), inp(f8, 2), out(f8, 2))
def diag_scatters(X, run_id, mu, w, out):
    """out[c, d] += sum_t w[t, c] (X[t, d] - mu[c, run_id[t], d])^2 over frames with w > 0.

    One pass over X for all components (the diagonal structure's M-step statistics).
    """
    T, D = X.shape
    C = w.shape[1]
    for t in range(T):
        k = run_id[t]
        for c in range(C):
            wt = w[t, c]
            if wt > 0.0:
                for d in range(D):
                    r = X[t, d] - mu[c, k, d]
                    out[c, d] += wt * (r * r)
    return out


@_jit(inp(f8, 2), inp(i8, 1), inp(f8, 3), inp(f8, 2), out(f8, 2))
def diag_quadratics(X, run_id, mu, prec, out):
    """out[t, c] = sum_d (X[t, d] - mu[c, run_id[t], d])^2 prec[c, d] (diagonal densities)."""
    T, D = X.shape
    C = prec.shape[0]
    for t in range(T):
        k = run_id[t]
        for c in range(C):
            s = 0.0
            for d in range(D):
                r = X[t, d] - mu[c, k, d]
                s += (r * r) * prec[c, d]
            out[t, c] = s
    return out


from sdtg.compiled import record_import  # noqa: E402

record_import(__name__, _STARTED)
