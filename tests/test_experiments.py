"""The experiment framework: configs, validation, data selection, sweeps tracked in MLflow.

Fast tests compose configs in-process.  The slow ones run real sweeps on tiny walker data
(60 frames per walk, 2 EM iterations) into a temporary SQLite store: a joblib sweep as a
subprocess (nesting, FAILED fits with reasons, histories, artifacts, progress lines, the
summary), an in-process sweep with a crashing job that a rerun then completes (and only it),
and an ``mlflow server`` queried over its REST API.
"""
from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

import experiments  # noqa: F401  (resolvers)
from experiments import tracking
from experiments.callbacks import expand_sweep, variant_overrides
from experiments.data import load_dataset
from experiments.errors import ConfigError
from experiments.paths import CONF_DIR, PROJECT_ROOT
from experiments.validate import check_group_overrides, validate_config

# MLflow's own SQLAlchemy deprecation, not ours.

TINY = ["data.n_frames=60", "hmm.n_iter=2", "hmm.n_mix=1"]
SWEEP = ["structure=full,dtg", "hmm.n_states=1,2"]


def composed(overrides=(), hydra=False):
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=list(overrides), return_hydra_config=hydra)
    return cfg


def container(overrides=()):
    return OmegaConf.to_container(composed(overrides), resolve=True)


def tracking_args(root: Path) -> list[str]:
    return [f"tracking.uri=sqlite:///{root}/mlflow.db", f"tracking.artifact_location={root}/artifacts",
            "tracking.experiment=test"]


# -- configuration ---------------------------------------------------------------------------------

def test_default_config_is_the_documented_one():
    cfg = container()
    assert cfg["structure"]["name"] == "dtg" and cfg["data"]["kind"] == "walker"
    assert (cfg["hmm"]["n_states"], cfg["hmm"]["n_mix"]) == (4, 2)
    # The store is the project root's mlflow.db by absolute path, found from the package.
    assert cfg["tracking"]["uri"] == f"sqlite:///{PROJECT_ROOT}/mlflow.db"
    assert cfg["tracking"]["uri"].startswith("sqlite:////")
    hyd = composed(hydra=True).hydra
    assert hyd.job.chdir is False


def test_paper_preset_is_the_papers_setting():
    cfg = container(["experiment=paper"])
    assert cfg["structure"]["name"] == "dtg" and cfg["features"]["joints"] == "paper19"
    assert (cfg["hmm"]["n_states"], cfg["hmm"]["n_mix"]) == (4, 2)
    assert cfg["synthesis"]["thetas"] == [0.0, 0.25, 0.5, 0.75, 1.0]
    data = load_dataset(cfg["data"])
    assert [t.theta[0] for t in data.train] == [0.0, 1.0]
    from sdtg.motion.features import PoseEncoder
    enc = PoseEncoder(**{k: cfg["features"][k] for k in ("joints", "root", "fps")}).fit(data.train[0].motion)
    # the heading-relative root (5 root dims); features=paper19 is the paper-literal 120-D global root
    assert cfg["features"]["root"] == "heading"
    assert enc.n_features_out_ == 119 and enc.n_joints_ == 19 and abs(1 / enc.frame_time_ - 33.3) < 1e-9
    literal = container(["experiment=paper", "features=paper19"])["features"]
    enc = PoseEncoder(**{k: literal[k] for k in ("joints", "root", "fps")}).fit(data.train[0].motion)
    assert enc.n_features_out_ == 120


def test_ablation_preset_expands_to_the_grid():
    jobs = expand_sweep(composed(["experiment=ablation"], hydra=True))
    assert len(jobs) == 8 * 5 * 3 * 3
    structures = [dict(o.split("=", 1) for o in job)["structure"] for job in jobs]
    # k only varies for PCA: 4 PCA options, each with the same 45 (N, M, seed) combinations.
    assert sum(s.startswith("pca") for s in structures) == 4 * 45
    assert all(not any(o.startswith("structure.n_components") for o in job) for job in jobs)
    ks = {s: container([f"structure={s}"])["structure"]["n_components"] for s in ("pca5", "pca10", "pca20", "pca40")}
    assert ks == {"pca5": 5, "pca10": 10, "pca20": 20, "pca40": 40}
    # A command-line override replaces the preset's sweep of that key.
    assert len(expand_sweep(composed(["experiment=ablation", "structure=dtg"], hydra=True))) == 45
    # Validation composes one variant per distinct swept value, not the whole product.
    assert len(variant_overrides(jobs)) == 1 + 7 + 4 + 2 + 2


def test_config_hash_and_flatten():
    base = container(TINY)
    h = tracking.config_hash(base)
    assert re.fullmatch(r"[0-9a-f]{16}", h)
    assert tracking.config_hash(container(TINY + ["tracking.uri=sqlite:////x/y.db", "force=true",
                                                  "artifacts.bvh=false"])) == h
    assert tracking.config_hash(container(TINY + ["hmm.seed=1"])) != h
    flat = tracking.flatten({"hmm": {"n_states": 4, "tol": 1e-3}, "synthesis": {"thetas": [0.0, 0.5]}, "x": None})
    assert flat == {"hmm.n_states": "4", "hmm.tol": "0.001", "synthesis.thetas": "[0.0, 0.5]", "x": "null"}
    assert tracking.run_name(container(["structure=pca10", "hmm.seed=2"])) == "pca10-N4-M2-s2-keypose-walker"
    assert tracking.run_name(container(["structure=pca10", "structure.standardize=true"])).startswith("pca10z-N4-")
    assert tracking.run_name(base) == "dtg-N4-M1-s0-keypose-walker"
    # a covariance prior is part of what was fitted: two sweeps over it must not share names
    assert tracking.run_name(container(["structure.shrinkage=auto"])).startswith("dtg+prior_auto-N4-")
    assert tracking.run_name(container(["structure.shrinkage=2.5"])).startswith("dtg+prior2.5-N4-")
    # the data said by the Dataset's params when present (interface.md), else by the config
    assert tracking.run_name(base, {"data.label": "bandai1"}) == "dtg-N4-M1-s0-keypose-bandai1"
    assert tracking.run_name(base, {"data.label": "bandai1", "data.pair_label": "normal_001+musical_002"}) == (
        "dtg-N4-M1-s0-keypose-normal_001+musical_002")
    bvh = container(["data=bvh", "data.folder=/somewhere/my_takes", "synthesis.method=mlpg", "data.holdout=sad"])
    assert tracking.run_name(bvh) == "dtg-N4-M2-s0-mlpg-my_takes-out-sad"


# -- bad configuration --------------------------------------------------------------------------------

@pytest.mark.parametrize("overrides, key, value", [
    (["hmm.n_states=0"], "hmm.n_states", "0"),
    (["hmm.n_mix=-1"], "hmm.n_mix", "-1"),
    (["structure.name=bogus"], "structure.name", "bogus"),
    (["structure=pca", "structure.n_components=0"], "structure.n_components", "0"),
    (["structure=pca10", "structure.standardize=1"], "structure.standardize", "1"),
    (["data.train=[{arm_raise: 2.0}]"], "data.train[0].arm_raise", "2.0"),
    (["data.style_keys=[wings]"], "data.style_keys", "wings"),
    (["synthesis.thetas=[[0,1]]"], "synthesis.thetas[0]", "[0, 1]"),
    (["tracking.uri=sqlite:///relative.db"], "tracking.uri", "sqlite:///relative.db"),
    # keypose pins planted feet on a synthesis at one style, not along a style path
    (["synthesis.planted_feet=true", "synthesis.style_path={times: [0, 8], thetas: [0, 1], n_cycles: 8}"],
     "synthesis.planted_feet", "True"),
    (["synthesis.planted_feet=true", "synthesis.keypose_planted_blend=linear"], "synthesis.keypose_planted_blend",
     "linear"),
    (["synthesis.keypose_planted_anchor=start"], "synthesis.keypose_planted_anchor", "start"),
    (["synthesis.keypose_planted_blend_frames=-1"], "synthesis.keypose_planted_blend_frames", "-1"),
    (["synthesis.cycle=longest"], "synthesis.cycle", "longest"),
    (["synthesis.method=mlpg", "synthesis.planted_phase_bins=0"], "synthesis.planted_phase_bins", "0"),
    (["synthesis.method=mlpg", "synthesis.planted_sigma_m_s=0"], "synthesis.planted_sigma_m_s", "0"),
    (["synthesis.accelerations=maybe"], "synthesis.accelerations", "maybe"),
    (["synthesis.accelerations_phase_bins=0"], "synthesis.accelerations_phase_bins", "0"),
    (["synthesis.floor=1.5"], "synthesis.floor", "1.5"),
    (["synthesis.keypose_phase_bins=-1"], "synthesis.keypose_phase_bins", "-1"),
    (["synthesis.mean_phase_bins=-1"], "synthesis.mean_phase_bins", "-1"),
    (["synthesis.mean_phase_context=maybe"], "synthesis.mean_phase_context", "maybe"),
    (["synthesis.keypose_phase_context=2"], "synthesis.keypose_phase_context", "2"),
    (["synthesis.keypose_tangents=catmull"], "synthesis.keypose_tangents", "catmull"),
    (["synthesis.min_part_frames=-1"], "synthesis.min_part_frames", "-1"),
    (["synthesis.min_part_frames=two"], "synthesis.min_part_frames", "two"),
    (["synthesis.accelerations_min_part_frames=-3"], "synthesis.accelerations_min_part_frames", "-3"),
])
def test_bad_values_name_key_value_and_allowed(overrides, key, value):
    with pytest.raises(ConfigError) as err:
        validate_config(container(overrides), check_data=False)
    line = str(err.value)
    assert "\n" not in line and line.startswith(f"{key} = {value}: ")
    assert err.value.key == key


def test_unknown_group_option_is_refused_before_hydra():
    with pytest.raises(ConfigError, match=r"^structure = bogus: unknown structure option; allowed: diag, dtg, full, pca"):
        check_group_overrides(["-m", "structure=full,bogus", "hmm.n_states=2"])
    check_group_overrides(["-m", "structure=full,dtg", "data=walker", "experiment=paper"])   # no error


@pytest.fixture(scope="module")
def walker_folder(tmp_path_factory):
    """BVH files of the walker at known arm raises; names whose labels mislead on purpose."""
    from sdtg.motion import write_bvh
    from sdtg.motion.walker import generate_walk

    folder = tmp_path_factory.mktemp("bvh")
    for name, raise_ in (("walk_high_001.bvh", 0.0), ("walk_mid_001.bvh", 0.3), ("walk_low_001.bvh", 1.0),
                         ("walk_low_002.bvh", 0.8)):
        write_bvh(generate_walk({"arm_raise": raise_}, n_frames=70, seed=1), folder / name)
    write_bvh(generate_walk({}, n_frames=20), folder / "walk_short_001.bvh")
    return folder


def bvh_data(folder, **kw):
    cfg = container(["data=bvh", f"data.folder={folder}"])["data"]
    cfg.update({"label_pattern": r"^walk_(?P<label>[a-z]+)_\d+\.bvh$", "anchor": "walk_mid_001.bvh", **kw})
    return cfg


def test_bvh_takes_are_chosen_by_measured_value_not_label(walker_folder):
    from sdtg.motion.styles import hand_height

    # farthest from the anchor (arm raise 0.3) on the measured axis: the arm-raise-1.0 take.
    data = load_dataset(bvh_data(walker_folder))
    assert [t.name for t in data.train] == ["walk_mid_001.bvh", "walk_low_001.bvh"]
    assert [t.theta[0] for t in data.train] == [0.0, 1.0]
    assert data.skipped == ["walk_short_001.bvh"]         # 20 frames < min_frames
    lo, hi = data.scale
    assert hi - lo == pytest.approx(hand_height(data.train[1].motion) - hand_height(data.train[0].motion))
    # extremes: lowest and highest measured right-hand height = arm raise 0 and 1.
    data = load_dataset(bvh_data(walker_folder, select="extremes"))
    assert [t.name for t in data.train] == ["walk_high_001.bvh", "walk_low_001.bvh"]
    # leave one label out: its takes become held-out, at their measured (scaled) style.
    data = load_dataset(bvh_data(walker_folder, select="all", holdout="low"))
    assert sorted(t.name for t in data.heldout) == ["walk_low_001.bvh", "walk_low_002.bvh"]
    (theta_08,) = [t.theta[0] for t in data.heldout if t.name == "walk_low_002.bvh"]
    assert theta_08 > 1.0        # arm raise 0.8 > the training maximum 0.3: an extrapolation


@pytest.mark.parametrize("kw, key, fragment", [
    ({"styles": [0.0, 1.0]}, "data.styles", "has 2 values for 5 files"),
    ({"styles": {"walk_mid_001.bvh": 0.0, "nope.bvh": 1.0}}, "data.styles", "not among the data files"),
    ({"files": ["walk_mid_001.bvh", "missing.bvh"]}, "data.files", "no such .bvh file"),
    ({"holdout": "bogus"}, "data.holdout",
     r"labels (from data.label_pattern = ^walk_(?P<label>[a-z]+)_\d+\.bvh$): high, low, mid; set data.holdout"),
    ({"anchor": "walk_short_001.bvh"}, "data.anchor", "is held out or shorter than data.min_frames"),
    ({"label_pattern": "(unclosed"}, "data.label_pattern", "quote it whole"),
    ({"files": ["walk_low_001.bvh", "walk_low_002.bvh"], "select": "all", "min_style_gap": 0.5},
     "data.files", "less than data.min_style_gap"),
])
def test_bvh_labels_that_do_not_match_the_files(walker_folder, kw, key, fragment):
    with pytest.raises(ConfigError) as err:
        load_dataset(bvh_data(walker_folder, **kw))
    assert err.value.key == key and fragment in str(err.value) and "\n" not in str(err.value)


def test_another_folder_needs_no_anchor_or_label_pattern(walker_folder, caplog):
    """The defaults name Bandai files; on a folder named otherwise select=farthest anchors at the take
    of lowest value and labels are the file names without take numbers, each said in a warning that
    names the key to set."""
    cfg = container(["data=bvh", f"data.folder={walker_folder}"])["data"]     # the Bandai defaults as they are
    with caplog.at_level("WARNING", logger="experiments.data"):
        data = load_dataset(cfg)
    from sdtg.motion import read_bvh
    from sdtg.motion.styles import hand_height

    # the anchor: lowest measured right-hand height among the candidates (arm raise 0, named
    # walk_high_001 by the fixture); farthest from it: arm raise 1.0 (walk_low_001)
    heights = {f: hand_height(read_bvh(walker_folder / f))
               for f in ("walk_high_001.bvh", "walk_mid_001.bvh", "walk_low_001.bvh", "walk_low_002.bvh")}
    assert min(heights, key=heights.get) == "walk_high_001.bvh"
    assert [t.name for t in data.train] == ["walk_high_001.bvh", "walk_low_001.bvh"]
    assert [t.label for t in data.train] == ["walk_high", "walk_low"]
    text = caplog.text
    assert "data.anchor = dataset-1_walk_normal_001.bvh is not in" in text and "set data.anchor" in text
    assert "data.label_pattern = ^dataset-1_walk_(?P<label>.+)_\\d+\\.bvh$ matches none of the 5 files" in text
    # a label read by the fallback can be held out
    data = load_dataset({**cfg, "select": "all", "holdout": "walk_low"})
    assert sorted(t.name for t in data.heldout) == ["walk_low_001.bvh", "walk_low_002.bvh"]


def test_missing_data_folder(tmp_path):
    with pytest.raises(ConfigError, match=r"^data\.folder = .*/nope: folder does not exist"):
        load_dataset(bvh_data(tmp_path / "nope"))


def test_bad_config_exits_2_with_one_line_before_any_work(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "experiments.run", "-m", "hmm.n_states=0,2",
                           f"hydra.sweep.dir={tmp_path}/sweep", *tracking_args(tmp_path)],
                          cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["config error: hmm.n_states = 0: expected an integer >= 1"]
    assert not (tmp_path / "mlflow.db").exists()        # refused before the store was even created


@pytest.mark.shared_data
def test_shared_bandai_pair_is_chosen_by_hand_height(mocap_dir):
    from experiments.mocap_styles import style_table

    df = style_table(mocap_dir / "bandai_dataset1_walk").set_index("file")
    h = df["hand_height_right"] * 100
    # The observation, measured: normal vs feminine < 1 cm, normal vs proud_002 ~20 cm.
    assert abs(h["dataset-1_walk_normal_001.bvh"] - h["dataset-1_walk_feminine_001.bvh"]) < 1.0
    assert h["dataset-1_walk_proud_002.bvh"] - h["dataset-1_walk_normal_001.bvh"] > 15.0
    data = load_dataset(container(["data=bvh", f"data.folder={mocap_dir / 'bandai_dataset1_walk'}"])["data"])
    partner = (h[df["frames"] >= 60] - h["dataset-1_walk_normal_001.bvh"]).abs().idxmax()
    assert [t.name for t in data.train] == ["dataset-1_walk_normal_001.bvh", partner]


# -- tracking, in-process ------------------------------------------------------------------------------

def test_stale_sweep_parent_of_a_dead_process_is_reaped(tmp_path):
    store = tracking.Store(f"sqlite:///{tmp_path}/mlflow.db", "test", str(tmp_path / "art"))
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    sid = store.start_sweep(str(tmp_path / "s"), ["a=1"], 2, "unknown", "sweep-x")
    store.client.set_tag(sid, tracking.TAG_PID, str(dead.pid))
    child = store.start_job("dtg-N1-M1-s0", {"hmm.n_states": "1"}, {tracking.TAG_CONFIG_HASH: "abc"}, sid)
    live = store.start_sweep(str(tmp_path / "t"), [], 1, "unknown", "sweep-live")   # this process: alive
    assert store.find_parent(str(tmp_path / "s")) == sid
    assert store.reap_stale_sweeps() == [sid]
    assert store.client.get_run(sid).info.status == "KILLED"
    assert store.client.get_run(child.run_id).info.status == "KILLED"
    assert store.client.get_run(live).info.status == "RUNNING"
    assert store.find_parent(str(tmp_path / "s")) is None
    assert store.completed_run("abc") is None               # a killed run is not a completed one


def test_result_params_and_every_tag_are_logged(tmp_path):
    """RunResult.params become MLflow params as named; every result tag becomes ``sdtg.<key>``."""
    from types import SimpleNamespace

    store = tracking.Store(f"sqlite:///{tmp_path}/mlflow.db", "test", str(tmp_path / "art"))
    job = store.start_job("diag-N1-M1-s0", {"hmm.n_states": "1"}, {tracking.TAG_CONFIG_HASH: "abc"}, None)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "note.txt").write_text("x")
    result = SimpleNamespace(metrics={"a": 1.5, "b": float("nan")}, params={"fit.k": 3, "fit.none": None},
                             tags={"outcome": "singular", "outcome_detail": "block 0", "failed_step": "fit"},
                             artifact_dir=tmp_path / "out")
    job.log_result(result)
    job.end("FAILED")
    run = store.client.get_run(job.run_id)
    assert run.data.params == {"hmm.n_states": "1", "fit.k": "3", "fit.none": "null"}
    assert run.data.metrics == {"a": 1.5}                     # a non-finite metric is not logged
    tags = run.data.tags
    assert (tags["sdtg.outcome"], tags["sdtg.outcome_detail"], tags["sdtg.failed_step"]) == ("singular", "block 0", "fit")
    assert [a.path for a in store.client.list_artifacts(job.run_id)] == ["note.txt"]
    # a result without params (the RunResult of today) logs no extra param
    job2 = store.start_job("diag-N1-M1-s1", {}, {}, None)
    job2.log_result(SimpleNamespace(metrics={}, tags={"outcome": "ok", "outcome_detail": ""},
                                    artifact_dir=tmp_path / "out"))
    assert store.client.get_run(job2.run_id).data.params == {}
    # the experiment opens on its training runs in MLflow 3's UI
    assert store.client.get_experiment(store.experiment_id).tags[tracking.EXPERIMENT_KIND_TAG] == "custom_model_development"


def test_redact_hides_passwords_and_tokens_only():
    from experiments.redact import redact

    assert redact("tracking.uri=http://alice:p@ss:w0rd@host:5000/x") == "tracking.uri=http://alice:***@host:5000/x"
    assert redact("https://tok123@host/api") == "https://***@host/api"
    assert redact("postgresql+psycopg://mlflow:pw@127.0.0.1:5432/db") == "postgresql+psycopg://mlflow:***@127.0.0.1:5432/db"
    for clean in ("sqlite:////abs/mlflow.db", "mail me at a@b.org", "http://host:5000/path?q=a@b"):
        assert redact(clean) == clean


# -- real sweeps ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A 4-job joblib sweep (2 workers) in a subprocess; returns its folder, store and output."""
    root = tmp_path_factory.mktemp("sweep")
    cmd = [sys.executable, "-m", "experiments.run", "-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
           *SWEEP, *TINY, f"hydra.sweep.dir={root}/multirun", *tracking_args(root)]
    proc = subprocess.run(cmd, cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    store = tracking.Store(f"sqlite:///{root}/mlflow.db", "test")
    return {"root": root, "cmd": cmd, "store": store, "out": proc.stdout + proc.stderr}


@pytest.mark.slow
def test_sweep_runs_are_nested_tracked_and_failures_recorded(sweep):
    store = sweep["store"]
    parents = store.search(f"tags.`{tracking.TAG_ROLE}` = 'sweep'")
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    sid = parents[0].info.run_id
    runs = {r.info.run_name: r for r in store.sweep_children(sid)}
    assert sorted(runs) == [f"{c}-keypose-walker" for c in ("dtg-N1-M1-s0", "dtg-N2-M1-s0", "full-N1-M1-s0",
                                                            "full-N2-M1-s0")]
    for name, r in runs.items():
        assert r.data.tags[tracking.TAG_PARENT] == sid
        assert r.data.params["hmm.n_states"] == name.split("-")[1][1:]
        assert r.data.tags[tracking.TAG_CONFIG_HASH] == tracking.config_hash(
            container([f"structure={name.split('-')[0]}", f"hmm.n_states={name.split('-')[1][1:]}", *TINY]))
    # 120 frames of 120-D features: every full covariance is singular -- a result, with its reason.
    for name in ("full-N1-M1-s0-keypose-walker", "full-N2-M1-s0-keypose-walker"):
        r = runs[name]
        assert r.info.status == "FAILED" and r.data.tags[tracking.TAG_OUTCOME] == "singular"
        assert "singular" in r.data.tags[tracking.TAG_OUTCOME_DETAIL]
        assert r.data.metrics["outcome_code"] == 4 and r.data.metrics["fit_failed"] == 1
        assert "train_loglik_per_frame" not in r.data.metrics          # no model, no likelihood
        assert r.data.metrics["skate_ratio_train"] == 0.0     # what exists is kept: the walker's feet are planted
    for name in ("dtg-N1-M1-s0-keypose-walker", "dtg-N2-M1-s0-keypose-walker"):
        r = runs[name]
        assert r.info.status == "FINISHED" and r.data.tags[tracking.TAG_OUTCOME] == "ok"
        hist = store.client.get_metric_history(r.info.run_id, "em.log_likelihood")
        assert [m.step for m in sorted(hist, key=lambda m: m.step)] == list(range(int(r.data.metrics["n_iter"]) + 1))
        values = [m.value for m in sorted(hist, key=lambda m: m.step)]
        assert all(b >= a - 1e-6 * abs(a) for a, b in zip(values, values[1:]))   # EM never falls
        # The terminal progress line of iteration 1 shows the logged value.
        per_frame = {m.step: m.value for m in store.client.get_metric_history(r.info.run_id,
                                                                              "em.log_likelihood_per_frame")}
        shown = re.search(rf"\[{name}\] EM iter +1 +log-likelihood/frame (\S+)", sweep["out"])
        assert shown and float(shown.group(1)) == pytest.approx(per_frame[1], rel=1e-5)
    # Every logged name is a documented one (docs/experiments.md lists FINAL_METRICS and the histories).
    from experiments.pipeline import FINAL_METRICS, PER_DIMENSION_METRIC_PREFIXES, PER_THETA_PREFIXES
    doc = (PROJECT_ROOT / "docs" / "experiments.md").read_text()
    logged = set().union(*(r.data.metrics for r in runs.values()))
    history = set(tracking.HISTORY_METRICS)
    per_theta = {k for k in logged if k.startswith(PER_THETA_PREFIXES)}
    grid = ("0", "0.25", "0.5", "0.75", "1")
    # every per-theta figure is named as documented; the style and speed ones exist at every theta
    # (a gait figure may not: a ratio refused or a heading of a root that stands is NaN, not logged)
    assert per_theta <= {f"{p}{t}" for p in PER_THETA_PREFIXES for t in grid}
    assert {f"{p}{t}" for p in PER_THETA_PREFIXES[:4] for t in grid} <= per_theta
    # per style dimension: <prefix><measure>, the walker's one measure (held out at five thetas: placed and ranked)
    per_dimension = {k for k in logged if k.startswith(PER_DIMENSION_METRIC_PREFIXES)}
    # and the held-out Spearman per kind of held-out take, over the dimensions and per dimension
    kinds = ("within_style", "other_style")
    assert per_dimension <= ({f"{p}hand_height_right" for p in PER_DIMENSION_METRIC_PREFIXES}
                             | {f"heldout_style_spearman/{d}{k}" for d in ("", "hand_height_right/") for k in kinds})
    assert logged - history - per_theta - per_dimension <= set(FINAL_METRICS) and history <= logged
    assert [m for m in (*FINAL_METRICS, *history) if f"`{m}`" not in doc] == []
    # The summary is printed and logged on the parent, one row per configuration.
    assert re.search(r"sweep \w+: 4 run\(s\) \+ 0 reused", sweep["out"])
    path = store.client.download_artifacts(sid, "summary.csv", str(sweep["root"]))
    import pandas as pd
    df = pd.read_csv(path)
    assert sorted(df["run"]) == sorted(runs) and set(df["outcome"]) == {"ok", "singular"}
    assert df.set_index("run").loc["dtg-N2-M1-s0-keypose-walker", "ll_train"] == pytest.approx(
        runs["dtg-N2-M1-s0-keypose-walker"].data.metrics["train_loglik_per_frame"])


@pytest.mark.slow
def test_artifacts_are_the_fitted_model_and_its_synthesis(sweep, tmp_path):
    from matplotlib.image import imread

    from sdtg.model import load_model
    from sdtg.motion import read_bvh
    from sdtg.motion.features import PoseEncoder

    store = sweep["store"]
    (run,) = store.search("attributes.run_name = 'dtg-N2-M1-s0-keypose-walker'")
    rid, metrics = run.info.run_id, run.data.metrics
    names = {a.path for a in store.client.list_artifacts(rid)}
    assert {"config.yaml", "model", "synth", "stick_figures.png", "learning_curve.png", "synthesis.json"} <= names
    local = Path(store.client.download_artifacts(rid, "", str(tmp_path)))
    cfg = OmegaConf.to_container(OmegaConf.load(local / "config.yaml"))
    assert cfg["hmm"]["n_states"] == 2 and cfg["structure"]["name"] == "dtg"
    # The logged model scores the training data at the logged per-frame log-likelihood.
    model = load_model(local / "model" / "model")
    data = load_dataset(cfg["data"])
    enc = PoseEncoder(joints="paper19", root="heading", fps=33.3,
                      heading_smoothing=cfg["features"]["heading_smoothing"]).fit([t.motion for t in data.train])
    X = enc.transform([t.motion for t in data.train])
    ll = model.score(X, np.stack([t.theta for t in data.train])) / sum(len(x) for x in X)
    assert ll == pytest.approx(metrics["train_loglik_per_frame"], rel=1e-9)
    bvh = sorted((local / "synth").glob("*.bvh"))
    assert [p.name for p in bvh] == ["theta_0.25.bvh", "theta_0.5.bvh", "theta_0.75.bvh", "theta_0.bvh", "theta_1.bvh"]
    assert read_bvh(bvh[0]).n_frames == metrics["synth_frames"]
    # the logged motion is the saved model's synthesis: re-synthesised from model.npz at theta = 0.5
    # it matches the BVH artifact joint for joint (BVH keeps 1e-6 of the numbers)
    from experiments.pipeline import _SideModels, _synthesize
    from sdtg.synthesis import TurningTarget

    # with the heading hold (on by default) learned again from the training takes
    assert cfg["synthesis"]["heading_hold"] is True
    side = _SideModels(heading=TurningTarget.learn(enc, X, np.stack([t.theta for t in data.train])))
    again = _synthesize(model, np.array([0.5]), enc, cfg["synthesis"], side).motion
    logged = read_bvh(local / "synth" / "theta_0.5.bvh")
    np.testing.assert_allclose(logged.world_positions(), again.world_positions(), atol=1e-3)
    assert metrics["synth_speed/0.5"] == pytest.approx(
        np.hypot(*(again.world_positions()[-1, 0, [0, 2]] - again.world_positions()[0, 0, [0, 2]]))
        / 100.0 / ((again.n_frames - 1) * again.frame_time), rel=1e-9)
    for png in ("stick_figures.png", "learning_curve.png", "root_top_view.png"):
        image = imread(local / png)
        assert image.ndim == 3 and image.shape[0] > 200 and image[..., :3].std() > 0.05   # drawn, not blank


@pytest.mark.slow
def test_training_features_artifact_is_the_data_the_model_was_fit_to(sweep, tmp_path):
    from experiments.training_features import FEATURES_ARTIFACT, read_features
    from sdtg.model import load_model
    from sdtg.motion.features import PoseEncoder

    store = sweep["store"]
    runs = {r.info.run_name: r for r in store.search(f"tags.`{tracking.TAG_ROLE}` = 'job'")}
    assert "`features/train.npz`" in (PROJECT_ROOT / "docs" / "experiments.md").read_text()
    loaded = {}
    for name in ("dtg-N2-M1-s0-keypose-walker", "full-N2-M1-s0-keypose-walker"):   # a usable fit and a singular one
        run = runs[name]
        (tmp_path / name).mkdir()
        path = Path(store.client.download_artifacts(run.info.run_id, FEATURES_ARTIFACT, str(tmp_path / name)))
        with np.load(path, allow_pickle=False) as z:         # plain arrays, nothing pickled
            assert sorted(z.files) == ["X", "labels", "lengths", "names", "style_keys", "theta"]
        f = read_features(path)
        # Independent re-encoding of the configured data gives the same arrays, bit for bit.
        cfg = OmegaConf.to_container(OmegaConf.load(
            store.client.download_artifacts(run.info.run_id, "config.yaml", str(tmp_path / name))))
        data = load_dataset(cfg["data"])
        enc = PoseEncoder(joints="paper19", root="heading", fps=33.3,
                          heading_smoothing=cfg["features"]["heading_smoothing"]).fit([t.motion for t in data.train])
        X = enc.transform([t.motion for t in data.train])
        assert f.X.shape == (run.data.metrics["n_train_frames"], run.data.metrics["n_features"]) == (120, 119)
        assert f.X.dtype == np.float64 and list(f.lengths) == [len(x) for x in X] == [60, 60]
        assert all(np.array_equal(a, b) for a, b in zip(f.sequences(), X))
        assert f.theta.tolist() == [[0.0], [1.0]] and list(f.style_keys) == ["arm_raise"]
        assert list(f.names) == [t.name for t in data.train]
        loaded[name] = f
    # The logged model scores the reloaded features at the logged training log-likelihood.
    dtg = runs["dtg-N2-M1-s0-keypose-walker"]
    model = load_model(Path(store.client.download_artifacts(dtg.info.run_id, "model", str(tmp_path))) / "model")
    f = loaded["dtg-N2-M1-s0-keypose-walker"]
    assert model.score(f.sequences(), f.theta) / len(f.X) == dtg.data.metrics["train_loglik_per_frame"]


@pytest.mark.slow
def test_same_config_and_seed_give_identical_metrics(sweep, tmp_path):
    from experiments import pipeline

    store = sweep["store"]
    (run,) = store.search("attributes.run_name = 'dtg-N2-M1-s0-keypose-walker'")
    cfg = container(["structure=dtg", "hmm.n_states=2", *TINY])
    result = pipeline.run(cfg, tmp_path)
    timing = {"fit_seconds", "compile_seconds", "seconds_per_iter", "peak_memory_mb"}
    logged = {k: v for k, v in run.data.metrics.items() if k not in timing and not k.startswith("em.")}
    fresh = {k: v for k, v in result.metrics.items() if k not in timing and np.isfinite(v)}
    assert logged.keys() == fresh.keys() and len(logged) > 30
    assert {k: fresh[k] for k in logged} == logged        # exactly equal, in another process


@pytest.mark.slow
def test_crashing_job_is_recorded_and_a_rerun_completes_only_what_is_missing(tmp_path, monkeypatch):
    from experiments import pipeline, run

    real = pipeline.run

    def flaky(cfg, *a, **kw):
        if cfg["structure"]["name"] == "diag" and cfg["hmm"]["n_states"] == 2:
            raise RuntimeError("injected crash")
        return real(cfg, *a, **kw)

    argv = ["-m", "structure=diag,full", "hmm.n_states=1,2", *TINY, "artifacts.bvh=false",
            "artifacts.plots=false", "artifacts.model=false", f"hydra.sweep.dir={tmp_path}/multirun",
            *tracking_args(tmp_path)]
    monkeypatch.setattr(pipeline, "run", flaky)
    GlobalHydra.instance().clear()
    with pytest.raises(SystemExit) as exit_:
        run.main(argv)
    assert exit_.value.code == 1                                  # the sweep reports its crash...
    store = tracking.Store(f"sqlite:///{tmp_path}/mlflow.db", "test")
    runs = {r.info.run_name: r for r in store.search(f"tags.`{tracking.TAG_ROLE}` = 'job'")}
    assert {n: (r.info.status, r.data.tags[tracking.TAG_OUTCOME]) for n, r in runs.items()} == {
        "diag-N1-M1-s0-keypose-walker": ("FINISHED", "ok"), "diag-N2-M1-s0-keypose-walker": ("FAILED", "error"),
        "full-N1-M1-s0-keypose-walker": ("FAILED", "singular"),
        "full-N2-M1-s0-keypose-walker": ("FAILED", "singular")}   # ...loses no other
    crashed = runs["diag-N2-M1-s0-keypose-walker"]
    assert crashed.data.tags[tracking.TAG_ERROR] == "RuntimeError: injected crash"
    path = store.client.download_artifacts(crashed.info.run_id, "error.txt", str(tmp_path))
    assert "RuntimeError: injected crash" in Path(path).read_text()

    # Rerun the same sweep: only the crash runs again.  Recorded fit failures (singular) are
    # results -- same config and seed fail the same way -- so they are reused like FINISHED runs.
    monkeypatch.setattr(pipeline, "run", real)
    GlobalHydra.instance().clear()
    run.main(argv)
    GlobalHydra.instance().clear()
    parents = store.search(f"tags.`{tracking.TAG_ROLE}` = 'sweep'", order_by=["attributes.start_time DESC"])
    assert [p.info.status for p in parents] == ["FINISHED", "FINISHED"]
    rerun = store.sweep_children(parents[0].info.run_id)
    assert [(r.info.run_name, r.info.status) for r in rerun] == [("diag-N2-M1-s0-keypose-walker", "FINISHED")]
    reused = set(store.reused_runs(parents[0].info.run_id).values())
    assert reused == {runs[f"{n}-keypose-walker"].info.run_id for n in ("diag-N1-M1-s0", "full-N1-M1-s0", "full-N2-M1-s0")}
    # force=true reruns a completed configuration anyway.
    GlobalHydra.instance().clear()
    run.main(["structure=diag", "hmm.n_states=1", *TINY, "artifacts.bvh=false", "artifacts.plots=false",
              "artifacts.model=false", "force=true", f"hydra.run.dir={tmp_path}/run", *tracking_args(tmp_path)])
    GlobalHydra.instance().clear()
    again = store.search("attributes.run_name = 'diag-N1-M1-s0-keypose-walker'")
    assert len(again) == 2 and {r.data.tags[tracking.TAG_ROLE] for r in again} == {"job", "single"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_mlflow_server_serves_the_sweep_over_rest(sweep):
    port = _free_port()
    db = f"sqlite:///{sweep['root']}/mlflow.db"
    server = subprocess.Popen([sys.executable, "-m", "mlflow", "server", "--backend-store-uri", db,
                               "--host", "127.0.0.1", "--port", str(port), "--workers", "1"],
                              cwd=sweep["root"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              # no background job runner (8 huey workers): this server only serves runs
                              env={**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"},
                              start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                with urllib.request.urlopen(f"{base}/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            assert server.poll() is None and time.monotonic() < deadline, "mlflow server did not come up"
            time.sleep(0.5)

        def call(path, body=None, **query):
            url = f"{base}/api/2.0/mlflow/{path}" + (f"?{urllib.parse.urlencode(query)}" if query else "")
            data = None if body is None else json.dumps(body).encode()
            req = urllib.request.Request(url, data=data, headers={"Content-Type": "application/json"})
            with urllib.request.urlopen(req, timeout=20) as r:
                return json.load(r)

        exp = call("experiments/get-by-name", experiment_name="test")["experiment"]
        found = call("runs/search", {"experiment_ids": [exp["experiment_id"]],
                                     "filter": f"tags.`{tracking.TAG_ROLE}` = 'job'", "max_results": 100})["runs"]
        local = {r.info.run_id: r for r in sweep["store"].sweep_children(
            sweep["store"].search(f"tags.`{tracking.TAG_ROLE}` = 'sweep'",
                                  order_by=["attributes.start_time ASC"])[0].info.run_id)}
        assert {r["info"]["run_id"] for r in found} >= set(local)
        for r in found:
            if r["info"]["run_id"] not in local:
                continue
            params = {p["key"]: p["value"] for p in r["data"]["params"]}
            assert params["hmm.n_states"] == local[r["info"]["run_id"]].data.params["hmm.n_states"]
            assert params["structure.name"] == local[r["info"]["run_id"]].data.params["structure.name"]
            hist = call("metrics/get-history", run_id=r["info"]["run_id"], metric_key="em.log_likelihood")
            mine = sweep["store"].client.get_metric_history(r["info"]["run_id"], "em.log_likelihood")
            assert sorted((m["step"], m["value"]) for m in hist.get("metrics", [])) == \
                sorted((m.step, m.value) for m in mine)
            if params["structure.name"] == "dtg":
                assert len(mine) >= 2
                # The dashboard's artifact route serves the run's files from the store's artifact root.
                with urllib.request.urlopen(f"{base}/get-artifact?" + urllib.parse.urlencode(
                        {"path": "stick_figures.png", "run_uuid": r["info"]["run_id"]}), timeout=20) as png:
                    assert png.read(8) == b"\x89PNG\r\n\x1a\n"
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait(timeout=30)
    assert server.returncode is not None


# -- synthesis side models from config --------------------------------------------------------------------

@pytest.mark.parametrize("method, extra", [("mlpg", ["synthesis.planted_feet=true"]),
                                           ("keypose", ["synthesis.keypose_phase_bins=3"])])
def test_the_synthesis_options_learn_the_side_models_every_synthesis_uses(method, extra, tmp_path):
    """Defaults: accelerations, floor and phase means (thirds) for mlpg (each learned once, written beside the
    contacts), phase key poses for keypose when asked; the pipeline's synthesis is synthesize() with exactly those models."""
    from experiments.pipeline import _encode, _side_models, _synthesize
    from sdtg.model import StyleHMM
    from sdtg.synthesis import expected_durations, synthesize

    cfg = container([f"synthesis.method={method}", "synthesis.n_cycles=2", *extra])
    data = load_dataset(cfg["data"])
    enc = _encode(cfg["features"], data)
    model = StyleHMM(n_states=3, n_mix=1, structure="dtg", n_iter=5, random_state=0).fit(enc.X, enc.thetas)
    side = _side_models(model, enc, data, cfg, tmp_path)
    if method == "mlpg":
        assert side.phase_keys is None and side.accelerations.coefficients.shape[:2] == (3, 3)
        assert side.phase_means.coefficients.shape[:2] == (3, 3)
        assert side.floor.feet and (tmp_path / "floor_levels.json").exists()
        assert (tmp_path / "state_contacts.json").exists()
    else:
        assert side.accelerations is side.floor is side.contacts is side.phase_means is None
        assert side.phase_keys.n_bins == 3 and not (tmp_path / "floor_levels.json").exists()
    got = _synthesize(model, np.array([0.5]), enc.encoder, cfg["synthesis"], side).poses
    durations = np.minimum(expected_durations(model.transmat_), float(cfg["synthesis"]["max_state_frames"]))
    want = synthesize(model, [0.5], enc.encoder, n_cycles=2, durations=durations, method=method,
                      cycle=cfg["synthesis"]["cycle"], contact_sigma=0.02, **side.synthesize_kwargs()).poses
    np.testing.assert_array_equal(got, want)
    plain = synthesize(model, [0.5], enc.encoder, n_cycles=2, durations=durations, method=method,
                       cycle=cfg["synthesis"]["cycle"]).poses
    assert got.shape != plain.shape or np.abs(got - plain).max() > 1e-3     # the side models change the motion


def test_keypose_with_planted_feet_is_a_valid_config():
    """No longer refused: keypose pins the planted feet by IK after its curve (sdtg.synthesis.keypose_planting)."""
    validate_config(container(["synthesis.method=keypose", "synthesis.planted_feet=true",
                               "synthesis.keypose_planted_blend=fade", "synthesis.keypose_planted_anchor=mean"]),
                    check_data=False)
