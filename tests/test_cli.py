"""The command line as a user meets it: quick answers, one-line errors with exit status 2,
credentials never written, progress, workers that stop with their sweep, CI's no-skip rule.

Every case runs the real ``python -m experiments.run`` (or pytest) in a subprocess.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support.mlflow_server import running_mlflow_server

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
TINY = ["structure=diag", "hmm.n_states=2", "hmm.n_mix=1", "hmm.n_iter=2", "data.n_frames=80",
        "synthesis.n_cycles=1", "synthesis.thetas=[0.25,0.75]", "artifacts.model=false", "artifacts.bvh=false",
        "artifacts.plots=false"]
HEAVY = ("numpy", "scipy", "scipy.stats", "mlflow", "matplotlib", "pandas", "sdtg")


def _env(**extra) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests")]), OPENBLAS_NUM_THREADS="1")
    env.pop("SDTG_TRACKING_URI", None)
    env.update(extra)
    return env


def _run(args, tmp: Path, timeout=300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([PY, *args], cwd=tmp, env=_env(), capture_output=True, text=True, timeout=timeout, **kw)


def _store(tmp: Path) -> list[str]:
    return [f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"tracking.artifact_location={tmp}/art",
            f"hydra.run.dir={tmp}/out", f"hydra.sweep.dir={tmp}/sweep"]


def _imported(stderr: str) -> set[str]:
    """Module names from ``python -X importtime`` output."""
    return {line.rsplit("|", 1)[1].strip() for line in stderr.splitlines() if line.startswith("import time:")}


# -- quick answers -----------------------------------------------------------------------------------------

def test_config_error_is_one_line_exit_2_without_heavy_imports(tmp_path):
    done = _run(["-X", "importtime", "-m", "experiments.run", "hmm.n_states=0", *_store(tmp_path)], tmp_path)
    assert done.returncode == 2, done.stderr[-2000:]
    other = [ln for ln in done.stderr.splitlines() if not ln.startswith("import time:")]
    assert other == ["config error: hmm.n_states = 0: expected an integer >= 1"]
    imported = _imported(done.stderr)
    assert "hydra" in imported                    # the parse really was recorded
    assert not imported & set(HEAVY), sorted(imported & set(HEAVY))
    assert not (tmp_path / "mlflow.db").exists()  # nothing opened the store


@pytest.mark.parametrize("override, line", [
    ("hmm.init=bogus", "config error: hmm.init = bogus: allowed: kmeans, uniform, phase"),
    ("hmm.covariance_tying=all", "config error: hmm.covariance_tying = all: allowed: none, state"),
    ("synthesis.method=spline", "config error: synthesis.method = spline: allowed: keypose, mlpg"),
    ("synthesis.n_cycles=0", "config error: synthesis.n_cycles = 0: expected an integer >= 1"),
])
def test_library_choices_and_synthesis_values_are_refused_before_the_library_loads(override, line, tmp_path):
    done = _run(["-X", "importtime", "-m", "experiments.run", override, *_store(tmp_path)], tmp_path)
    assert done.returncode == 2, done.stderr[-2000:]
    assert [ln for ln in done.stderr.splitlines() if not ln.startswith("import time:")] == [line]
    imported = _imported(done.stderr)
    assert not imported & set(HEAVY) - {"sdtg"}, sorted(imported & set(HEAVY))   # sdtg.choices only
    assert not (tmp_path / "mlflow.db").exists()


def test_help_imports_no_numpy_mlflow_matplotlib(tmp_path):
    done = _run(["-X", "importtime", "-m", "experiments.run", "--help"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "== Configuration groups ==" in done.stdout
    assert not _imported(done.stderr) & set(HEAVY)


def test_help_lists_every_preset_with_its_summary_and_job_count_and_points_at_the_docs(tmp_path):
    import math

    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    done = _run(["-m", "experiments.run", "--help"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    text = done.stdout
    assert "docs/experiments.md" in text and " -m " in text and "hydra/launcher=joblib" in text
    section = text.split("== Experiment presets", 1)[1].split("\n\n", 1)[0].splitlines()[1:]
    listed = [ln.split()[0] for ln in section]
    on_disk = sorted(p.stem for p in (ROOT / "conf" / "experiment").glob("*.yaml"))
    assert listed == on_disk and len(on_disk) >= 4
    for line, name in zip(section, on_disk):
        path = ROOT / "conf" / "experiment" / f"{name}.yaml"
        (summary,) = [ln[len("# Summary:"):].strip() for ln in path.read_text().splitlines()
                      if ln.startswith("# Summary:")]
        assert line.endswith(summary), (line, summary)
        cfg = OmegaConf.load(path)
        if OmegaConf.select(cfg, "hydra.mode") != "MULTIRUN":
            assert " one run " in line
            continue
        # Hydra's own parser expands each swept list: the product is the number of jobs
        params = OmegaConf.to_container(cfg.hydra.sweeper.params)
        parsed = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
        jobs = math.prod(len(list(ov.sweep_string_iterator())) if ov.is_sweep_override() else 1 for ov in parsed)
        assert f" sweep, {jobs} jobs " in line, (line, jobs)


def test_help_asked_again_comes_from_the_cache_unchanged_and_without_hydra(tmp_path):
    env = _env(SDTG_CACHE_DIR=str(tmp_path / "cache"))
    argv = [PY, "-X", "importtime", "-m", "experiments.run", "experiment=paper", "hmm.n_iter=7", "structure=diag", "--help"]
    first = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    again = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == again.returncode == 0, first.stderr[-2000:]
    assert "n_iter: 7" in first.stdout and "name: diag" in first.stdout   # the overrides are applied
    assert again.stdout == first.stdout
    assert "hydra" in _imported(first.stderr)           # the first answer was composed by Hydra
    assert "hydra" not in _imported(again.stderr)       # the second is the stored text
    # the stored text is what Hydra composes now (not a stale copy): compare with a fresh composition
    fresh = subprocess.run(argv[:1] + argv[3:], cwd=tmp_path, env=_env(SDTG_CACHE_DIR=str(tmp_path / "other")),
                           capture_output=True, text=True, timeout=300)
    assert fresh.stdout == first.stdout


def test_cached_composition_follows_every_edit_of_the_config_files(tmp_path, monkeypatch):
    import shutil

    import experiments.config_cache as cache
    from experiments.paths import CONF_DIR

    conf = tmp_path / "conf"
    shutil.copytree(CONF_DIR, conf)
    monkeypatch.setattr(cache, "CONF_DIR", conf)
    monkeypatch.setenv("SDTG_CACHE_DIR", str(tmp_path / "cache"))
    calls = []

    def make():
        calls.append(1)
        return f"text {len(calls)}"

    assert cache.cached("help", ["a=1"], make) == "text 1"
    assert cache.cached("help", ["a=1"], make) == "text 1" and len(calls) == 1   # stored
    assert cache.cached("help", ["a=2"], make) == "text 2"                       # other arguments
    assert cache.composed(["structure=diag"])["hmm"]["n_states"] == 4
    hmm = conf / "hmm" / "default.yaml"
    hmm.write_text(hmm.read_text().replace("n_states: 4", "n_states: 5"))
    assert cache.composed(["structure=diag"])["hmm"]["n_states"] == 5            # not the stale 4
    assert cache.cached("help", ["a=1"], make) == "text 3"                       # a new key


def test_a_bad_value_is_refused_from_one_composition_as_the_job_would(tmp_path, monkeypatch):
    from experiments.config_cache import composed
    from experiments.errors import ConfigError
    from experiments.validate import check_values_before_run

    monkeypatch.setenv("SDTG_CACHE_DIR", str(tmp_path / "cache"))
    tree = composed(["experiment=paper"])
    with pytest.raises(ConfigError, match="hmm.tol = -1: expected a number >= 0"):
        check_values_before_run(["experiment=paper", "hmm.tol=-1"], tree)
    with pytest.raises(ConfigError, match="structure.variance_floor"):
        check_values_before_run(["structure.variance_floor=-0.5"], composed([]))
    check_values_before_run(["experiment=paper", "hmm.tol=0.5", "hmm.seed=3"], tree)   # valid: passes
    # options, sweeps and additions are left to Hydra and the job
    for argv in (["-m", "hmm.tol=-1"], ["hmm.tol=-1,0.5"], ["+hmm.tol2=-1"], ["--cfg", "job", "hmm.tol=-1"]):
        check_values_before_run(argv, tree)


def test_the_stored_run_mode_is_the_one_hydra_composes_and_odd_command_lines_are_left_to_hydra(tmp_path, monkeypatch):
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from experiments.paths import CONF_DIR
    from experiments.run import _UNKNOWN, stored_hydra_mode

    monkeypatch.setenv("SDTG_CACHE_DIR", str(tmp_path / "cache"))
    lines = [[], ["experiment=paper", "hmm.seed=1"], ["experiment=main"], ["experiment=takes", "structure=dtg"]]
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            hydra_says = [GlobalHydra.instance().hydra.get_mode(config_name="config", overrides=list(a)) for a in lines]
    finally:
        GlobalHydra.instance().clear()
    assert [None if m is None else m.name for m in hydra_says] == [None, None, "MULTIRUN", "MULTIRUN"]
    assert [stored_hydra_mode(a) for a in lines] == [None, None, "MULTIRUN", "MULTIRUN"]
    assert stored_hydra_mode(["-m", "experiment=paper"]) is None      # -m is Hydra's to combine with it
    for odd in (["hydra.mode=MULTIRUN"], ["hydra/launcher=joblib"], ["+hmm.extra=1"], ["structure=full,dtg"],
                ["--cfg", "job"], ["-cn", "other"], ["structure=bogus"]):
        assert stored_hydra_mode(odd) is _UNKNOWN, odd


@pytest.mark.parametrize("uri, database", [("sqlite:////tmp/x/mlflow.db", True), ("SQLite:///rel.db", True),
                                           ("postgresql+psycopg2://u@host/db", True), ("http://127.0.0.1:5000", False),
                                           ("https://host/", False), ("file:///tmp/mlruns", False), (None, False)])
def test_database_tracking_uris_are_told_from_http_and_files(uri, database):
    from experiments.run import opens_database

    assert opens_database(uri) is database


@pytest.mark.slow
def test_the_tracking_thread_imports_the_sqlite_store_and_opens_nothing(tmp_path):
    code = ("import sys; from experiments.run import prefetch_tracking; "
            f"t = prefetch_tracking('sqlite:///{tmp_path}/mlflow.db'); t.join(); "
            "print('mlflow.store.tracking.sqlalchemy_store' in sys.modules, 'mlflow.tracking' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["True", "True"]
    assert not (tmp_path / "mlflow.db").exists()        # imported, not opened


# -- unknown keys --------------------------------------------------------------------------------------------

def test_unknown_key_gets_the_nearest_key_and_exit_2(tmp_path):
    done = _run(["-m", "experiments.run", "hmm.n_state=4", *_store(tmp_path)], tmp_path)
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("config error: hmm.n_state = 4: unknown config key; did you mean hmm.n_states?")
    assert "init, n_iter, n_mix, n_states, seed, tol" in line        # the keys hmm really has
    assert "To append" not in done.stderr


def test_keys_of_the_chosen_group_option_and_additions_pass(tmp_path):
    # structure.n_components exists only under structure=pca; +key adds on purpose: both reach Hydra
    done = _run(["-m", "experiments.run", "structure=pca", "structure.n_components=7", "+hmm.note=x",
                 "--cfg", "job"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "n_components: 7" in done.stdout and "note: x" in done.stdout
    # a key of another option of the group is unknown here
    done = _run(["-m", "experiments.run", "structure=diag", "structure.n_components=7", "--cfg", "job"], tmp_path)
    assert done.returncode == 2 and "structure.n_components = 7: unknown config key" in done.stderr


def test_a_group_set_to_null_is_refused_and_deleting_it_works(tmp_path):
    """Hydra cannot compose ``experiment=null`` (a ValueError deep inside its defaults list): it is
    refused in one line naming the way that works, ``~experiment``, which does reach Hydra."""
    done = _run(["-m", "experiments.run", "experiment=null", "--help"], tmp_path)
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("config error: experiment = null: a config group cannot be set to null")
    assert "~experiment" in line and "paper" in line
    done = _run(["-m", "experiments.run", "~experiment", "--cfg", "job"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "n_states: 4" in done.stdout


# -- a corrupt BVH in a data folder ---------------------------------------------------------------------------

def _walk_folder(folder: Path) -> dict:
    """Three walker takes written as BVH (arm_raise 0, .5, 1); the middle one then corrupted."""
    from sdtg.motion import write_bvh
    from sdtg.motion.walker import generate_walk

    folder.mkdir()
    styles = {"walk_a.bvh": 0.0, "walk_b.bvh": 0.5, "walk_c.bvh": 1.0}
    for i, (name, raise_) in enumerate(styles.items()):
        write_bvh(generate_walk({"arm_raise": raise_}, n_frames=90, fps=1000 / 30, seed=i), folder / name)
    lines = (folder / "walk_b.bvh").read_text().splitlines()
    bad = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time")) + 3
    lines[bad] = lines[bad].rsplit(" ", 2)[0] + " not-a-number 1.0"
    (folder / "walk_b.bvh").write_text("\n".join(lines) + "\n")
    return {"styles": styles, "bad_line": bad + 1}


def _bvh_args(folder: Path, styles: dict) -> list[str]:
    mapping = "{" + ",".join(f"{k}:{v}" for k, v in styles.items()) + "}"
    return ["data=bvh", f"data.folder={folder}", f"data.styles={mapping}", "data.select=all", "data.min_frames=10",
            "data.heldout_files=[]", "features.joints=null", "metrics.style_measure=hand_height_right"]


@pytest.mark.slow
def test_corrupt_bvh_one_line_exit_2_or_skipped(tmp_path):
    info = _walk_folder(tmp_path / "takes")
    tiny = [a for a in TINY if not a.startswith("data.")]          # data.n_frames is the walker's
    args = ["-m", "experiments.run", *tiny, *_store(tmp_path), *_bvh_args(tmp_path / "takes", info["styles"])]
    done = _run(args, tmp_path)
    assert done.returncode == 2, done.stderr[-3000:]
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, done.stderr[-3000:]
    assert lines[0].startswith(f"data error: {tmp_path / 'takes' / 'walk_b.bvh'}:{info['bad_line']}: ")
    assert "expected" in lines[0] and "Traceback" not in done.stderr

    done = _run([*args, "data.on_error=skip"], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "data.on_error=skip: skipped walk_b.bvh" in done.stdout + done.stderr
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path}/mlflow.db")
    (run,) = client.search_runs([client.get_experiment_by_name("takes").experiment_id])   # the folder's name
    assert run.info.status == "FINISHED"
    assert run.data.tags["sdtg.data_skipped"].startswith(f"walk_b.bvh: {tmp_path / 'takes' / 'walk_b.bvh'}:")
    assert run.data.params["data.files"] == '["walk_a.bvh", "walk_c.bvh"]'


#: What a data error must not wait for: the model (scipy.special), numba, MLflow, matplotlib
DATA_HEAVY = ("sdtg.model", "numba", "mlflow", "matplotlib", "scipy.special", "scipy.spatial")


def test_a_missing_data_folder_is_one_line_before_hydra_and_the_library(tmp_path):
    done = _run(["-X", "importtime", "-m", "experiments.run", "data=bvh", f"data.folder={tmp_path}/nowhere",
                 *_store(tmp_path)], tmp_path)
    assert done.returncode == 2, done.stderr[-2000:]
    other = [ln for ln in done.stderr.splitlines() if not ln.startswith("import time:")]
    assert other == [f"config error: data.folder = {tmp_path}/nowhere: folder does not exist; expected a folder "
                     "of .bvh files (set data.folder, or $SDTG_MOCAP_DIR for the shared mocap)"]
    imported = _imported(done.stderr)
    assert not imported & set(DATA_HEAVY + ("numpy",)), sorted(imported & set(DATA_HEAVY + ("numpy",)))
    assert not (tmp_path / "mlflow.db").exists()


def test_a_truncated_bvh_is_one_line_naming_file_and_line_before_the_model_loads(tmp_path):
    from sdtg.motion import write_bvh
    from sdtg.motion.walker import generate_walk

    folder = tmp_path / "takes"
    folder.mkdir()
    for i in range(2):
        write_bvh(generate_walk({"arm_raise": 0.5 * i}, n_frames=40, fps=30, seed=i), folder / f"walk_{i}.bvh")
    text = (folder / "walk_1.bvh").read_text()
    lines = text.splitlines()
    header = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time")) + 1
    n_values = len(lines[header].split())
    cut = header + 20                               # the file ends half-way through frame 21 of 40
    (folder / "walk_1.bvh").write_text("\n".join(lines[:cut]) + "\n" + " ".join(lines[cut].split()[:7]))
    done = _run(["-X", "importtime", "-m", "experiments.run", "data=bvh", f"data.folder={folder}", *_store(tmp_path)],
                tmp_path)
    assert done.returncode == 2, done.stderr[-2000:]
    other = [ln for ln in done.stderr.splitlines() if not ln.startswith("import time:")]
    assert len(other) == 1, other
    assert other[0].startswith(f"data error: {folder / 'walk_1.bvh'}:{cut + 1}: found 7 values on frame line 21; "
                               f"expected {n_values} values"), other[0]
    imported = _imported(done.stderr)
    assert "sdtg.motion.bvh" in imported
    assert not imported & set(DATA_HEAVY), sorted(imported & set(DATA_HEAVY))
    assert not (tmp_path / "mlflow.db").exists()


# -- credentials in the tracking URI ------------------------------------------------------------------------

@pytest.fixture
def mlflow_server(tmp_path):
    """A local ``mlflow server`` (SQLite behind it) on a free port; stopped by its own process group."""
    with running_mlflow_server(tmp_path, env=_env(), artifacts="server-art") as port:
        yield port


@pytest.mark.slow
def test_password_in_tracking_uri_is_never_written(tmp_path, mlflow_server):
    secret = "s3cret-Pw"
    uri = f"http://alice:{secret}@127.0.0.1:{mlflow_server}"
    args = [*TINY, "tracking=server", f"tracking.uri={uri}", "tracking.experiment=cred", f"hydra.run.dir={tmp_path}/out",
            f"hydra.sweep.dir={tmp_path}/sweep"]
    single = _run(["-m", "experiments.run", *args], tmp_path)
    assert single.returncode == 0, single.stderr[-3000:]
    sweep = _run(["-m", "experiments.run", "-m", *args, "hmm.seed=1,2"], tmp_path)
    assert sweep.returncode == 0, sweep.stderr[-3000:]
    for out in (single, sweep):
        assert secret not in out.stdout + out.stderr
    assert "alice:***@127.0.0.1" in sweep.stdout + sweep.stderr      # Hydra's launch lines, redacted
    written = [p for p in tmp_path.rglob("*.yaml") if "server-art" not in p.parts]
    assert any(p.parent.name == ".hydra" for p in written) and any(p.name == "multirun.yaml" for p in written)
    for path in written:
        assert secret not in path.read_text(), path
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"http://127.0.0.1:{mlflow_server}")
    exp = client.get_experiment_by_name("cred")
    assert exp.tags["mlflow.experimentKind"] == "custom_model_development"
    runs = client.search_runs([exp.experiment_id])
    assert len(runs) == 4                         # the single run, the sweep's parent and its 2 jobs
    for run in runs:
        assert run.info.status == "FINISHED"
        assert secret not in repr(run.data.tags) + repr(run.data.params), run.info.run_name
        for art in ("config.yaml", "multirun.yaml"):
            if art in {a.path for a in client.list_artifacts(run.info.run_id)}:
                assert secret not in Path(client.download_artifacts(run.info.run_id, art, str(tmp_path))).read_text()
    parent = next(r for r in runs if r.data.tags.get("sdtg.role") == "sweep")
    assert "tracking.uri=http://alice:***@127.0.0.1" in parent.data.params["sweep.overrides"]


# -- sweep progress, and workers that stop with their sweep -----------------------------------------------------

@pytest.mark.slow
def test_sweep_prints_progress_and_the_newest_sweep_of_any_experiment_is_reported(tmp_path):
    done = _run(["-m", "experiments.run", "-m", *TINY, *_store(tmp_path), "tracking.experiment=other",
                 "hmm.seed=0,1,2"], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    text = done.stdout + done.stderr
    assert [int(k) for k in re.findall(r"sweep job (\d) of 3", text)] == [1, 2, 3]
    done_counts = re.findall(r"sweep progress: (\d) of 3 job\(s\) done, (\d+) s elapsed(, about \d+ s left)?", text)
    assert [int(d) for d, _, _ in done_counts] == [1, 2, 3]
    assert [bool(left) for _, _, left in done_counts] == [True, True, False]
    assert [int(e) for _, e, _ in done_counts] == sorted(int(e) for _, e, _ in done_counts)

    # reports.build with no experiment finds that sweep (experiment "other", not the default "walker")
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("other")
    assert exp.tags["mlflow.experimentKind"] == "custom_model_development"
    runs = client.search_runs([exp.experiment_id])
    (parent,) = [r for r in runs if r.data.tags["sdtg.role"] == "sweep"]
    rep = _run(["-m", "reports.build", "--tracking-uri", uri, "--out", str(tmp_path / "rep"), "--no-log"], tmp_path)
    assert rep.returncode == 0, rep.stderr[-3000:]
    steps = re.findall(r"^\[ *[\d.]+ s\] (\w+)", rep.stderr, flags=re.M)
    assert steps[:2] == ["opening", "reading"] and steps[-1] == "done", rep.stderr[-2000:]
    assert f"3 run(s) of experiment 'other', sweep {parent.info.run_id}" in rep.stderr
    # one line says which sweep of which experiment it builds, and how that one was chosen
    assert (f"reading sweep {parent.info.run_id} of experiment 'other' to build its report (the newest sweep "
            "of any experiment; --experiment or --sweep-id chooses another)") in rep.stderr
    assert (tmp_path / "rep" / "report.html").stat().st_size > 0
    # --run-id: one job's own report, logged under that run
    job = next(r for r in runs if r.data.tags["sdtg.role"] == "job")
    one = _run(["-m", "reports.build", "--tracking-uri", uri, "--run-id", job.info.run_id, "--out",
                str(tmp_path / "one")], tmp_path)
    assert one.returncode == 0, one.stderr[-3000:]
    assert "1 run(s) of experiment 'other';" in one.stderr
    assert {a.path for a in client.list_artifacts(job.info.run_id, "report")} >= {"report/report.html", "report/report.md"}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"


def _descends_from(pid: int, ancestor: int) -> bool:
    while pid > 1:
        pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        if pid == ancestor:
            return True
    return False


@pytest.mark.slow
def test_joblib_workers_stop_when_the_sweep_process_is_killed(tmp_path):
    from mlflow.tracking import MlflowClient

    pause = ["+hydra.callbacks.pause_job._target_=support.faults.PauseJob", "+hydra.callbacks.pause_job.run_name=*",
             "+hydra.callbacks.pause_job.seconds=300"]
    main = subprocess.Popen([PY, "-m", "experiments.run", "-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
                             *TINY, *_store(tmp_path), "hmm.seed=0,1", *pause], cwd=tmp_path, env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        pids = []
        while time.monotonic() < deadline and len(pids) < 2:
            time.sleep(2)
            if not (tmp_path / "mlflow.db").exists():
                continue
            from experiments.tracking import store_creation_lock

            uri = f"sqlite:///{tmp_path}/mlflow.db"
            with store_creation_lock(uri):     # the sweep may be creating the tables right now
                client = MlflowClient(tracking_uri=uri)
            exp = client.get_experiment_by_name("walker")
            if exp is None:
                continue
            pids = [int(r.data.tags["sdtg.pid"]) for r in client.search_runs([exp.experiment_id])
                    if r.data.tags.get("sdtg.role") == "job" and r.info.status == "RUNNING"]
        assert len(pids) == 2, "the two jobs never started"
        for pid in pids:   # they are the sweep process's own workers, paused inside their job
            assert pid != main.pid and _pid_alive(pid)
            assert _descends_from(pid, main.pid), pid
        main.send_signal(signal.SIGKILL)
        main.wait(timeout=30)
        gone_by = time.monotonic() + 20
        while time.monotonic() < gone_by and any(_pid_alive(p) for p in pids):
            time.sleep(0.5)
        assert not [p for p in pids if _pid_alive(p)], "workers outlived their sweep"
    finally:
        if main.poll() is None:
            main.kill()
            main.wait()


# -- CI: no test may skip -------------------------------------------------------------------------------------

def test_a_skip_fails_under_sdtg_require_all(tmp_path):
    (tmp_path / "conftest.py").write_text((ROOT / "tests" / "conftest.py").read_text())
    (tmp_path / "test_demo.py").write_text(
        "import pytest\n"
        "def test_needs_the_moon():\n    pytest.skip('the moon is not installed')\n"
        "def test_plain():\n    assert True\n")
    (tmp_path / "test_module_skip.py").write_text("import pytest\npytest.importorskip('no_such_module_xyz')\n")
    base = [PY, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir", str(tmp_path), str(tmp_path)]
    env = _env()
    env.pop("SDTG_REQUIRE_ALL", None)
    relaxed = subprocess.run(base, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert relaxed.returncode == 0, relaxed.stdout[-2000:]
    assert "1 passed, 2 skipped" in relaxed.stdout
    strict = subprocess.run([*base, "--continue-on-collection-errors"], cwd=tmp_path, env=dict(env, SDTG_REQUIRE_ALL="1"), capture_output=True, text=True,
                            timeout=300)
    assert strict.returncode != 0
    assert "FAILED" in strict.stdout and "the moon is not installed" in strict.stdout
    assert "ERROR" in strict.stdout and "no_such_module_xyz" in strict.stdout
