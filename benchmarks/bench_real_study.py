"""Wall time of the README's real-data study: ``experiment=real_pairs``, then its report.

    python benchmarks/bench_real_study.py              # seed 0 of every pair, structure and method (1/3), x 3
    python benchmarks/bench_real_study.py --full       # the whole preset (210 jobs)
    python benchmarks/bench_real_study.py --quick      # one pair, one structure, one seed (checks the script)

The whole study is 210 jobs (5 pairs x 7 structures x 3 seeds x 2 synthesis methods); on a
shared 2-core machine that is hours, so by default one EM seed of every pair, structure and
method is run (70 jobs: seeds change only the EM start, so a seed costs what another does) and
the sweep's time is extrapolated by the job count; the table says which rows are measured and
which extrapolated.  Each command runs in a fresh temporary tracking store, timed from process
start to exit, with ``hydra/launcher=joblib hydra.launcher.n_jobs=2`` as the preset sets it.
Saves ``benchmarks/results/real_study.csv`` (+ ``real_study.meta.txt``);
``benchmarks/update_readme.py`` copies it into the README.  The machine's load is recorded
beside the numbers: on a shared box they are an upper bound.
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
#: The README's real study (keep in step with the README's command).
STUDY = ["experiment=real_pairs"]
#: Jobs of the whole preset, and of each subset run here.
FULL_JOBS = 5 * 7 * 3 * 2
SUBSETS = {"full": ([], FULL_JOBS), "seed0": (["hmm.seed=0"], FULL_JOBS // 3),
           "quick": (["data.pair=0", "structure=dtg", "hmm.seed=0"], 2)}
#: The experiment the study's runs land in (the data set's label).
EXPERIMENT = "bandai_dataset1_walk"


def timed(argv: list[str], env: dict, log: Path) -> tuple[float, int]:
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        done = subprocess.run(argv, cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        sys.stderr.write(log.read_text()[-3000:])
    return seconds, done.returncode


def main(argv=None) -> int:
    args = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = args.add_mutually_exclusive_group()
    group.add_argument("--full", action="store_true", help="run all 210 jobs")
    group.add_argument("--quick", action="store_true", help="2 jobs: checks the script")
    opts = args.parse_args(argv)
    subset = "full" if opts.full else "quick" if opts.quick else "seed0"
    overrides, n_jobs = SUBSETS[subset]
    tmp = Path(tempfile.mkdtemp(prefix="sdtg-realstudy-"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("SDTG_TRACKING_URI", None)
    uri = f"sqlite:///{tmp}/mlflow.db"
    store = [f"tracking.uri={uri}", f"tracking.artifact_location={tmp}/art", f"hydra.sweep.dir={tmp}/sweep"]
    sweep = [*STUDY, *overrides]
    rows = []
    s, rc = timed([sys.executable, "-m", "experiments.run", *sweep, *store], env, tmp / "sweep.log")
    rows.append({"step": f"sweep {' '.join(sweep)} ({n_jobs} of {FULL_JOBS} jobs)", "wall_s": round(s, 1),
                 "measured": "yes", "exit": rc})
    if n_jobs != FULL_JOBS:
        rows.append({"step": f"sweep {' '.join(STUDY)} ({FULL_JOBS} jobs), extrapolated x {FULL_JOBS / n_jobs:g}",
                     "wall_s": round(s * FULL_JOBS / n_jobs, 1), "measured": "no", "exit": rc})
    r, rc2 = timed([sys.executable, "-m", "reports.build", "--tracking-uri", uri, "--experiment", EXPERIMENT,
                    "--out", str(tmp / "report")], env, tmp / "report.log")
    rows.append({"step": f"reports.build --experiment {EXPERIMENT} (on the {n_jobs} runs)", "wall_s": round(r, 1),
                 "measured": "yes", "exit": rc2})
    load = os.getloadavg()[0]
    meta = (f"{'' if subset == 'full' else subset + ' subset: '}python {platform.python_version()}, "
            f"{os.cpu_count()} CPUs visible, 2 jobs in parallel, 1-min load average {load:.1f} at the end "
            f"of the run ({time.strftime('%Y-%m-%d')}); store and logs in {tmp}")
    out = RESULTS / ("real_study" if subset != "quick" else "real_study_quick")
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["step", "wall_s", "measured", "exit"])
        w.writeheader()
        w.writerows(rows)
    out.with_suffix(".meta.txt").write_text(meta + "\n")
    print(meta)
    for row in rows:
        print(f"{row['step']:<90} {row['wall_s']:>9.1f} s  measured {row['measured']:<3}  exit {row['exit']}")
    return max(rc, rc2)


if __name__ == "__main__":
    sys.exit(main())
