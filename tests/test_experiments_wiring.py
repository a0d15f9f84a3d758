"""The experiments package's own shape: no import circle, no side effect at import, and the
sweep expansion the callback validates is the one Hydra's basic sweeper launches."""
from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import textwrap

from experiments.paths import PROJECT_ROOT

PACKAGE = PROJECT_ROOT / "experiments"


def _imports() -> dict[str, set[str]]:
    """experiments module -> the experiments modules it imports anywhere (also inside functions)."""
    graph = {}
    for path in sorted(PACKAGE.glob("*.py")):
        name = "experiments" if path.stem == "__init__" else f"experiments.{path.stem}"
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name.split(".")[0] == "experiments"}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                    and node.module.split(".")[0] == "experiments":
                # "from experiments import pipeline" imports the module experiments.pipeline
                deps |= ({f"experiments.{a.name}" for a in node.names} if node.module == "experiments"
                         else {node.module})
        graph[name] = deps - {name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (as a path that returns to its start), or None."""
    state: dict[str, int] = {}           # 1: on the current path, 2: done

    def visit(node, path):
        state[node] = 1
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return path[path.index(dep):] + [dep]
            if dep not in state and (found := visit(dep, path + [dep])):
                return found
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (found := visit(start, [start])):
            return found
    return None


def test_cycle_finder_finds_a_circle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_import_circle_among_experiments_modules():
    graph = _imports()
    assert {"experiments.run", "experiments.callbacks", "experiments.sweep_parent"} <= set(graph)
    assert "experiments.sweep_parent" in graph["experiments.run"] & graph["experiments.callbacks"]
    assert _cycle(graph) is None


def test_importing_the_app_leaves_streams_and_logging_alone():
    code = ("import logging, sys; f = logging.getLogRecordFactory(); import experiments.run, experiments.callbacks; "
            "print(type(sys.stdout).__name__, type(sys.stderr).__name__, logging.getLogRecordFactory() is f)")
    out = subprocess.run([sys.executable, "-c", code], cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["TextIOWrapper", "TextIOWrapper", "True"]


def test_the_job_entry_redacts_what_it_prints(capsys):
    """:func:`experiments.run.redact_output` (run by main and by every job) hides a password."""
    code = ("import sys, logging; import experiments.run as r; r.redact_output(); r.redact_output(); "
            "print(type(sys.stdout).__name__, 'http://alice:s3cret@host:5000'); "
            "logging.basicConfig(stream=sys.stderr); logging.getLogger('x').warning('uri %s', 'https://tok@host')")
    out = subprocess.run([sys.executable, "-c", code], cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "RedactingStream http://alice:***@host:5000"     # wrapped once, idempotent
    assert "uri https://***@host" in out.stderr and "tok@" not in out.stderr


def test_expand_sweep_is_the_basic_sweepers_launch(tmp_path):
    """A real multirun (Hydra's basic sweeper and launcher, public API only) on a tiny app: the
    jobs it launches, in order, are what expand_sweep computed from the same config in the
    sweep callback.  Preset params are replaced in place by the command line, a range and a
    choice sweep expand, a plain override stays one value."""
    (tmp_path / "config.yaml").write_text(textwrap.dedent(f"""\
        a: 1
        b: x
        c: 0
        d: 0
        hydra:
          sweeper:
            params:
              a: 1,2
              b: x,y,z
          callbacks:
            record:
              _target_: record_sweep.Record
          sweep:
            dir: {tmp_path}/multirun
        """))
    (tmp_path / "record_sweep.py").write_text(textwrap.dedent(f"""\
        import json
        from hydra.experimental.callback import Callback
        from experiments.callbacks import expand_sweep

        class Record(Callback):
            def on_multirun_start(self, config, **kwargs):
                with open({str(tmp_path / 'expanded.json')!r}, "w") as f:
                    json.dump(expand_sweep(config), f)
        """))
    (tmp_path / "app.py").write_text(textwrap.dedent(f"""\
        import json
        import hydra
        from hydra.core.hydra_config import HydraConfig
        from omegaconf import OmegaConf

        @hydra.main(version_base="1.3", config_path=".", config_name="config")
        def main(cfg):
            with open({str(tmp_path / 'launched.jsonl')!r}, "a") as f:
                f.write(json.dumps(OmegaConf.to_container(HydraConfig.get().overrides.task)) + "\\n")

        main()
        """))
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{PROJECT_ROOT}")
    out = subprocess.run([sys.executable, str(tmp_path / "app.py"), "-m", "b=y,z", "c=range(0,2)", "a=5,6",
                          "d=choice(7,8)", "+e=plain"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    launched = [json.loads(line) for line in (tmp_path / "launched.jsonl").read_text().splitlines()]
    expanded = json.loads((tmp_path / "expanded.json").read_text())
    assert len(launched) == 2 * 2 * 2 * 2 == len(expanded)
    assert expanded == launched
    assert expanded[0] == ["a=5", "b=y", "c=0", "d=7", "+e=plain"] and expanded[1][-2:] == ["d=8", "+e=plain"]
