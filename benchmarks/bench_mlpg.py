"""Cost of maximum-likelihood parameter generation (sdtg.synthesis.mlpg) against the number of frames T.

D = 120 in the paper's global-root layout (60 static dims -- root position and 19 joints' exp
maps -- each with a velocity partner), N = 4 states, M = 2 components, a cyclic state path of
8-frame holds.  Covariances: each structure's learner fitted on a random dense
positive-definite scatter (as in bench_structure.py), one per component.  For every structure
(diag, dtg, full, pca with k = 20) and T, the median wall time of ``mlpg_trajectory`` (dominant
components; the banded LAPACK solver, and SuperLU on the scipy.sparse system), and its
seconds per frame: constant in T means linear cost.  For dtg also ``banded+exp_maps``: the
19 joints' exp maps with body-frame angular velocities (the fixed point of several solves).  ``band_MB`` is the banded matrix's
storage, 2 n_free * T * n_free doubles (the factor needs the same).

Run:  .venv/bin/python benchmarks/bench_mlpg.py [--quick] [--repeats 3] [--threads 1]
      quick: T = 100, 300, 1000 (about a minute); full: T = 100 .. 10,000.
Writes benchmarks/results/mlpg.csv (mlpg_quick.csv with --quick) and prints the table.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

D, N, M, HOLD = 120, 4, 2, 8
STRUCTURES = ("diag", "dtg", "full", "pca")
T_FULL = (100, 300, 1000, 3000, 10_000)
T_QUICK = (100, 300, 1000)
SPARSE_MAX_T = 3000       # SuperLU is the slower of the two; spare the shared machine
EXP_MAX_T = 3000          # the exp-map fixed point: several solves, each assembled per frame
#: static dims 3..59 as 19 joints' exp maps (0..2 are the root position)
EXP_MAPS = [[3 + 3 * j, 4 + 3 * j, 5 + 3 * j] for j in range(19)]
RESULTS = Path(__file__).resolve().parent / "results"


def make_model(structure, rng):
    import numpy as np

    from sdtg.model import StyleHMM
    from sdtg.structure import make_covariance

    learner = make_covariance(structure, **({"n_components": 20} if structure == "pca" else {}))
    A = rng.normal(size=(D, D))
    X = rng.multivariate_normal(np.zeros(D), A @ A.T / D + 0.1 * np.eye(D), size=409)
    learner.prepare(X)
    covs = []
    for _ in range(N):
        row = []
        for _ in range(M):
            Xb = X[rng.integers(0, len(X), size=len(X))]          # a bootstrap scatter per component
            row.append(learner.fit(Xb.T @ Xb / len(Xb)))
        covs.append(row)
    trans = np.full((N, N), 0.1 / (N - 1)) + np.eye(N) * (0.9 - 0.1 / (N - 1))
    return StyleHMM.from_params(np.full(N, 1 / N), trans, rng.dirichlet(np.ones(M), size=N),
                                rng.normal(size=(N, M, D, 2)), covs, structure=structure)


def timings(fn, repeats):
    import numpy as np
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.min(times))


def run(t_values, repeats):
    import numpy as np
    import pandas as pd

    from sdtg.synthesis import mlpg_trajectory

    static = np.arange(60)
    velocity = np.arange(60, 120)
    n_free = D - len(velocity)
    rows = []
    for structure in STRUCTURES:
        model = make_model(structure, np.random.default_rng(0))
        for T in t_values:
            q = np.tile(np.repeat(np.arange(N), HOLD), T // (N * HOLD) + 1)[:T]
            for solver in ("banded", "sparse", "banded+exp_maps"):
                if solver == "sparse" and T > SPARSE_MAX_T:
                    continue
                if solver == "banded+exp_maps" and (structure != "dtg" or T > EXP_MAX_T):
                    continue
                reps = repeats if T <= 1000 else 1
                kw = ({"solver": "banded", "exp_maps": EXP_MAPS} if solver == "banded+exp_maps"
                      else {"solver": solver})
                med, mn = timings(lambda: mlpg_trajectory(model, [0.5], q, static, velocity, 1 / 30, **kw), reps)
                rows.append({"structure": structure, "solver": solver, "T": T, "D": D, "n_free": n_free,
                             "seconds": med, "seconds_min": mn, "ms_per_frame": 1e3 * med / T,
                             "band_MB": 2 * n_free * T * n_free * 8 / 1e6, "repeats": reps})
                print(f"{structure:5s} {solver:6s} T={T:6d} {med:8.3f} s  {1e3 * med / T:7.3f} ms/frame",
                      file=sys.stderr, flush=True)
    return pd.DataFrame(rows)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="T = 100, 300, 1000 only")
    parser.add_argument("--repeats", type=int, default=3, help="runs per timing for T <= 1000 (median)")
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads (set before numpy loads)")
    args = parser.parse_args()
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.threads)
    import pandas as pd

    df = run(T_QUICK if args.quick else T_FULL, args.repeats)
    df.insert(2, "blas_threads", args.threads)
    df.insert(3, "load_avg_1min", round(os.getloadavg()[0], 2))  # the machine is shared
    out = RESULTS / ("mlpg_quick.csv" if args.quick else "mlpg.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(df.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"\nsaved {out}")


if __name__ == "__main__":
    main()
