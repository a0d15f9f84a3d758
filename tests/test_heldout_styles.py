"""The pipeline records where the model places each held-out take (experiments.heldout_styles)."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf
from scipy.stats import spearmanr

from experiments.paths import CONF_DIR

KNOBS = [0.2, 0.5, 0.8, 0.35]


def walker_cfg(extra=()):
    GlobalHydra.instance().clear()
    held = "[" + ",".join(f"{{arm_raise:{k}}}" for k in KNOBS) + "]"
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["data.n_frames=120", "data.noise=0.3", "hmm.n_iter=8", "hmm.n_states=4",
                                           "hmm.n_mix=1", f"data.heldout={held}", "artifacts.plots=false",
                                           "artifacts.bvh=false", "artifacts.model=false", *extra])
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.fixture(scope="module")
def walker_run(tmp_path_factory):
    from experiments.pipeline import run

    return run(walker_cfg(), tmp_path_factory.mktemp("run"))


@pytest.mark.slow
def test_held_out_walks_are_placed_at_their_knob_and_the_spearman_is_logged(walker_run):
    res = walker_run
    record = json.loads((res.artifact_dir / "style_estimates.json").read_text())
    rows = record["takes"]
    assert [r["take"] for r in rows] == [f"walker-heldout[{i}]" for i in range(len(KNOBS))]
    assert all(r["placeable"] and r["status"] == "placed" and r["dimension"] == "hand_height_right" for r in rows)
    # walker ground truth: theta is the knob itself
    np.testing.assert_allclose([r["theta"] for r in rows], KNOBS)
    np.testing.assert_allclose([r["theta_hat"] for r in rows], KNOBS, atol=0.1)
    # the logged correlation is scipy's over the recorded estimates and measured hand heights
    expected = spearmanr([r["theta_hat"] for r in rows], [r["measured"] for r in rows]).statistic
    assert res.metrics["heldout_style_spearman/hand_height_right"] == pytest.approx(expected, abs=1e-12)
    assert res.metrics["heldout_style_spearman"] == pytest.approx(expected, abs=1e-12)
    assert res.metrics["heldout_style_not_placeable"] == 0
    assert record["spearman"]["hand_height_right"] == pytest.approx(expected, abs=1e-12)
    # every walk held out here is at a knob no training walk has: the one kind's Spearman is the whole one
    assert {r["kind"] for r in rows} == {"other_style"}
    assert res.metrics["heldout_style_spearman/hand_height_right/other_style"] == pytest.approx(expected, abs=1e-12)
    assert res.metrics["heldout_style_spearman/other_style"] == pytest.approx(expected, abs=1e-12)
    assert "heldout_style_spearman/within_style" not in res.metrics
    assert record["spearman_by_kind"] == {"other_style": {"hand_height_right": pytest.approx(expected, abs=1e-12)}}
    # one estimate per take: the held-out estimate error is that of the recorded theta_hat
    errors = [abs(r["theta_hat_search"] - r["theta"]) for r in rows]
    assert res.metrics["heldout_style_estimate_error"] == pytest.approx(np.mean(errors), abs=1e-12)
    with open(res.artifact_dir / "style_estimates.csv") as f:
        table = list(csv.DictReader(f))
    assert [float(r["theta_hat"]) for r in table] == pytest.approx([r["theta_hat"] for r in rows])


@pytest.mark.slow
def test_the_report_section_tabulates_the_logged_spearman_and_draws_every_take(walker_run):
    """The section reads the runs' metrics and style_estimates.json: the table shows the logged
    Spearman, the figure one panel per structure and dimension with every held-out take."""
    from types import SimpleNamespace

    import pandas as pd

    from reports.collect import derive, metric, param
    from reports.sections.style_placement import placement_figure, placement_rows, style_placement_section

    res = walker_run
    runs = derive(pd.DataFrame([{"run_id": rid, param("structure.name"): "dtg", param("hmm.seed"): str(seed),
                                 param("hmm.n_states"): "4", param("hmm.n_mix"): "1",
                                 metric("fit_failed"): 0.0,
                                 **{metric(k): v for k, v in res.metrics.items()}}
                                for rid, seed in (("a" * 32, 0), ("b" * 32, 1))]))
    asked = []

    def artifact(run_id, path):
        asked.append((run_id, path))
        return res.artifact_dir / path

    # one synthesis method's runs (``one``) are the figure's: the placement depends on the fit alone
    builder = SimpleNamespace(runs=runs, one=runs, one_note="", data=SimpleNamespace(artifact=artifact),
                              synthesised_plane=lambda run_id: ([], []))     # a P = 1 run: no theta plane
    rows = placement_rows(builder)
    assert len(rows) == 2 * len(KNOBS) and {r["label"] for r in rows} == {"dtg"}
    section = style_placement_section(builder)
    (table,) = [b for b in section.blocks if getattr(b, "id", "") == "style-placement-table"]
    spearman = table.header.index("Spearman hand_height_right")
    assert table.rows[0][spearman].value == pytest.approx(res.metrics["heldout_style_spearman/hand_height_right"])
    assert table.rows[0][table.header.index("takes not placeable")].value == 0
    kind = table.header.index("Spearman other_style")              # the walks held out are all of one kind
    assert table.rows[0][kind].value == pytest.approx(res.metrics["heldout_style_spearman/other_style"])
    assert "Spearman within_style" not in table.header and "Spearman other_style/hand_height_right" not in table.header
    (fig,) = [b for b in section.blocks if getattr(b, "id", "") == "style-placement"]
    assert fig.data[:8] == b"\x89PNG\r\n\x1a\n" and fig.data == placement_figure(rows)


@pytest.fixture(scope="module")
def requests_run(tmp_path_factory):
    from experiments.pipeline import run

    return run(walker_cfg(["synthesis.targets=interior", "synthesis.thetas=[0,0.25,0.5,0.75,1]"]),
               tmp_path_factory.mktemp("requests"))


@pytest.mark.slow
def test_requests_in_metres_are_met_through_the_calibration_of_the_synthesis(requests_run):
    from experiments.data import load_dataset
    from sdtg.motion.styles import hand_height

    res = requests_run
    record = json.loads((res.artifact_dir / "calibration.json").read_text())
    # interior requests: the training walks' measured hand heights at 25, 50, 75 % of their range
    data = load_dataset(walker_cfg()["data"])
    lo, hi = sorted(hand_height(t.motion) for t in data.train)
    np.testing.assert_allclose([r["target"][0] for r in record["requests"]],
                               [lo + f * (hi - lo) for f in (0.25, 0.5, 0.75)], rtol=1e-12)
    # the calibration is fitted on the synthesised grid only: its knots are the logged synth_measure/<theta>
    (knots,) = record["knots"]
    assert knots["theta"] == [0.0, 0.25, 0.5, 0.75, 1.0]
    grid_measure = [res.metrics[f"synth_measure/{t:g}"] for t in knots["theta"]]
    if knots["increasing"] and all(np.diff(grid_measure) >= 0):      # already monotone: the fit is the data
        np.testing.assert_allclose(knots["measured"], grid_measure, rtol=1e-12)
    # the logged errors are the recorded misses over the training range
    for kind, name in (("calibrated", "calibrated_style_error"), ("raw", "uncalibrated_style_error")):
        miss = [abs(r[f"measured_{kind}"][0] - r["target"][0]) / (hi - lo) for r in record["requests"]]
        assert res.metrics[name] == pytest.approx(max(miss), rel=1e-9)
        assert res.metrics[f"{name}/hand_height_right"] == pytest.approx(max(miss), rel=1e-9)
    assert res.metrics["calibrated_unreachable"] == 0
    # raw theta control reads theta off the training walks' straight line: theta 0 and 1 at lo and hi
    np.testing.assert_allclose([r["theta_raw"][0] for r in record["requests"]], [0.25, 0.5, 0.75], atol=1e-9)


@pytest.mark.slow
def test_the_report_shows_calibrated_beside_raw_theta_control(requests_run):
    from types import SimpleNamespace

    import pandas as pd

    from reports.collect import derive, metric, param
    from reports.sections.style_placement import style_placement_section

    res = requests_run
    runs = derive(pd.DataFrame([{"run_id": "c" * 32, param("structure.name"): "dtg", param("hmm.seed"): "0",
                                 metric("fit_failed"): 0.0, **{metric(k): v for k, v in res.metrics.items()}}]))
    builder = SimpleNamespace(runs=runs, one=runs, one_note="",
                              data=SimpleNamespace(artifact=lambda rid, path: res.artifact_dir / path),
                              synthesised_plane=lambda run_id: ([], []))
    (table,) = [b for b in style_placement_section(builder).blocks if getattr(b, "id", "") == "calibrated-requests-table"]
    row = table.rows[0]
    assert row[table.header.index("calibrated: worst miss")].value == pytest.approx(res.metrics["calibrated_style_error"])
    assert row[table.header.index("raw theta: worst miss")].value == pytest.approx(res.metrics["uncalibrated_style_error"])


def test_spearman_per_kind_ranks_each_kinds_takes_alone():
    """Six takes, three of each kind, theta_hat and measured with known ranks: each kind's correlation
    is scipy's over its own takes, and a metric name splits into its dimension and kind."""
    from experiments.heldout_styles import spearman_by_kind, spearman_parts
    from sdtg.metrics.style_placement import StylePlacement

    theta = np.array([[0.1], [0.2], [0.3], [0.9], [0.5], [0.7]])
    measured = np.array([[1.0], [2.0], [3.0], [1.0], [2.0], [3.0]])
    kinds = ["within_style"] * 3 + ["other_style"] * 3
    pls = [StylePlacement(f"t{h}", theta[h], 0.0, np.ones(1), np.ones(1), np.zeros(1), np.zeros(1, bool),
                          np.ones(1, bool), []) for h in range(6)]
    rho = spearman_by_kind(pls, measured, kinds, ["speed"])
    assert rho["within_style"][0] == pytest.approx(1.0)
    assert rho["other_style"][0] == pytest.approx(spearmanr(theta[3:, 0], measured[3:, 0]).statistic)   # -0.5
    assert rho["other_style"][0] == pytest.approx(-0.5)
    assert spearman_by_kind(pls[:3], measured[:3], kinds[:3], ["speed"]).keys() == {"within_style"}
    assert spearman_parts("heldout_style_spearman") == ("", "")
    assert spearman_parts("heldout_style_spearman/speed") == ("speed", "")
    assert spearman_parts("heldout_style_spearman/within_style") == ("", "within_style")
    assert spearman_parts("heldout_style_spearman/speed/other_style") == ("speed", "other_style")
    assert spearman_parts("metrics.heldout_style_spearman/speed", "metrics.heldout_style_spearman") == ("speed", "")
    assert spearman_parts("heldout_style_spearmanx") is None and spearman_parts("calibrated_style_error") is None
