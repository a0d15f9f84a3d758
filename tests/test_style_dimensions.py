"""P = 2 measured style dimensions end to end: data.style_measure as a list, on walker takes written as BVH."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import spearmanr

from experiments.errors import ConfigError
from experiments.style_dimensions import style_measures

#: (file, speed knob m/s, arm_raise): training takes span both knobs; three held out inside the range.
TAKES = [("w_slowlow_01.bvh", 0.8, 0.0), ("w_slowhigh_01.bvh", 0.8, 1.0), ("w_fastlow_01.bvh", 1.6, 0.0),
         ("w_fasthigh_01.bvh", 1.6, 1.0), ("w_mid_01.bvh", 1.2, 0.5),
         ("w_a_01.bvh", 1.0, 0.3), ("w_b_01.bvh", 1.3, 0.8), ("w_c_01.bvh", 1.45, 0.15)]
HELD = ["w_a_01.bvh", "w_b_01.bvh", "w_c_01.bvh"]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from sdtg.motion import write_bvh
    from sdtg.motion.walker import generate_walk

    root = tmp_path_factory.mktemp("p2")
    for i, (name, speed, arm) in enumerate(TAKES):
        write_bvh(generate_walk({"speed": speed, "arm_raise": arm}, n_frames=110, fps=30.0, seed=i, noise=0.3),
                  root / name)
    return root


def cfg(folder, extra=()):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from experiments.paths import CONF_DIR

    grid = "[" + ",".join(f"[{a},{b}]" for a in (0, 0.5, 1) for b in (0, 0.5, 1)) + "]"
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        c = compose("config", overrides=[
            "data=bvh", f"data.folder={folder}", "data.select=all", "data.style_measure=[speed,hand_height_right]",
            f"data.heldout_files=[{','.join(HELD)}]", "data.min_style_gap=0.01", "hmm.n_states=4", "hmm.n_mix=1",
            "hmm.n_iter=8", f"synthesis.thetas={grid}", "artifacts.plots=false", "artifacts.bvh=false",
            "artifacts.model=false", *extra])
    return OmegaConf.to_container(c, resolve=True)


def test_the_measure_list_is_checked():
    assert style_measures("speed") == ["speed"]
    assert style_measures(["speed", "cadence"]) == ["speed", "cadence"]
    with pytest.raises(ConfigError, match="^data.style_measure = bogus: not a style measure"):
        style_measures(["speed", "bogus"])
    with pytest.raises(ConfigError, match="names a measure twice"):
        style_measures(["speed", "speed"])


def test_each_take_has_a_theta_per_measure_scaled_over_the_training_takes(folder):
    from experiments.data import load_dataset
    from sdtg.motion.styles import hand_height, walking_speed

    data = load_dataset(cfg(folder)["data"])
    assert data.style_keys == ["speed", "hand_height_right"] and data.n_styles == 2
    values = np.array([[walking_speed(t.motion), hand_height(t.motion)] for t in data.train])
    lo, hi = values.min(axis=0), values.max(axis=0)
    for t in data.train + data.heldout:
        expected = np.array([walking_speed(t.motion), hand_height(t.motion)])
        np.testing.assert_allclose(t.measures, expected, rtol=1e-12)
        np.testing.assert_allclose(t.theta, (expected - lo) / (hi - lo), rtol=1e-9, atol=1e-12)
    assert data.run_params()["data.heldout.0.theta"].count(",") == 1


@pytest.mark.slow
def test_a_two_dimensional_run_places_held_out_takes_and_meets_requests_per_dimension(folder, tmp_path):
    from experiments.pipeline import run

    res = run(cfg(folder, ["synthesis.targets=interior"]), tmp_path)
    assert res.metrics["n_style"] == 2
    import re

    # every name is one MLflow accepts (no comma: a P = 2 theta is joined by '_')
    assert [k for k in res.metrics if not re.fullmatch(r"[\w\-. :/]+", k)] == []
    assert "synth_measure/0.5_1" in res.metrics
    rows = json.loads((res.artifact_dir / "style_estimates.json").read_text())["takes"]
    for dim in ("speed", "hand_height_right"):
        mine = [r for r in rows if r["dimension"] == dim]
        assert [r["take"] for r in mine] == HELD and all(r["placeable"] for r in mine)
        expected = spearmanr([r["theta_hat"] for r in mine], [r["measured"] for r in mine]).statistic
        assert res.metrics[f"heldout_style_spearman/{dim}"] == pytest.approx(expected, abs=1e-12)
        assert f"calibrated_style_error/{dim}" in res.metrics
    assert res.metrics["heldout_style_spearman"] == pytest.approx(
        min(res.metrics["heldout_style_spearman/speed"], res.metrics["heldout_style_spearman/hand_height_right"]))
    record = json.loads((res.artifact_dir / "calibration.json").read_text())
    assert len(record["requests"]) == 3 and len(record["effects"]) == 2
    assert np.isfinite(res.metrics["style_cross_effect"])
