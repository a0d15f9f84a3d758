"""One EM iteration: sdtg full/diag/dtg against hmmlearn's GMMHMM full/diag and the FLOP bound.

Not a timed test: prints a table and writes

    benchmarks/results/hmm.csv, hmm.meta.txt   the comparison (README block ``bench:hmm``)
    benchmarks/results/hmm_scaling.csv         with ``--scaling``: seconds and peak memory vs T, D, N, M

Problem (issue 15): two sequences of ``--frames`` (default 2000) frames, D = 120, N = 4 states,
M = 2 components, styles 0 and 1, random-walk-like synthetic frames identical for every
library.  Both libraries add 1e-3 to every covariance diagonal (hmmlearn's ``min_covar``
default; ours ``structure_options={"regularization": 1e-3}``).  BLAS threads = ``--threads``
(default 1, through threadpoolctl).

Method.  Each library's own iteration boundaries, never differences of whole fits
(hmmlearn's k-means initialisation varies more than three iterations cost):

* sdtg: ``history_[i]["seconds"]`` for i >= 1 -- re-seeding, M-step (structure learning
  included) and E-step of iteration i; the initialisation is record 0 and excluded.  The
  time spent in forward-backward inside those iterations is measured too (by wrapping
  the function the E-step calls, when it exists), to show what the statistics cost alone.
* hmmlearn: from the start of ``_do_estep`` to the end of ``_do_mstep`` of every
  iteration (a thin subclass records both).
* FLOP bound: the two dense products a full-covariance iteration cannot avoid for each of
  the N M components -- the scatter (D x T)(T x D) and the quadratic form (T x D)(D x D)
  -- timed as 1-thread ``numpy`` matmuls of exactly those shapes in the same run; the bound
  is N M (t_scatter + t_quadratic).

Every job runs ``--repeats`` times round-robin so background load hits all alike; the
figures are medians over all iterations of all repeats (minimum alongside).  A warm-up fit
of every structure first loads the compiled kernels (numba's disk cache).

Targets (issue 15, at 2 x 2000 frames, 1 thread): full >= 20x faster than hmmlearn full;
diag >= 1.5x faster than hmmlearn diag; a DTG iteration <= 1.2x our full; full within 3x
of the FLOP bound.

Usage::

    python benchmarks/bench_hmm.py [--quick] [--frames 2000] [--iters 3] [--repeats 5]
                                   [--threads 1] [--scaling]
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


OURS = ["full", "diag", "dtg"]
PEERS = ["full", "diag"]
N_STATES, N_MIX, DIM = 4, 2, 120


class ForwardBackwardTimer:
    """Wraps the forward-backward the E-step calls and adds up its seconds (if present)."""

    def __init__(self):
        import sdtg.model.base as hmm_module   # the E-step (BaseStyleHMM._do_estep) calls it there
        self.module, self.seconds = hmm_module, 0.0
        self.original = getattr(hmm_module, "forward_backward_batch", None)

    def __enter__(self):
        if self.original is not None:
            original = self.original

            def timed(*a, **k):
                t0 = time.perf_counter()
                try:
                    return original(*a, **k)
                finally:
                    self.seconds += time.perf_counter() - t0
            self.module.forward_backward_batch = timed
        return self

    def __exit__(self, *exc):
        if self.original is not None:
            self.module.forward_backward_batch = self.original


def ours_job(seqs, styles, structure, iters):
    def job():
        model = StyleHMM(n_states=N_STATES, n_mix=N_MIX, structure=structure, n_iter=iters,
                         tol=-np.inf, random_state=0,
                         structure_options=ours_options(structure, 1e-3))
        status = "ok"
        fb = []
        timer = ForwardBackwardTimer()
        # Per-iteration forward-backward time: the timer's total at each history record.
        marks = []
        model.callback = lambda m, rec: marks.append(timer.seconds)
        with timer:
            try:
                model.fit(seqs, styles)
            except FitFailure as e:
                status = f"{e.reason}: {str(e)[:90]}"
        fb = list(np.diff(marks)) if timer.original is not None else []
        secs = [h["seconds"] for h in model.history_[1:]]
        ll = model.history_[-1]["log_likelihood"] if model.history_ else np.nan
        # The iteration less its forward-backward, iteration by iteration.
        rest = [a - b for a, b in zip(secs, fb)] if len(fb) == len(secs) else []
        return secs, {"status": status, "final_loglik": ll, "fb": fb, "rest": rest}
    return job


def peer_job(seqs, ct, iters):
    def job():
        X, lengths = np.concatenate(seqs), [len(s) for s in seqs]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = hmmlearn_model(ct, N_STATES, N_MIX, iters).fit(X, lengths)
        return list(m.iteration_seconds_), {"status": "ok", "final_loglik": float(m.monitor_.history[-1]),
                                            "fb": [], "rest": []}
    return job


def flop_bound_job(T, D, NM, inner=5):
    """N M (t_scatter + t_quadratic) of 1-thread matmuls of the iteration's shapes."""
    rng = np.random.default_rng(0)
    A = rng.standard_normal((T, D))
    K = rng.standard_normal((D, D))
    K = K @ K.T

    def timed(f):
        ts = []
        for _ in range(inner):
            t0 = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t0)
        return float(np.median(ts))

    def job():
        t_scatter = timed(lambda: A.T @ A)
        t_quad = timed(lambda: A @ K)
        return [NM * (t_scatter + t_quad)], {"status": "ok", "final_loglik": np.nan, "fb": [], "rest": [],
                                             "gflops": NM * 4.0 * T * D * D / 1e9 / (NM * (t_scatter + t_quad))}
    return job


def interleaved(runs, repeats):
    """Every job ``repeats`` times round-robin; key -> (all seconds, info of each run)."""
    secs = {k: [] for k in runs}
    infos = {k: [] for k in runs}
    for r in range(repeats):
        for k, job in runs.items():
            s, info = job()
            secs[k].extend(s)
            infos[k].append(info)
            print(f"  repeat {r + 1}/{repeats} {k[0]:8s} {k[1]:10s} median "
                  f"{np.median(s) if s else np.nan:8.4f} s/iter", flush=True)
    return secs, infos


def comparison(args):
    lengths = (args.frames, args.frames)
    seqs, styles = random_walk(lengths, DIM, seed=0)
    T = sum(lengths)
    # Warm-up: load the compiled kernels (and pay any JIT compilation) outside the timing.
    small, small_styles = random_walk((60, 60), 12, seed=1)
    for s in OURS:
        fit_ours(small, small_styles, s, 2, 2, 1, 1e-3)
    runs = {("sdtg", s): ours_job(seqs, styles, s, args.iters) for s in OURS}
    runs.update({("hmmlearn", ct): peer_job(seqs, ct, args.iters) for ct in PEERS})
    runs[("flop-bound", "full")] = flop_bound_job(T, DIM, N_STATES * N_MIX)
    secs, infos = interleaved(runs, args.repeats)
    rows = []
    for (lib, s), v in secs.items():
        fb = [x for info in infos[(lib, s)] for x in info["fb"]]
        rest = [x for info in infos[(lib, s)] for x in info["rest"]]
        statuses = sorted({info["status"] for info in infos[(lib, s)]})
        rows.append({"library": lib, "structure": s, "T": T, "D": DIM, "N": N_STATES, "M": N_MIX,
                     "sec_per_iter": float(np.median(v)) if v else np.nan,
                     "sec_per_iter_min": float(np.min(v)) if v else np.nan,
                     "n_timed": len(v),
                     "forward_backward_sec": float(np.median(fb)) if fb else np.nan,
                     "without_fb_sec": float(np.median(rest)) if rest else np.nan,
                     "final_loglik": infos[(lib, s)][-1]["final_loglik"],
                     "status": "; ".join(statuses), "threads": args.threads})
    gflops = infos[("flop-bound", "full")][-1]["gflops"]
    return rows, gflops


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
    p.add_argument("--frames", type=int, default=2000, help="frames per sequence (two sequences)")
    p.add_argument("--iters", type=int, default=3, help="EM iterations timed per fit")
    p.add_argument("--repeats", type=int, default=5, help="round-robin repeats of every job")
    p.add_argument("--threads", type=int, default=1, help="BLAS threads (threadpoolctl)")
    p.add_argument("--quick", action="store_true", help="2 repeats of 2 iterations (and a small "
                   "scaling grid with --scaling)")
    p.add_argument("--scaling", action="store_true", help="also the T/D/N/M scaling grid")
    p.add_argument("--scaling-iters", type=int, default=3)
    args = p.parse_args(argv)
    if args.quick:
        args.repeats, args.iters = min(args.repeats, 2), min(args.iters, 2)
    try:
        from threadpoolctl import threadpool_limits
        limiter = threadpool_limits(limits=args.threads, user_api="blas")
    except ImportError:
        limiter = None
        print("threadpoolctl not available: BLAS threads not limited", file=sys.stderr)

    load0 = os.getloadavg()[0]
    rows, gflops = comparison(args)
    load1 = os.getloadavg()[0]
    load = round(max(load0, load1), 2)
    for r in rows:
        r["load_avg"] = load
    cols = ["library", "structure", "T", "D", "N", "M", "sec_per_iter", "sec_per_iter_min", "n_timed",
            "forward_backward_sec", "without_fb_sec", "final_loglik", "status", "threads", "load_avg"]
    print(f"\nOne EM iteration, 2 x {args.frames} frames, D = {DIM}, N = {N_STATES}, M = {N_MIX}; "
          f"{os.cpu_count()} CPUs, 1-min load average {load0:.1f} -> {load1:.1f}")
    print_table(rows, cols)
    write_csv(RESULTS / "hmm.csv", rows, cols)

    t = {(r["library"], r["structure"]): r["sec_per_iter"] for r in rows}
    fb = {r["structure"]: r["forward_backward_sec"] for r in rows if r["library"] == "sdtg"}
    checks = [
        ("full: hmmlearn full / sdtg full", t[("hmmlearn", "full")] / t[("sdtg", "full")], ">=", 20.0),
        ("diag: hmmlearn diag / sdtg diag", t[("hmmlearn", "diag")] / t[("sdtg", "diag")], ">=", 1.5),
        ("dtg / full (sdtg)", t[("sdtg", "dtg")] / t[("sdtg", "full")], "<=", 1.2),
        ("sdtg full / FLOP bound", t[("sdtg", "full")] / t[("flop-bound", "full")], "<=", 3.0),
    ]
    lines = []
    for name, value, op, target in checks:
        ok = value >= target if op == ">=" else value <= target
        lines.append(f"{name} = {value:.2f}x (target {op} {target:g}x: {'met' if ok else 'NOT met'})")
    rest = {r["structure"]: r["without_fb_sec"] for r in rows if r["library"] == "sdtg"}
    if np.isfinite(fb.get("full", np.nan)):
        lines.append("forward-backward inside the sdtg iteration: " + ", ".join(
            f"{s} {fb[s]:.3f} s of {t[('sdtg', s)]:.3f} s" for s in OURS))
        # Diagnostic, not a target: the statistics alone (iteration less forward-backward).
        lines.append(
            "without forward-backward (diagnostic): "
            f"hmmlearn full / sdtg full {t[('hmmlearn', 'full')] / rest['full']:.1f}x, "
            f"hmmlearn diag / sdtg diag {t[('hmmlearn', 'diag')] / rest['diag']:.2f}x, "
            f"dtg / full {rest['dtg'] / rest['full']:.2f}x, "
            f"full / FLOP bound {rest['full'] / t[('flop-bound', 'full')]:.2f}x")
    lines.append(f"FLOP bound measured at {gflops:.1f} GFLOP/s (1-thread matmul)")
    print("\n" + "\n".join(lines))
    # The ratios head the README table (benchmarks/update_readme.py reads NAME.meta.txt).
    (RESULTS / "hmm.meta.txt").write_text(
        f"Seconds per EM iteration (medians of {args.repeats} interleaved repeats x {args.iters} "
        f"iterations, each library's own iteration boundaries), 2 x {args.frames} frames, D = {DIM}, "
        f"N = {N_STATES}, M = {N_MIX}, BLAS threads = {args.threads}, 1-min load average {load:.1f} "
        f"on {os.cpu_count()} CPUs: " + "; ".join(lines) + ".\n")

    if args.scaling:
        print("\nScaling (random-walk data, one knob at a time from T=409, D=120, N=4, M=2)")
        srows = scaling(args)
        scols = ["knob", "value", "T", "D", "N", "M", "structure", "sec_per_iter", "peak_MB",
                 "status", "threads"]
        write_csv(RESULTS / "hmm_scaling.csv", srows, scols)
    print(f"\nwrote {RESULTS / 'hmm.csv'}" + (f" and {RESULTS / 'hmm_scaling.csv'}" if args.scaling else ""))
    if limiter is not None:
        limiter.restore_original_limits()


if __name__ == "__main__":
    main()
