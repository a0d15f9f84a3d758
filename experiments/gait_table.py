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
``<!-- gait-summary:start -->`` / ``end`` and ``<!-- gait-pairs:start -->`` / ``end`` in the file,
and, with ``--figures DIR``, the block ``<!-- gait-figures:start -->`` / ``end``: one run's own
``root_top_view.png`` and ``ankle_heights.png`` artifacts copied into ``DIR`` (as
``gait_root_top_view.png``, ``gait_ankle_heights.png``), captioned with the figures that run logged.
The run is the lowest seed of ``--figure-run`` (pair, synthesis, structure; by default the first
pair, DTG, ``mlpg+planted``).
"""
from __future__ import annotations

import argparse
import math
import os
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


#: Figures whose training takes' own value (``<name>_train``) the summary shows in its last row.
TRAIN_SHOWN = ("heading_change_deg_per_10m", "straightness", "floor_penetration_share", "floor_penetration_depth_cm",
               "cadence_steps_per_s", "lateral_crossing_share")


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
            structure += "z" if p.get("structure.standardize") == "True" else ""
        base = {"run_id": run.info.run_id, "pair": f"{_short(p.get('data.train.0.name'))} / "
                f"{_short(p.get('data.train.1.name'))}", "method": method, "structure": structure,
                "N": p.get("hmm.n_states"), "seed": p.get("hmm.seed"),
                "implausible_thetas": m.get("implausible_thetas", math.nan), "n_thetas": len(thetas),
                "crossing_train": m.get("lateral_crossing_share_train", math.nan),
                "heading_train": m.get("heading_change_deg_per_10m_train", math.nan),
                **{f"train:{key}": m.get(f"{key}_train", math.nan) for key in TRAIN_SHOWN}}
        for t in thetas:
            rows.append({**base, "theta": float(t), **{key: m.get(f"{key}/{t}", math.nan) for _, key, _ in SHOWN}})
    return pd.DataFrame(rows)


def _fmt(v: float) -> str:
    if not np.isfinite(v):
        return "-"
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def _median(values) -> float:
    """Median of the finite values (NaN when none: a ratio refused on every run)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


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
    # the takes themselves, one value per pair (every run of a pair measured the same takes)
    pairs = df.drop_duplicates("pair")
    cells = ["training takes", "", "", f"{len(pairs)} pairs"]
    for _, key, worst_max in SHOWN:
        v = pairs[f"train:{key}"].to_numpy(dtype=float) if key in TRAIN_SHOWN else np.array([])
        fin = v[np.isfinite(v)]
        cells.append(f"{_fmt(np.median(fin))} [{_fmt(fin.max() if worst_max else fin.min())}]" if fin.size else "")
    lines.append("| " + " | ".join(cells + [""]) + " |")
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
        cells = [pair, method, structure, str(n)] + [_fmt(_median(g[k])) for k in keys] + \
            [_fmt(float(runs["crossing_train"].median())),
             f"{int(runs['implausible_thetas'].sum())} of {int(runs['n_thetas'].sum())}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: The artifacts a docs page shows of one run: (artifact, file written, what it shows).
FIGURES = (("root_top_view.png", "gait_root_top_view.png", "the root's path on the floor over the run's long synthesis (at least eight cycles)"),
           ("ankle_heights.png", "gait_ankle_heights.png", "each ankle's height above the takes' floor"))


def pick_run(df, pair: str | None = None, method: str = "mlpg+planted", structure: str = "dtg"):
    """The (run, theta) rows of the lowest-seed run of ``pair`` (default: the first pair in sorted
    order), ``method`` and ``structure``; raises SystemExit naming what the store holds when none is."""
    pair = sorted(df["pair"].unique())[0] if pair is None else pair
    hit = df[(df["pair"] == pair) & (df["method"] == method) & (df["structure"] == structure)]
    if hit.empty:
        have = sorted({f"{p} | {m} | {s}" for p, m, s in zip(df["pair"], df["method"], df["structure"])})
        raise SystemExit(f"no finished run of pair {pair!r}, synthesis {method!r}, structure {structure!r}; "
                         f"the store has: {'; '.join(have)}")
    seed = sorted(hit["seed"].unique(), key=lambda v: int(v))[0]
    run = hit[hit["seed"] == seed]
    return run[run["run_id"] == sorted(run["run_id"].unique())[0]]


def _span(values, fmt: str) -> str:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return "-"
    lo, hi = fmt.format(v.min()), fmt.format(v.max())
    return lo if lo == hi else f"{lo}-{hi}"


def figures_block(run, uri: str, out_dir: Path, docs_dir: Path) -> str:
    """Copy the run's long-look artifacts into ``out_dir`` and return the Markdown that shows them,
    captioned with the figures the run logged (ranges over its thetas)."""
    import shutil
    import tempfile

    import mlflow.artifacts

    first = run.iloc[0]
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gait-figures-") as tmp:
        for artifact, name, _ in FIGURES:
            got = mlflow.artifacts.download_artifacts(run_id=first["run_id"], artifact_path=artifact, dst_path=tmp,
                                                      tracking_uri=uri)
            shutil.copyfile(got, out_dir / name)
    where = f"{first['pair']}, {first['structure']}, N = {first['N']}, {first['method']}, seed {first['seed']} " \
            f"(run {first['run_id']})"
    caption = (f"the takes turn {_span([first['heading_train']], '{:.1f}')} deg per 10 m, the synthesis "
               f"{_span(run['heading_change_deg_per_10m'], '{:.0f}')} (thetas "
               f"{_span(run['theta'], '{:g}')}); peak ankle acceleration "
               f"{_span(run['ankle_accel_peak_ratio'], '{:.1f}')}x the takes', swing clearance "
               f"{_span(run['swing_clearance_ratio'], '{:.2f}')}x, "
               f"{_span(100 * run['floor_penetration_share'], '{:.0f}')} % of frames 1 cm under the floor, steps "
               f"{_span(run['steps'], '{:.0f}')}; {int(first['implausible_thetas'])} of {int(first['n_thetas'])} "
               "thetas implausible")
    rel = Path(os.path.relpath(Path(out_dir).resolve(), Path(docs_dir).resolve()))   # links relative to the page
    lines = []
    for _, name, what in FIGURES:
        lines += [f"![{what}]({(rel / name).as_posix()})", "", f"*{what}: {where}.*", ""]
    lines.append(f"*What that run logged: {caption}.*")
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
    ap.add_argument("--figures", type=Path, help="with --docs: copy one run's long-look figures here and replace "
                    "the file's gait-figures block")
    ap.add_argument("--figure-run", nargs=3, metavar=("PAIR", "SYNTHESIS", "STRUCTURE"),
                    help="the run whose figures to show (lowest seed), e.g. 'normal_001 / musical_002' "
                    "mlpg+planted dtg; default the first pair, mlpg+planted, dtg")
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
        text = _replace_block(text, "gait-pairs", pairs, args.docs)
        if args.figures:
            pair, method, structure = args.figure_run or (None, "mlpg+planted", "dtg")
            block = figures_block(pick_run(df, pair, method, structure), args.tracking_uri, args.figures,
                                  args.docs.parent)
            text = _replace_block(text, "gait-figures", block, args.docs)
        args.docs.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
