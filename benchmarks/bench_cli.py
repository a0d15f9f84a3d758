"""How fast the command line answers ``--help`` and a refused value (issue 15: well under a second).

    python benchmarks/bench_cli.py            # 7 interleaved runs of each command
    python benchmarks/bench_cli.py --quick    # 3

Not a timed test: prints a table and saves ``benchmarks/results/cli.csv`` (+ ``cli.meta.txt``),
which ``benchmarks/update_readme.py`` copies into the README (block ``bench:cli``).

Each command runs as its own process, timed from start to exit (wall, and the child's user +
system CPU from ``getrusage``), all of them round-robin so background load hits all alike;
medians and minima.  The commands:

* ``--help`` and ``hmm.n_states=0`` (one line, exit 2) *stored*: asked before, so the
  composition of ``conf/`` comes from the cache (:mod:`experiments.config_cache`), the everyday case;
* the same *first time*: an empty cache folder each run (``SDTG_CACHE_DIR``), so Hydra composes;
* the peers measured in the same run: an empty interpreter, and ``import omegaconf`` (what every
  ``experiments`` process imports first) and ``import hydra`` (what composing imports).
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

import numpy as np

from bench_io import child_cpu, save_table

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 1.0


def timed(argv, env, expect) -> tuple[float, float]:
    cpu0 = child_cpu()
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != expect:
        raise RuntimeError(f"{argv} exited {done.returncode}, expected {expect}: {done.stderr[-2000:]}")
    return wall, child_cpu() - cpu0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="3 runs of each command")
    p.add_argument("--runs", type=int, default=7)
    args = p.parse_args(argv)
    runs = min(args.runs, 3) if args.quick else args.runs
    tmp = Path(tempfile.mkdtemp(prefix="sdtg-cli-"))
    base = dict(os.environ, PYTHONPATH=str(ROOT))
    base.pop("SDTG_TRACKING_URI", None)
    stored = dict(base, SDTG_CACHE_DIR=str(tmp / "cache"))
    store = [f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"hydra.run.dir={tmp}/out"]
    run = [sys.executable, "-m", "experiments.run"]
    commands = {
        "--help (stored)": (run + ["--help"], stored, 0),
        "hmm.n_states=0 (stored)": (run + ["hmm.n_states=0", *store], stored, 2),
        "--help (first time)": (run + ["--help"], None, 0),
        "hmm.n_states=0 (first time)": (run + ["hmm.n_states=0", *store], None, 2),
        "peer: empty interpreter": ([sys.executable, "-c", "pass"], base, 0),
        "peer: import omegaconf": ([sys.executable, "-c", "import omegaconf"], base, 0),
        "peer: import hydra": ([sys.executable, "-c", "import hydra"], base, 0),
    }
    for argv_, env, expect in commands.values():       # fill the stored cache (untimed)
        if env is stored:
            timed(argv_, env, expect)
    times = {name: [] for name in commands}
    load0 = os.getloadavg()[0]
    for r in range(runs):
        for name, (argv_, env, expect) in commands.items():
            if env is None:                             # an empty cache every time: Hydra composes
                env = dict(base, SDTG_CACHE_DIR=str(tmp / f"fresh-{r}-{len(times[name])}-{name[:5]}"))
            times[name].append(timed(argv_, env, expect))
        print(f"  repeat {r + 1}/{runs}", flush=True)
    load1 = os.getloadavg()[0]
    rows = []
    for name, t in times.items():
        wall, cpu = np.array(t).T
        rows.append({"command": name, "wall_median_s": round(float(np.median(wall)), 3),
                     "wall_min_s": round(float(np.min(wall)), 3), "cpu_median_s": round(float(np.median(cpu)), 3),
                     "runs": len(t)})
    med = {r["command"]: r for r in rows}
    empty = med["peer: empty interpreter"]["wall_median_s"]

    def verdict(name):
        w, c = med[name]["wall_median_s"], med[name]["cpu_median_s"]
        return (f"{name} {w:.2f} s wall / {c:.2f} s CPU ({w / empty:.1f}x the empty interpreter; "
                f"target < {TARGET_S:g} s: {'met' if w < TARGET_S else 'NOT met'})")

    meta = ("`python -m experiments.run`, medians of " f"{runs} interleaved runs: "
            + "; ".join(verdict(n) for n in ("--help (stored)", "hmm.n_states=0 (stored)", "--help (first time)",
                                              "hmm.n_states=0 (first time)"))
            + f"; peers in the same run: import omegaconf {med['peer: import omegaconf']['wall_median_s']:.2f} s, "
              f"import hydra {med['peer: import hydra']['wall_median_s']:.2f} s, empty interpreter {empty:.2f} s. "
              f"python {platform.python_version()}, {os.cpu_count()} CPUs, 1-min load average {load0:.1f} -> "
              f"{load1:.1f} ({time.strftime('%Y-%m-%d')}).")
    written = save_table(("cli_quick" if args.quick else "cli"), rows, meta)
    for r in rows:
        print(f"{r['command']:<32} wall {r['wall_median_s']:6.3f} s (min {r['wall_min_s']:.3f})  "
              f"cpu {r['cpu_median_s']:6.3f} s")
    print(f"\nwrote {written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
