"""A study's tables: plain rows of text, written as GitHub Markdown, and the cells they are made of.

Every number is taken from the study's tracked runs by the report's own rules
(:mod:`reports.stats`: the mean over replicates -- training data units with their seeds
averaged first, else seeds -- with an interval whose method respects the quantity's range);
a table's note says what its intervals are over.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import pandas as pd

from reports.stats import Estimate, format_estimate, format_number, seed_estimate


@dataclass
class StudyTable:
    """One table of a study view.

    Attributes
    ----------
    name : str
        Its name within the study (the ``TABLE`` of a docs block ``<!-- study:STUDY/TABLE -->``).
    caption : str
    header : list of str
    rows : list of list of str
    note : str
        What the cells are (aggregation, interval, units), printed under the table.
    """

    name: str
    caption: str
    header: list
    rows: list = field(default_factory=list)
    note: str = ""

    def markdown(self) -> str:
        """The table as GitHub Markdown (``|`` in a cell escaped), its note under it."""
        def cell(v) -> str:
            return str(v).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")

        lines = ["| " + " | ".join(cell(h) for h in self.header) + " |",
                 "|" + "|".join("---" for _ in self.header) + "|"]
        lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in self.rows]
        return "\n".join(lines) + (f"\n\n{self.note}" if self.note else "")


@dataclass
class StudyText:
    """A study's block written as Markdown by its own reader (several tables with headings and
    notes), shown as it is: what a reader that builds Markdown lines gives a view.

    Attributes
    ----------
    name : str
        Its name within the study (the ``TABLE`` of a docs block ``<!-- study:STUDY/TABLE -->``).
    caption : str
    text : str
        The Markdown.
    """

    name: str
    caption: str
    text: str

    def markdown(self) -> str:
        """The Markdown as the reader wrote it (without trailing newlines)."""
        return self.text.rstrip("\n")


def numbers(runs: pd.DataFrame, column: str) -> pd.Series:
    """``column`` of ``runs`` as floats (NaN where absent)."""
    return pd.to_numeric(runs[column], errors="coerce") if column in runs else pd.Series(math.nan, index=runs.index)


def estimate_cell(runs: pd.DataFrame, column: str, kind: str | None = None, digits: int = 3) -> str:
    """``mean [lo, hi]`` over the replicates of ``runs`` (``-`` when no run carries a value)."""
    if numbers(runs, column).notna().sum() == 0:
        return "-"
    return format_estimate(seed_estimate(runs, column, kind=kind), digits)


def worst_cell(runs: pd.DataFrame, column: str, digits: int = 3, worst=max) -> str:
    """The worst single run's value (``max`` by default), ``-`` when none."""
    v = numbers(runs, column).dropna()
    return format_number(worst(v), digits) if len(v) else "-"


def count_cell(runs: pd.DataFrame, mask: pd.Series) -> str:
    """``k / n``: runs where ``mask`` holds, of the runs where it is known (not NA)."""
    known = mask.dropna()
    return f"{int(known.astype(bool).sum())} / {len(known)}"


def range_cell(runs: pd.DataFrame, column: str, digits: int = 3) -> str:
    """``lo to hi`` of the runs' values (``-`` when none)."""
    v = numbers(runs, column).dropna()
    if not len(v):
        return "-"
    lo, hi = float(v.min()), float(v.max())
    return format_number(lo, digits) if lo == hi else f"{format_number(lo, digits)} to {format_number(hi, digits)}"


def over_note(estimates: list[Estimate]) -> str:
    """What the intervals of a table are over (the distinct descriptions of its estimates)."""
    seen = list(dict.fromkeys(e.over for e in estimates if e.n))
    if not seen:
        return ""
    return "Intervals over " + "; or over ".join(seen) + "."


def first_estimates(runs: pd.DataFrame, columns: list[str]) -> list[Estimate]:
    """The estimates of ``columns`` over ``runs`` (those with values), for :func:`over_note`."""
    return [seed_estimate(runs, c) for c in columns if numbers(runs, c).notna().any()]
