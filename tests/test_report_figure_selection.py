"""Which runs the report's comparison figures draw: panels that differ in the structure alone."""
from __future__ import annotations

from types import SimpleNamespace

import pandas as pd

from reports.collect import derive
from reports.sections.paper_figures import root_top_views


def _row(run_id, structure, pair, seed, method):
    return {"run_id": run_id, "status": "FINISHED", "start_time": pd.Timestamp("2026-01-01", tz="UTC"),
            "params.structure.name": structure, "params.hmm.n_states": "4", "params.hmm.n_mix": "2",
            "params.hmm.seed": str(seed), "params.data.pair_label": pair, "params.synthesis.method": method,
            "tags.sdtg.outcome": "ok", "tags.sdtg.config_hash": run_id, "metrics.fit_failed": 0.0}


def test_root_top_views_draw_one_pair_and_one_method_lowest_seed_per_structure():
    rows = []
    for structure in ("diag", "dtg"):
        for pair in ("a_001+b_002", "c_001+d_002"):
            for seed in (1, 0):
                for method in ("keypose", "mlpg"):
                    rows.append(_row(f"{structure}-{pair}-{seed}-{method}", structure, pair, seed, method))
    rows = [r for r in rows if r["run_id"] != "dtg-a_001+b_002-0-mlpg"]      # pair a lacks dtg at seed 0
    rows = [r for r in rows if not r["run_id"].startswith("dtg-a_001+b_002-1-mlpg")]   # ... and at seed 1
    runs = derive(pd.DataFrame(rows))
    asked = []
    one = runs[runs["method"] == "mlpg"]
    builder = SimpleNamespace(runs=runs, one=one, judged="mlpg",
                              synthesised=lambda rid: (asked.append(rid), ([], []))[1])
    root_top_views(builder)
    # pair c has both structures under mlpg (pair a has only diag): c's seed-0 mlpg run of each structure
    assert sorted(asked) == ["diag-c_001+d_002-0-mlpg", "dtg-c_001+d_002-0-mlpg"]
