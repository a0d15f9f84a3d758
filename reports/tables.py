"""Table helpers shared by the report's sections and the claims: groups of runs, cells, summaries, evidence.

Every table is built from the sorted run table (:func:`reports.collect.derive`), so the same
runs always give the same rows; a group's value follows the aggregation rule of
:mod:`reports.stats` (mean over seeds of per-seed means, with an interval).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from reports.collect import metric
from reports.document import Cell, Heading, Paragraph, Table, est, num, text
from reports.stats import LEVEL, format_number, seed_estimate

#: How intervals are computed, in one line (every table note refers to it).
INTERVAL_NOTE = (f"{int(LEVEL * 100)}% intervals over the replicates -- the training data units (pairs of takes, "
                 "data sets) when the runs have several, each unit's seeds averaged first; else the seeds, which then "
                 "measure the optimiser rather than the data unless each seed draws new data -- whose method respects "
                 "the quantity's range: percentile bootstrap for non-negative and bounded quantities (skate ratios, "
                 "cm, seconds, errors, R²), Wilson score over runs for rates with one data unit (Newcombe for a "
                 "difference of rates; with several units, each unit's rate first), Student-t for unbounded ones "
                 "(log-likelihoods, paired differences).")


def run_groups(runs: pd.DataFrame, keys: list[str]):
    """Groups of ``runs`` by ``keys`` in the run table's (sorted) order."""
    seen = {}
    for _, row in runs.iterrows():
        k = tuple(row[c] for c in keys)
        seen.setdefault(k, []).append(row.name)
    return [(k, runs.loc[idx]) for k, idx in seen.items()]


def several_methods(runs: pd.DataFrame) -> bool:
    """True when the runs used more than one synthesis method (tables then split by it)."""
    return "method" in runs and runs["method"].nunique() > 1


def has_values(runs: pd.DataFrame, column: str) -> bool:
    """True when some run carries a numeric value of ``column``."""
    return column in runs and pd.to_numeric(runs[column], errors="coerce").notna().any()


def run_cell(row, column: str, digits: int = 4) -> Cell:
    """One run's tracked value; a metric the run did not log shows as ``-``, without a value."""
    value = row.get(column)
    if column.startswith("metrics."):
        v = pd.to_numeric(pd.Series([value]), errors="coerce").iloc[0]
        return num(None if pd.isna(v) else float(v), digits, run_id=row["run_id"], key=column)
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return Cell("-", None, run_id=row["run_id"], key=column)
    return text(value, run_id=row["run_id"], key=column)


def summary_table(runs: pd.DataFrame, tid: str, caption: str, columns: list, by=("label",),
                  ok_only: bool = True) -> Table:
    """Rows: groups of runs by ``by``; columns: mean [interval] over seeds of a metric column.

    ``columns`` holds ``(header, column)`` pairs, over the usable fits (``ok_only``) or every
    run that did not crash; ``(header, column, "all")`` takes every run that did not crash
    for that column (e.g. the training motion's own skate, logged whatever the fit did).
    A ``holdout`` grouping key is dropped when no run holds a style out.
    """
    by = [k for k in by if k != "holdout" or (runs["holdout"] != "").any()]
    if several_methods(runs) and "method" not in by:
        by.insert(1 if by and by[0] == "label" else 0, "method")   # never pool two synthesis methods
    done = runs[~runs["crashed"]]
    header = [{"label": "structure", "N": "N", "M": "M", "holdout": "held out", "method": "synthesis"}[k] for k in by]
    header += ["usable / runs"] + [c[0] for c in columns]
    rows = []
    for key, g in run_groups(done, list(by)):
        usable = g[g["ok"]] if ok_only else g
        row = [text(v if not isinstance(v, float) else f"{v:g}") for v in key]
        row.append(Cell(f"{int(g['ok'].sum())} / {len(g)}", float(g["ok"].sum())))
        for spec in columns:
            col, pool = spec[1], (g if len(spec) > 2 and spec[2] == "all" else usable)
            row.append(est(seed_estimate(pool, col)) if col in pool else text("-"))
        rows.append(row)
    which = "usable fits" if ok_only else "every run that did not crash"
    note = (f"Mean over replicates (data units, else seeds) of per-seed means [interval], over {which}"
            + ("; training-motion columns over every run that did not crash." if any(len(c) > 2 for c in columns)
               else ".") + " " + INTERVAL_NOTE)
    return Table(tid, caption, header, rows, note)


def seed_identical(runs: pd.DataFrame) -> tuple[int, int]:
    """(configurations with two or more usable seeds, those whose usable seeds all gave the same fit).

    Only usable fits count: a configuration whose seeds all fail the same deterministic way
    (e.g. a full covariance singular at iteration 0 whatever the seed) shows nothing about
    seed variation, and its failure rate is an exact result.  Same fit: same outcome, EM
    iteration count and training log-likelihood per frame.  Where seeds do not change the
    fit, an interval over seeds has zero width and says nothing about certainty; the report
    points this out.
    """
    n_cfg = n_same = 0
    keys = ["label", "N", "M", "holdout"] + (["method"] if "method" in runs else [])
    for _, g in run_groups(runs[runs["ok"]], keys):
        if g["seed"].nunique() < 2:
            continue
        n_cfg += 1
        sig = {(r["outcome"], repr(r.get(metric("n_iter"))), repr(r.get(metric("train_loglik_per_frame"))))
               for _, r in g.iterrows()}
        n_same += len(sig) == 1
    return n_cfg, n_same


def numeric_column(runs: pd.DataFrame, column: str) -> pd.Series:
    """``column`` as numbers (NaN where absent)."""
    return pd.to_numeric(runs[column], errors="coerce") if column in runs else pd.Series(np.nan, index=runs.index)


def figure_or_reason(reason, make):
    """The figure ``make()`` builds, or one line saying why it is omitted (``reason`` not None)."""
    return Paragraph(f"Figure omitted: {reason}", css="omitted") if reason else make()


def single_value(runs: pd.DataFrame, column: str):
    """The one value (as text) every run that has ``column`` shares, else None."""
    if column not in runs:
        return None
    values = sorted({str(v) for v in runs[column].dropna()})
    return values[0] if len(values) == 1 else None


def claim_subsection(claim, before=(), after=()) -> list:
    """The subsection of a :class:`reports.verdicts.Claim` in the Claims section: its heading,
    ``before``, the verdict with its reason, the evidence table (the per-seed or per-model values
    of the deciding number first), then ``after`` (the claim module's own tables and figures)."""
    c = claim
    blocks = [Heading(f"Claim {c.number}: {c.statement}", f"claim-{c.number}"), *before]
    rows = [[text(name), text(value)] for name, value in c.evidence]
    if c.estimate is not None and c.estimate.n and c.estimate.method not in ("wilson", "newcombe"):
        rows.insert(0, [text("per-seed values of the deciding number" if c.estimate.method != "max"
                             else "per-model values of the deciding number"),
                        text(", ".join(format_number(v, 6) for v in c.estimate.values))])
    blocks.append(Paragraph(f"Verdict: {c.verdict}. {c.reason[:1].upper() + c.reason[1:]}."))
    blocks.append(Table(f"claim-{c.number}-evidence", "Evidence", ["quantity", "value"], rows,
                        "Intervals: " + INTERVAL_NOTE))
    blocks.extend(after)
    return blocks
