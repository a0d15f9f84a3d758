"""Cost of maximum-likelihood parameter generation (sdtg.synthesis.mlpg) against the number of frames T.

D = 120 in the paper's global-root layout (60 static dims -- root position and 19 joints' exp
maps -- each with a velocity partner), N = 4 states, M = 2 components, a cyclic state path of
8-frame holds.  Covariances: each structure's learner fitted on a random dense
positive-definite scatter (as in bench_structure.py), one per component.  For every structure
(diag, dtg, full, pca with k = 20) and T, the median wall time of ``mlpg_trajectory`` (dominant
components; the banded LAPACK solver, and SuperLU on the scipy.sparse system), and its
seconds per frame: constant in T means linear cost.  For dtg also ``banded+exp_maps``: the
19 joints' exp maps with body-frame angular velocities (the fixed point of several solves).  ``band_MB`` is the banded matrix's
storage, 2 n_free * T * n_free doubles (the factor needs the same).

Run:  .venv/bin/python benchmarks/bench_mlpg.py [--quick] [--repeats 3] [--threads 1]
      quick: T = 100, 300, 1000 (about a minute); full: T = 100 .. 10,000.
Writes benchmarks/results/mlpg.csv (mlpg_quick.csv with --quick) and prints the table.

Old against new:  .venv/bin/python benchmarks/bench_mlpg.py --compare [--baseline REV] [--repeats 5] [--job]
      The relinearised fixed point (exp-map Jacobians, planted feet, the floor, the accelerations
      prior) of the tree at ``REV`` (default :data:`BASELINE`, the sparse assembly) and of this tree,
      each in its own child process on the same problems: the walker's planted-feet synthesis
      (8 cycles, as ``synthesis=mlpg_planted``; pca10 as the README main job's runs, dtg, and diag
      with the sparse solver) and the dtg model above with exp maps.  Median wall and CPU seconds of ``repeats`` runs, old / new, and the largest difference of the two
      trajectories relative to their scale; ``--job`` also times the walker job
      ``experiments.run experiment=paper synthesis=mlpg_planted structure=pca10 hmm.seed=0`` with
      each tree (wall and the child's CPU).  Writes benchmarks/results/mlpg_compare.csv (and
      mlpg_job.csv), each with a .meta.txt.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

D, N, M, HOLD = 120, 4, 2, 8
STRUCTURES = ("diag", "dtg", "full", "pca")
T_FULL = (100, 300, 1000, 3000, 10_000)
T_QUICK = (100, 300, 1000)
SPARSE_MAX_T = 3000       # SuperLU is the slower of the two; spare the shared machine
EXP_MAX_T = 3000          # the exp-map fixed point: several solves, each assembled per frame
#: static dims 3..59 as 19 joints' exp maps (0..2 are the root position)
EXP_MAPS = [[3 + 3 * j, 4 + 3 * j, 5 + 3 * j] for j in range(19)]
RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parents[1]
#: The commit before the banded relinearised assembly: the old path --compare times.
BASELINE = "704499a"
#: The walker job --job times (one of the README main job's mlpg_planted runs).
JOB = ["experiment=paper", "synthesis=mlpg_planted", "structure=pca10", "hmm.seed=0"]


def make_model(structure, rng):
    import numpy as np

    from sdtg.model import StyleHMM
    from sdtg.structure import make_covariance

    learner = make_covariance(structure, **({"n_components": 20} if structure == "pca" else {}))
    A = rng.normal(size=(D, D))
    X = rng.multivariate_normal(np.zeros(D), A @ A.T / D + 0.1 * np.eye(D), size=409)
    learner.prepare(X)
    covs = []
    for _ in range(N):
        row = []
        for _ in range(M):
            Xb = X[rng.integers(0, len(X), size=len(X))]          # a bootstrap scatter per component
            row.append(learner.fit(Xb.T @ Xb / len(Xb)))
        covs.append(row)
    trans = np.full((N, N), 0.1 / (N - 1)) + np.eye(N) * (0.9 - 0.1 / (N - 1))
    return StyleHMM.from_params(np.full(N, 1 / N), trans, rng.dirichlet(np.ones(M), size=N),
                                rng.normal(size=(N, M, D, 2)), covs, structure=structure)


def timings(fn, repeats):
    import numpy as np
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.min(times))


def run(t_values, repeats):
    import numpy as np
    import pandas as pd

    from sdtg.synthesis import mlpg_trajectory

    static = np.arange(60)
    velocity = np.arange(60, 120)
    n_free = D - len(velocity)
    rows = []
    for structure in STRUCTURES:
        model = make_model(structure, np.random.default_rng(0))
        for T in t_values:
            q = np.tile(np.repeat(np.arange(N), HOLD), T // (N * HOLD) + 1)[:T]
            for solver in ("banded", "sparse", "banded+exp_maps"):
                if solver == "sparse" and T > SPARSE_MAX_T:
                    continue
                if solver == "banded+exp_maps" and (structure != "dtg" or T > EXP_MAX_T):
                    continue
                reps = repeats if T <= 1000 else 1
                kw = ({"solver": "banded", "exp_maps": EXP_MAPS} if solver == "banded+exp_maps"
                      else {"solver": solver})
                med, mn = timings(lambda: mlpg_trajectory(model, [0.5], q, static, velocity, 1 / 30, **kw), reps)
                rows.append({"structure": structure, "solver": solver, "T": T, "D": D, "n_free": n_free,
                             "seconds": med, "seconds_min": mn, "ms_per_frame": 1e3 * med / T,
                             "band_MB": 2 * n_free * T * n_free * 8 / 1e6, "repeats": reps})
                print(f"{structure:5s} {solver:6s} T={T:6d} {med:8.3f} s  {1e3 * med / T:7.3f} ms/frame",
                      file=sys.stderr, flush=True)
    return pd.DataFrame(rows)


def walker_planted_problem(structure: str = "pca10"):
    """A walker model as ``experiment=paper`` fits it (N = 4, M = 2, heading root; ``structure``
    dtg, or pca10 as the README main job's mlpg_planted runs) with the planted-feet, floor and
    accelerations side models: the call of ``synthesis=mlpg_planted``."""
    from sdtg.model import StyleHMM
    from sdtg.motion.features import PoseEncoder
    from sdtg.motion.walker import generate_walk
    from sdtg.synthesis import FloorLevels, StateAccelerations, StateContacts

    walks = [generate_walk({"arm_raise": a}, n_frames=n, fps=1000 / 30, seed=s, noise=0.3)
             for a, n, s in [(0.0, 180, 0), (1.0, 160, 1)]]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    X = enc.transform(walks)
    kind, options = ("pca", {"n_components": 10}) if structure == "pca10" else (structure, None)
    model = StyleHMM(n_states=4, n_mix=2, structure=kind, structure_options=options, n_iter=10,
                     random_state=0).fit(X, [0.0, 1.0])
    side = {"contacts": StateContacts.learn(model, enc, walks, [0.0, 1.0]),
            "accelerations": StateAccelerations.learn(model, enc, X, [0.0, 1.0]),
            "floor": FloorLevels.learn(enc, walks)}
    return model, enc, side


def worker(case: str, repeats: int, save: str):
    """One tree's timings of ``case`` (JSON on stdout); its trajectory saved to ``save``."""
    import json

    import numpy as np

    import sdtg

    if case.startswith("walker_planted"):                 # walker_planted_<structure>
        from sdtg.synthesis import synthesize
        model, enc, side = walker_planted_problem(case.rsplit("_", 1)[1])

        def job():
            return synthesize(model, [0.5], enc, n_cycles=8, method="mlpg", cycle="mean", **side).poses
    else:                                       # dtg_exp_maps_T<T>
        from sdtg.synthesis import mlpg_trajectory
        T = int(case.rsplit("T", 1)[1])
        model = make_model("dtg", np.random.default_rng(0))
        q = np.tile(np.repeat(np.arange(N), HOLD), T // (N * HOLD) + 1)[:T]

        def job():
            return mlpg_trajectory(model, [0.5], q, np.arange(60), np.arange(60, 120), 1 / 30, solver="banded",
                                   exp_maps=EXP_MAPS)
    Y = job()                                   # warm: the kernels' import, the first allocation
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        Y = job()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    np.save(save, Y)
    print(json.dumps({"wall": wall, "cpu": cpu, "T": int(len(Y)), "sdtg": str(Path(sdtg.__file__).parents[1])}))


def export_tree(rev: str, into: Path) -> Path:
    """The repository's files at ``rev`` under ``into`` (git archive)."""
    import subprocess
    into.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def tree_env(tree: Path, threads: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = str(threads)
    env.pop("SDTG_TRACKING_URI", None)
    return env


def compare(baseline: str, repeats: int, threads: int, with_job: bool, new: str | None = None):
    """Old (``baseline``) against new (this tree): see the module docstring."""
    import json
    import subprocess
    import tempfile

    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_io import child_cpu, save_table

    tmp = Path(tempfile.mkdtemp(prefix="sdtg-bench-mlpg-"))
    trees = {"old": export_tree(baseline, tmp / "old"), "new": ROOT if new is None else export_tree(new, tmp / "new")}
    rows = []
    for case in ("walker_planted_pca10", "walker_planted_dtg", "walker_planted_diag", "dtg_exp_maps_T300",
                 "dtg_exp_maps_T1000"):
        res = {}
        for name, tree in trees.items():
            out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", case, "--repeats",
                                  str(repeats), "--save", str(tmp / f"{case}_{name}.npy")],
                                 env=tree_env(tree, threads), capture_output=True, text=True)
            if out.returncode != 0:
                sys.stderr.write(out.stderr[-3000:])
                raise SystemExit(f"the {name} tree's worker failed on {case}")
            res[name] = json.loads(out.stdout.strip().splitlines()[-1])
            if Path(res[name]["sdtg"]).resolve() != tree.resolve():
                raise SystemExit(f"the {name} worker imported sdtg from {res[name]['sdtg']}, not {tree}")
            print(f"{case:20s} {name}: wall {np.median(res[name]['wall']):.3f} s, cpu {np.median(res[name]['cpu']):.3f} s",
                  file=sys.stderr, flush=True)
        Y_old, Y_new = (np.load(tmp / f"{case}_{n}.npy") for n in ("old", "new"))
        rows.append({"case": case, "T": res["new"]["T"], "repeats": repeats,
                     "old_wall_s": float(np.median(res["old"]["wall"])), "new_wall_s": float(np.median(res["new"]["wall"])),
                     "old_cpu_s": float(np.median(res["old"]["cpu"])), "new_cpu_s": float(np.median(res["new"]["cpu"])),
                     "wall_ratio": float(np.median(res["old"]["wall"]) / np.median(res["new"]["wall"])),
                     "cpu_ratio": float(np.median(res["old"]["cpu"]) / np.median(res["new"]["cpu"])),
                     "max_rel_diff": float(np.abs(Y_new - Y_old).max() / np.abs(Y_old).max())})
    meta = (f"bench_mlpg --compare: old = {baseline} (sparse W'PW assembly), new = {new or 'the working tree'}; "
            f"median of {repeats} runs after one warm run, BLAS threads {threads}, "
            f"load average (1 min) at the end {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    save_table("mlpg_compare", rows, meta)
    print(_table(rows))
    if with_job:
        job_rows = []
        for name, tree in trees.items():
            store = tmp / f"job_{name}"
            argv = [sys.executable, "-m", "experiments.run", *JOB, f"tracking.uri=sqlite:///{store}/mlflow.db",
                    f"tracking.artifact_location={store}/art", f"hydra.run.dir={store}/run"]
            c0, t0 = child_cpu(), time.perf_counter()
            done = subprocess.run(argv, cwd=tree, env=tree_env(tree, threads), capture_output=True, text=True)
            wall, cpu = time.perf_counter() - t0, child_cpu() - c0
            if done.returncode != 0:
                sys.stderr.write(done.stderr[-3000:])
            job_rows.append({"tree": name, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "exit": done.returncode,
                             "load_avg_1min": round(os.getloadavg()[0], 1)})
            print(f"job {name}: wall {wall:.1f} s, cpu {cpu:.1f} s", file=sys.stderr, flush=True)
        job_rows.append({"tree": "old / new", "wall_s": round(job_rows[0]["wall_s"] / job_rows[1]["wall_s"], 2),
                         "cpu_s": round(job_rows[0]["cpu_s"] / job_rows[1]["cpu_s"], 2), "exit": "",
                         "load_avg_1min": ""})
        save_table("mlpg_job", job_rows, f"bench_mlpg --compare --job: python -m experiments.run {' '.join(JOB)}, "
                   f"old = {baseline}, new = {new or 'the working tree'}, one after the other in one run; "
                   f"BLAS threads {threads}; cpu = the job process's user + system seconds")
        print(_table(job_rows))


def _table(rows) -> str:
    import pandas as pd
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        return pd.DataFrame(rows).to_string(index=False, float_format=lambda v: f"{v:.3g}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="T = 100, 300, 1000 only")
    parser.add_argument("--repeats", type=int, default=3, help="runs per timing for T <= 1000 (median)")
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads (set before numpy loads)")
    parser.add_argument("--compare", action="store_true", help="old (--baseline) against new, each in a child")
    parser.add_argument("--baseline", default=BASELINE, help="the old tree's git revision (--compare)")
    parser.add_argument("--new", help="--compare: the new tree's git revision (default: the working tree)")
    parser.add_argument("--job", action="store_true", help="--compare: also time the walker mlpg_planted job")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--save", help=argparse.SUPPRESS)
    args = parser.parse_args()
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.threads)
    if args.worker:
        return worker(args.worker, args.repeats, args.save)
    if args.compare:
        return compare(args.baseline, args.repeats, args.threads, args.job, args.new)
    import pandas as pd

    df = run(T_QUICK if args.quick else T_FULL, args.repeats)
    df.insert(2, "blas_threads", args.threads)
    df.insert(3, "load_avg_1min", round(os.getloadavg()[0], 2))  # the machine is shared
    out = RESULTS / ("mlpg_quick.csv" if args.quick else "mlpg.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(df.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"\nsaved {out}")


if __name__ == "__main__":
    main()
