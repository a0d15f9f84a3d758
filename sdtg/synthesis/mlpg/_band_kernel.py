"""numba kernel of :func:`sdtg.synthesis.mlpg.normal_equations.assemble_relinearised` (imported on first use).

Frame by frame: the exp-map joints' Jacobians applied to the frame's precision blocks (3 x 3 products
on adjacent column triples), the frame's block W_t' P_t W_t formed and added straight into LAPACK's
lower banded storage in the unknowns' own order.  The numpy formulation of the same sums took some
twenty passes over (T, n_free, n_free) arrays and several times the time (benchmarks/bench_mlpg.py).
"""
import time

_STARTED = time.perf_counter()   # numba's import and the compilation below: sdtg.compiled

import numba  # noqa: E402
import numpy as np  # noqa: E402

from sdtg._jit import f8, i8, inp, out  # noqa: E402


# one explicit signature (sdtg._jit): compiled, or loaded from numba's cache, on import
@numba.njit((inp(f8, 3), inp(f8, 3), inp(f8, 3), inp(f8, 2), inp(f8, 2), inp(f8, 4), inp(i8, 1), i8, f8,
             out(f8, 2), out(f8, 1)), cache=True, fastmath=False, nogil=True)
def relinearised_band_into(free_free, free_vel, vel_vel, k_free, k_vel, jac, unknowns, n_triples, dt, ab, b):
    """Add every frame's W_t' P_t W_t into ``ab`` (u + 1, T nF) and W_t' P_t mu_t into ``b`` (T nF,).

    The blocks are in :class:`~sdtg.synthesis.mlpg.normal_equations.FramePrecisions`' order (pairs'
    static unknowns with the exp-map triples first, then the unpaired unknowns; velocities as their
    pairs); ``unknowns[a]`` is unknown a's position in its frame; ``jac`` (T-1, nJ, 3, 3).
    """
    T, nF = free_free.shape[0], free_free.shape[1]
    nV = vel_vel.shape[1]
    X = np.empty((nF, nV))          # P_FV G / dt
    M = np.empty((nV, nV))          # P_VV G
    Z = np.empty((nV, nV))          # G' P_VV G / dt^2
    Lk = np.empty(nV)               # G' P_V mu / dt
    for t in range(T):
        tp = min(t, T - 2)
        for f in range(nF):
            for i in range(nV):
                if i < n_triples:
                    j, c = i // 3, i % 3
                    v = free_vel[t, f, 3 * j] * jac[tp, j, 0, c]
                    v += free_vel[t, f, 3 * j + 1] * jac[tp, j, 1, c]
                    v += free_vel[t, f, 3 * j + 2] * jac[tp, j, 2, c]
                    X[f, i] = v / dt
                else:
                    X[f, i] = free_vel[t, f, i] / dt
        for r in range(nV):
            for i in range(nV):
                if i < n_triples:
                    j, c = i // 3, i % 3
                    v = vel_vel[t, r, 3 * j] * jac[tp, j, 0, c]
                    v += vel_vel[t, r, 3 * j + 1] * jac[tp, j, 1, c]
                    v += vel_vel[t, r, 3 * j + 2] * jac[tp, j, 2, c]
                    M[r, i] = v
                else:
                    M[r, i] = vel_vel[t, r, i]
        for r in range(nV):
            if r < n_triples:
                j, c = r // 3, r % 3
                for i in range(nV):
                    v = jac[tp, j, 0, c] * M[3 * j, i]
                    v += jac[tp, j, 1, c] * M[3 * j + 1, i]
                    v += jac[tp, j, 2, c] * M[3 * j + 2, i]
                    Z[r, i] = v / (dt * dt)
                v = jac[tp, j, 0, c] * k_vel[t, 3 * j]
                v += jac[tp, j, 1, c] * k_vel[t, 3 * j + 1]
                v += jac[tp, j, 2, c] * k_vel[t, 3 * j + 2]
                Lk[r] = v / dt
            else:
                for i in range(nV):
                    Z[r, i] = M[r, i] / (dt * dt)
                Lk[r] = k_vel[t, r] / dt
        # Frame t < T-1 on (x_t, x_(t+1)), f = x_t:  [[P_FF - X - X' + Z, X - Z], [X' - Z, Z]];
        # the last frame on (x_(T-2), x_(T-1)), f = x_(T-1):  [[Z, -X' - Z], [-X - Z, P_FF + X + X' + Z]].
        last = t == T - 1
        p = tp * nF                  # first unknown of the pair's first frame
        sign = 1.0 if last else -1.0
        for a in range(nF):
            ra = unknowns[a]
            for c in range(nF):
                rc = unknowns[c]
                x_ac = X[a, c] if c < nV else 0.0
                x_ca = X[c, a] if a < nV else 0.0
                z = Z[a, c] if (a < nV and c < nV) else 0.0
                own = free_free[t, a, c] + sign * (x_ac + x_ca) + z       # the block of f's frame
                if ra >= rc:
                    if last:
                        ab[ra - rc, p + rc] += z                           # x_(T-2): Z
                        ab[ra - rc, p + nF + rc] += own                    # x_(T-1)
                    else:
                        ab[ra - rc, p + rc] += own                         # x_t
                        ab[ra - rc, p + nF + rc] += z                      # x_(t+1): Z
                # row a of x_(t'+1), column c of x_t': X' - Z, or -X - Z for the last frame
                low = (-x_ac if last else x_ca) - z
                ab[nF + ra - rc, p + rc] += low
        for a in range(nF):
            lk = Lk[a] if a < nV else 0.0
            if last:
                b[p + unknowns[a]] -= lk
                b[p + nF + unknowns[a]] += k_free[t, a] + lk
            else:
                b[p + unknowns[a]] += k_free[t, a] - lk
                b[p + nF + unknowns[a]] += lk


from sdtg.compiled import record_import  # noqa: E402

record_import(__name__, _STARTED)
