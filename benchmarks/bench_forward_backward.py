"""Forward-backward (E-step posteriors) speed: our compiled kernel vs hmmlearn's C and our old Python loop.

Not a timed test: prints a table and writes ``benchmarks/results/forward_backward.csv``
(``forward_backward.meta.txt`` holds the headline ratios and the machine load).

What is timed, per implementation, for K = 2 sequences of T frames, N = 4 states, on the
same log-emissions (per-frame state gaps of tens to hundreds of nats, as 120-D densities
give): everything an EM E-step needs from the HMM layer -- log P per sequence, gamma
(T, N), sum_k gamma_k[0] and the time-summed xi (N, N).

- ``sdtg``: :func:`sdtg.model.forward_backward.forward_backward_batch`, one call for both sequences.
- ``hmmlearn``: what ``hmmlearn.base.BaseHMM`` does per sequence with ``implementation="log"``:
  ``_hmmc.forward_log``, ``_hmmc.backward_log``, gamma by ``utils.log_normalize`` + exp,
  ``_hmmc.compute_log_xi_sum`` + exp (hmmlearn's private compiled module, version printed).
- ``old``: the pre-numba Python loop over t (shift each step by the largest log alpha, exp,
  dot; copied below verbatim in substance from commit 12c1fd4) -- kept only as the baseline.

Method: 1 BLAS thread (threadpoolctl) and 1 numba thread; every repeat runs each
implementation once, in a rotating order, so background load hits all alike; the table
reports the median (and minimum) over repeats.  Compilation is excluded from those timings
and measured separately in fresh subprocesses with an empty numba cache directory (cold:
compile + write the cache) and then the same directory again (warm: load the cache), as
the first forward-backward call of a process (numba's import included), in wall and CPU
seconds.  Accuracy: all three against the 50-digit mpmath referee on 300 frames.  The outputs of all three are compared with ours (relative log P, absolute gamma and
first, xi relative to its total) so the race is between equals.

Usage::

    python benchmarks/bench_forward_backward.py [--quick] [--repeats 15] [--lengths 2000 4000]
"""
from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.special import logsumexp  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results"

from sdtg.model.forward_backward import forward_backward_batch  # noqa: E402


# ----------------------------------------------------------------------------- the old Python loop
def old_forward(log_pi, log_A, log_b):
    T, N = log_b.shape
    A = np.exp(log_A)
    log_alpha = np.empty((T, N))
    log_alpha[0] = log_pi + log_b[0]
    prev = log_alpha[0]
    with np.errstate(divide="ignore"):
        for t in range(1, T):
            c = prev.max()
            if c == -np.inf:
                c = 0.0
            row = log_alpha[t]
            np.log(np.dot(np.exp(prev - c), A), out=row)
            row += log_b[t]
            row += c
            prev = row
    return log_alpha, float(logsumexp(log_alpha[-1]))


def old_backward(log_A, log_b):
    T, N = log_b.shape
    A = np.exp(log_A)
    log_beta = np.empty((T, N))
    log_beta[-1] = 0.0
    with np.errstate(divide="ignore"):
        for t in range(T - 2, -1, -1):
            nxt = log_b[t + 1] + log_beta[t + 1]
            c = nxt.max()
            if c == -np.inf:
                c = 0.0
            np.log(np.dot(A, np.exp(nxt - c)), out=log_beta[t])
            log_beta[t] += c
    return log_beta


def old_posteriors(log_alpha, log_beta, log_A, log_b, ll):
    gamma = np.exp(log_alpha + log_beta - ll)
    gamma /= gamma.sum(axis=1, keepdims=True)
    right = log_b[1:] + log_beta[1:]
    log_xi = log_alpha[:-1, :, None] + log_A[None] + right[:, None, :] - ll
    with np.errstate(divide="ignore"):
        return gamma, np.exp(logsumexp(log_xi, axis=0))


def run_old(log_pi, log_A, log_b, bounds):
    N = len(log_pi)
    lls, gamma, first, xi = [], np.empty_like(log_b), np.zeros(N), np.zeros((N, N))
    for a, b in zip(bounds[:-1], bounds[1:]):
        la, ll = old_forward(log_pi, log_A, log_b[a:b])
        lb = old_backward(log_A, log_b[a:b])
        g, x = old_posteriors(la, lb, log_A, log_b[a:b], ll)
        lls.append(ll)
        gamma[a:b] = g
        first += g[0]
        xi += x
    return np.array(lls), gamma, first, xi


# ----------------------------------------------------------------------------- hmmlearn, as BaseHMM does it
def run_hmmlearn(startprob, transmat, log_b, bounds):
    from hmmlearn import _hmmc
    from hmmlearn.utils import log_normalize
    N = len(startprob)
    lls, gamma, first, xi = [], np.empty_like(log_b), np.zeros(N), np.zeros((N, N))
    for a, b in zip(bounds[:-1], bounds[1:]):
        lf = log_b[a:b]
        ll, fwd = _hmmc.forward_log(startprob, transmat, lf)
        bwd = _hmmc.backward_log(startprob, transmat, lf)
        log_gamma = fwd + bwd
        log_normalize(log_gamma, axis=1)
        with np.errstate(under="ignore"):
            g = np.exp(log_gamma)
            x = np.exp(_hmmc.compute_log_xi_sum(fwd, transmat, bwd, lf))
        lls.append(ll)
        gamma[a:b] = g
        first += g[0]
        xi += x
    return np.array(lls), gamma, first, xi


# ----------------------------------------------------------------------------- problem and timing
def problem(T, K=2, N=4, seed=0):
    """A sticky 4-state chain and log-emissions like 120-D densities: ~ -150 nats per frame,
    the true state ahead of the others by 20-300 nats."""
    rng = np.random.default_rng(seed)
    startprob = rng.dirichlet(np.ones(N))
    transmat = 0.9 * np.eye(N) + 0.1 * rng.dirichlet(np.ones(N), size=N)
    states = np.repeat(rng.integers(N, size=K * T // 50 + 1), 50)[:K * T]
    log_b = -150.0 - rng.uniform(20.0, 300.0, size=(K * T, N))
    log_b[np.arange(K * T), states] = -150.0 + rng.normal(scale=5.0, size=K * T)
    bounds = np.arange(K + 1) * T
    return startprob, transmat, log_b, bounds


COMPILE_SNIPPET = """
import time
import numpy as np
from sdtg.model.forward_backward import forward_backward_batch, viterbi
t1, c1 = time.perf_counter(), time.process_time()
lb = np.log(np.full((10, 4), 0.25)); lp = lb[0]; lA = np.log(np.full((4, 4), 0.25))
forward_backward_batch(lp, lA, lb, np.array([0, 5, 10])); viterbi(lp, lA, lb)
print(time.perf_counter() - t1, time.process_time() - c1)
"""


def first_call_seconds():
    """{"cold"|"warm": (wall, cpu)} seconds of the first forward_backward_batch + viterbi call
    of a fresh process (CPU seconds are the less load-sensitive figure on a shared machine)."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="sdtg-numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        for label in ("cold", "warm"):
            res = subprocess.run([sys.executable, "-c", COMPILE_SNIPPET], env=env, cwd=ROOT,
                                 capture_output=True, text=True, check=True)
            out[label] = tuple(float(v) for v in res.stdout.split())
    return out


def differences(ref, other):
    """max relative |diff| of log P; max absolute |diff| of gamma, and of xi relative to its total."""
    (l0, g0, f0, x0), (l1, g1, f1, x1) = ref, other
    return {"loglik_rel_diff": float(np.max(np.abs(l1 - l0) / np.abs(l0))),
            "gamma_abs_diff": float(max(np.max(np.abs(g1 - g0)), np.max(np.abs(f1 - f0)))),
            "xi_rel_diff": float(np.max(np.abs(x1 - x0)) / x0.sum())}


ACCURACY_T = 300


def accuracy_vs_mpmath():
    """Each implementation's outputs against :func:`sdtg.model.reference.forward_backward_mpmath`."""
    from sdtg.model.reference import forward_backward_mpmath
    startprob, transmat, log_b, bounds = problem(ACCURACY_T, K=1)
    ll, gamma, xi = forward_backward_mpmath(startprob, transmat, log_b, dps=50)
    ref = (np.array([float(ll)]), gamma, gamma[0], xi)
    log_pi, log_A = np.log(startprob), np.log(transmat)
    return {"sdtg": differences(ref, forward_backward_batch(log_pi, log_A, log_b, bounds)),
            "hmmlearn": differences(ref, run_hmmlearn(startprob, transmat, log_b, bounds)),
            "old": differences(ref, run_old(log_pi, log_A, log_b, bounds))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="5 repeats (the old Python loop is slow)")
    p.add_argument("--repeats", type=int, default=15)
    p.add_argument("--lengths", type=int, nargs="+", default=[2000, 4000], help="frames T per sequence")
    args = p.parse_args(argv)
    repeats = 5 if args.quick else args.repeats
    try:
        from threadpoolctl import threadpool_limits
        limiter = threadpool_limits(limits=1, user_api="blas")
    except ImportError:
        limiter = None
        print("threadpoolctl not available: BLAS threads not limited", file=sys.stderr)
    import hmmlearn

    first = first_call_seconds()
    (cold, cold_cpu), (warm, warm_cpu) = first["cold"], first["warm"]
    rows = []
    for T in args.lengths:
        startprob, transmat, log_b, bounds = problem(T)
        log_pi, log_A = np.log(startprob), np.log(transmat)
        impls = {
            "sdtg": lambda: forward_backward_batch(log_pi, log_A, log_b, bounds),
            "hmmlearn": lambda: run_hmmlearn(startprob, transmat, log_b, bounds),
            "old": lambda: run_old(log_pi, log_A, log_b, bounds),
        }
        outs = {name: f() for name, f in impls.items()}       # warm-up (and compilation)
        diff = {name: differences(outs["sdtg"], outs[name]) for name in impls}
        times = {name: [] for name in impls}
        names = list(impls)
        for r in range(repeats):
            for name in names[r % 3:] + names[:r % 3]:
                t0 = time.perf_counter()
                impls[name]()
                times[name].append(time.perf_counter() - t0)
        for name in names:
            rows.append({"impl": name, "K": 2, "T": T, "N": 4, "repeats": repeats,
                         "median_ms": 1e3 * float(np.median(times[name])),
                         "min_ms": 1e3 * float(np.min(times[name])), **diff[name]})
    for r in rows:
        ours = next(x for x in rows if x["T"] == r["T"] and x["impl"] == "sdtg")
        r["median_vs_sdtg"] = r["median_ms"] / ours["median_ms"]
    load = os.getloadavg()[0]
    accuracy = accuracy_vs_mpmath()

    head = (f"{'impl':9s} {'T':>5s} {'median ms':>10s} {'min ms':>8s} {'x sdtg':>7s} "
            f"{'dlogP rel':>10s} {'dgamma':>8s} {'dxi rel':>8s}")
    print(f"forward-backward posteriors, K = 2 sequences, N = 4, 1 thread, {repeats} interleaved repeats "
          f"(hmmlearn {hmmlearn.__version__}, 1-min load {load:.1f})")
    print(head)
    for r in rows:
        print(f"{r['impl']:9s} {r['T']:5d} {r['median_ms']:10.2f} {r['min_ms']:8.2f} "
              f"{r['median_vs_sdtg']:7.1f} {r['loglik_rel_diff']:10.1e} {r['gamma_abs_diff']:8.1e} "
              f"{r['xi_rel_diff']:8.1e}")
    print(f"accuracy against the 50-digit mpmath referee (1 x {ACCURACY_T} frames of the same problem):")
    for name, d in accuracy.items():
        print(f"  {name:9s} logP rel {d['loglik_rel_diff']:.1e}  gamma abs {d['gamma_abs_diff']:.1e}  "
              f"xi rel {d['xi_rel_diff']:.1e}")
    print(f"first call in a fresh process (numba import + compile or cache load): cold {cold:.2f} s "
          f"({cold_cpu:.2f} s CPU), warm (cached) {warm:.2f} s ({warm_cpu:.2f} s CPU)")

    RESULTS.mkdir(parents=True, exist_ok=True)
    for name, d in accuracy.items():
        rows.append({"impl": f"{name} vs mpmath", "K": 1, "T": ACCURACY_T, "N": 4, **d})
    with open(RESULTS / "forward_backward.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    t_main = args.lengths[0]
    by = {r["impl"]: r for r in rows if r["T"] == t_main}
    (RESULTS / "forward_backward.meta.txt").write_text(
        f"Forward-backward posteriors at 2 x {t_main} frames, N = 4, 1 thread, median of {repeats} interleaved "
        f"repeats, 1-min load average {load:.1f}: sdtg {by['sdtg']['median_ms']:.1f} ms, "
        f"hmmlearn / sdtg = {by['hmmlearn']['median_vs_sdtg']:.1f}x, old Python loop / sdtg = "
        f"{by['old']['median_vs_sdtg']:.0f}x; first call of a process {cold:.1f} s cold (compiling; "
        f"{cold_cpu:.1f} s CPU), {warm:.2f} s with numba's cache ({warm_cpu:.2f} s CPU).\n")
    if limiter is not None:
        limiter.restore_original_limits()
    return 0


if __name__ == "__main__":
    sys.exit(main())
