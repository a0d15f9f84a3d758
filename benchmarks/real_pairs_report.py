"""Summarise ``benchmarks/results/real_pairs_<tag>.csv`` into the tables of docs/real_data.md.

    python benchmarks/real_pairs.py --floor          # the no-model floor (real_pairs_floor.csv)
    python benchmarks/real_pairs_report.py kmeans phase phase_tied phase_mlpg phase_global

Replaces the block between ``<!-- real_pairs:summary -->`` and ``<!-- /real_pairs:summary -->``
(one row per configuration: medians and worst cases over pairs and seeds) and the block
``real_pairs:detail`` (one row per pair and configuration, median over seeds).
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from real_pairs import markdown_table  # noqa: E402

DOC = ROOT / "docs" / "real_data.md"
#: Issue 10's bounds: interior interpolation error <= 0.1 of the span, speed within 15 %.
BOUNDS = {"hand_interior_err": 0.1, "speed_rel_err_max": 0.15, "estimate_spearman": 0.8}


def load(tags: list[str]) -> pd.DataFrame:
    frames = []
    for tag in tags:
        path = ROOT / "benchmarks" / "results" / f"real_pairs_{tag}.csv"
        df = pd.read_csv(path)
        df["config"] = tag
        frames.append(df)
    return pd.concat(frames, ignore_index=True)


def _cycle_text(g: pd.DataFrame) -> str:
    """", cycle=mean" for runs made with --cycle mean; nothing for the paper's (older CSVs lack the column)."""
    c = g["cycle"].iloc[0] if "cycle" in g else None
    return f", cycle={c}" if isinstance(c, str) and c != "probable" else ""


def summary(df: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for tag, g in df.groupby("config", sort=False):
        ok = g[g["status"] == "ok"]
        row = {"config": tag, "options": g["options"].iloc[0], "synthesis": g["method"].iloc[0] + _cycle_text(g),
               "root": g["root"].iloc[0], "fits ok": f"{len(ok)}/{len(g)}",
               "runs with an unidentified component": f"{int((ok['unidentified'] > 0).sum())}/{len(ok)}"}
        for col, label in (("hand_interior_err", "hand height interior error / span"),
                           ("speed_rel_err_max", "speed relative error (max over theta)"),
                           ("hand_end_err", "theta = 0, 1 hand error / span"),
                           ("dtw_mpjpe_cm_ends", "theta = 0, 1 DTW per-joint error (cm)")):
            v = ok[col].to_numpy(float)
            row[label] = f"{np.nanmedian(v):.3f} (worst {np.nanmax(v):.3f})"
        for col, bound in (("hand_interior_err", 0.1), ("speed_rel_err_max", 0.15)):
            row[f"{col} <= {bound}"] = f"{int((ok[col] <= bound).sum())}/{len(ok)}"
        if "implausible_thetas" in ok:
            row["runs with an implausible theta"] = f"{int((ok['implausible_thetas'] > 0).sum())}/{len(ok)}"
        s = ok["estimate_spearman"].to_numpy(float)
        row["estimate_style Spearman"] = f"{np.nanmedian(s):.2f} (>= 0.8: {int(np.sum(s >= 0.8))}/{len(ok)})"
        rows.append(row)
    return pd.DataFrame(rows)


def detail(df: pd.DataFrame) -> pd.DataFrame:
    ok = df[df["status"] == "ok"]
    cols = ["unidentified", "hand_interior_err", "hand_end_err", "speed_rel_err_max", "dtw_mpjpe_cm_ends",
            "estimate_spearman"] + (["implausible_thetas"] if "implausible_thetas" in ok else [])
    out = ok.groupby(["pair", "config"], sort=False)[cols].median().reset_index()
    return out


def replace_block(text: str, name: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- {name} -->\n).*?(<!-- /{name} -->)", re.S)
    if not pattern.search(text):
        raise SystemExit(f"{DOC}: marker <!-- {name} --> not found")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)


def main(argv=None):
    tags = (argv if argv is not None else sys.argv[1:]) or ["kmeans", "phase", "phase_tied", "phase_mlpg", "phase_global"]
    df = load(tags)
    text = DOC.read_text()
    text = replace_block(text, "real_pairs:summary", markdown_table(summary(df)))
    text = replace_block(text, "real_pairs:detail", markdown_table(detail(df)))
    floor = ROOT / "benchmarks" / "results" / "real_pairs_floor.csv"
    if floor.exists():
        text = replace_block(text, "real_pairs:floor", markdown_table(pd.read_csv(floor)))
    DOC.write_text(text)
    print(markdown_table(summary(df)))


if __name__ == "__main__":
    main()
