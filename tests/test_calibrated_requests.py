"""Requests in physical units through the calibration, with the procedural walker as the synthesiser
(its motion at any knob is the ground truth)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.calibrated_requests import calibrated_requests, parse_targets
from experiments.errors import ConfigError
from sdtg.motion.styles import hand_height, walking_speed
from sdtg.motion.walker import generate_walk

FPS = 30.0


def walk(theta):
    """theta = (speed knob m/s, arm_raise)."""
    return generate_walk({"speed": float(theta[0]), "arm_raise": float(theta[1])}, n_frames=120, fps=FPS, seed=0,
                         noise=0.0)


@pytest.mark.slow
def test_walker_requests_in_m_s_and_m_are_met_and_each_knob_moves_its_own_measure(tmp_path):
    grid = [np.array([v, a]) for v in (0.8, 1.2, 1.6) for a in (0.0, 0.25, 0.5, 0.75, 1.0)]
    motions = [walk(t) for t in grid]
    train = np.array([[0.8, 0.0], [1.6, 1.0]])
    train_measured = np.array([[walking_speed(m), hand_height(m)] for m in (walk(t) for t in train)])
    into = {}
    record = calibrated_requests(walk, grid, motions, train, train_measured, ["speed", "hand_height_right"],
                                 [[1.0, float(hand_height(walk([1.0, 0.3])))]], tmp_path, into,
                                 joint=["grid", "quadratic"])
    (req,) = record["requests"]
    # the walker's speed and hand height are each met within 2 % of the training range ...
    assert into["calibrated_style_error"] < 0.02
    assert into["calibrated_style_error/speed"] == pytest.approx(req["error_calibrated"][0])
    # ... at the knobs that produce them (ground truth: speed 1.0 m/s, arm_raise 0.3)
    np.testing.assert_allclose(req["theta_calibrated"], [1.0, 0.3], atol=0.03)
    # speed does not move the hand, arm_raise does not move the speed: cross-effects far under a third
    S = np.array(record["effects"])
    assert S[0, 0] > 0.5 and S[1, 1] > 0.1
    assert into["style_cross_effect"] == pytest.approx(max(abs(S[0, 1]) / S[0, 0], abs(S[1, 0]) / S[1, 1]))
    assert into["style_cross_effect"] < 1 / 3
    assert json.loads((tmp_path / "calibration.json").read_text())["effects"] == record["effects"]
    # the joint grid map meets the same request at the same knobs, and its metrics are the request's misses
    np.testing.assert_allclose(req["theta_grid"], [1.0, 0.3], atol=0.03)
    assert into["calibrated_style_error_grid"] == pytest.approx(max(req["error_grid"]))
    assert into["calibrated_style_error_grid/hand_height_right"] == pytest.approx(req["error_grid"][1])
    assert into["calibrated_style_error_grid"] < 0.02 and into["calibrated_unreachable_grid"] == 0
    # the quadric assumes a shape the walker's arm (forward kinematics of a raised angle) does not have
    assert 0.02 < into["calibrated_style_error_quadratic"] == pytest.approx(max(req["error_quadratic"]))
    assert record["joint"]["quadratic"]["monotone"] == [True, True]
    # the grid spans both training takes' knobs and the walker's map never turns back: full reach, no turnover
    assert into["calibration_reach/speed"] == pytest.approx(1.0, abs=1e-9)
    assert into["calibration_reach/hand_height_right"] == pytest.approx(1.0, abs=1e-9)
    assert into["calibration_turnover"] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(record["grid"]["measured"][3], [walking_speed(motions[3]), hand_height(motions[3])])
    # two takes span a segment of the plane: a request at a knob pair off it is outside their hull
    assert req["inside_training_hull"] is False and into["calibrated_outside_training_hull"] == 1
    assert "calibrated_style_error_grid_in_hull" not in into            # no request inside: no worst among them
    # the training takes' midpoint lies on their segment: the worst miss inside the hull is that request's alone
    both = {}
    mid_then_off = [train_measured.mean(axis=0).tolist(), req["target"]]
    two = calibrated_requests(walk, grid, motions, train, train_measured, ["speed", "hand_height_right"],
                              mid_then_off, tmp_path, both, joint=["grid"])["requests"]
    assert [r["inside_training_hull"] for r in two] == [True, False] and both["calibrated_outside_training_hull"] == 1
    assert both["calibrated_style_error_grid_in_hull"] == pytest.approx(max(two[0]["error_grid"]))
    assert both["calibrated_style_error_in_hull/speed"] == pytest.approx(two[0]["error_calibrated"][0])
    with pytest.raises(ConfigError, match="synthesis.joint_calibration"):
        calibrated_requests(walk, grid, motions, train, train_measured, ["speed", "hand_height_right"],
                            [[1.0, 0.1]], tmp_path, {}, joint="cubic")


def test_targets_are_checked_and_interior_is_the_training_range():
    rng = np.array([[0.5, 1.5]])
    np.testing.assert_allclose(parse_targets("interior", 1, rng), [[0.75], [1.0], [1.25]])
    np.testing.assert_allclose(parse_targets([1.1, 1.2], 1), [[1.1], [1.2]])
    assert parse_targets(None, 1) is None
    with pytest.raises(ConfigError, match=r"^synthesis.targets\[1\] = \[1.0\]: expected 2 finite number"):
        parse_targets([[1.0, 0.3], [1.0]], 2)
    with pytest.raises(ConfigError, match="^synthesis.targets = middle: expected null, interior"):
        parse_targets("middle", 1)


@pytest.mark.parametrize("override, fragment", [
    ("synthesis.targets=middle", "synthesis.targets = middle: expected null, interior"),
    ("synthesis.targets=[[1.0,2.0]]", "synthesis.targets[0] = [1.0, 2.0]: expected 1 finite number"),
    ("synthesis.calibration_thetas=[0.5]", "synthesis.calibration_thetas = [0.5]: expected null or a list of two"),
])
def test_bad_requests_are_refused_before_any_work(override, fragment):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from experiments.paths import CONF_DIR
    from experiments.validate import validate_config

    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("config", overrides=[override]), resolve=True)
    with pytest.raises(ConfigError) as err:
        validate_config(cfg, check_data=False)
    assert str(err.value).startswith(fragment)


def test_a_request_is_inside_the_training_hull_as_qhull_says():
    from scipy.spatial import Delaunay

    from experiments.calibrated_requests import _inside_hull

    rng = np.random.default_rng(3)
    takes = rng.uniform([0.4, -0.1], [1.9, 0.3], size=(15, 2))        # m/s, m: the shared walks' ranges
    span = np.ptp(takes, axis=0)
    requests = rng.uniform([0.3, -0.2], [2.0, 0.4], size=(200, 2))
    reference = Delaunay((takes - takes.min(axis=0)) / span).find_simplex((requests - takes.min(axis=0)) / span) >= 0
    assert 20 < reference.sum() < 180                                  # both answers occur
    np.testing.assert_array_equal(_inside_hull(takes, requests, span), reference)
    # one dimension: the training range itself
    np.testing.assert_array_equal(_inside_hull(takes[:, :1], np.array([[0.3], [1.0], [2.0]]), span[:1]),
                                  [False, True, False])
