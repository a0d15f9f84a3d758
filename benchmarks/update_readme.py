"""Copy the benchmark tables saved in benchmarks/results/*.csv into README.md.

README numbers are measured, never typed: each benchmark script saves its table as CSV,
and this script replaces the text between ``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->``
with the table of ``benchmarks/results/NAME.csv`` (plus its ``NAME.meta.txt`` if present).

    python benchmarks/update_readme.py
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub Markdown table (no tabulate dependency)."""
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    head = "| " + " | ".join(map(str, df.columns)) + " |"
    rule = "|" + "|".join("---" for _ in df.columns) + "|"
    rows = ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, rule, *rows])


def main(readme: Path = ROOT / "README.md") -> int:
    text = readme.read_text()
    missing = []

    def replace(match: re.Match) -> str:
        name = match.group(1)
        csv = RESULTS / f"{name}.csv"
        if not csv.exists():
            missing.append(name)
            return match.group(0)
        body = markdown_table(pd.read_csv(csv))
        meta = RESULTS / f"{name}.meta.txt"
        if meta.exists():
            body = meta.read_text().strip() + "\n\n" + body
        return f"<!-- bench:{name} -->\n{body}\n<!-- /bench:{name} -->"

    new = re.sub(r"<!-- bench:([\w-]+) -->.*?<!-- /bench:\1 -->", replace, text, flags=re.S)
    readme.write_text(new)
    for name in missing:
        print(f"no results for {name}: run its benchmark first", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
