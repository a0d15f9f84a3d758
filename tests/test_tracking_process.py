"""A single run tracked by a second process (``tracking.process=sidecar``) stores the same run as
in-process tracking, records a crash, and loses nothing when that process fails.

Each test runs tiny walker runs (60 frames, 2 EM iterations, no BVH or model artifacts) through
``experiments.run.main`` in this process; the sidecar is a real ``python -m
experiments.tracking_sidecar``.  The reference is the same run tracked in-process
(``tracking.process=inline``) into another store.
"""
from __future__ import annotations

import os
import re
import signal
import sys
import types
from pathlib import Path

import pytest
from hydra.core.global_hydra import GlobalHydra

from experiments import pipeline, run, tracking, tracking_process

TINY = ["data.n_frames=60", "hmm.n_iter=2", "hmm.n_mix=1", "structure=diag", "hmm.n_states=2",
        "artifacts.bvh=false", "artifacts.model=false"]
#: Tags that name the process or the moment, not the run (the pid is the job's in both modes).
VOLATILE_TAGS = ("sdtg.pid",)
#: Metrics that measure the process (time, memory: MLflow's import is not in the job's process with
#: the sidecar), not the run: their keys and steps are compared, not their values.


def measured(key: str) -> bool:
    return "seconds" in key or key == "peak_memory_mb"


def single_run(root: Path, *extra: str) -> None:
    GlobalHydra.instance().clear()
    try:
        run.main([*TINY, f"tracking.uri=sqlite:///{root}/mlflow.db", f"tracking.artifact_location={root}/art",
                  "tracking.experiment=test", f"hydra.run.dir={root}/out", *extra])
    finally:
        GlobalHydra.instance().clear()


def only_run(root: Path):
    store = tracking.Store(f"sqlite:///{root}/mlflow.db", "test")
    runs = store.search("attributes.run_name LIKE '%'")
    assert len(runs) == 1, [r.info.run_name for r in runs]
    return store, runs[0]


def artifact_paths(client, run_id: str, path: str | None = None) -> list[str]:
    out = []
    for a in client.list_artifacts(run_id, path):
        out += artifact_paths(client, run_id, a.path) if a.is_dir else [a.path]
    return sorted(out)


def stored(root: Path) -> dict:
    """Everything the store holds of the one run, but ids, times and measured seconds."""
    store, r = only_run(root)
    client = store.client
    history = {k: [(m.step, None if measured(k) else m.value) for m in client.get_metric_history(r.info.run_id, k)]
               for k in r.data.metrics}
    inputs = sorted((d.dataset.name, d.dataset.digest, d.dataset.source_type, d.dataset.source, d.dataset.profile,
                     tuple((t.key, t.value) for t in d.tags)) for d in r.inputs.dataset_inputs)
    tags = {k: v for k, v in r.data.tags.items() if k not in VOLATILE_TAGS}
    # the command lines differ by the store's folder and the mode asked for, only
    tags[tracking.TAG_OVERRIDES] = re.sub(r" tracking\.process=\w+", "",
                                          tags[tracking.TAG_OVERRIDES].replace(str(root), "<root>"))
    return {"name": r.info.run_name, "status": r.info.status, "params": r.data.params, "tags": tags,
            "metrics": {k: None if measured(k) else v for k, v in r.data.metrics.items()},
            "history": history, "artifacts": artifact_paths(client, r.info.run_id), "inputs": inputs}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("inline")
    single_run(root, "tracking.process=inline")
    return stored(root)


def test_sidecar_stores_the_run_in_process_tracking_stores(reference, tmp_path, monkeypatch):
    started = []
    real_init = tracking_process.SidecarTracking.__init__

    def spy(self, *a, **kw):
        real_init(self, *a, **kw)
        started.append(self)

    monkeypatch.setattr(tracking_process.SidecarTracking, "__init__", spy)
    single_run(tmp_path, "tracking.process=sidecar")
    assert len(started) == 1 and started[0].local is None      # tracked by the second process, no fallback
    got = stored(tmp_path)
    assert {k: v for k, v in got["metrics"].items() if reference["metrics"].get(k) != v} == {}
    assert got == reference
    # the reference is a real run: a history per EM iteration, its figures, config and dataset inputs
    assert [s for s, _ in reference["history"]["em.log_likelihood"]] == [0, 1, 2]
    assert "config.yaml" in reference["artifacts"] and any(a.endswith(".png") for a in reference["artifacts"])
    assert {i[5] for i in reference["inputs"]} == {(("mlflow.data.context", "training"),),
                                                   (("mlflow.data.context", "held-out"),)}
    _, r = only_run(tmp_path)
    assert r.data.tags["sdtg.pid"] == str(os.getpid())        # the job's process owns the run, as inline


def test_auto_uses_the_sidecar_only_for_a_single_run_without_mlflow_loaded_and_a_free_core(monkeypatch):
    uses = tracking_process.uses_sidecar
    assert uses({"process": "sidecar"}, multirun=False, spare=False)             # asked for: always
    assert not uses({"process": "sidecar"}, multirun=True, spare=True)           # sweeps: inline
    assert not uses({"process": "inline"}, multirun=False, spare=True)
    monkeypatch.setitem(sys.modules, "mlflow", types.ModuleType("mlflow"))
    assert not uses({"process": "auto"}, multirun=False, spare=True)   # imported already: nothing to hide
    monkeypatch.delitem(sys.modules, "mlflow")
    assert uses({"process": "auto"}, multirun=False, spare=True)
    assert uses({}, multirun=False, spare=True)                                  # auto is the default
    assert not uses({"process": "auto"}, multirun=False, spare=False)            # a saturated machine
    assert not uses({}, multirun=True, spare=True)


def test_a_spare_core_is_a_load_below_the_cpus_less_one_half():
    from experiments.forked import runnable_others, spare_core

    assert spare_core(load=0.0, cpus=2, others=9) and spare_core(load=1.49, cpus=2, others=9)
    assert not spare_core(load=1.5, cpus=2, others=2) and not spare_core(load=6.2, cpus=2, others=5)
    assert spare_core(load=0.4, cpus=1, others=3) and not spare_core(load=0.5, cpus=1, others=1)
    # a minute of back-to-back runs keeps the average up; nothing else runnable now: a core is free
    assert spare_core(load=1.8, cpus=2, others=0) and spare_core(load=1.8, cpus=2, others=1)
    assert not spare_core(load=1.8, cpus=2, others=2)
    assert runnable_others("4.10 7.02 7.67 5/151 22382\n") == 4 and runnable_others("0.0 0.0 0.0 1/80 7") == 0
    assert runnable_others("garbage") is None


def test_a_crash_is_recorded_failed_with_its_error_through_the_sidecar(tmp_path, monkeypatch):
    def crash(*a, **kw):
        raise RuntimeError("injected crash")

    monkeypatch.setattr(pipeline, "run", crash)
    with pytest.raises((RuntimeError, SystemExit)):
        single_run(tmp_path, "tracking.process=sidecar")
    store, r = only_run(tmp_path)
    assert (r.info.status, r.data.tags[tracking.TAG_OUTCOME], r.data.tags[tracking.TAG_ERROR]) == (
        "FAILED", "error", "RuntimeError: injected crash")
    text = Path(store.client.download_artifacts(r.info.run_id, "error.txt", str(tmp_path))).read_text()
    assert "RuntimeError: injected crash" in text


@pytest.mark.slow
def test_a_sidecar_that_dies_at_start_is_replaced_and_its_stderr_shown(reference, tmp_path, monkeypatch, capfd):
    monkeypatch.setattr(tracking_process, "sidecar_argv", lambda: [
        sys.executable, "-c", "import sys; sys.stderr.write('sidecar-boom-7431'); sys.exit(3)"])
    single_run(tmp_path, "tracking.process=sidecar")
    out = "".join(capfd.readouterr())                        # Hydra's job logging writes to the streams
    warning = next(line for line in out.splitlines() if "WARNING" in line)
    assert f"tracking store sqlite:///{tmp_path}/mlflow.db" in warning and "code 3" in warning
    assert "sidecar-boom-7431" in out
    assert stored(tmp_path) == reference                     # the job's process logged the same run


@pytest.mark.slow
def test_a_sidecar_killed_after_opening_the_run_loses_nothing(reference, tmp_path, monkeypatch):
    real = pipeline.run
    started = []
    real_init = tracking_process.SidecarTracking.__init__

    def spy(self, *a, **kw):
        real_init(self, *a, **kw)
        started.append(self)

    def kill_then_run(*a, **kw):
        side = started[0]
        side.wait_for("opened")                  # the run exists, with its config.yaml and inputs
        os.kill(side.pid, signal.SIGKILL)
        side.proc.wait()
        return real(*a, **kw)

    monkeypatch.setattr(tracking_process.SidecarTracking, "__init__", spy)
    monkeypatch.setattr(pipeline, "run", kill_then_run)
    single_run(tmp_path, "tracking.process=sidecar")
    assert started[0].local is not None                      # the job's process took over...
    assert stored(tmp_path) == reference                     # ...the same run: one run, nothing missing


@pytest.mark.slow
def test_a_store_that_opens_nowhere_fails_naming_it(tmp_path, capfd):
    bad = tmp_path / "not-a-dir"
    bad.write_text("a file where the store's folder should be")
    with pytest.raises((RuntimeError, SystemExit)) as err:
        GlobalHydra.instance().clear()
        try:
            run.main([*TINY, f"tracking.uri=sqlite:///{bad}/mlflow.db", f"tracking.artifact_location={tmp_path}/art",
                      "tracking.experiment=test", f"hydra.run.dir={tmp_path}/out", "tracking.process=sidecar"])
        finally:
            GlobalHydra.instance().clear()
    shown = str(err.value) + "".join(capfd.readouterr())      # Hydra prints a single run's exception
    assert f"tracking store sqlite:///{bad}/mlflow.db" in shown and "failed too" in shown


@pytest.mark.slow
def test_a_completed_configuration_is_skipped_through_the_sidecar(tmp_path, capfd):
    single_run(tmp_path, "tracking.process=inline")
    _, first = only_run(tmp_path)
    capfd.readouterr()
    single_run(tmp_path, "tracking.process=sidecar")
    _, still = only_run(tmp_path)                            # no second run
    assert still.info.run_id == first.info.run_id
    assert f"already completed as run {first.info.run_id}" in capfd.readouterr().out
