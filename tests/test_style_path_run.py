"""A run with synthesis.style_path: the walk's per-cycle style against the requested curve."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from experiments.errors import ConfigError
from experiments.paths import CONF_DIR
from experiments.style_path_run import parse_style_path


def cfg(extra=()):
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        c = compose("config", overrides=["data.n_frames=120", "data.noise=0.3", "hmm.n_iter=8", "hmm.n_states=4",
                                         "hmm.n_mix=1", "artifacts.bvh=false", "artifacts.model=false", *extra])
    return OmegaConf.to_container(c, resolve=True)


def test_the_style_path_config_is_checked():
    times, thetas, n = parse_style_path({"times": [0, 8], "thetas": [0, 1], "n_cycles": 8}, 1)
    assert times.tolist() == [0.0, 8.0] and thetas.tolist() == [[0.0], [1.0]] and n == 8
    with pytest.raises(ConfigError, match="^synthesis.style_path.times = \\[2, 1\\]: expected finite, strictly"):
        parse_style_path({"times": [2, 1], "thetas": [0, 1], "n_cycles": 3}, 1)
    with pytest.raises(ConfigError, match="^synthesis.style_path.n_cycles = 0"):
        parse_style_path({"times": [0], "thetas": [0], "n_cycles": 0}, 1)
    with pytest.raises(ConfigError, match="as many thetas as times"):
        parse_style_path({"times": [0, 1], "thetas": [0, 1, 2], "n_cycles": 2}, 1)


@pytest.mark.slow
def test_a_ramp_over_eight_cycles_is_logged_against_the_training_line(tmp_path):
    from experiments.data import load_dataset
    from experiments.pipeline import run
    from sdtg.motion.styles import hand_height

    res = run(cfg(["synthesis.style_path={times:[0,8],thetas:[0,1],n_cycles:8}"]), tmp_path)
    record = json.loads((res.artifact_dir / "style_path.json").read_text())
    data = load_dataset(cfg()["data"])
    h0, h1 = (hand_height(t.motion) for t in sorted(data.train, key=lambda t: t.theta[0]))
    mid = (np.arange(8) + 0.5) / 8
    np.testing.assert_allclose(np.array(record["theta"])[:, 0], mid, atol=1e-12)
    np.testing.assert_allclose(np.array(record["requested"])[:, 0], h0 + mid * (h1 - h0), rtol=1e-9)
    miss = np.abs(np.array(record["measured"])[:, 0] - np.array(record["requested"])[:, 0]) / abs(h1 - h0)
    assert res.metrics["style_path_error"] == pytest.approx(miss.max(), rel=1e-9)
    assert res.metrics["style_path_error/hand_height_right"] == pytest.approx(miss.max(), rel=1e-9)
    assert np.all(np.diff(np.array(record["measured"])[:, 0]) > 0)          # the hand rises cycle by cycle
    assert (res.artifact_dir / "style_path.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_the_ramp_requested_through_the_calibration_meets_the_line_closer(tmp_path):
    from experiments.pipeline import run

    res = run(cfg(["synthesis.style_path={times:[0,8],thetas:[0,1],n_cycles:8}", "synthesis.targets=interior",
                   "synthesis.calibration_thetas=[-0.25,0,0.25,0.5,0.75,1,1.25]"]), tmp_path)
    record = json.loads((res.artifact_dir / "style_path.json").read_text())
    c_miss = np.array(record["calibrated_error"])[:, 0]
    assert res.metrics["calibrated_style_path_error"] == pytest.approx(c_miss.max(), rel=1e-9)
    assert res.metrics["calibrated_style_path_error/hand_height_right"] == pytest.approx(c_miss.max(), rel=1e-9)
    # the calibration inverts the synthesis' own map: per cycle closer to the line than the raw theta ramp
    assert res.metrics["calibrated_style_path_error"] < res.metrics["style_path_error"]
    # a cycle is out of reach when its request lies beyond the calibration's values; the others' worst miss
    cal = json.loads((res.artifact_dir / "calibration.json").read_text())
    knots = np.array(cal["knots"][0]["measured"])
    requested = np.array(record["requested"])[:, 0]
    beyond = (requested < knots.min()) | (requested > knots.max())
    assert record["calibrated_reachable"] == (~beyond).tolist()
    assert res.metrics["calibrated_style_path_unreachable"] == beyond.sum()
    assert res.metrics["calibrated_style_path_error_reachable"] == pytest.approx(c_miss[~beyond].max(), rel=1e-9)
    # each cycle against the calibration's own figure at that cycle's theta (constant-theta walks on its grid)
    expected = np.interp(np.array(record["calibrated_theta"])[:, 0], cal["knots"][0]["theta"], knots)
    span = cal["train_range"][0][1] - cal["train_range"][0][0]
    tracking = np.abs(np.array(record["calibrated_measured"])[:, 0] - expected) / span
    assert res.metrics["calibrated_style_path_tracking_error"] == pytest.approx(tracking.max(), rel=1e-9)
    # the walker's ramp follows what constant-theta walks give within a tenth of its span: no lag at the keyframes
    assert res.metrics["calibrated_style_path_tracking_error"] < 0.1
    assert res.metrics["style_path_tracking_error"] < 0.1


@pytest.mark.slow
def test_an_mlpg_run_walks_the_path_by_the_ml_trajectory_with_its_side_models(tmp_path):
    """synthesis.method=mlpg: the style path is the ML trajectory with the run's side models (here the
    accelerations), measured per cycle as the walk synthesize_style_path makes."""
    from experiments.calibrated_requests import train_measured
    from experiments.data import load_dataset
    from experiments.pipeline import _encode
    from experiments.style_path_run import run_style_path
    from sdtg.model import StyleHMM
    from sdtg.motion.styles import hand_height
    from sdtg.synthesis import StateAccelerations, expected_durations
    from sdtg.synthesis.style_path import measure_per_cycle, synthesize_style_path

    c = cfg(["synthesis=mlpg", "synthesis.style_path={times:[0,2],thetas:[0,1],n_cycles:2}"])
    data = load_dataset(c["data"])
    enc = _encode(c["features"], data)
    model = StyleHMM(n_states=4, n_mix=1, structure="dtg", n_iter=8, random_state=0).fit(enc.X, enc.thetas)
    acc = StateAccelerations.learn(model, enc.encoder, enc.X, enc.thetas)
    into = {}
    record = run_style_path(model, enc.encoder, data, c["synthesis"], ["hand_height_right"], tmp_path, into,
                            plots=False, bvh=False, train_measured=train_measured,
                            side={"accelerations": acc, "contacts": None, "floor": None, "phase_keys": None})
    assert record["method"] == "mlpg"
    dur = np.minimum(expected_durations(model.transmat_), float(c["synthesis"]["max_state_frames"]))
    walk = synthesize_style_path(model, [0.0, 2.0], [0.0, 1.0], enc.encoder, n_cycles=2, durations=dur,
                                 method="mlpg", cycle=c["synthesis"]["cycle"], accelerations=acc,
                                 contact_sigma=c["synthesis"]["planted_sigma_m_s"])
    np.testing.assert_allclose(np.array(record["measured"])[:, 0], measure_per_cycle(walk.motion, hand_height, 2),
                               rtol=1e-9)
    without = synthesize_style_path(model, [0.0, 2.0], [0.0, 1.0], enc.encoder, n_cycles=2, durations=dur,
                                    method="mlpg", cycle=c["synthesis"]["cycle"])
    assert np.abs(without.poses - walk.poses).max() > 1e-6        # the accelerations were used
    assert into["style_path_error"] == pytest.approx(np.max(record["error"]), rel=1e-12)


@pytest.mark.slow
def test_a_run_with_holds_by_style_learns_them_on_its_takes_and_holds_each_grid_theta_by_them(tmp_path):
    """synthesis.durations=by_style: the run writes the StateDurations its training paths give, and each grid
    synthesis is the state path held by them at its theta (frame count = the path expanded by those holds)."""
    from experiments.pipeline import run
    from sdtg.model import load_model
    from sdtg.motion import read_bvh
    from sdtg.synthesis import StateDurations, best_path, expected_durations, state_sequence

    c = cfg(["synthesis=mlpg", "synthesis.durations=by_style", "synthesis.n_cycles=2", "artifacts.model=true",
             "artifacts.bvh=true", "synthesis.thetas=[0.0,1.0]"])
    res = run(c, tmp_path)
    art = res.artifact_dir
    model = load_model(art / "model" / "model.json")
    z = np.load(art / "features" / "train.npz", allow_pickle=True)
    X = np.split(z["X"], np.cumsum(z["lengths"])[:-1])
    d = StateDurations.learn(model, X, z["theta"], max_frames=float(c["synthesis"]["max_state_frames"]))
    record = json.loads((art / "state_durations.json").read_text())
    np.testing.assert_allclose(record["intercepts"], d.intercepts, rtol=1e-12)
    np.testing.assert_allclose(record["slopes"], d.slopes, rtol=1e-12)
    cycle = best_path(model.transmat_, int(np.argmax(model.startprob_)), None, cycle=c["synthesis"]["cycle"])
    expected = np.minimum(expected_durations(model.transmat_), float(c["synthesis"]["max_state_frames"]))
    unheld = state_sequence(cycle * 2, expected[cycle * 2]).size
    counts = []
    for theta in (0.0, 1.0):
        counts.append(read_bvh(art / "synth" / f"theta_{theta:g}.bvh").n_frames)
        assert counts[-1] == state_sequence(cycle * 2, d.at([theta])[cycle * 2]).size
    assert counts != [unheld, unheld]          # the walker's Viterbi holds are not its expected ones
