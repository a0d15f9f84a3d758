"""``python -m experiments.gait_table``: issue 21's gait figures of tracked runs, as Markdown tables.

    python -m experiments.gait_table --tracking-uri sqlite:////abs/gait.db --experiment gait
    python -m experiments.gait_table --tracking-uri sqlite:////abs/gait.db --experiment gait --docs docs/gait.md

Reads every finished job run of the experiment (the preset ``experiment=gait``), takes each gait
figure of :data:`sdtg.metrics.gait_reference.GAIT_KEYS` at every theta of the grid
(``<name>/<theta>``), and prints, per synthesis method and structure over all pairs and seeds:

* the median and the worst value over (run, theta) of each figure, and the share of (run, theta)
  within issue 21's bound (:data:`BOUNDS`);
* the runs' plausibility: thetas flagged implausible over all thetas;

then one row per pair (median over seeds and thetas).  ``--docs`` replaces the blocks between
``<!-- gait-summary:start -->`` / ``end`` and ``<!-- gait-pairs:start -->`` / ``end`` in the file.
"""
from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import numpy as np

from sdtg.metrics.gait_reference import GAIT_TARGETS

#: Issue 21's bounds ("How it is judged"), per figure: (comparison, value).
BOUNDS = GAIT_TARGETS
#: Shown, in order: (column header, figure, worst is the max (True) or the min (False)).
SHOWN = (
    ("heading deg/10 m", "heading_change_deg_per_10m", True),
    ("straightness", "straightness", False),
    ("net speed rel. error", "net_speed_relative_error", True),
    ("ankle accel peak / captures'", "ankle_accel_peak_ratio", True),
    ("ankle accel p95 / captures'", "ankle_accel_p95_ratio", True),
    ("ankle jerk p95 / captures'", "ankle_jerk_p95_ratio", True),
    ("frames 1 cm under the floor", "floor_penetration_share", True),
    ("deepest cm", "floor_penetration_depth_cm", True),
    ("swing clearance / captures'", "swing_clearance_ratio", False),
    ("steps", "steps", False),
    ("cadence steps/s", "cadence_steps_per_s", False),
    ("lateral crossing share", "lateral_crossing_share", True),
)


def _short(name: str) -> str:
    m = re.match(r"^dataset-1_walk_(.+)\.bvh$", str(name))
    return m.group(1) if m else str(name)


def collect(uri: str, experiment: str):
    """One row per (finished job run, theta): the run's configuration and every gait figure."""
    import pandas as pd

    from experiments.tracking import TAG_ROLE, Store

    store = Store(uri, experiment)
    rows = []
    for run in store.search(f"tags.`{TAG_ROLE}` = 'job' and attributes.status = 'FINISHED'"):
        p, m = run.data.params, run.data.metrics
        thetas = sorted({k.split("/", 1)[1] for k in m if k.startswith("steps/")}, key=float)
        method = p.get("synthesis.method", "keypose")
        if p.get("synthesis.planted_feet") == "True":
            method += "+planted"
        structure = p.get("structure.name", "?")
        if structure == "pca":
            structure += str(p.get("structure.n_components", ""))
        base = {"run_id": run.info.run_id, "pair": f"{_short(p.get('data.train.0.name'))} / "
                f"{_short(p.get('data.train.1.name'))}", "method": method, "structure": structure,
                "N": p.get("hmm.n_states"), "seed": p.get("hmm.seed"),
                "implausible_thetas": m.get("implausible_thetas", math.nan), "n_thetas": len(thetas),
                "crossing_train": m.get("lateral_crossing_share_train", math.nan)}
        for t in thetas:
            rows.append({**base, "theta": float(t), **{key: m.get(f"{key}/{t}", math.nan) for _, key, _ in SHOWN}})
    return pd.DataFrame(rows)


def _fmt(v: float) -> str:
    if not np.isfinite(v):
        return "-"
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def _within(values, key) -> str:
    op, bound = BOUNDS[key]
    v = values[np.isfinite(values)]
    if not v.size:
        return "-"
    ok = (v <= bound) if op == "<=" else (v >= bound)
    return f"{ok.mean():.0%}"


def summary_table(df) -> str:
    """Per synthesis method, structure and N: median [worst] over (run, theta), share within bound."""
    head = ["synthesis", "structure", "N", "runs"] + [h for h, _, _ in SHOWN] + ["implausible thetas"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 3 + "---:|" * (len(head) - 3)]
    for (method, structure, n), g in df.groupby(["method", "structure", "N"], sort=True):
        cells = [method, structure, str(n), str(g["run_id"].nunique())]
        for _, key, worst_max in SHOWN:
            v = g[key].to_numpy(dtype=float)
            fin = v[np.isfinite(v)]
            worst = (fin.max() if worst_max else fin.min()) if fin.size else math.nan
            cell = f"{_fmt(np.median(fin) if fin.size else math.nan)} [{_fmt(worst)}]"
            if key in BOUNDS:
                cell += f" {_within(v, key)}"
            cells.append(cell)
        runs = g.drop_duplicates("run_id")
        cells.append(f"{int(runs['implausible_thetas'].sum())} of {int(runs['n_thetas'].sum())}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def pairs_table(df) -> str:
    """Per pair, synthesis method and structure: medians over seeds and thetas."""
    keys = [k for k in ("heading_change_deg_per_10m", "net_speed_relative_error", "ankle_accel_peak_ratio",
                        "ankle_accel_p95_ratio", "floor_penetration_share", "swing_clearance_ratio", "steps",
                        "lateral_crossing_share")]
    head = ["pair (theta 0 / 1)", "synthesis", "structure", "N"] + [h for h, k, _ in SHOWN if k in keys] + \
        ["captures' crossing", "implausible thetas"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 4 + "---:|" * (len(head) - 4)]
    for (pair, method, structure, n), g in df.groupby(["pair", "method", "structure", "N"], sort=True):
        runs = g.drop_duplicates("run_id")
        cells = [pair, method, structure, str(n)] + [_fmt(float(np.nanmedian(g[k]))) for k in keys] + \
            [_fmt(float(runs["crossing_train"].median())),
             f"{int(runs['implausible_thetas'].sum())} of {int(runs['n_thetas'].sum())}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _replace_block(text: str, name: str, table: str, path: Path) -> str:
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    if start not in text or end not in text:
        raise SystemExit(f"{path}: no block {start} ... {end} to replace")
    a, b = text.index(start) + len(start), text.index(end)
    return text[:a] + "\n" + table + "\n" + text[b:]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracking-uri", required=True)
    ap.add_argument("--experiment", default="gait")
    ap.add_argument("--docs", type=Path, help="a Markdown file whose gait-summary and gait-pairs blocks to replace")
    args = ap.parse_args(argv)
    df = collect(args.tracking_uri, args.experiment)
    if df.empty:
        print(f"no finished job run with gait figures in experiment {args.experiment!r} of {args.tracking_uri}",
              file=sys.stderr)
        return 2
    summary, pairs = summary_table(df), pairs_table(df)
    print(summary, "\n", pairs, sep="\n")
    if args.docs:
        text = args.docs.read_text()
        text = _replace_block(text, "gait-summary", summary, args.docs)
        args.docs.write_text(_replace_block(text, "gait-pairs", pairs, args.docs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
