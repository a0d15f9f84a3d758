"""Wall time of the CI Slurm sweep: 3 structures x 2 seeds on the walker, as a job array on the
one-node cluster, into ``mlflow server`` over PostgreSQL (``tests/test_slurm.py``'s sweep, without its faults).

    bash .ci/setup.d/60-slurm.sh                      # the cluster (once; as root)
    python benchmarks/bench_slurm_sweep.py            # one pass of each phase
    python benchmarks/bench_slurm_sweep.py --update-docs   # and copy the table into docs/experiments.md

Not a timed test: prints a table and saves ``benchmarks/results/slurm_sweep.csv`` (+
``slurm_sweep.meta.txt``); ``--update-docs`` replaces the ``bench:slurm_sweep`` block of
``docs/experiments.md`` with them (``benchmarks/update_readme.py``'s format).  Phases, each timed
from its start to its end:

* the tracking server: a private PostgreSQL (no fsync) and ``mlflow server --serve-artifacts``;
* the sweep: the driver from start to exit (composing, validating, creating the parent run,
  ``sbatch``, waiting for the array); beside it what ``sacct`` recorded: the array from the first
  task's start to the last task's end, the median and longest task, the largest resident memory;
* the same sweep again: every configuration already finished, so the driver submits nothing;
* the report built from the server (``python -m reports.build``).
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_io import save_table  # noqa: E402  (benchmarks/ is not a package)
sys.path.insert(0, str(ROOT / "tests"))

from support.slurm import cluster as cluster_mod  # noqa: E402
from support.slurm.sweep import (TINY, WALKER_SWEEP, driver_env, start_tracking_server,  # noqa: E402
                                 stop_tracking_server, submitted_arrays, sweep_command)


def _seconds(elapsed: str) -> float:
    """``[D-]HH:MM:SS`` (sacct's Elapsed) in seconds."""
    days, _, hms = elapsed.rpartition("-")
    h, m, s = (int(x) for x in hms.split(":"))
    return (int(days) if days else 0) * 86400 + h * 3600 + m * 60 + s


def _array_record(cluster, array: str) -> dict:
    """sacct's view of an array: span from first start to last end, task times, peak memory (MB)."""
    fields = "JobID,State,Start,End,Elapsed,MaxRSS"
    deadline = time.monotonic() + 120
    while True:     # the driver has every result before Slurm has recorded the last task's end
        done = subprocess.run(["sacct", "-n", "-P", "-o", fields, "-j", array], capture_output=True, text=True,
                              timeout=60, env=cluster.env(), check=True)
        rows = [dict(zip(fields.split(","), line.split("|"))) for line in done.stdout.splitlines() if line.strip()]
        tasks = [r for r in rows if "." not in r["JobID"]]
        if all(r["End"] != "Unknown" for r in rows) or time.monotonic() > deadline:
            break
        time.sleep(1)
    starts = [datetime.fromisoformat(r["Start"]) for r in tasks]
    ends = [datetime.fromisoformat(r["End"]) for r in tasks]
    rss = [float(r["MaxRSS"][:-1]) * {"K": 1 / 1024, "M": 1, "G": 1024}[r["MaxRSS"][-1]]
           for r in rows if r["MaxRSS"][-1:] in ("K", "M", "G")]
    elapsed = [_seconds(r["Elapsed"]) for r in tasks]
    return {"tasks": len(tasks), "states": sorted({r["State"] for r in tasks}),
            "span_s": (max(ends) - min(starts)).total_seconds(), "task_median_s": statistics.median(elapsed),
            "task_max_s": max(elapsed), "max_rss_mb": max(rss, default=float("nan"))}


def _timed(argv, env) -> tuple[float, str]:
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv[:6])} ... exited {done.returncode}:\n{(done.stdout + done.stderr)[-3000:]}")
    return wall, done.stdout + done.stderr


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--update-docs", action="store_true", help="copy the table into docs/experiments.md")
    args = p.parse_args(argv)
    cluster = cluster_mod.running()
    if cluster is None:
        print(f"no Slurm cluster running in {cluster_mod.default_root()}: run .ci/setup.d/60-slurm.sh "
              "(or PYTHONPATH=tests python -m support.slurm up)", file=sys.stderr)
        return 2
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="sdtg-bench-slurm-"))
    rows = []
    t0 = time.perf_counter()
    server = start_tracking_server()
    rows.append({"phase": "tracking server up (PostgreSQL + mlflow server)", "wall_s": time.perf_counter() - t0,
                 "detail": "initdb, PostgreSQL start, mlflow server's first start (it creates its tables)"})
    try:
        env = driver_env(cluster, server.uri)
        cmd = sweep_command(cluster, "bench-slurm", tmp / "sweep", *WALKER_SWEEP, *TINY)
        wall, out = _timed(cmd, env)
        (array, n_jobs), = submitted_arrays(out)
        rec = _array_record(cluster, array)
        if rec["states"] != ["COMPLETED"] or rec["tasks"] != n_jobs:
            raise RuntimeError(f"array {array}: {rec}")
        rows.append({"phase": f"sweep, {n_jobs} jobs (driver start to exit)", "wall_s": wall,
                     "detail": f"array {rec['span_s']:.0f} s from first start to last end; task median "
                               f"{rec['task_median_s']:.0f} s, longest {rec['task_max_s']:.0f} s; "
                               f"peak memory {rec['max_rss_mb']:.0f} MB"})
        wall, out = _timed(cmd, env)
        if submitted_arrays(out) or f"0 run(s) + {n_jobs} reused" not in out:
            raise RuntimeError(f"the repeated sweep submitted or ran jobs again:\n{out[-3000:]}")
        rows.append({"phase": f"same sweep again ({n_jobs} jobs, all reused)", "wall_s": wall,
                     "detail": "the driver finds every configuration finished and submits nothing"})
        wall, _ = _timed([sys.executable, "-m", "reports.build", "--tracking-uri", server.uri,
                          "--experiment", "bench-slurm", "--out", str(tmp / "report"), "--quiet"], env)
        rows.append({"phase": "report built from the server", "wall_s": wall,
                     "detail": "python -m reports.build: the runs and their artifacts over HTTP, figures, "
                               "the report logged on the parent"})
    finally:
        stop_tracking_server(server)
    load1 = os.getloadavg()[0]
    for r in rows:
        r["wall_s"] = round(r["wall_s"], 1)
    slurm = subprocess.run(["sinfo", "-V"], capture_output=True, text=True, env=cluster.env()).stdout.strip()
    meta = (f"The CI Slurm sweep (`structure=diag,dtg,pca10 hmm.seed=0,1 hmm.n_iter=5 data.n_frames=120`, one CPU "
            f"and 1 GB per job) on the one-node cluster of `.ci/setup.d/60-slurm.sh` ({slurm}, "
            f"{cluster.node['cpus']} CPUs), measured by `benchmarks/bench_slurm_sweep.py`: python "
            f"{platform.python_version()}, 1-min load average {load0:.1f} -> {load1:.1f} "
            f"({time.strftime('%Y-%m-%d')}).")
    written = save_table("slurm_sweep", rows, meta)
    for r in rows:
        print(f"{r['phase']:<52} {r['wall_s']:7.1f} s  {r['detail']}")
    print(f"\nwrote {written}")
    if args.update_docs:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        import update_readme

        update_readme.main(ROOT / "docs" / "experiments.md")
        print("updated the bench:slurm_sweep block of docs/experiments.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
