"""Wall time of the ``ablation`` sweep on walker data with local parallel jobs.

Runs ``python -m experiments.run experiment=ablation hydra.launcher.n_jobs=<n>`` (the joblib
launcher, 2 jobs by default) into a fresh temporary tracking store, so every configuration
really runs, then reads the runs back from MLflow and prints a table per structure (jobs,
fit outcomes, mean fit and per-iteration seconds, summed job time) with the total wall time
against the target (15 minutes on a 2-core machine for the full 360-job grid).

Extra arguments are Hydra overrides, to time a subset (the grid's other keys stay swept):

    python benchmarks/bench_ablation.py                    # the full default grid (360 jobs)
    python benchmarks/bench_ablation.py hmm.seed=0         # one seed: 120 jobs
    python benchmarks/bench_ablation.py --n-jobs 1 structure=dtg,pca10 hmm.n_states=2,4

Writes ``benchmarks/results/bench_ablation_runs.csv`` (one row per run) and
``benchmarks/results/bench_ablation.csv`` (the printed table, with the command and wall time).
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
TARGET_SECONDS = 15 * 60
FULL_GRID_JOBS = 8 * 5 * 3 * 3


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-jobs", type=int, default=2, help="parallel local jobs (joblib launcher)")
    parser.add_argument("--keep", action="store_true", help="keep the temporary tracking store and print its path")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides (e.g. hmm.seed=0 to time one seed)")
    args = parser.parse_args(argv)

    sys.path.insert(0, str(ROOT))
    import pandas as pd

    from experiments.tracking import TAG_OUTCOME, TAG_ROLE, Store

    store_dir = Path(tempfile.mkdtemp(prefix="sdtg-bench-ablation-"))
    uri = f"sqlite:///{store_dir}/mlflow.db"
    cmd = [sys.executable, "-m", "experiments.run", "experiment=ablation", f"hydra.launcher.n_jobs={args.n_jobs}",
           f"tracking.uri={uri}", f"tracking.artifact_location={store_dir}/artifacts",
           f"hydra.sweep.dir={store_dir}/multirun", *args.overrides]
    print("running:", " ".join(cmd[1:]), flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    wall = time.perf_counter() - t0
    log_tail = "\n".join(proc.stdout.splitlines()[-5:])

    store = Store(uri, "ablation")
    runs = store.search(f"tags.`{TAG_ROLE}` = 'job'")
    rows = []
    for r in runs:
        p, m = r.data.params, r.data.metrics
        label = p.get("structure.name", "?") + (p.get("structure.n_components", "") if p.get("structure.name") == "pca" else "")
        rows.append({"structure": label, "n_states": int(p["hmm.n_states"]), "n_mix": int(p["hmm.n_mix"]),
                     "seed": int(p["hmm.seed"]), "status": r.info.status, "outcome": r.data.tags.get(TAG_OUTCOME),
                     "n_iter": m.get("n_iter"), "fit_seconds": m.get("fit_seconds"),
                     "seconds_per_iter": m.get("seconds_per_iter"), "peak_memory_mb": m.get("peak_memory_mb"),
                     "job_seconds": (r.info.end_time - r.info.start_time) / 1000.0 if r.info.end_time else None})
    df = pd.DataFrame(rows)
    RESULTS.mkdir(parents=True, exist_ok=True)
    df.to_csv(RESULTS / "bench_ablation_runs.csv", index=False)
    if df.empty:
        print(proc.stdout[-4000:])
        print("no runs were recorded")
        return 1

    table = df.groupby("structure").agg(
        jobs=("status", "size"),
        ok=("outcome", lambda s: int(s.isin(["ok", "empty-component"]).sum())),
        failed_fits=("outcome", lambda s: int((~s.isin(["ok", "empty-component", "error"])).sum())),
        crashed=("outcome", lambda s: int((s == "error").sum())),
        mean_fit_s=("fit_seconds", "mean"),
        mean_s_per_iter=("seconds_per_iter", "mean"),
        job_s_total=("job_seconds", "sum"),
        peak_mb_max=("peak_memory_mb", "max"),
    ).reset_index()
    total = pd.DataFrame([{"structure": "TOTAL", "jobs": int(table["jobs"].sum()), "ok": int(table["ok"].sum()),
                           "failed_fits": int(table["failed_fits"].sum()), "crashed": int(table["crashed"].sum()),
                           "mean_fit_s": df["fit_seconds"].mean(), "mean_s_per_iter": df["seconds_per_iter"].mean(),
                           "job_s_total": df["job_seconds"].sum(), "peak_mb_max": df["peak_memory_mb"].max()}])
    table = pd.concat([table, total], ignore_index=True)
    n = len(df)
    projected = wall * FULL_GRID_JOBS / n
    machine = f"{platform.node()} {os.cpu_count()} cpu, load avg {os.getloadavg()[0]:.1f} at end"
    print()
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"\nwall time {wall:.1f} s for {n} job(s) with {args.n_jobs} local job(s) in parallel "
          f"(exit status {proc.returncode}); {machine}")
    if n != FULL_GRID_JOBS:
        print(f"projected for the full {FULL_GRID_JOBS}-job grid (linear in jobs): {projected / 60:.1f} min "
              f"(target {TARGET_SECONDS / 60:.0f} min)")
    else:
        print(f"target {TARGET_SECONDS / 60:.0f} min: {'met' if wall <= TARGET_SECONDS else 'NOT met'}")
    table["wall_seconds"] = wall
    table["n_jobs_parallel"] = args.n_jobs
    table["overrides"] = " ".join(args.overrides)
    table["projected_full_grid_s"] = projected
    table["machine"] = machine
    table.to_csv(RESULTS / "bench_ablation.csv", index=False)
    print(f"saved {RESULTS / 'bench_ablation.csv'} and {RESULTS / 'bench_ablation_runs.csv'}")
    if args.keep:
        print(f"tracking store kept at {store_dir}")
    else:
        import shutil

        shutil.rmtree(store_dir, ignore_errors=True)
    if proc.returncode not in (0,):
        print(log_tail)
    return 0


if __name__ == "__main__":
    sys.exit(main())
