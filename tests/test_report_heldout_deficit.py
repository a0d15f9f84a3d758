"""Claim 2's follow-up: the DTG's held-out deficit decomposed in the report, from hand-made
heldout_attribution.json artifacts (numbers recomputed here independently with scipy)."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from reports.collect import SweepData, derive
from reports.document import Paragraph, Table
from reports.heldout_deficit import deficit_blocks
from reports.stats import Estimate
from reports.verdicts import INCONCLUSIVE, SUPPORTED, Claim

FEATURES = ["Hips.rot.x", "LowerLeg_L.rot.z", "Hand_R.angvel.y", "root.vel.x"]
#: (pair, seed) -> (fitted, diag, dtg_no_floor) held-out emission per frame
EMISSIONS = {("A", 0): (-120.0, -100.0, -90.0), ("A", 1): (-110.0, -100.0, -95.0), ("B", 0): (-200.0, -150.0, -140.0)}
FITTED_DIMS, DIAG_DIMS = [-30.0, -60.0, -20.0, -10.0], [-25.0, -40.0, -20.0, -15.0]


def _row(i, structure, pair, seed):
    return {"run_id": f"r{i}", "status": "FINISHED", "start_time": pd.Timestamp("2026-01-01", tz="UTC"),
            "params.structure.name": structure, "params.hmm.n_states": "4", "params.hmm.n_mix": "2",
            "params.hmm.seed": str(seed), "params.data.pair_label": pair, "params.structure.shrinkage": "0.0",
            "tags.sdtg.outcome": "ok", "tags.sdtg.config_hash": f"h{i}", "metrics.fit_failed": 0.0}


def _data(tmp_path, with_artifacts=True):
    rows = []
    for i, ((pair, seed), (fitted, diag, no_floor)) in enumerate(EMISSIONS.items()):
        rows.append(_row(i, "dtg", pair, seed))
        rows.append(_row(100 + i, "diag", pair, seed))
        if with_artifacts:
            variants = {"fitted": {"emission_per_frame": fitted, "per_dimension": FITTED_DIMS},
                        "diag": {"emission_per_frame": diag, "per_dimension": DIAG_DIMS},
                        "dtg_no_floor": {"emission_per_frame": no_floor, "per_dimension": FITTED_DIMS}}
            record = {"feature_names": FEATURES, "groups": {"within_style": {"variants": variants}}}
            (tmp_path / f"r{i}").mkdir()
            (tmp_path / f"r{i}" / "heldout_attribution.json").write_text(json.dumps(record))
    df = derive(pd.DataFrame(rows))
    data = SweepData("sqlite://", "1", "test", None, df, df.iloc[0:0],
                     pd.DataFrame(columns=["run_id", "key", "step", "value"]), _cache=tmp_path)
    return SimpleNamespace(data=data, runs=data.runs)


def _claim(mean, verdict):
    return Claim(2, "The DTG learns without PCA.", "rule", verdict, "why", Estimate(mean, mean - 1, mean + 1, 3, ()))


def _t(values):
    v = np.asarray(values, dtype=float)
    lo, hi = stats.t.interval(0.95, len(v) - 1, loc=v.mean(), scale=stats.sem(v))
    return v.mean(), lo, hi


def test_the_deficit_is_decomposed_per_variant_and_body_part_with_pairs_as_the_unit(tmp_path):
    blocks = deficit_blocks(_claim(-30.0, INCONCLUSIVE), _data(tmp_path))
    tables = {b.id: b for b in blocks if isinstance(b, Table)}
    variants = {r[0].text.split(":")[0]: r[1] for r in tables["claim-2-deficit-variants"].rows}
    # fitted minus diag: pair A's seeds (-20, -10) averaged first -> -15; pair B -50
    mean, lo, hi = _t([-15.0, -50.0])
    assert variants["fitted"].value == pytest.approx(mean)
    assert variants["fitted"].text == f"{mean:.4g} [{lo:.4g}, {hi:.4g}]"
    assert variants["dtg_no_floor"].value == pytest.approx(np.mean([7.5, 10.0]))
    assert variants["diag"].value == 0.0
    parts = {(r[0].text, r[1].text): r for r in tables["claim-2-deficit-parts"].rows}
    # legs' rotation (LowerLeg_L.rot.z): -60 - (-40) = -20 in every run; the root's translation +5
    assert parts[("legs", "rotation")][3].text.startswith("-20") and parts[("legs", "rotation")][2].value == 1
    assert parts[("root", "root translation")][3].value == pytest.approx(5.0)
    assert "over 2 pairs" in next(b.text for b in blocks if isinstance(b, Paragraph))


def test_nothing_is_shown_when_the_dtg_wins_and_a_reason_when_artifacts_are_missing(tmp_path):
    assert deficit_blocks(_claim(12.0, SUPPORTED), _data(tmp_path)) == []
    (tmp_path / "none").mkdir()
    blocks = deficit_blocks(_claim(-30.0, INCONCLUSIVE), _data(tmp_path / "none", with_artifacts=False))
    assert any(isinstance(b, Paragraph) and "heldout_attribution=true" in b.text for b in blocks)
