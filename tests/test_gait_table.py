"""``python -m experiments.gait_table``: the tables docs/gait.md shows, from (run, theta) rows.

The rows stand in for :func:`experiments.gait_table.collect`'s (one per finished run and theta);
every cell is checked against a median, worst value or share computed here by hand.
"""
import math

import numpy as np
import pandas as pd
import pytest

from experiments.gait_table import SHOWN, TRAIN_SHOWN, pairs_table, pick_run, summary_table


def _rows():
    """Two dtg runs of pair A (seeds 0, 1) and one of pair B, two thetas each; headings 2, 30 | 4, 8 | 12, 6."""
    rows = []
    headings = {("A", "0", "r0"): (2.0, 30.0), ("A", "1", "r1"): (4.0, 8.0), ("B", "0", "r2"): (12.0, 6.0)}
    for (pair, seed, run), hs in headings.items():
        for theta, h in zip((0.0, 1.0), hs):
            row = {"run_id": run, "pair": pair, "method": "mlpg+planted", "structure": "dtg", "N": "4", "seed": seed,
                   "implausible_thetas": 1.0 if run == "r0" else 0.0, "n_thetas": 2, "crossing_train": 0.1,
                   "heading_train": 1.5, "theta": theta, **{key: math.nan for _, key, _ in SHOWN},
                   **{f"train:{key}": math.nan for key in TRAIN_SHOWN}}
            row.update(heading_change_deg_per_10m=h, steps=0.0 if (run, theta) == ("r2", 1.0) else 1.0,
                       swing_clearance_ratio=math.nan if run == "r1" else 0.7)
            row["train:heading_change_deg_per_10m"] = 1.5 if pair == "A" else 3.5
            rows.append(row)
    return pd.DataFrame(rows)


def _cells(line):
    return [c.strip() for c in line.strip().strip("|").split("|")]


def test_summary_gives_median_worst_and_share_within_issue_21s_bound():
    lines = summary_table(_rows()).splitlines()
    head, dtg, takes = _cells(lines[0]), _cells(lines[2]), _cells(lines[3])
    heading = dtg[head.index("heading deg/10 m")]
    values = [2, 30, 4, 8, 12, 6]
    share = np.mean([v <= 10 for v in values])                      # 4 of 6 within 10 deg/10 m
    assert heading == f"{np.median(values):.3g} [30] {share:.0%}" == "7 [30] 67%"
    assert dtg[head.index("steps")] == "1 [0] 83%"                    # one (run, theta) of six does not step
    # a refused ratio (NaN) is left out of the median, the worst and the share
    assert dtg[head.index("swing clearance / captures'")] == "0.7 [0.7] 100%"
    assert dtg[head.index("runs")] == "3" and dtg[-1] == "1 of 6"
    # the takes: one value per pair (1.5 and 3.5), median [worst]
    assert takes[0] == "training takes" and takes[head.index("heading deg/10 m")] == "2.5 [3.5]"


def test_pairs_table_gives_the_median_over_seeds_and_thetas_of_each_pair():
    lines = pairs_table(_rows()).splitlines()
    head = _cells(lines[0])
    rows = {c[0]: c for c in map(_cells, lines[2:])}
    col = head.index("heading deg/10 m")
    assert rows["A"][col] == f"{np.median([2, 30, 4, 8]):.3g}" == "6"
    assert rows["B"][col] == "9" and rows["A"][-1] == "1 of 4" and rows["B"][-1] == "0 of 2"


def test_the_figure_run_is_the_lowest_seed_of_the_asked_pair_and_a_missing_one_is_named():
    df = _rows()
    assert set(pick_run(df)["run_id"]) == {"r0"}                      # first pair, seed 0
    assert set(pick_run(df, "B")["run_id"]) == {"r2"}
    with pytest.raises(SystemExit, match=r"no finished run of pair 'B', synthesis 'keypose'.*A \| mlpg\+planted \| dtg"):
        pick_run(df, "B", "keypose", "dtg")
