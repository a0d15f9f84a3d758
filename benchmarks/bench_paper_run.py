"""Wall time of one paper run (``experiment=paper hmm.seed=0``), how much of it is the fit, and where the rest goes.

    python benchmarks/bench_paper_run.py            # 5 timed runs of each job
    python benchmarks/bench_paper_run.py --quick    # 2 timed runs
    python benchmarks/bench_paper_run.py --no-cold  # without the cold-compile pair
    python benchmarks/bench_paper_run.py --baseline /tmp/main-tree   # also time another checkout's run (repeatable)

Issue 25's target: the single paper run (one seed, warm store, warm numba cache) at most 6 s
wall (issue 15 had asked for 4 s).  Not a timed test: prints a table and saves ``benchmarks/results/paper_run.csv`` (+ ``paper_run.meta.txt``),
which ``benchmarks/update_readme.py`` copies into the README (block ``bench:paper_run``).

Method.  A fresh temporary tracking store is warmed by one untimed run (its tables created,
numba's cache for the kernels written), then each job runs ``--repeats`` times round-robin, so
that background load hits all alike; medians (minimum alongside) of wall and CPU time (user +
system of the child, from ``getrusage``), each process timed from its start to its exit:

* ``paper run (warm store)``: ``python -m experiments.run experiment=paper hmm.seed=0
  force=true`` (``force`` so the finished configuration is not skipped; ``tracking.process``
  at its default, ``auto``: MLflow in a second process and the figures in a forked copy when a core
  is free, :mod:`experiments.tracking_process`, else in the job's process), split into its
  phases from the run's own records: *startup* (process start to the job's first "run ... (config"
  log line: imports, Hydra's composition, validation and data; with in-process tracking also
  opening the store, which the tracking process does during the fit), *fit*
  (the run's ``fit_seconds`` metric, read from the store's SQLite file), *rest of the job*
  (synthesis, metrics, figures, artifacts; with the tracking process, waiting for it too) and *exit*;
* ``paper run (warm store), tracking.process=sidecar`` / ``=inline``: the same with MLflow always in a
  second process / always in the job's process (what a sweep's job does), whatever the load;
* with ``--baseline PATH``: the same paper run from another checkout of the project (e.g. the
  commit before a change, ``git archive <commit> | tar -x -C PATH``), run from that folder with
  its own store and numba cache, interleaved with the others;
* imports alone, the peers that say where the startup goes: ``python -c "import X"`` for
  mlflow (and its client with the SQLAlchemy store a sqlite URI opens), scipy.stats,
  matplotlib.pyplot, numba (with the run's kernels loaded from the cache) and Hydra, an empty
  interpreter, and *every import of the run* in one process (the floor no code of ours can
  go below without dropping a package: the run minus it is what the job itself costs).

Then one more pair (unless ``--no-cold``): the same run with ``NUMBA_CACHE_DIR`` pointing at an empty
folder (a fresh machine: every kernel compiled, *cold*), then again with that folder filled
(*warm cache*) -- reported apart from the warm-store figures.
"""
from __future__ import annotations

import argparse
import csv
import os
import platform
import re
import resource
import sqlite3
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
RUN = ["-m", "experiments.run", "experiment=paper", "hmm.seed=0", "force=true"]
#: What a paper run imports, in one process: MLflow's client and SQLite store, Hydra, the library
#: with its numba kernels (from the cache), the pipeline and matplotlib.
RUN_IMPORTS = ("from mlflow.tracking import MlflowClient; import mlflow.store.tracking.sqlalchemy_store; "
               "import hydra, omegaconf; from hydra import compose; import experiments.pipeline; "
               "from sdtg.compiled import load_kernels; load_kernels(); "
               "import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot")
IMPORTS = {
    "python (empty interpreter)": "pass",
    "every import of the run": RUN_IMPORTS,
    "import mlflow": "import mlflow",
    "mlflow client + sqlite store": "from mlflow.tracking import MlflowClient; "
                                    "import mlflow.store.tracking.sqlalchemy_store",
    "import scipy.stats": "import scipy.stats",
    "import matplotlib.pyplot": "import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot",
    "import numba": "import numba",
    "numba + kernels (cached)": "from sdtg.compiled import load_kernels; load_kernels()",
    "import hydra (+ compose)": "import hydra, omegaconf; from hydra import compose",
}
TARGET_S = 6.0
MAIN = "paper run (warm store)"
SIDECAR = "paper run (warm store), tracking.process=sidecar"
INLINE = "paper run (warm store), tracking.process=inline"
BASELINE = "paper run (warm store), baseline checkout"
_LOG_TIME = re.compile(r"^\[(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3})\]")


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(argv: list[str], env: dict, cwd: Path = ROOT) -> dict:
    """Run ``argv``; wall and CPU seconds (its children's included: the tracking process), start
    time, output and exit code."""
    cpu0, start = _child_cpu(), time.time()
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        sys.stderr.write(done.stdout[-3000:])
    return {"wall": wall, "cpu": _child_cpu() - cpu0, "start": start, "end": start + wall,
            "out": done.stdout, "rc": done.returncode}


def _log_time(line: str) -> float | None:
    m = _LOG_TIME.match(line)
    if not m:
        return None
    return datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()


def phases(run: dict, db: Path) -> dict:
    """Startup / fit / rest / exit seconds of one paper run, from its log lines and its store."""
    lines = run["out"].splitlines()
    opened = next((_log_time(ln) for ln in lines if "] run " in ln and "(config" in ln), None)
    finished = next((_log_time(ln) for ln in reversed(lines) if " FINISHED " in ln or " FAILED " in ln), None)
    con = sqlite3.connect(db)
    try:
        row = con.execute("SELECT m.value FROM metrics m JOIN runs r ON m.run_uuid = r.run_uuid "
                          "WHERE m.key = 'fit_seconds' ORDER BY r.start_time DESC LIMIT 1").fetchone()
    finally:
        con.close()
    fit = float(row[0]) if row else np.nan
    if opened is None or finished is None:
        return {"startup": np.nan, "fit": fit, "rest": np.nan, "exit": np.nan}
    return {"startup": opened - run["start"], "fit": fit, "rest": finished - opened - fit,
            "exit": run["end"] - finished}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="2 timed runs of each job")
    p.add_argument("--no-cold", action="store_true", help="leave out the cold-compile pair")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--baseline", type=Path, action="append", default=[],
                   help="another checkout of the project whose paper run is timed alongside (before/after); "
                        "repeat for several, the first is the one the meta line compares against")
    args = p.parse_args(argv)
    repeats = min(args.repeats, 2) if args.quick else args.repeats
    tmp = Path(tempfile.mkdtemp(prefix="sdtg-paperrun-"))
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    env.pop("SDTG_TRACKING_URI", None)
    #: the paper runs timed: label -> (project folder, extra overrides); each its own store
    variants = {MAIN: (ROOT, []), SIDECAR: (ROOT, ["tracking.process=sidecar"]),
                INLINE: (ROOT, ["tracking.process=inline"])}
    for tree in args.baseline:
        variants[f"{BASELINE} {tree.name}"] = (tree.resolve(), [])

    def paper(tag: str, variant: str = MAIN, extra_env: dict | None = None) -> dict:
        tree, extra = variants[variant]
        db = tmp / f"{list(variants).index(variant)}" / "mlflow.db"
        store = [f"tracking.uri=sqlite:///{db}", f"tracking.artifact_location={db.parent}/art"]
        run = timed([sys.executable, *RUN, *store, *extra, f"hydra.run.dir={tmp}/out-{tag}"],
                    {**env, "PYTHONPATH": str(tree), **(extra_env or {})}, cwd=tree)
        run.update(phases(run, db))
        return run

    load0 = os.getloadavg()[0]
    print("warm-up runs (store tables, numba cache) ...", flush=True)
    warm = {v: paper(f"warmup{i}", v) for i, v in enumerate(variants)}[MAIN]
    jobs: dict[str, list[dict]] = {v: [] for v in variants}
    jobs.update({name: [] for name in IMPORTS})
    for r in range(repeats):
        for i, v in enumerate(variants):
            jobs[v].append(paper(f"r{r}-{i}", v))
        for name, code in IMPORTS.items():
            jobs[name].append(timed([sys.executable, "-c", code], env))
        print(f"  repeat {r + 1}/{repeats}: " + ", ".join(f"{v} {jobs[v][-1]['wall']:.2f} s" for v in variants),
              flush=True)
    cold = []
    if not args.no_cold:
        cache = tmp / "numba-cache"
        cache.mkdir()
        cold = [("paper run, numba cache empty (cold compile)", paper("cold", MAIN, {"NUMBA_CACHE_DIR": str(cache)})),
                ("paper run, numba cache filled (same folder)", paper("cached", MAIN, {"NUMBA_CACHE_DIR": str(cache)}))]
    load1 = os.getloadavg()[0]

    def row(name, runs):
        wall = [r["wall"] for r in runs]
        out = {"measurement": name, "wall_median_s": float(np.median(wall)), "wall_min_s": float(np.min(wall)),
               "cpu_median_s": float(np.median([r["cpu"] for r in runs])), "runs": len(runs)}
        for k in ("startup", "fit", "rest", "exit"):
            vals = [r[k] for r in runs if k in r]
            out[f"{k}_s"] = float(np.median(vals)) if vals else np.nan
        out["fit_share"] = out["fit_s"] / out["wall_median_s"] if np.isfinite(out["fit_s"]) else np.nan
        out["exit_code"] = max(r["rc"] for r in runs)
        return out

    rows = [row(name, runs) for name, runs in jobs.items()] + [row(name, [run]) for name, run in cold]
    main_row = rows[0]
    ok = main_row["wall_median_s"] <= TARGET_S
    imp = {r["measurement"]: r["wall_median_s"] for r in rows}
    cpu = {r["measurement"]: r["cpu_median_s"] for r in rows}
    inline = imp[INLINE]
    before = "".join(f"; from the baseline checkout {t.name}: {imp[f'{BASELINE} {t.name}']:.1f} s wall, "
                     f"{cpu[f'{BASELINE} {t.name}']:.1f} s CPU (after/before "
                     f"{main_row['wall_median_s'] / imp[f'{BASELINE} {t.name}']:.2f})" for t in args.baseline)
    meta = (f"{'quick mode: ' if args.quick else ''}`python -m experiments.run experiment=paper hmm.seed=0` "
            f"(warm store, force=true), medians of {repeats} interleaved runs: {main_row['wall_median_s']:.1f} s wall "
            f"(target <= {TARGET_S:g} s: {'met' if ok else 'NOT met'}), {main_row['cpu_median_s']:.1f} s CPU "
            f"(its processes together); with tracking.process=sidecar {imp[SIDECAR]:.1f} s wall, {cpu[SIDECAR]:.1f} s "
            f"CPU, with tracking.process=inline {inline:.1f} s wall, {cpu[INLINE]:.1f} s CPU (sidecar/inline "
            f"{imp[SIDECAR] / inline:.2f}){before}; "
            f"{main_row['wall_median_s'] / imp['every import of the run']:.1f}x the wall of every import of the run "
            f"in one process ({imp['every import of the run']:.1f} s wall, {cpu['every import of the run']:.1f} s CPU; "
            f"the run's CPU is {main_row['cpu_median_s'] / cpu['every import of the run']:.1f}x theirs) and "
            f"{main_row['wall_median_s'] / imp['import mlflow']:.1f}x `import mlflow`; "
            f"the fit is {main_row['fit_s']:.2f} s ({100 * main_row['fit_share']:.0f}%), startup (imports, "
            f"composition, data, store) {main_row['startup_s']:.1f} s, the rest of the job {main_row['rest_s']:.1f} s; "
            f"imports alone in the same run: mlflow {imp['import mlflow']:.1f} s (its client and sqlite store "
            f"{imp['mlflow client + sqlite store']:.1f} s), scipy.stats "
            f"{imp['import scipy.stats']:.1f} s, matplotlib {imp['import matplotlib.pyplot']:.1f} s, numba "
            f"{imp['import numba']:.1f} s (with the kernels {imp['numba + kernels (cached)']:.1f} s), hydra "
            f"{imp['import hydra (+ compose)']:.1f} s, empty interpreter "
            f"{imp['python (empty interpreter)']:.2f} s (warm-up run {warm['wall']:.1f} s)"
            + (f"; cold numba compile (empty NUMBA_CACHE_DIR) {cold[0][1]['wall']:.1f} s, the same with that cache "
               f"filled {cold[1][1]['wall']:.1f} s" if cold else "")
            + f". python {platform.python_version()}, {os.cpu_count()} CPUs, 1-min load average {load0:.1f} -> "
            f"{load1:.1f} ({time.strftime('%Y-%m-%d')}).")
    cols = ["measurement", "wall_median_s", "wall_min_s", "cpu_median_s", "startup_s", "fit_s", "rest_s", "exit_s",
            "fit_share", "runs", "exit_code"]
    out = RESULTS / ("paper_run_quick" if args.quick else "paper_run")
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({c: (round(r[c], 3) if isinstance(r[c], float) else r[c]) for c in cols})
    out.with_suffix(".meta.txt").write_text(meta + "\n")
    print("\n" + meta + "\n")
    for r in rows:
        print(f"{r['measurement']:<46} wall {r['wall_median_s']:6.2f} s  cpu {r['cpu_median_s']:6.2f} s  "
              f"fit {r['fit_s']:6.2f} s  startup {r['startup_s']:6.2f} s  rest {r['rest_s']:6.2f} s")
    print(f"\nwrote {out.with_suffix('.csv')}")
    return main_row["exit_code"]


if __name__ == "__main__":
    sys.exit(main())
