"""The dashboard as a researcher opens it (issue 26).

- the takes each run learned from are MLflow dataset inputs whose digests are the SHA-256 of the
  file (as ``sha256sum`` prints it, and as the registry lists it) or of the walker regenerated here;
- a real sweep names its runs by structure, N, M, seed, synthesis and data, publishes shared views
  whose filters select exactly its runs, describes its parent with the report's link, and prints
  the URL of its runs;
- in headless Chromium against ``mlflow ui`` started as the README says, the README's URL shows the
  sweep's training runs (not the GenAI start page) with the structure, seed and held-out likelihood
  columns inside the table's visible width, and a run's page lists its training takes; screenshots
  go to ``$SDTG_ARTIFACTS_DIR`` (``.ci/run`` keeps them in ``ci-artifacts/``), else the pytest tmp dir.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from experiments import dashboard, tracking
from experiments.data import load_dataset
from experiments.dataset_inputs import CONTEXT_TAG, DIGEST_CHARS, HELD_OUT, TRAINING, dataset_inputs
from experiments.paths import CONF_DIR
from support.chromium import CHROMIUM, Page, headless_chromium

REPO = Path(__file__).resolve().parents[1]
TINY = ["hmm.n_iter=3", "data.n_frames=120", "artifacts.bvh=false", "artifacts.plots=false"]
SWEEP = ["structure=diag,dtg", "hmm.seed=0,1"]


def container(overrides=()):
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return OmegaConf.to_container(compose("config", overrides=list(overrides)), resolve=True)


def sha256sum(path: Path) -> str:
    """The coreutils tool's answer: an implementation independent of Python's hashlib."""
    return subprocess.run(["sha256sum", str(path)], capture_output=True, text=True, check=True).stdout.split()[0]


def _by_context(inputs):
    out = {}
    for d in inputs:
        (context,) = [t.value for t in d.tags if t.key == CONTEXT_TAG]
        out.setdefault(context, []).append(d.dataset)
    return out


# -- the takes as datasets ---------------------------------------------------------------------------

def test_walker_takes_are_datasets_whose_digest_is_the_regenerated_walk():
    from sdtg.motion.walker import generate_walk

    cfg = container(["data.n_frames=80"])
    data = load_dataset(cfg["data"])
    got = _by_context(dataset_inputs(data))
    assert [d.name for d in got[TRAINING]] == ["walker-train[0]", "walker-train[1]"]
    assert [d.name for d in got[HELD_OUT]] == [f"walker-heldout[{i}]" for i in range(len(cfg["data"]["heldout"]))]
    d = cfg["data"]
    for i, (ds, raise_) in enumerate(zip(got[TRAINING], (0.0, 1.0))):   # conf/data/walker.yaml's two walks
        walk = generate_walk({"arm_raise": raise_}, n_frames=80, fps=d["fps"], seed=d["seed"] + i, noise=d["noise"])
        sha = hashlib.sha256(walk.rotations.astype(np.float64).tobytes()
                             + walk.translations.astype(np.float64).tobytes()).hexdigest()
        profile = json.loads(ds.profile)
        assert (ds.digest, profile["sha256"]) == (sha[:DIGEST_CHARS], sha)
        assert (profile["frames"], profile["theta"]) == (80, raise_)
        assert ds.source_type == "code" and json.loads(json.loads(ds.source)["tags"]["knobs"])["arm_raise"] == raise_
    assert got[TRAINING][0].digest != got[TRAINING][1].digest


def test_bvh_takes_are_their_files_with_the_files_sha256(tmp_path):
    from sdtg.motion import write_bvh
    from sdtg.motion.walker import generate_walk

    for name, raise_ in (("walk_a_001.bvh", 0.0), ("walk_b_001.bvh", 1.0), ("walk_c_001.bvh", 0.4)):
        write_bvh(generate_walk({"arm_raise": raise_}, n_frames=70, seed=1), tmp_path / name)
    cfg = container(["data=bvh", f"data.folder={tmp_path}", "data.select=all", "data.min_frames=10",
                     "data.files=[walk_a_001.bvh,walk_b_001.bvh]", "data.heldout_files=[walk_c_001.bvh]"])
    got = _by_context(dataset_inputs(load_dataset(cfg["data"])))
    assert sorted(d.name for d in got[TRAINING]) == ["walk_a_001.bvh", "walk_b_001.bvh"]
    assert [d.name for d in got[HELD_OUT]] == ["walk_c_001.bvh"]
    for ds in got[TRAINING] + got[HELD_OUT]:
        sha = sha256sum(tmp_path / ds.name)
        assert (ds.digest, json.loads(ds.profile)["sha256"]) == (sha[:DIGEST_CHARS], sha)
        assert (ds.source_type, json.loads(ds.source)) == ("local", {"uri": str((tmp_path / ds.name).resolve())})
    thetas = {ds.name: json.loads(ds.profile)["theta"] for ds in got[TRAINING]}
    assert sorted(thetas.values()) == [0.0, 1.0]          # data.scale=unit: the two takes span 0..1


@pytest.mark.slow
def test_registered_takes_carry_the_registry_checksum(mocap_dir):
    cfg = container(["data=bandai1"])
    data = load_dataset(cfg["data"])
    listed = dict(line.split()[::-1] for line in (REPO / "sdtg/datasets/registry/bandai_dataset1_walk.sha256")
                  .read_text().splitlines() if line.strip() and not line.startswith("#"))
    got = _by_context(dataset_inputs(data))
    assert len(got[TRAINING]) == len(data.train) == 2
    for ds, take in zip(got[TRAINING] + got.get(HELD_OUT, []), data.train + data.heldout):
        sha = sha256sum(Path(take.path))
        assert (ds.digest, json.loads(ds.profile)["sha256"]) == (sha[:DIGEST_CHARS], sha)
        assert [v for k, v in listed.items() if Path(k).name == take.name] == [sha]
        assert ds.source_type == "http" and json.loads(ds.source)["url"].endswith(take.name)


# -- views, URLs ---------------------------------------------------------------------------------------

def test_runs_url_opens_training_mode_and_the_shared_view():
    assert dashboard.runs_url("http://127.0.0.1:5000", "3", "sdtg-runs") == (
        "http://127.0.0.1:5000/#/experiments/3/runs?workflowType=machine_learning&viewStateShareKey=sdtg-runs")
    assert dashboard.ui_base("sqlite:////x/mlflow.db") == "http://127.0.0.1:5000"
    assert dashboard.ui_base("https://mlflow.example.org:5000/") == "https://mlflow.example.org:5000"
    from experiments.redact import redact

    # the view's key is no secret; a real token beside it still is
    url = dashboard.runs_url("http://h:5000", "1", "sdtg-runs") + "&token=abc"
    assert redact(url) == url.replace("token=abc", "token=***")


def test_readme_links_the_runs_view_and_starts_the_ui_light():
    text = (REPO / "README.md").read_text()
    assert readme_url() == dashboard.runs_url(dashboard.DEFAULT_UI, "1", dashboard.RUNS_VIEW)
    (line,) = [ln for ln in text.splitlines() if " mlflow ui " in f" {ln} " or "/mlflow ui " in ln]
    assert line.startswith("MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false ") and line.endswith(" --workers 1")


def readme_url() -> str:
    (url,) = re.findall(r"<(http://127\.0\.0\.1:5000/#/experiments/[^>]+)>", (REPO / "README.md").read_text())
    return url


# -- a real sweep ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A 4-job sweep (walker, few iterations) in a subprocess: its folder, store, output."""
    root = tmp_path_factory.mktemp("dash")
    cmd = [sys.executable, "-m", "experiments.run", "-m", *SWEEP, *TINY, f"hydra.sweep.dir={root}/multirun",
           f"tracking.uri=sqlite:///{root}/mlflow.db", f"tracking.artifact_location={root}/artifacts",
           "tracking.experiment=paper"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    store = tracking.Store(f"sqlite:///{root}/mlflow.db", "paper")
    (parent,) = store.search("tags.`sdtg.role` = 'sweep'")
    return {"root": root, "store": store, "parent": parent, "out": proc.stdout + proc.stderr}


@pytest.mark.slow
def test_sweep_runs_say_what_they_are_and_what_they_learned_from(sweep):
    store, parent = sweep["store"], sweep["parent"]
    children = store.sweep_children(parent.info.run_id)
    names = sorted(r.info.run_name for r in children)
    assert names == [f"{s}-N4-M2-s{seed}-keypose-walker" for s in ("diag", "dtg") for seed in (0, 1)]
    for run in children:
        p = run.data.params
        assert run.info.run_name == (f"{p['structure.name']}-N{p['hmm.n_states']}-M{p['hmm.n_mix']}-s{p['hmm.seed']}"
                                     f"-{p['synthesis.method']}-{p['data.kind']}")
        inputs = store.client.get_run(run.info.run_id).inputs.dataset_inputs
        by = _by_context(inputs)
        assert [d.name for d in by[TRAINING]] == [p[f"data.train.{i}.name"] for i in range(int(p["data.n_train"]))]
        assert [d.name for d in by[HELD_OUT]] == [p[f"data.heldout.{i}.name"] for i in range(int(p["data.n_heldout"]))]
    # the walker's noise follows hmm.seed (conf/data/walker.yaml): the same takes for both structures
    # of a seed, other takes for the other seed -- (training + held-out walks) x 2 seeds
    digests = {(r.data.params["hmm.seed"], d.dataset.name, d.dataset.digest) for r in children
               for d in store.client.get_run(r.info.run_id).inputs.dataset_inputs}
    takes = int(p["data.n_train"]) + int(p["data.n_heldout"])
    assert len(digests) == 2 * takes and len({(name, digest) for _, name, digest in digests}) == 2 * takes


@pytest.mark.slow
def test_sweep_views_select_exactly_its_runs_and_its_link_is_printed(sweep):
    store, parent = sweep["store"], sweep["parent"]
    sid, eid = parent.info.run_id, parent.info.experiment_id
    tags = store.client.get_experiment(eid).tags
    children = {r.info.run_id for r in store.sweep_children(sid)}
    for key, expected in ((dashboard.RUNS_VIEW, children), (dashboard.sweep_view_key(sid), children)):
        view = json.loads(tags[dashboard.SHARED_VIEW_PREFIX + key])
        assert {r.info.run_id for r in store.search(view["searchFilter"])} == expected
        assert view["columnOrder"] == view["selectedColumns"] == list(dashboard.KEY_COLUMNS)
    url = dashboard.runs_url(dashboard.DEFAULT_UI, eid, dashboard.sweep_view_key(sid))
    assert f"sweep {sid}: its runs in the dashboard (mlflow ui, README): {url}" in sweep["out"]
    note = store.client.get_run(sid).data.tags[dashboard.DESCRIPTION_TAG]
    assert f"#/experiments/{eid}/runs/{sid}/artifacts/report/report.html" in note and url in note
    assert f"--sweep-id {sid}" in note


# -- in a browser ----------------------------------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _artifacts_dir(tmp_path_factory) -> Path:
    env = os.environ.get("SDTG_ARTIFACTS_DIR")
    if env:
        Path(env).mkdir(parents=True, exist_ok=True)
        return Path(env)
    return tmp_path_factory.mktemp("dashboard-screenshots")


@pytest.fixture(scope="module")
def mlflow_ui(sweep):
    """``mlflow ui`` on the sweep's store, started as the README gives it (one worker, no job runners)."""
    port = _free_port()
    env = {**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}
    log = open(sweep["root"] / "mlflow-ui.log", "w")
    mlflow = Path(sys.executable).with_name("mlflow")
    proc = subprocess.Popen([str(mlflow), "ui", "--backend-store-uri", f"sqlite:///{sweep['root']}/mlflow.db",
                             "--workers", "1", "--port", str(port)], cwd=sweep["root"], env=env,
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 180
        while True:
            try:
                with urllib.request.urlopen(base + "/health", timeout=5) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            assert proc.poll() is None and time.monotonic() < deadline, (sweep["root"] / "mlflow-ui.log").read_text()
            time.sleep(0.5)
        yield base
    finally:
        os.killpg(proc.pid, 15)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            proc.wait()
        log.close()


_HEADERS = """Array.from(document.querySelectorAll('[role=columnheader]')).map(h => {
  const r = h.getBoundingClientRect(), g = h.closest('.ag-root-wrapper, .ag-root').getBoundingClientRect();
  return [h.innerText.trim(), r.left >= g.left && r.right <= g.right + 1 && r.width > 20]; })"""


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (CI installs it: .ci/setup.d/20-chromium.sh)")
def test_readme_url_shows_the_training_runs_and_key_columns(sweep, mlflow_ui, tmp_path_factory):
    store, parent = sweep["store"], sweep["parent"]
    assert parent.info.experiment_id == "1"          # a fresh store's first experiment, as the README says
    url = readme_url().replace(dashboard.DEFAULT_UI, mlflow_ui)
    children = store.sweep_children(parent.info.run_id)
    names = sorted(r.info.run_name for r in children)
    shots = _artifacts_dir(tmp_path_factory)
    with headless_chromium(tmp_path_factory.mktemp("chromium-profile"), shots / "dashboard-chromium.log") as cdp:
        page = Page(cdp, width=1400, height=900)
        page.navigate(url)
        page.wait_for("document.body && " + " && ".join(f"document.body.innerText.includes({json.dumps(n)})"
                                                        for n in names), timeout=120)
        page.wait_for("document.querySelectorAll('[role=columnheader]').length > 5", timeout=30)
        page.screenshot(shots / "dashboard-runs.png")
        text, headers = page.text(), page.evaluate(_HEADERS)
        in_view = {name for name, visible in headers if visible}
        # the training page, not GenAI's start page
        assert "Send your first trace" not in text and "Group: dtg" in text and "Group: diag" in text
        assert {"Run Name", "structure.name", "hmm.seed", "heldout_loglik_per_frame"} <= in_view, headers
        # a run's page lists its training takes as datasets
        run = children[0]
        page.navigate(dashboard.run_url(mlflow_ui, "1", run.info.run_id))
        page.wait_for("document.body && document.body.innerText.includes('walker-train[0]')", timeout=120)
        page.screenshot(shots / "dashboard-run.png")
        run_text = page.text()
        assert "Datasets" in run_text and "Training" in run_text
        digest = [d.dataset.digest for d in store.client.get_run(run.info.run_id).inputs.dataset_inputs
                  if d.dataset.name == "walker-train[0]"][0]
        assert f"walker-train[0] ({digest})" in run_text
    print(f"dashboard screenshots: {shots / 'dashboard-runs.png'}, {shots / 'dashboard-run.png'}")
