"""Time to an error, and to ``--help`` (issue 25: every config or data error in at most 2 s).

    python benchmarks/bench_errors.py             # 5 interleaved repeats of each command
    python benchmarks/bench_errors.py --quick     # 2

Not a timed test: prints a table and saves ``benchmarks/results/errors.csv`` (+ ``errors.meta.txt``).

Each command is its own process, timed from start to exit (wall, and the child's user + system CPU
from ``getrusage``), all of them round-robin so that background load hits all alike; medians, and
each median's ratio to the peer ``python -c "import numpy"`` of the same repeats.  Every error
command must exit 2 with one line on stderr.  The mistakes (the newcomer's of issue 25):

* ``data.folder`` that does not exist; a folder whose second BVH file is truncated (walker takes
  written by :func:`sdtg.motion.write_bvh`, the file cut half-way through a frame line);
* a ``file://`` tracking URI; a value out of range (``hmm.n_states=0``), a name the library does not
  know (``hmm.init=bogus``);
* ``reports.build`` on an MLflow store that holds no run (made by MLflow, untimed), and on a
  store file that does not exist;
* ``--help`` of both commands (``experiments.run``'s from the stored answer, the everyday case).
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
TARGET_S = 2.0


def timed(argv: list[str], env: dict, expect: int) -> tuple[float, float]:
    """Run ``argv``; (wall, CPU) seconds.  Raises unless it exits ``expect`` (with one stderr line if 2)."""
    cpu0 = child_cpu()
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    if done.returncode != expect or (expect == 2 and len(lines) != 1):
        raise RuntimeError(f"{' '.join(argv)} exited {done.returncode} (expected {expect}): {done.stderr[-2000:]}")
    return wall, child_cpu() - cpu0


def truncated_folder(folder: Path) -> Path:
    """Two walker takes as BVH, the second cut half-way through frame line 21."""
    from sdtg.motion import write_bvh
    from sdtg.motion.walker import generate_walk

    folder.mkdir(parents=True)
    for i in range(2):
        write_bvh(generate_walk({"arm_raise": 0.5 * i}, n_frames=60, fps=30, seed=i), folder / f"walk_{i}.bvh")
    lines = (folder / "walk_1.bvh").read_text().splitlines()
    cut = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time")) + 21
    (folder / "walk_1.bvh").write_text("\n".join(lines[:cut]) + "\n" + " ".join(lines[cut].split()[:7]))
    return folder


def empty_store(db: Path) -> str:
    """An MLflow SQLite store with its tables and no run (MLflow makes it: what a first run leaves
    when it stops before logging)."""
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{db}"
    MlflowClient(tracking_uri=uri).search_experiments()
    return uri


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="2 repeats")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    repeats = min(args.repeats, 2) if args.quick else args.repeats
    tmp = Path(tempfile.mkdtemp(prefix="sdtg-errors-"))
    env = dict(os.environ, PYTHONPATH=str(ROOT), SDTG_CACHE_DIR=str(tmp / "cache"))
    for key in ("SDTG_TRACKING_URI", "MLFLOW_TRACKING_URI"):
        env.pop(key, None)
    py = sys.executable
    run = [py, "-m", "experiments.run"]
    build = [py, "-m", "reports.build"]
    store = [f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"hydra.run.dir={tmp}/out"]
    folder = truncated_folder(tmp / "takes")
    empty = empty_store(tmp / "empty.db")
    commands = {
        "peer: python -c 'import numpy'": ([py, "-c", "import numpy"], 0),
        "peer: empty interpreter": ([py, "-c", "pass"], 0),
        "run: data.folder does not exist": (run + ["data=bvh", f"data.folder={tmp}/nowhere", *store], 2),
        "run: a truncated BVH in data.folder": (run + ["data=bvh", f"data.folder={folder}", *store], 2),
        "run: file:// tracking URI": (run + [f"tracking.uri=file://{tmp}/mlruns", f"hydra.run.dir={tmp}/out"], 2),
        "run: hmm.n_states=0": (run + ["hmm.n_states=0", *store], 2),
        "run: hmm.init=bogus": (run + ["hmm.init=bogus", *store], 2),
        "reports.build: store without runs": (build + ["--tracking-uri", empty, "--out", str(tmp / "r")], 2),
        "reports.build: store file missing": (build + ["--tracking-uri", f"sqlite:///{tmp}/no.db"], 2),
        "run: --help (stored)": (run + ["--help"], 0),
        "reports.build --help": (build + ["--help"], 0),
    }
    timed(*commands["run: --help (stored)"][:1], env, 0)        # store the help (untimed)
    times: dict[str, list] = {name: [] for name in commands}
    load0 = os.getloadavg()[0]
    for r in range(repeats):
        for name, (argv_, expect) in commands.items():
            times[name].append(timed(argv_, env, expect))
        print(f"  repeat {r + 1}/{repeats}", flush=True)
    load1 = os.getloadavg()[0]
    peer = float(np.median([w for w, _ in times["peer: python -c 'import numpy'"]]))
    rows = []
    for name, t in times.items():
        wall, cpu = np.array(t).T
        rows.append({"command": name, "wall_median_s": round(float(np.median(wall)), 3),
                     "wall_min_s": round(float(np.min(wall)), 3), "cpu_median_s": round(float(np.median(cpu)), 3),
                     "ratio_to_numpy_import": round(float(np.median(wall)) / peer, 2), "runs": len(t)})
    answers = [r for r in rows if not r["command"].startswith("peer")]
    slowest = max(answers, key=lambda r: r["wall_median_s"])
    met = all(r["wall_median_s"] <= TARGET_S for r in answers)
    meta = (f"Time to an error or --help, medians of {repeats} interleaved runs: the slowest is "
            f"'{slowest['command']}' at {slowest['wall_median_s']:.2f} s wall / {slowest['cpu_median_s']:.2f} s CPU "
            f"({slowest['ratio_to_numpy_import']:.1f}x `import numpy` = {peer:.2f} s); target <= {TARGET_S:g} s for "
            f"every one: {'met' if met else 'NOT met'}. python {platform.python_version()}, {os.cpu_count()} CPUs, "
            f"1-min load average {load0:.1f} -> {load1:.1f} ({time.strftime('%Y-%m-%d')}).")
    written = save_table(("errors_quick" if args.quick else "errors"), rows, meta)
    print(f"{'command':<40} {'wall s':>7} {'min s':>7} {'cpu s':>7} {'x numpy':>8}")
    for r in rows:
        print(f"{r['command']:<40} {r['wall_median_s']:7.3f} {r['wall_min_s']:7.3f} {r['cpu_median_s']:7.3f} "
              f"{r['ratio_to_numpy_import']:8.2f}")
    print(f"\nwrote {written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
