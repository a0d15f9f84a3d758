"""What the command-line benchmarks share: the CPU their child processes used, and saving a table.

A table goes to ``benchmarks/results/<name>.csv`` with its one-paragraph context (load, versions,
peers) in ``<name>.meta.txt``, which ``benchmarks/update_readme.py`` copies into the README.
"""
from __future__ import annotations

import csv
import resource
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def child_cpu() -> float:
    """User + system CPU seconds of every finished child process so far (``getrusage``)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def save_table(name: str, rows: list[dict], meta: str) -> Path:
    """Write ``rows`` to ``results/<name>.csv`` and ``meta`` to ``results/<name>.meta.txt``; print ``meta``."""
    out = RESULTS / name
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    out.with_suffix(".meta.txt").write_text(meta + "\n")
    print("\n" + meta + "\n")
    return out.with_suffix(".csv")
