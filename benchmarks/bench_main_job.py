"""Wall time of the README's main job: the paper sweep, then its report (pip install not included).

    python benchmarks/bench_main_job.py            # the README's command exactly
    python benchmarks/bench_main_job.py --quick    # one structure, one seed (checks the script)

Runs the two commands of the README's first block in a fresh temporary tracking store (so no
configuration is skipped as already done), each timed from process start to exit, and saves
``benchmarks/results/main_job.csv`` (+ ``main_job.meta.txt``); ``benchmarks/update_readme.py``
copies it into the README.  The machine's load is recorded beside the numbers: on a shared
box they are an upper bound.
"""
from __future__ import annotations

import argparse
import csv
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
#: The README's main job (keep in step with the README's first code block).
SWEEP = ["experiment=main"]      # conf/experiment/main.yaml: 6 structures x keypose, mlpg_planted x 3 seeds
QUICK = ["experiment=main", "structure=dtg", "hmm.seed=0"]
#: The experiment the main job's runs land in (the walker's data label).
EXPERIMENT = "walker"


def timed(argv: list[str], env: dict) -> tuple[float, int]:
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        sys.stderr.write(done.stderr[-3000:])
    return seconds, done.returncode


def main(argv=None) -> int:
    args = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    args.add_argument("--quick", action="store_true")
    opts = args.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="sdtg-mainjob-"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("SDTG_TRACKING_URI", None)
    store = [f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"tracking.artifact_location={tmp}/art",
             f"hydra.sweep.dir={tmp}/sweep"]
    sweep = QUICK if opts.quick else SWEEP
    rows = []
    s, rc = timed([sys.executable, "-m", "experiments.run", *sweep, *store], env)
    rows.append({"step": "sweep " + " ".join(sweep), "wall_s": round(s, 1), "exit": rc})
    s, rc = timed([sys.executable, "-m", "reports.build", "--tracking-uri", f"sqlite:///{tmp}/mlflow.db",
                   "--experiment", EXPERIMENT, "--out", str(tmp / "report")], env)
    rows.append({"step": f"reports.build --experiment {EXPERIMENT}", "wall_s": round(s, 1), "exit": rc})
    rows.append({"step": "total (pip install not included)", "wall_s": round(sum(r["wall_s"] for r in rows[:2]), 1),
                 "exit": max(r["exit"] for r in rows[:2])})
    load = os.getloadavg()[0]
    meta = (f"{'quick mode: ' if opts.quick else ''}python {platform.python_version()}, {os.cpu_count()} CPUs visible, "
            f"1-min load average {load:.1f} at the end of the run ({time.strftime('%Y-%m-%d')})")
    out = RESULTS / ("main_job_quick" if opts.quick else "main_job")
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["step", "wall_s", "exit"])
        w.writeheader()
        w.writerows(rows)
    out.with_suffix(".meta.txt").write_text(meta + "\n")
    print(meta)
    for r in rows:
        print(f"{r['step']:<55} {r['wall_s']:>8.1f} s  exit {r['exit']}")
    return max(r["exit"] for r in rows)


if __name__ == "__main__":
    sys.exit(main())
