"""One run of the pipeline judged on its motion: walking speed, reproduction of the training takes,
plausibility, style learned across takes, and a crash after the fit that keeps the fit's metrics.

The walker gives exact ground truth (its speed knob); the shared Bandai pair of
``experiment=paper data=bvh`` checks the same on real motion capture.
"""
from __future__ import annotations

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

import experiments  # noqa: F401  (resolvers)
from experiments.paths import CONF_DIR
from experiments.pipeline import run


def config(overrides) -> dict:
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=list(overrides))
    out = OmegaConf.to_container(cfg, resolve=True)
    out["artifacts"] = {"model": False, "bvh": False, "plots": False}
    return out


@pytest.fixture(scope="module")
def walker_run(tmp_path_factory):
    cfg = config(["experiment=paper", "structure=diag", "hmm.n_iter=8"])
    return run(cfg, tmp_path_factory.mktemp("walker"))


def test_walker_run_walks_at_the_knob_speed(walker_run):
    """Both training walks have the walker's default speed: the linear speed target is that
    speed at every theta, and the synthesised walk keeps it within 15 %."""
    from sdtg.motion.walker import WalkStyle

    m = walker_run.metrics
    truth = WalkStyle().speed
    for theta in ("0", "0.25", "0.5", "0.75", "1"):
        assert m[f"synth_speed_target/{theta}"] == pytest.approx(truth, rel=0.02)
        assert m[f"synth_speed/{theta}"] == pytest.approx(truth, rel=0.15)
    assert m["speed_relative_error"] < 0.15
    assert m["unidentified_components"] == 0
    assert m["implausible_thetas"] == 0
    assert "failed_step" not in walker_run.tags


def test_walker_run_logs_its_gait_per_theta_and_against_the_captures(walker_run):
    """The gait figures (docs/experiments.md) per theta and their mean over the grid, the captures' own
    as ``*_train``, and the contact thresholds used: calibrated on the walker's takes, a quarter of
    its 12 cm ankle lift and the 5 cm/s floor of the skate speed (its planted feet never move).  The
    walker's synthesis walks straight, steps, stays on the floor and lifts its feet."""
    import json

    from sdtg.metrics.gait_reference import GAIT_KEYS
    from sdtg.motion.contact import MIN_SKATE_SPEED_M_S

    m = walker_run.metrics
    grid = ("0", "0.25", "0.5", "0.75", "1")
    for key in GAIT_KEYS:
        values = [m[f"{key}/{t}"] for t in grid]
        assert m[key] == pytest.approx(np.mean(values)), key
    assert m["net_speed_relative_error"] == pytest.approx(
        np.mean([abs(m[f"synth_speed/{t}"] - m[f"synth_speed_target/{t}"]) / m[f"synth_speed_target/{t}"]
                 for t in grid]), rel=1e-6)
    assert m["contact_height_cm_used"] == pytest.approx(0.25 * 11.8, abs=0.1)
    assert m["skate_speed_cm_s_used"] == pytest.approx(100 * MIN_SKATE_SPEED_M_S)
    assert m["contact_speed_m_s_used"] == 1.5
    # issue 21's bound; with features=heading's 0.5 s heading smoothing the walker's synthesis turns 5.9
    # deg per 10 m (1.1 without smoothing): the smoothing's price on a walk that was already straight
    assert m["heading_change_deg_per_10m_train"] < 0.5 and m["heading_change_deg_per_10m"] < 10.0
    assert m["floor_penetration_share_train"] == 0.0 and m["floor_penetration_share"] == 0.0
    assert m["swing_clearance_cm_train"] == pytest.approx(12.0, abs=0.1)
    assert m["steps"] == 1.0 and 0.6 < m["swing_clearance_ratio"] < 1.4
    record = json.loads((walker_run.artifact_dir / "gait.json").read_text())
    assert record["captures"]["thresholds"]["source"] == "calibrated, speed given"
    assert len(record["motions"]) == 5 and record["motions"][0]["refused"] == []


def test_contact_thresholds_are_calibrated_unless_fixed_by_hand():
    """metrics.contact_height_cm / skate_speed_m_s null: calibrated on the captures; a number: used."""
    from experiments.pipeline import contact_thresholds
    from sdtg.motion.contact import calibrate_contact_thresholds
    from sdtg.motion.walker import generate_walk

    takes = [generate_walk(n_frames=200)]
    auto = contact_thresholds(takes, {"contact_height_cm": None, "contact_speed_m_s": 1.5, "skate_speed_m_s": None})
    cal = calibrate_contact_thresholds(takes)
    assert (auto.height_m, auto.skate_speed_m_s) == (cal.height_m, cal.skate_speed_m_s)
    fixed = contact_thresholds(takes, {"contact_height_cm": 5.0, "contact_speed_m_s": 1.0, "skate_speed_m_s": 0.5})
    assert (fixed.height_m, fixed.speed_m_s, fixed.skate_speed_m_s, fixed.source) == (0.05, 1.0, 0.5, "given")


def test_walker_run_reproduces_its_training_walks(walker_run):
    """theta = 0 and 1 give their own walk's hand height, and their poses are closer (DTW
    per-joint error) to their own walk than to the other training walk."""
    m = walker_run.metrics
    assert m["reproduce_style_error"] < 0.1            # fraction of the hand-height span
    assert m["reproduce_dtw_ratio"] < 1.0


@pytest.mark.parametrize("target, step, kept", [
    # a measure crashes: the synthesis' metrics measured before it stay
    ("grid_plausibility", "metrics", ("skate_ratio_synth", "synth_speed/0.5")),
    # the synthesis crashes: the fit, the densities and the training motion's quality stay
    ("_synthesize", "synthesis", ()),
    # the held-out takes' synthesis or measures crash: the whole grid's metrics stay
    ("_synthesise_heldout", "synthesis.heldout", ("skate_ratio_synth", "synth_speed/0.5", "interp_max_error",
                                                  "implausible_thetas")),
    ("heldout_motion_errors", "metrics.heldout", ("skate_ratio_synth", "interp_max_error",
                                                  "implausible_thetas")),
])
def test_a_crash_after_the_fit_keeps_the_fit_metrics(tmp_path, monkeypatch, target, step, kept):
    """A failure after the fit (injected into the plausibility measure, or into the synthesis)
    names the step in a tag and keeps everything measured before it: the fit, the densities,
    the skate of the training (and, for a measure, what the synthesis measured before it)."""
    import experiments.pipeline as pipeline

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("SVD did not converge")

    monkeypatch.setattr(pipeline, target, broken)
    res = run(config(["experiment=paper", "structure=diag", "hmm.n_iter=3"]), tmp_path)
    assert res.tags["failed_step"].startswith(f"{step}: LinAlgError: SVD did not converge")
    assert res.outcome.status == "ok"
    for key in ("fit_seconds", "n_iter", "train_loglik_per_frame", "skate_ratio_train", *kept):
        assert np.isfinite(res.metrics[key]), key
    if step == "synthesis":
        assert not any(k.startswith("synth") or k.startswith("interp_") for k in res.metrics)
    if step.endswith(".heldout"):       # nothing of the held-out synthesis was half-logged
        assert not any(k.startswith("heldout_dtw") or k.startswith("heldout_style") for k in res.metrics)
    assert (res.artifact_dir / "failed_step.txt").read_text().strip().endswith("SVD did not converge")


@pytest.mark.slow
@pytest.mark.shared_data
def test_real_pair_walks_reproduces_and_stays_plausible(mocap_dir, tmp_path):
    """The paper's setting on the shared pair (normal_001 vs musical_002): no component fed by one
    take, poses within the takes' ranges at every theta, speed within 15 % of its linear target,
    theta = 0 and 1 reproduce their takes' hand height within 10 % of the span (docs/real_data.md).
    The gait checks (issue 21) are judged by experiment=gait (docs/gait.md): today's keypose stance
    ankles sit 1-2 cm under the floor, and implausible_thetas counts exactly the thetas they flag."""
    import json

    cfg = config(["experiment=paper", "data=bvh", f"data.folder={mocap_dir}/bandai_dataset1_walk",
                  "hmm.seed=0"])
    res = run(cfg, tmp_path)
    m = res.metrics
    assert "failed_step" not in res.tags
    assert m["unidentified_components"] == 0
    checks = json.loads((res.artifact_dir / "synthesis.json").read_text())["plausibility"]
    pose = {"rotation_out_of_range_ratio", "root_height_ratio_range", "feet_above_knees_ratio", "foot_above_hip_ratio"}
    assert [set(c["failed_checks"]) & pose for c in checks] == [set()] * 5
    assert m["implausible_thetas"] == sum(bool(c["failed_checks"]) for c in checks)
    assert all(set(c["reasons"]) == set(c["failed_checks"]) for c in checks)
    assert m["speed_relative_error"] < 0.15
    assert m["reproduce_style_error"] < 0.1
    assert m["reproduce_dtw_ratio"] < 1.0
    assert m["interp_relative_error"] < 0.2
    assert res.params["data.train.0.name"] != res.params["data.train.1.name"]


@pytest.mark.slow
@pytest.mark.shared_data
def test_real_pair_mlpg_with_planted_feet_slides_like_the_captures(mocap_dir, tmp_path):
    """Issue 12's bounds through the pipeline, on the shared pair in the paper's setting: with
    ``synthesis.planted_feet`` the synthesised feet slide at most 1.5x the training takes' own
    median contact speed, and after foot_lock at most 1.1x; forward speed stays within 15 %."""
    cfg = config(["experiment=paper", "data=bvh", f"data.folder={mocap_dir}/bandai_dataset1_walk",
                  "hmm.seed=0", "synthesis.method=mlpg", "synthesis.planted_feet=true", "synthesis.foot_lock=true"])
    res = run(cfg, tmp_path)
    m = res.metrics
    assert "failed_step" not in res.tags
    train = m["median_contact_speed_cm_s_train"]
    assert 0 < train < 10
    assert m["median_contact_speed_cm_s_synth"] <= 1.5 * train
    assert m["median_contact_speed_cm_s_synth_locked"] <= 1.1 * train
    assert m["speed_relative_error"] < 0.15
