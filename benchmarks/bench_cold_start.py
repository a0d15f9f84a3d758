"""The first run of a fresh install: how long the numba kernels take to compile, and that the
run reports it as ``compile_seconds``, apart from ``fit_seconds`` (issue 25: at most 10 s; on a loaded
machine read the CPU column, which the load does not inflate).

    python benchmarks/bench_cold_start.py             # 3 interleaved repeats of each row
    python benchmarks/bench_cold_start.py --quick     # 2 repeats, no paper runs
    python benchmarks/bench_cold_start.py --repeats 5

Not a timed test: prints a table and saves ``benchmarks/results/cold_start.csv``
(+ ``cold_start.meta.txt``).

Every row is a fresh process, timed from start to exit (wall, and the child's user + system CPU
from ``getrusage``); the rows run round-robin so that background load hits all alike; medians,
and each median's ratio to the peer ``python -c "import numpy"`` measured in the same repeats.
A *fresh* cache is a new empty ``NUMBA_CACHE_DIR`` for every repeat (a fresh install: every
kernel compiled); *warm* is the same folder once filled.  Rows:

* ``import numpy`` (the peer);
* ``load kernels``: ``sdtg.compiled.load_kernels(kernels_for("keypose"))`` alone -- the kernels a
  first run (the paper's keypose synthesis) compiles: numba's import and each kernel's compilation,
  or its load from the cache; ``kernel_s`` is what :func:`sdtg.compiled.kernel_seconds` says the
  process spent on them (the ML trajectory's banded kernel compiles on the first mlpg run, ~3 s more);
* ``paper run`` (unless ``--quick``): ``python -m experiments.run experiment=paper hmm.seed=0
  force=true`` on a temporary store, with the run's own ``compile_seconds`` and ``fit_seconds``
  metrics read from the store: the compile lands in the first, and ``fit_seconds`` is the same
  fresh or warm.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_io import child_cpu, save_table

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 10.0
LOAD = ("import json; from sdtg.compiled import kernels_for, load_kernels, kernel_seconds; "
        "load_kernels(kernels_for('keypose')); "
        "print(json.dumps({'kernel_s': kernel_seconds()}))")
PAPER = ["-m", "experiments.run", "experiment=paper", "hmm.seed=0", "force=true"]


def timed(argv: list[str], env: dict) -> dict:
    """Run ``argv`` to its exit: wall and CPU seconds and its stdout; raises if it failed."""
    cpu0 = child_cpu()
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} exited {done.returncode}: {done.stderr[-3000:]}")
    return {"wall": wall, "cpu": child_cpu() - cpu0, "out": done.stdout}


def last_run_metrics(db: Path, keys=("compile_seconds", "fit_seconds")) -> dict:
    """The latest run's metrics ``keys`` from an MLflow SQLite store."""
    con = sqlite3.connect(db)
    try:
        run = con.execute("SELECT run_uuid FROM runs ORDER BY start_time DESC LIMIT 1").fetchone()[0]
        rows = con.execute(f"SELECT key, value FROM metrics WHERE run_uuid = ? AND key IN "
                           f"({', '.join('?' * len(keys))})", (run, *keys)).fetchall()
    finally:
        con.close()
    return dict(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="2 repeats, kernels only (no paper runs)")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)
    repeats = min(args.repeats, 2) if args.quick else args.repeats
    tmp = Path(tempfile.mkdtemp(prefix="sdtg-coldstart-"))
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    env.pop("SDTG_TRACKING_URI", None)
    db = tmp / "mlflow.db"
    store = [f"tracking.uri=sqlite:///{db}", f"tracking.artifact_location={tmp}/art"]
    py = sys.executable

    if not args.quick:                 # the store's tables exist before the first timed run
        print("warm-up paper run (store tables) ...", flush=True)
        timed([py, *PAPER, *store, f"hydra.run.dir={tmp}/out-warmup"], env)

    def kernels(cache: Path) -> dict:
        r = timed([py, "-c", LOAD], {**env, "NUMBA_CACHE_DIR": str(cache)})
        r.update(json.loads(r["out"].strip().splitlines()[-1]))
        return r

    def paper(cache: Path, tag: str) -> dict:
        r = timed([py, *PAPER, *store, f"hydra.run.dir={tmp}/out-{tag}"], {**env, "NUMBA_CACHE_DIR": str(cache)})
        m = last_run_metrics(db)
        r.update(compile_s=m.get("compile_seconds", np.nan), fit_s=m.get("fit_seconds", np.nan))
        return r

    names = ["peer: python -c 'import numpy'", "load kernels, fresh numba cache", "load kernels, warm numba cache"]
    if not args.quick:
        names += ["paper run, fresh numba cache", "paper run, warm numba cache"]
    got: dict[str, list[dict]] = {n: [] for n in names}
    load0 = os.getloadavg()[0]
    for r in range(repeats):
        got[names[0]].append(timed([py, "-c", "import numpy"], env))
        cache = tmp / f"numba-{r}"
        got[names[1]].append(kernels(cache))
        got[names[2]].append(kernels(cache))
        if not args.quick:
            cache = tmp / f"numba-run-{r}"
            got[names[3]].append(paper(cache, f"fresh-{r}"))
            got[names[4]].append(paper(cache, f"warm-{r}"))
        print(f"  repeat {r + 1}/{repeats}: cold kernels {got[names[1]][-1]['wall']:.1f} s", flush=True)
    load1 = os.getloadavg()[0]

    peer = float(np.median([x["wall"] for x in got[names[0]]]))
    rows = []
    for name, runs in got.items():
        def med(key):
            vals = [x[key] for x in runs if key in x]
            return round(float(np.median(vals)), 3) if vals else np.nan
        rows.append({"measurement": name, "wall_median_s": med("wall"),
                     "wall_min_s": round(float(min(x["wall"] for x in runs)), 3), "cpu_median_s": med("cpu"),
                     "ratio_to_numpy_import": round(med("wall") / peer, 1), "kernel_s": med("kernel_s"),
                     "compile_seconds": med("compile_s"), "fit_seconds": med("fit_s"), "runs": len(runs)})
    by = {r["measurement"]: r for r in rows}
    cold = by[names[1]]["kernel_s"]
    cpu = by[names[1]]["cpu_median_s"]       # the whole process's CPU: what the compile costs at any load
    meta = (f"Cold start, medians of {repeats} interleaved repeats: the kernels a first (keypose) run uses "
            f"compile in {cold:.1f} s wall, "
            f"{cpu:.1f} s CPU for the whole process, on a fresh numba cache (target <= {TARGET_S:g} s: "
            f"{'met' if cold <= TARGET_S else 'NOT met'} on wall, {'met' if cpu <= TARGET_S else 'NOT met'} on "
            f"CPU; wall is CPU only on an idle machine); process wall "
            f"{by[names[1]]['wall_median_s']:.1f} s, {by[names[1]]['ratio_to_numpy_import']:.0f}x "
            f"`import numpy` = {peer:.2f} s) and load in {by[names[2]]['kernel_s']:.2f} s once cached")
    if not args.quick:
        f, w = by[names[3]], by[names[4]]
        meta += (f"; the paper run logs compile_seconds {f['compile_seconds']:.1f} s fresh / {w['compile_seconds']:.2f} s "
                 f"warm, fit_seconds {f['fit_seconds']:.2f} s fresh / {w['fit_seconds']:.2f} s warm (wall "
                 f"{f['wall_median_s']:.1f} s / {w['wall_median_s']:.1f} s)")
    meta += (f". python {platform.python_version()}, {os.cpu_count()} CPUs, 1-min load average {load0:.1f} -> "
             f"{load1:.1f} ({time.strftime('%Y-%m-%d')}).")
    written = save_table(("cold_start_quick" if args.quick else "cold_start"), rows, meta)
    print(f"{'measurement':<36} {'wall s':>7} {'x numpy':>8} {'cpu s':>7} {'kernel s':>9} {'compile s':>10} "
          f"{'fit s':>7}")
    for r in rows:
        print(f"{r['measurement']:<36} {r['wall_median_s']:7.2f} {r['ratio_to_numpy_import']:8.1f} "
              f"{r['cpu_median_s']:7.2f} {r['kernel_s']:9.2f} {r['compile_seconds']:10.2f} {r['fit_seconds']:7.2f}")
    print(f"\nwrote {written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
