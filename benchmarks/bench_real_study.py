"""Wall time of the README's real-data study: ``experiment=real_pairs``, then its report.

    python benchmarks/bench_real_study.py              # seed 0 of every pair, structure and method (1/3), x 3
    python benchmarks/bench_real_study.py --full       # the whole preset (its job count: experiments.run --help)
    python benchmarks/bench_real_study.py --quick      # one pair, one structure, one seed (checks the script)
    python benchmarks/bench_real_study.py --from-store sqlite:////tmp/h-ev20/mlflow.db --load-log /tmp/h-ev20/load.log
                                                       # the whole preset's tracked wall time, no rerun

The whole study is :data:`FULL_JOBS` jobs (5 pairs x 5 structures x 3 seeds x 2 synthesis methods, read from the preset);
by default one EM seed of every pair, structure and method is run (a third: seeds change only
the EM start, so a seed costs what another does) and the sweep's time is extrapolated by the job
count; the table says which rows are measured and which extrapolated.  ``--from-store`` reruns
nothing: it reads the newest sweep of the preset already tracked in a store (a whole one: its
parent run's ``sweep_seconds``, the sweep's own clock from launch to its last job; one still
running or stopped: launch to its newest job's end, extrapolated by the job count, said so) and
times only the report built on it; ``--load-log`` (lines ``<unix seconds> <1-min load>``, e.g. sampled every
30 s while the sweep ran) adds the machine's load over the sweep's span to the meta line.  Each command runs in a fresh temporary tracking store, timed from process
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
def preset_jobs(name: str) -> int:
    """Jobs of the sweep preset ``conf/experiment/<name>.yaml`` (as ``--help`` counts them)."""
    from experiments.presets import experiment_presets

    (preset,) = [p for p in experiment_presets() if p.name == name]
    return preset.jobs


FULL_JOBS = preset_jobs("real_pairs")
SUBSETS = {"full": ([], FULL_JOBS), "seed0": (["hmm.seed=0"], FULL_JOBS // 3),
           "quick": (["data.pair=0", "structure=dtg", "hmm.seed=0"], 2)}
#: The sweeps of the README's command read by --from-store, in its order: (preset, jobs of the whole preset).
#: Claim 1's control (the training-size axis) first: the report judges claim 1 with it.
README_SWEEPS = (("training_size", preset_jobs("training_size")), ("real_pairs", FULL_JOBS))
#: Command-line options naming where a sweep was stored, left out of the command the README shows.
STORE_OPTIONS = ("tracking.", "hydra.sweep.dir=")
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


def tracked_sweep(uri: str, preset: str = "real_pairs", full_jobs: int = FULL_JOBS) -> dict:
    """The newest sweep of the study in ``uri``: its id, its wall time so far, jobs done of the preset's.

    A finished sweep of every job gives its tracked ``sweep_seconds`` (the sweep's own clock from
    launch to its last job; ``complete`` True).  One still running (or stopped) gives the time from its
    parent run's start to its newest job's end and the jobs that ended by then (``complete`` False),
    for the caller to extrapolate: the preset varies the seed outermost, so finished jobs are whole
    seeds of every pair, structure and method first.

    Raises
    ------
    SystemExit
        No sweep of the study in the store, or none of its jobs has ended.
    """
    from mlflow.tracking import MlflowClient

    from reports.studies.runs import _search, study_sweeps

    client = MlflowClient(tracking_uri=uri)
    sweeps = study_sweeps(uri, preset)
    if not sweeps:
        raise SystemExit(f"no sweep of experiment={preset} in {uri}")
    s = sweeps[0]
    run = client.get_run(s.run_id)
    m, start = run.data.metrics, run.info.start_time / 1000.0
    command = " ".join(w for w in s.command.split() if not w.startswith(STORE_OPTIONS))
    jobs = int(m.get("n_runs", 0) + m.get("n_reused", 0))
    parallel = launcher_jobs(run.data.tags.get("sdtg.sweep_dir", ""))
    if "sweep_seconds" in m and jobs == full_jobs:
        return {"sweep_id": s.run_id, "seconds": float(m["sweep_seconds"]), "done": jobs,
                "n_reused": int(m.get("n_reused", 0)), "start": start, "end": start + float(m["sweep_seconds"]),
                "command": command, "complete": True, "n_jobs": parallel}
    done = _search(uri, s.experiment_id, f"tags.`sdtg.sweep_id` = '{s.run_id}' AND tags.`sdtg.role` = 'job'")
    done = done[done["status"].isin(["FINISHED", "FAILED"])] if not done.empty else done
    if done.empty:
        raise SystemExit(f"sweep {s.run_id} of experiment={preset} in {uri} has no finished job yet")
    end = done["end_time"].max().timestamp()
    return {"sweep_id": s.run_id, "seconds": end - start, "done": len(done), "n_reused": 0, "start": start,
            "end": end, "command": command, "complete": False, "n_jobs": parallel}


def launcher_jobs(sweep_dir: str) -> str:
    """Jobs the sweep ran in parallel (``hydra.launcher.n_jobs`` of its ``multirun.yaml``), "?" when unreadable
    (the tag ``sdtg.n_jobs`` counts the sweep's jobs, not its parallelism)."""
    import yaml

    try:
        cfg = yaml.safe_load((Path(sweep_dir) / "multirun.yaml").read_text())
        return str(cfg["hydra"]["launcher"]["n_jobs"])
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return "?"


def load_over(log: Path, start: float, end: float) -> str:
    """``load 9.1-16.2 (mean 13.0, 57 samples)`` of a load log's samples within [start, end]."""
    samples = []
    for line in log.read_text().splitlines():
        parts = line.split()
        if len(parts) == 2:
            t, v = float(parts[0]), float(parts[1])
            if start <= t <= end:
                samples.append(v)
    if not samples:
        return f"no load samples of {log} within the sweep's span"
    return (f"1-min load average {min(samples):.1f}-{max(samples):.1f} over the sweep (mean "
            f"{sum(samples) / len(samples):.1f}, {len(samples)} samples of {log.name})")


def sweep_rows(preset: str, full_jobs: int, sweep: dict) -> tuple[list[dict], float]:
    """The table rows of one tracked sweep (:func:`tracked_sweep`) and its (extrapolated) seconds."""
    short = sweep["sweep_id"][:8]
    if sweep["complete"]:
        return [{"step": f"sweep experiment={preset} ({full_jobs} jobs; tracked sweep_seconds of sweep {short}, "
                         f"{sweep['n_reused']} reused)", "wall_s": round(sweep["seconds"], 1), "measured": "yes",
                 "exit": 0}], sweep["seconds"]
    scale = full_jobs / sweep["done"]
    return [{"step": f"sweep experiment={preset}: its first {sweep['done']} of {full_jobs} jobs (sweep {short}, "
                     "launch to the newest job's end, tracked run times)", "wall_s": round(sweep["seconds"], 1),
             "measured": "yes", "exit": 0},
            {"step": f"sweep experiment={preset} ({full_jobs} jobs), extrapolated x {scale:.3g}",
             "wall_s": round(sweep["seconds"] * scale, 1), "measured": "no", "exit": 0}], sweep["seconds"] * scale


def from_store(uri: str, load_log: Path | None) -> int:
    """The README's table from the newest tracked sweeps of :data:`README_SWEEPS` in ``uri`` (see the module
    docstring); the report it builds on the study's sweep is kept (its folder is printed)."""
    sweeps = [(preset, jobs, tracked_sweep(uri, preset, jobs)) for preset, jobs in README_SWEEPS]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("SDTG_TRACKING_URI", None)
    tmp = Path(tempfile.mkdtemp(prefix="sdtg-realstudy-"))
    study = sweeps[-1][2]
    r, rc = timed([sys.executable, "-m", "reports.build", "--tracking-uri", uri, "--experiment", EXPERIMENT,
                   "--sweep-id", study["sweep_id"], "--no-log", "--out", str(tmp / "report")], env,
                  tmp / "report.log")
    rows, total, loads = [], 0.0, []
    for preset, jobs, sweep in sweeps:
        more, seconds = sweep_rows(preset, jobs, sweep)
        rows += more
        total += seconds
        if load_log:
            loads.append(f"{preset}: {load_over(load_log, sweep['start'], sweep['end'])}")
    complete = all(s["complete"] for _, _, s in sweeps)
    rows += [{"step": f"reports.build --experiment {EXPERIMENT} --sweep-id <the real_pairs sweep> (on its "
                      f"{study['done']} runs)", "wall_s": round(r, 1), "measured": "yes", "exit": rc},
             {"step": "total: the sweeps' wall times added (the command runs them one after the other)"
                      + ("" if complete else ", extrapolated"), "wall_s": round(total + r, 1),
              "measured": "yes" if complete else "no", "exit": rc}]
    load = "; ".join(loads) if loads else "load during the sweeps not recorded"
    (_, _, first), (_, _, last) = sweeps[0], sweeps[-1]
    overlap = max(0.0, min(first["end"], last["end"]) - max(first["start"], last["start"]))
    parallel = ", ".join(f"{p} {s['n_jobs']} jobs in parallel" for p, _, s in sweeps)
    meta = (f"python {platform.python_version()}, {os.cpu_count()} CPUs visible; {parallel}"
            + (f", the two sweeps overlapping for {overlap / 60:.0f} min" if overlap > 0 else ", one after the other")
            + f"; {load}; sweeps of "
            f"{time.strftime('%Y-%m-%d', time.gmtime(study['start']))}: "
            + "; ".join(f"`{s['command']}`" for _, _, s in sweeps))
    print(f"report built in {tmp / 'report'}")
    return write(rows, meta, "real_study")


def write(rows: list[dict], meta: str, name: str) -> int:
    """Save ``rows`` as ``benchmarks/results/<name>.csv`` with ``meta`` beside, and print them."""
    out = RESULTS / name
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["step", "wall_s", "measured", "exit"])
        w.writeheader()
        w.writerows(rows)
    out.with_suffix(".meta.txt").write_text(meta + "\n")
    print(meta)
    for row in rows:
        print(f"{row['step']:<90} {row['wall_s']:>9.1f} s  measured {row['measured']:<3}  exit {row['exit']}")
    return max(int(row["exit"]) for row in rows)


def main(argv=None) -> int:
    args = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = args.add_mutually_exclusive_group()
    group.add_argument("--full", action="store_true", help=f"run all {FULL_JOBS} jobs")
    group.add_argument("--quick", action="store_true", help="2 jobs: checks the script")
    group.add_argument("--from-store", metavar="URI", help="read the tracked whole sweep of the study in this "
                       "tracking store (no rerun) and time its report")
    args.add_argument("--load-log", type=Path, help="with --from-store: '<unix s> <load>' samples taken while it ran")
    opts = args.parse_args(argv)
    if opts.from_store:
        return from_store(opts.from_store, opts.load_log)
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
    return max(write(rows, meta, "real_study" if subset != "quick" else "real_study_quick"), rc, rc2)


if __name__ == "__main__":
    sys.exit(main())
