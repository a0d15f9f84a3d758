"""Figures drawn in a forked copy of the process (a single run's ``figures_beside``) are the files
drawn in the process itself, and a failure there surfaces in the parent as what it was."""
from __future__ import annotations

import hashlib
import os

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

import experiments  # noqa: F401  (resolvers)
from experiments import pipeline
from experiments.forked import Forked, can_fork
from experiments.paths import CONF_DIR

TINY = ["data.n_frames=60", "hmm.n_iter=2", "hmm.n_mix=1", "structure=diag", "hmm.n_states=2",
        "artifacts.bvh=false", "artifacts.model=false"]
MEASURED = {"fit_seconds", "compile_seconds", "seconds_per_iter", "peak_memory_mb"}

needs_fork = pytest.mark.skipif(not can_fork(), reason="fork is used on Linux only")


def tiny_config() -> dict:
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=TINY)
    GlobalHydra.instance().clear()
    return OmegaConf.to_container(cfg, resolve=True)


def files(folder) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@needs_fork
def test_the_forked_figures_are_the_same_files(tmp_path):
    cfg = tiny_config()
    here = pipeline.run(cfg, tmp_path / "here")
    beside = pipeline.run(cfg, tmp_path / "beside", figures_beside=True)
    a, b = files(here.artifact_dir), files(beside.artifact_dir)
    pngs = sorted(k for k in a if k.endswith(".png"))
    assert len(pngs) >= 4 and pngs == sorted(k for k in b if k.endswith(".png"))
    # byte for byte, but the learning curve: it draws each iteration's measured seconds
    drawn = [k for k in pngs if k != "learning_curve.png"]
    assert len(drawn) >= 3 and {k: a[k] for k in drawn} == {k: b[k] for k in drawn}
    same = {k: v for k, v in here.metrics.items() if k not in MEASURED and np.isfinite(v)}
    assert len(same) > 30 and {k: beside.metrics[k] for k in same} == same


@needs_fork
def test_a_failure_in_the_copy_is_raised_in_the_parent_as_it_was():
    parent = os.getpid()

    def fails():
        raise ValueError(f"bad figure in {os.getpid()}")

    job = Forked(fails)
    with pytest.raises(ValueError) as err:
        job.wait()
    assert str(err.value) != f"bad figure in {parent}"                 # it ran in the copy...
    assert "raised in the forked process" in "".join(getattr(err.value, "__notes__", []))


def test_without_fork_the_call_runs_at_wait(monkeypatch):
    import experiments.forked as forked

    monkeypatch.setattr(forked, "can_fork", lambda: False)
    ran = []
    job = forked.Forked(lambda: ran.append(os.getpid()))
    assert ran == []
    job.wait()
    assert ran == [os.getpid()]
