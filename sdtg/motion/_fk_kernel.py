"""numba kernel of :func:`sdtg.motion.motion.forward_kinematics` (imported on first use; see there).

The same floating-point operations in the same order as the numpy block code it replaced
(kept in the tests as the reference it must equal bit for bit): no fastmath, so no
reassociation or fused multiply-add.
"""
import time

_STARTED = time.perf_counter()   # numba's import and the compilation below: sdtg.compiled

import numba  # noqa: E402
import numpy as np  # noqa: E402

from sdtg._jit import b1, f8, i8, inp, out  # noqa: E402


# one explicit signature (sdtg._jit): compiled, or loaded from numba's cache, on import
@numba.njit((inp(i8, 1), inp(b1, 1), inp(f8, 3), inp(f8, 3), inp(i8, 1), out(f8, 3), out(f8, 4)),
            cache=True, fastmath=False, nogil=True)
def forward_kinematics_into(parents, need, rotations, translations, wanted, positions, world):
    """Positions (T, J, 3) and world rotations of ``wanted`` (T, W, 3, 3) into the given arrays.

    Returns -1, or the (frame, joint) index ``t * J + j`` of the first zero quaternion whose
    rotation is needed.
    """
    T, J = rotations.shape[0], rotations.shape[1]
    R = np.empty((J, 3, 3))
    L = np.empty((3, 3))
    for t in range(T):
        for j in range(J):
            if not need[j]:
                continue
            x, y, z, w = rotations[t, j, 0], rotations[t, j, 1], rotations[t, j, 2], rotations[t, j, 3]
            s = x * x
            s += y * y
            s += z * z
            s += w * w
            if s == 0:
                return t * J + j
    for t in range(T):
        for j in range(J):
            pj = parents[j]
            if need[j]:
                # local rotation matrix (R = I + 2 / |q|^2 (w [v]_x + [v]_x^2))
                x, y, z, w = rotations[t, j, 0], rotations[t, j, 1], rotations[t, j, 2], rotations[t, j, 3]
                s = x * x
                s += y * y
                s += z * z
                s += w * w
                s = 2.0 / s
                xs, ys, zs = x * s, y * s, z * s
                xx, yy, zz = x * xs, y * ys, z * zs
                L[0, 0] = 1.0 - (yy + zz)
                L[1, 1] = 1.0 - (xx + zz)
                L[2, 2] = 1.0 - (xx + yy)
                a, b = x * ys, w * zs
                L[0, 1], L[1, 0] = a - b, a + b
                a, b = x * zs, w * ys
                L[0, 2], L[2, 0] = a + b, a - b
                a, b = y * zs, w * xs
                L[1, 2], L[2, 1] = a - b, a + b
            if pj < 0:
                for r in range(3):
                    positions[t, j, r] = translations[t, j, r]
                if need[j]:
                    for r in range(3):
                        for c in range(3):
                            R[j, r, c] = L[r, c]
                continue
            t0, t1, t2 = translations[t, j, 0], translations[t, j, 1], translations[t, j, 2]
            for r in range(3):
                v = R[pj, r, 0] * t0
                v += R[pj, r, 1] * t1
                v += R[pj, r, 2] * t2
                v += positions[t, pj, r]
                positions[t, j, r] = v
            if need[j]:
                for r in range(3):
                    for c in range(3):
                        v = R[pj, r, 0] * L[0, c]
                        v += R[pj, r, 1] * L[1, c]
                        v += R[pj, r, 2] * L[2, c]
                        R[j, r, c] = v
        for k in range(wanted.shape[0]):
            for r in range(3):
                for c in range(3):
                    world[t, k, r, c] = R[wanted[k], r, c]
    return -1


from sdtg.compiled import record_import  # noqa: E402

record_import(__name__, _STARTED)
