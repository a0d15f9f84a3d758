"""The study readers' aggregation: seeds averaged within a pair, then the interval over pairs.

Constructed run tables with known values: the means, Student-t intervals and pair-by-pair win
counts in the Markdown are recomputed here by hand.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from reports.studies.dtg_generalisation import body_part_table, comparison_table, heldout_table, per_pair


def _runs():
    rows = []
    values = {("dtg", "auto"): {"p0": (10.0, 12.0), "p1": (-4.0, -6.0), "p2": (3.0, 3.0)},
              ("diag", "auto"): {"p0": (8.0, 8.0), "p1": (-1.0, -1.0), "p2": (1.0, 2.0)},
              ("pca5", "auto"): {"p0": (0.0, 0.0), "p1": (-9.0, -9.0), "p2": (5.0, 5.0)},
              ("pca10", "auto"): {"p0": (2.0, 2.0), "p1": (-2.0, -3.0), "p2": (0.0, 0.0)}}
    for (label, prior), pairs in values.items():
        for pair, seeds in pairs.items():
            for seed, v in enumerate(seeds):
                rows.append({"run_id": f"{label}-{pair}-{seed}", "label": label, "prior": prior, "pair": pair,
                             "seed": seed, "ok": True, "outcome": "ok", "within": v, "other": np.nan,
                             "chosen": 3.0 if label == "dtg" else 10.0, "floor_uses": 0})
    return pd.DataFrame(rows)


def test_pairs_are_the_unit():
    df = _runs()
    table = per_pair(df, "within")
    assert table[("dtg", "auto")].tolist() == [11.0, -5.0, 3.0]       # the seeds' mean per pair
    lines = heldout_table(df)
    row = next(line for line in lines if line.startswith("| dtg | auto"))
    values = np.array([11.0, -5.0, 3.0])
    half = stats.t.ppf(0.975, 2) * values.std(ddof=1) / np.sqrt(3)
    assert f"{values.mean():.4g} [{values.mean() - half:.4g}, {values.mean() + half:.4g}]" in row
    assert "| 3 | 6 / 6 | 3 (3 to 3) |" in row


def test_dtg_against_diag_and_the_best_pca_pair_by_pair():
    lines = comparison_table(_runs())
    diag = next(line for line in lines if "| diag, prior auto |" in line)
    assert "| 2 / 3 |" in diag                        # 11 >= 8, -5 < -1, 3 >= 1.5
    best_pca = next(line for line in lines if "best PCA" in line)
    # best PCA per pair: max(0, 2) = 2, max(-9, -2.5) = -2.5, max(5, 0) = 5 -> DTG wins 1 of 3
    assert "| 1 / 3 |" in best_pca
    d = np.array([11 - 2, -5 + 2.5, 3 - 5.0])
    assert f"{d.mean():.4g} [" in best_pca


def test_body_parts_sum_their_dimensions():
    dim = pd.DataFrame({"LowerArm_R.rot.y": [-3.0, -5.0], "Hand_L.rot.x": [-1.0, -1.0],
                        "LowerLeg_L.rot.y": [0.5, 1.5], "Hips.hvel.z": [0.0, 0.2]}, index=["p0", "p1"])
    lines = body_part_table(dim, n_worst=2)
    arms = next(line for line in lines if line.startswith("| arms | rotation"))
    assert "| 2 |" in arms and arms.split("|")[4].strip().startswith("-5 [")     # (-4 - 6) / 2
    assert "`LowerArm_R.rot.y` -4" in lines[-1]
