"""How long and how much memory refusing a crafted model file takes (issue 22 items 7-8).

Each case of ``tests/support/crafted_models.CRAFTED`` (an honest file, then files whose sizes
lie, a 1 MB member that decompresses to 1 GB, members the json does not list, overlapping
members, oversized or malformed json, inconsistent junction trees -- all with correct digests)
is written once, then loaded in a fresh Python process that times ``load_model`` alone and
reports the process's peak resident memory before and after the call (``ru_maxrss``) and the
peak memory numpy and Python allocated during it (``tracemalloc``).  The issue's budget: a
crafted file is refused in under 1 s and under 100 MB.

Run:  .venv/bin/python benchmarks/bench_model_files.py
Writes benchmarks/results/model_files.csv and prints the table.
"""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from support.crafted_models import CRAFTED, small_model  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "model_files.csv"

CHILD = r"""
import json, resource, sys, time, tracemalloc
from sdtg.model import load_model
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
tracemalloc.start()
t0 = time.perf_counter()
try:
    load_model(sys.argv[1])
    outcome = "loaded"
except Exception as e:
    outcome = f"{type(e).__name__}: {str(e).split(': ', 1)[-1][:90]}"
seconds = time.perf_counter() - t0
traced = tracemalloc.get_traced_memory()[1] / 2 ** 20
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"seconds": seconds, "traced_mb": traced, "rss_before_mb": before,
                  "rss_after_mb": after, "outcome": outcome}))
"""


def main():
    model = small_model()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (case, craft) in enumerate(CRAFTED.items()):
            npz, js = model.save(Path(tmp) / f"case{k}")
            craft(npz, js, model)
            env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
            out = subprocess.run([sys.executable, "-c", CHILD, str(npz)], cwd=ROOT, env=env,
                                 capture_output=True, text=True, check=True)
            rec = json.loads(out.stdout.strip().splitlines()[-1])
            rec.update(case=case, npz_kb=npz.stat().st_size / 1024, json_kb=js.stat().st_size / 1024,
                       rss_growth_mb=rec["rss_after_mb"] - rec["rss_before_mb"])
            rows.append(rec)
            print(f"{case:32s} {rec['seconds']:7.3f} s  traced {rec['traced_mb']:7.1f} MB  "
                  f"rss +{rec['rss_growth_mb']:6.1f} MB  {rec['outcome']}", flush=True)
    columns = ["case", "seconds", "traced_mb", "rss_before_mb", "rss_after_mb", "rss_growth_mb", "npz_kb",
               "json_kb", "outcome"]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    with open(RESULTS, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({c: (round(r[c], 4) if isinstance(r[c], float) else r[c]) for c in columns})
    worst = max((r for r in rows if r["case"] != "honest"), key=lambda r: r["seconds"])
    print(f"slowest refusal: {worst['case']} in {worst['seconds']:.3f} s; largest traced peak "
          f"{max(r['traced_mb'] for r in rows if r['case'] != 'honest'):.1f} MB; largest RSS growth "
          f"{max(r['rss_growth_mb'] for r in rows if r['case'] != 'honest'):.1f} MB -> {RESULTS}")


if __name__ == "__main__":
    main()
