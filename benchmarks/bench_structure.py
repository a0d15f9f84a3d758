"""Cost of each covariance structure: fit (scatter -> StructuredGaussian) and logpdf.

For D in 30, 60, 120, 240 and every structure, the median (and min) wall time of runs of
``learner.fit(S)`` and of ``g.logpdf(X)`` on n = 409 rows (the paper's 220 + 189 training
frames), with the DTG's conditional-entropy count (DESIGN section 2: (D - 2)^2) and the
PCA subspace time (``prepare``, once per model, not per fit).  Data: a random dense
positive-definite covariance, so every structure (including full) fits.

BLAS threads default to 1 (``--threads``): on a small shared machine multi-threaded
OpenBLAS under contention turns millisecond calls into 10-20 ms spikes, which would
measure the neighbours rather than the code.

The first ``logpdf`` of each Gaussian (which picks its evaluation plan -- sparse kernel,
Cholesky product or diagonal, column ``logpdf_plan`` -- and loads the compiled kernels)
is a warm-up and not timed.

Run:  .venv/bin/python benchmarks/bench_structure.py [--quick] [--repeats 9] [--threads 1]
Writes benchmarks/results/structure.csv and prints the table.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

N_ROWS = 409
DIMS = (30, 60, 120, 240)
STRUCTURES = ("full", "diag", "tree", "dtg", "pca")
RESULTS = Path(__file__).resolve().parent / "results" / "structure.csv"


def timings(fn, repeats):
    """(median, min) wall seconds of ``repeats`` calls."""
    import numpy as np
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.min(times))


def run(repeats: int, dims=DIMS):
    import numpy as np
    import pandas as pd

    from sdtg.structure import make_covariance

    rows = []
    for D in dims:
        rng = np.random.default_rng(D)
        A = rng.normal(size=(D, D))
        X = rng.multivariate_normal(np.zeros(D), A @ A.T / D + 0.1 * np.eye(D), size=N_ROWS)
        S = X.T @ X / N_ROWS
        for name in STRUCTURES:
            learner = make_covariance(name, **({"n_components": 0.95} if name == "pca" else {}))
            prepare_s, _ = timings(lambda: learner.prepare(X), repeats)
            g = learner.fit(S)  # warm-up, and the model whose logpdf is timed
            g.logpdf(X)         # warm-up: evaluation plan and compiled kernels
            fit_s, fit_min = timings(lambda: learner.fit(S), repeats)
            logpdf_s, logpdf_min = timings(lambda: g.logpdf(X), repeats)
            rows.append({
                "D": D, "structure": name, "n_rows": N_ROWS,
                "fit_ms": 1e3 * fit_s, "fit_ms_min": 1e3 * fit_min,
                "logpdf_ms": 1e3 * logpdf_s, "logpdf_ms_min": 1e3 * logpdf_min,
                "prepare_ms": 1e3 * prepare_s if name == "pca" else np.nan,
                "logpdf_plan": g._quadratic_plan()[0],
                "n_cliques": len(g.cliques), "n_edges": g.n_edges,
                "entropy_evals": getattr(learner, "n_entropy_evals_", np.nan),
                "n_components": getattr(learner, "n_components_", np.nan),
                "train_loglik_per_frame": float(g.logpdf(X).mean()),
            })
            print(f"D={D:4d} {name:5s} fit {rows[-1]['fit_ms']:8.2f} ms  "
                  f"logpdf {rows[-1]['logpdf_ms']:7.3f} ms", file=sys.stderr, flush=True)
    return pd.DataFrame(rows)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9, help="runs per timing (median reported)")
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads (set before numpy loads)")
    parser.add_argument("--quick", action="store_true", help="3 repeats, D up to 120")
    args = parser.parse_args()
    if args.quick:
        args.repeats = min(args.repeats, 3)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.threads)
    import pandas as pd

    df = run(args.repeats, DIMS[:3] if args.quick else DIMS)
    df.insert(3, "blas_threads", args.threads)
    df.insert(4, "load_avg_1min", round(os.getloadavg()[0], 2))  # the machine is shared
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(RESULTS, index=False)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(df.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    print(f"\nsaved {RESULTS}")


if __name__ == "__main__":
    main()
