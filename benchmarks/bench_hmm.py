"""Cost of a StyleHMM EM iteration per structure, against hmmlearn's GMMHMM, and its scaling.

Not a timed test: prints tables and writes

    benchmarks/results/hmm.csv          paper-size problem, every structure + hmmlearn full/diag
    benchmarks/results/hmm_scaling.csv  seconds per iteration and peak memory vs T, D, N, M

Paper-size problem (paper section III): two sequences of 220 and 189 frames (409), D = 120,
N = 4 states, M = 2 components, styles 0 and 1.  Data: random-walk-like synthetic frames
(identical for every model and the peer) and, when ``sdtg.motion.walker`` is importable, the
procedural walker encoded as the paper's 120-D pose vectors.

Method.  Seconds per iteration: ours from ``history_[i]["seconds"]`` (M-step + E-step,
structure learning included; initialisation excluded); hmmlearn's from E-step start to
M-step end of every iteration, measured by a thin subclass of GMMHMM (initialisation
excluded likewise).  All fits run ``--repeats`` times round-robin so background load hits
every model alike; ``sec_per_iter`` is the minimum over all iterations of all repeats (the
robust figure on a shared machine), ``sec_per_iter_median`` the median.  The scaling grid
reports the minimum over ``--scaling-iters`` iterations of one fit.  Peak memory: tracemalloc peak of
a separate fit (numpy reports its buffers to tracemalloc).  Both libraries add 1e-3 to every
covariance diagonal on the random-walk data (hmmlearn's ``min_covar`` default; ours
``structure_options={"regularization": 1e-3}``) so full covariances of 51 frames in 120-D
stay invertible for the comparison.  BLAS threads are limited to ``--threads`` (default 1:
these are small matrices, and on a shared machine OpenBLAS threading is slower, not faster).

Usage::

    python benchmarks/bench_hmm.py [--quick] [--iters 5] [--repeats 3] [--threads 1]
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sdtg.exceptions import FitFailure  # noqa: E402
from sdtg.model import StyleHMM  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
STRUCTURES = ["full", "diag", "tree", "dtg", "pca"]
PCA_OPTIONS = {"n_components": 10}


def random_walk(lengths=(220, 189), D=120, seed=0):
    """Random-walk-like sequences with a style offset: smooth drift + frame noise."""
    rng = np.random.default_rng(seed)
    scale = rng.uniform(0.2, 2.0, size=D)
    seqs = []
    for k, T in enumerate(lengths):
        drift = 0.15 * np.cumsum(rng.standard_normal((T, D)), axis=0)
        seqs.append(scale * (drift + 0.5 * rng.standard_normal((T, D))) + k * scale)
    styles = np.linspace(0.0, 1.0, len(lengths)) if len(lengths) > 1 else np.zeros(1)
    return seqs, styles


def walker_data():
    try:
        from sdtg.motion.features import PoseEncoder
        from sdtg.motion.walker import generate_walk
    except ImportError:
        return None
    walks = [generate_walk(style={"arm_raise": 0.0}, n_frames=220),
             generate_walk(style={"arm_raise": 1.0}, n_frames=189)]
    enc = PoseEncoder(joints="paper19", fps=1000 / 30).fit(walks)
    return [enc.transform(w) for w in walks], np.array([0.0, 1.0])


def ours_options(structure, regularization):
    opts = dict(PCA_OPTIONS) if structure == "pca" else {}
    if regularization:
        opts["regularization"] = regularization
    return opts or None


def fit_ours(seqs, styles, structure, N, M, iters, regularization):
    """One fit; returns (per-iteration seconds, status, model)."""
    model = StyleHMM(n_states=N, n_mix=M, structure=structure, n_iter=iters, tol=-np.inf,
                     random_state=0, structure_options=ours_options(structure, regularization))
    status = "ok"
    try:
        model.fit(seqs, styles)
    except FitFailure as e:
        status = f"{e.reason}: {str(e)[:90]}"
    return [h["seconds"] for h in model.history_[1:]], status, model


def memory_ours(seqs, styles, structure, N, M, iters, regularization):
    model = StyleHMM(n_states=N, n_mix=M, structure=structure, n_iter=iters, tol=-np.inf,
                     random_state=0, structure_options=ours_options(structure, regularization))
    tracemalloc.start()
    try:
        model.fit(seqs, styles)
    except FitFailure:
        pass
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2 ** 20


def hmmlearn_model(ct, N, M, n_iter):
    """hmmlearn's GMMHMM, instrumented: each EM iteration (E-step + M-step) is timed."""
    from hmmlearn.hmm import GMMHMM

    class TimedGMMHMM(GMMHMM):
        def _do_estep(self, X, lengths):
            self._t_start = time.perf_counter()
            return super()._do_estep(X, lengths)

        def _do_mstep(self, stats):
            super()._do_mstep(stats)
            self.iteration_seconds_.append(time.perf_counter() - self._t_start)

    m = TimedGMMHMM(n_components=N, n_mix=M, covariance_type=ct, n_iter=n_iter, tol=-np.inf,
                    random_state=0, init_params="stmcw", params="stmcw")
    m.iteration_seconds_ = []
    return m


def fit_hmmlearn(seqs, ct, N, M, iters):
    """One fit; returns (per-iteration seconds, final log-likelihood)."""
    X, lengths = np.concatenate(seqs), [len(s) for s in seqs]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = hmmlearn_model(ct, N, M, iters).fit(X, lengths)
    return list(m.iteration_seconds_), float(m.monitor_.history[-1])


def interleaved(runs, repeats):
    """Run every job ``repeats`` times round-robin (so background load hits all alike).

    ``runs`` maps a key to a zero-argument callable returning (seconds list, info).
    Returns key -> (min seconds, median seconds, info of the last run).
    """
    secs = {k: [] for k in runs}
    info = {}
    for _ in range(repeats):
        for k, job in runs.items():
            s, info[k] = job()
            secs[k].extend(s)
    return {k: (float(np.min(v)) if v else np.nan, float(np.median(v)) if v else np.nan, info[k])
            for k, v in secs.items()}


def memory_hmmlearn(seqs, ct, N, M, iters):
    X, lengths = np.concatenate(seqs), [len(s) for s in seqs]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tracemalloc.start()
        hmmlearn_model(ct, N, M, iters).fit(X, lengths)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak / 2 ** 20


def print_table(rows, columns):
    widths = [max(len(c), *(len(_fmt(r[c])) for r in rows)) for c in columns]
    print("  ".join(c.ljust(w) for c, w in zip(columns, widths)))
    for r in rows:
        print("  ".join(_fmt(r[c]).ljust(w) for c, w in zip(columns, widths)))


def _fmt(v):
    if isinstance(v, float):
        return "nan" if np.isnan(v) else f"{v:.4g}"
    return str(v)


def write_csv(path, rows, columns):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({c: r[c] for c in columns})


def paper_size(args):
    rows = []
    seqs, styles = random_walk()
    N, M = 4, 2
    base = {"T": 409, "D": 120, "N": N, "M": M, "threads": args.threads}

    def ours(data_seqs, data_styles, s, reg):
        def job():
            t, status, model = fit_ours(data_seqs, data_styles, s, N, M, args.iters, reg)
            ll = model.history_[-1]["log_likelihood"] if model.history_ else np.nan
            return t, (status, ll)
        return job

    def peer(ct):
        def job():
            t, ll = fit_hmmlearn(seqs, ct, N, M, args.iters)
            return t, ("ok", ll)
        return job

    runs = {("randomwalk", "sdtg", s): ours(seqs, styles, s, 1e-3) for s in STRUCTURES}
    runs.update({("randomwalk", "hmmlearn", ct): peer(ct) for ct in ("full", "diag")})
    walk = walker_data()
    if walk is not None:
        runs.update({("walker", "sdtg", s): ours(*walk, s, 0.0) for s in STRUCTURES})
    for (data, lib, s), (tmin, tmed, (status, ll)) in interleaved(runs, args.repeats).items():
        if data == "randomwalk":
            mem = (memory_ours(seqs, styles, s, N, M, 2, 1e-3) if lib == "sdtg"
                   else memory_hmmlearn(seqs, s, N, M, 2))
        else:
            mem = np.nan
        rows.append({"data": data, "library": lib, "structure": s, **base, "sec_per_iter": tmin,
                     "sec_per_iter_median": tmed, "peak_MB": mem, "final_loglik": ll,
                     "status": status})
    return rows


def scaling(args):
    rows = []
    base = {"T": 409, "D": 120, "N": 4, "M": 2}
    if args.quick:
        grid = {"T": [409, 818, 1636], "D": [30, 60, 120], "N": [2, 4, 8], "M": [1, 2, 4]}
    else:
        grid = {"T": [409, 818, 1636, 3272], "D": [30, 60, 120, 240], "N": [2, 4, 8, 16],
                "M": [1, 2, 4]}
    for knob, values in grid.items():
        for v in values:
            cfg = {**base, knob: v}
            reps = cfg["T"] // 409
            lengths = [220, 189] * reps
            seqs, styles = random_walk(lengths, cfg["D"], seed=1)
            for s in ("full", "diag", "dtg"):
                t, status, _ = fit_ours(seqs, styles, s, cfg["N"], cfg["M"], args.scaling_iters, 1e-3)
                sec = float(np.min(t)) if t else np.nan
                mem = memory_ours(seqs, styles, s, cfg["N"], cfg["M"], 1, 1e-3)
                rows.append({"knob": knob, "value": v, **cfg, "structure": s, "sec_per_iter": sec,
                             "peak_MB": mem, "status": status, "threads": args.threads})
                print(f"  scaling {knob}={v:<5} {s:5s} {sec:8.4f} s/iter  {mem:8.2f} MB  {status}",
                      flush=True)
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--iters", type=int, default=5, help="EM iterations timed per fit")
    p.add_argument("--scaling-iters", type=int, default=3)
    p.add_argument("--repeats", type=int, default=5, help="round-robin repeats of every fit")
    p.add_argument("--threads", type=int, default=1, help="BLAS threads (threadpoolctl)")
    p.add_argument("--quick", action="store_true", help="smaller scaling grid")
    p.add_argument("--skip-scaling", action="store_true")
    args = p.parse_args(argv)
    try:
        from threadpoolctl import threadpool_limits
        limiter = threadpool_limits(limits=args.threads, user_api="blas")
    except ImportError:
        limiter = None
        print("threadpoolctl not available: BLAS threads not limited", file=sys.stderr)

    load0 = os.getloadavg()[0]
    rows = paper_size(args)
    load1 = os.getloadavg()[0]
    for r in rows:
        r["load_avg"] = round(max(load0, load1), 2)
    cols = ["data", "library", "structure", "T", "D", "N", "M", "sec_per_iter",
            "sec_per_iter_median", "peak_MB", "final_loglik", "status", "threads", "load_avg"]
    print(f"\nPaper-size problem (T = 220 + 189, D = 120, N = 4, M = 2); {os.cpu_count()} CPUs, "
          f"1-min load average {load0:.1f} -> {load1:.1f}")
    print_table(rows, cols)
    write_csv(RESULTS / "hmm.csv", rows, cols)

    rw = {(r["library"], r["structure"]): r for r in rows if r["data"] == "randomwalk"}
    ours_full, peer_full = rw[("sdtg", "full")]["sec_per_iter"], rw[("hmmlearn", "full")]["sec_per_iter"]
    ours_diag, peer_diag = rw[("sdtg", "diag")]["sec_per_iter"], rw[("hmmlearn", "diag")]["sec_per_iter"]
    dtg = rw[("sdtg", "dtg")]["sec_per_iter"]
    ratios = [f"full: hmmlearn / sdtg = {peer_full / ours_full:.1f}x (target >= 5x)",
              f"diag: hmmlearn / sdtg = {peer_diag / ours_diag:.1f}x",
              f"dtg / full (sdtg) = {dtg / ours_full:.2f}x (target <= 3x)"]
    print("\n" + "\n".join(ratios))
    # The ratios head the README table (benchmarks/update_readme.py reads NAME.meta.txt).
    (RESULTS / "hmm.meta.txt").write_text(
        "Seconds per EM iteration, same data and machine, BLAS threads = "
        f"{args.threads}, 1-min load average {max(load0, load1):.1f}: " + "; ".join(ratios) + ".\n")

    if not args.skip_scaling:
        print("\nScaling (random-walk data, one knob at a time from T=409, D=120, N=4, M=2)")
        srows = scaling(args)
        scols = ["knob", "value", "T", "D", "N", "M", "structure", "sec_per_iter", "peak_MB",
                 "status", "threads"]
        write_csv(RESULTS / "hmm_scaling.csv", srows, scols)
        tr = [r for r in srows if r["knob"] == "T"]
        for s in ("full", "diag", "dtg"):
            rs = [r for r in tr if r["structure"] == s]
            if len(rs) >= 2:
                a, b = rs[0], rs[-1]
                print(f"T x{b['T'] / a['T']:.0f}: {s:5s} time x{b['sec_per_iter'] / a['sec_per_iter']:.2f}, "
                      f"peak memory x{b['peak_MB'] / a['peak_MB']:.2f}")
    print(f"\nwrote {RESULTS / 'hmm.csv'}" + ("" if args.skip_scaling else f" and {RESULTS / 'hmm_scaling.csv'}"))
    if limiter is not None:
        limiter.restore_original_limits()


if __name__ == "__main__":
    main()
