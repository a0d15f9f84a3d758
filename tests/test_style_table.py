"""experiments.style_table: the docs table from tracked runs' metrics."""
from __future__ import annotations

import numpy as np
import pandas as pd

from experiments.style_table import markdown, summarise


def test_rows_per_structure_and_measure_summarise_the_seeds():
    runs = pd.DataFrame({
        "structure": ["dtg", "dtg", "dtg", "diag"], "measure": ["speed"] * 4,
        "heldout_style_spearman": [0.9, 0.7, np.nan, 0.5], "heldout_style_not_placeable": [0, 2, 1, 0],
        "calibrated_style_error": [0.05, 0.08, 0.02, 0.3], "uncalibrated_style_error": [0.1, 0.2, 0.15, 0.4]})
    table = summarise(runs).set_index("structure")
    dtg = table.loc["dtg"]
    assert dtg["runs"] == 3
    assert dtg["Spearman held-out θ̂ vs measured"] == "0.80 (0.70 to 0.90)"        # NaN seed left out
    assert dtg["not placeable (takes, all seeds)"] == "3"
    assert dtg["calibrated request: worst miss / range"] == "0.05 (0.02 to 0.08)"
    assert dtg["unidentified components"] == "-"                                   # not tracked
    assert table.loc["diag", "raw θ request: worst miss / range"] == "0.40 (0.40 to 0.40)"
    md = markdown(summarise(runs)).splitlines()
    assert md[0].startswith("| structure | measure | runs |") and len(md) == 4
