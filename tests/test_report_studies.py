"""Study views and the docs tables they regenerate (issue 19 item 3).

- The docs regeneration replaces exactly the marked block: every byte outside it (and the
  markers) stays, a block whose study cannot be rendered stays as it was, a mismatched pair of
  markers is no block.
- A reader that writes its own Markdown (dtg_generalisation, singular_control) is a view: on
  constructed runs its block holds the seeds-within-pair means and the Student-t interval over
  pairs computed here with scipy, and frames per component T / (N M) by hand.
- A study view's table against a small real tracked sweep: a walker sweep of the experiment app
  over two synthesis options (keypose, mlpg, with foot_lock measured beside),
  read back with ``MlflowClient`` (not the report's code) and compared cell by cell; then
  ``python -m reports.studies --docs`` fills a page's block with that table and the command that
  made its runs.
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from reports.studies.docs import block_table, blocks_in, only_blocks, regenerate, replace_blocks
from reports.studies.runs import names_preset

REPO = Path(__file__).resolve().parents[1]

PAGE = """# A page

Text before, with a table that is not a block:

| a | b |
|---|---|
| 1 | 2 |

<!-- study:alpha/summary -->
| old | table |
|---|---|
| 3 | 4 |
<!-- /study:alpha/summary -->

Between the blocks.
<!-- study:beta/summary -->
kept as it is
<!-- /study:beta/summary -->
<!-- study:alpha/summary -->
not a block: its closing marker names another table
<!-- /study:alpha/other -->
Text after.
"""


def test_docs_regeneration_replaces_exactly_the_marked_block():
    def render(study, table):
        return "| new |\n|---|\n| 5 |\n\nmade by: `python -m experiments.run experiment=alpha`" if study == "alpha" else None

    assert blocks_in(PAGE) == [("alpha", "summary"), ("beta", "summary")]
    new, replaced, kept = replace_blocks(PAGE, render)
    assert replaced == [("alpha", "summary")] and kept == [("beta", "summary")]
    start = PAGE.index("<!-- study:alpha/summary -->\n") + len("<!-- study:alpha/summary -->\n")
    end = PAGE.index("<!-- /study:alpha/summary -->")
    want = PAGE[:start] + "| new |\n|---|\n| 5 |\n\nmade by: `python -m experiments.run experiment=alpha`\n" + PAGE[end:]
    assert new == want
    # idempotent: rendering again changes nothing
    assert replace_blocks(new, render)[0] == new


def test_docs_regeneration_limited_to_named_blocks_keeps_the_others_byte_for_byte():
    # both studies render, but only beta/summary is asked for: alpha's old table stays as it was
    def render(study, table):
        return f"| {study} new |\n|---|"

    new, replaced, kept = replace_blocks(PAGE, only_blocks(render, ["beta/summary"]))
    assert replaced == [("beta", "summary")] and kept == [("alpha", "summary")]
    assert "| 3 | 4 |" in new and "kept as it is" not in new and "| beta new |" in new
    assert new.replace("| beta new |\n|---|", "kept as it is") == PAGE
    with pytest.raises(ValueError, match="STUDY/TABLE.*'long_walks'"):
        only_blocks(render, ["long_walks"])


def test_a_tagged_block_is_a_second_block_of_the_same_table_selected_apart():
    page = ("<!-- study:alpha/summary -->\nfirst\n<!-- /study:alpha/summary -->\n"
            "<!-- study:alpha/summary@other -->\nsecond\n<!-- /study:alpha/summary@other -->\n")
    assert blocks_in(page) == [("alpha", "summary"), ("alpha", "summary@other")]
    assert block_table("summary@other") == "summary" and block_table("summary") == "summary"
    seen = []

    def render(study, table):
        seen.append(table)
        return f"| {block_table(table)} from the other store |"

    new, replaced, kept = replace_blocks(page, only_blocks(render, ["alpha/summary@other"]))
    assert replaced == [("alpha", "summary@other")] and kept == [("alpha", "summary")] and seen == ["summary@other"]
    assert new == page.replace("second", "| summary from the other store |")
    with pytest.raises(ValueError, match="STUDY/TABLE@TAG"):
        only_blocks(render, ["alpha/summary@"])


def test_docs_regeneration_writes_only_pages_that_change(tmp_path):
    a, b, c = tmp_path / "a.md", tmp_path / "b.md", tmp_path / "c.md"
    a.write_text(PAGE)
    b.write_text("<!-- study:beta/summary -->\nx\n<!-- /study:beta/summary -->\n")
    c.write_text("no blocks here\n")

    def render(study, table):
        return "T" if study == "alpha" else None

    out = regenerate([a, b, c], render, check=True)
    assert set(out) == {a, b} and out[a][2] is True and out[b][2] is False
    assert a.read_text() == PAGE                       # --check writes nothing
    regenerate([a, b, c], render)
    assert "<!-- study:alpha/summary -->\nT\n<!-- /study:alpha/summary -->" in a.read_text()
    assert b.read_text() == "<!-- study:beta/summary -->\nx\n<!-- /study:beta/summary -->\n"


def test_a_study_sweep_is_found_by_its_recorded_preset_override():
    assert names_preset("experiment=planted_feet hmm.seed=0 tracking.uri=sqlite:////x", "planted_feet")
    assert not names_preset("experiment=planted_feet_big hmm.seed=0", "planted_feet")
    assert not names_preset("structure=dtg,full hmm.seed=0", "planted_feet")
    assert names_preset("+experiment=mlpg_takes", "mlpg_takes")


def test_provenance_prints_each_sweeps_command_line_runnable_and_flags_a_sweep_that_did_not_record_it():
    import pandas as pd

    from reports.studies import provenance
    from reports.studies.runs import StudySweep

    t0 = pd.Timestamp("2026-12-17", tz="UTC")
    old = StudySweep("paper", "1", "r1", t0, "hmm.seed=0,1 experiment=planted_feet")
    new = StudySweep("bandai_dataset1_walk", "2", "r2", t0 + pd.Timedelta(seconds=1),
                     "hmm.seed=0,1 experiment=planted_feet data.files=[a.bvh,b.bvh]",
                     "experiment=planted_feet 'data.files=[a.bvh,b.bvh]'")
    again = StudySweep("bandai_dataset1_walk", "2", "r3", t0 + pd.Timedelta(seconds=2), new.overrides, new.command_line)
    text = provenance("planted_feet", [again, new, old], 7)
    assert text.startswith("From 7 tracked run(s) of 3 sweep(s) of experiment=planted_feet (MLflow experiment "
                           "bandai_dataset1_walk, paper)")
    lines = text.splitlines()
    i = lines.index("# sweep r1 did not record its command line apart: its overrides as expanded (the preset's "
                    "sweeper params first, then the command line's)")
    assert lines[i + 1] == "python -m experiments.run hmm.seed=0,1 experiment=planted_feet"
    # the newer sweeps' command, once (the same command twice is one line), shell-quoted as recorded
    assert lines.count("python -m experiments.run -m experiment=planted_feet 'data.files=[a.bvh,b.bvh]'") == 1
    assert shlex.split(lines[i + 2])[-1] == "data.files=[a.bvh,b.bvh]"


def test_a_sweeps_command_line_is_kept_shell_quoted_with_a_secret_holding_a_quote_masked(tmp_path):
    from experiments import redact as R
    from experiments.tracking import TAG_COMMAND_LINE, Store

    secret = "ab'c d"                        # a quote and a space: shell quoting cuts it into pieces
    words = [f"tracking.uri=http://alice:{secret}@host:5000", "experiment=planted_feet", "data.files=[a.bvh,b.bvh]"]
    R.register_secrets(*words)               # as the sweep's process registers its command line
    store = Store(f"sqlite:///{tmp_path}/mlflow.db", "quoted", str(tmp_path / "art"))
    sid = store.start_sweep(str(tmp_path / "s"), ["hmm.seed=0,1", *words], 2, "unknown", "sweep-q",
                            command_line=words)
    tag = store.client.get_run(sid).data.tags[TAG_COMMAND_LINE]
    assert shlex.split(tag) == ["tracking.uri=http://alice:***@host:5000", "experiment=planted_feet",
                                "data.files=[a.bvh,b.bvh]"]
    assert "ab" not in tag.replace("alice", "") and "c d" not in tag
    assert b"c d@host" not in (tmp_path / "mlflow.db").read_bytes()


def test_only_the_sweeps_that_make_a_run_no_newer_sweep_makes_are_printed():
    from reports.studies.runs import StudySweep, making_sweeps

    def sweep(i):
        return StudySweep("paper", "1", f"s{i}", pd.Timestamp(i, unit="s", tz="UTC"), f"experiment=x a={i}")

    newest_first = [sweep(3), sweep(2), sweep(1), sweep(0)]
    covers = {"s3": {"r1", "r2"}, "s2": {"r2"}, "s1": {"r3", "r1"}, "s0": {"r4"}}
    # s2 adds nothing s3 has not; s1 adds r3; s0 made only r4, a run the table no longer holds
    assert [s.run_id for s in making_sweeps(newest_first, covers, {"r1", "r2", "r3"})] == ["s3", "s1"]


# -- readers that write their own Markdown, as views ---------------------------------------------------

def _generalisation_runs():
    """Runs of experiment=dtg_generalisation as collected: 3 pairs x 2 seeds x (dtg, diag), no prior."""
    within = {"dtg": {"a+b": (-10.0, -14.0), "c+d": (2.0, 4.0), "e+f": (-1.0, -1.0)},
              "diag": {"a+b": (-5.0, -5.0), "c+d": (1.0, 1.0), "e+f": (-2.0, 0.0)}}
    rows = [{"run_id": f"{label}-{pair}-{seed}", "label": label, "seed": seed, "ok": True, "outcome": "ok",
             "params.data.pair_label": pair, "params.structure.shrinkage": "0.0",
             "metrics.heldout_loglik_per_frame/within_style": v}
            for label, pairs in within.items() for pair, seeds in pairs.items() for seed, v in enumerate(seeds)]
    return pd.DataFrame(rows), within


def _fake_data(runs):
    return types.SimpleNamespace(runs=runs, experiment_name="bandai_dataset1_walk", sweep_id="abc",
                                 artifact=lambda run_id, path: None, artifact_errors=[])


def test_a_reader_writing_markdown_is_a_view_whose_block_the_docs_command_fills():
    from reports.studies import views
    from reports.studies.tables import StudyText

    runs, within = _generalisation_runs()
    view = views.study("dtg_generalisation")
    assert view.experiment_preset == "dtg_generalisation"
    (table,) = view.tables(_fake_data(runs))
    assert isinstance(table, StudyText) and table.name == "tables"
    text = table.markdown()
    # the DTG's row: seeds averaged within each pair (-12, 3, -1), then a Student-t interval over the 3 pairs
    v = np.array([np.mean(within["dtg"][p]) for p in ("a+b", "c+d", "e+f")])
    half = stats.t.ppf(0.975, 2) * v.std(ddof=1) / np.sqrt(3)
    row = next(line for line in text.splitlines() if line.startswith("| dtg | 0 |"))
    assert f"{v.mean():.4g} [{v.mean() - half:.4g}, {v.mean() + half:.4g}]" in row and "| 3 | 6 / 6 |" in row
    # pair by pair against diag (-5, 1, -1): the DTG is at least as good on c+d and e+f
    diag_row = next(line for line in text.splitlines() if "| diag, prior 0 |" in line)
    assert "| 2 / 3 |" in diag_row
    # the docs block takes the reader's Markdown as it is
    page = "x\n<!-- study:dtg_generalisation/tables -->\nold\n<!-- /study:dtg_generalisation/tables -->\ny\n"
    new, replaced, _ = replace_blocks(page, lambda s, t: view.tables(_fake_data(runs))[0].markdown())
    assert replaced == [("dtg_generalisation", "tables")] and f"\n{text}\n<!-- /study:" in new


def test_the_singular_control_view_computes_frames_per_component():
    from reports.studies import views

    runs = pd.DataFrame({"N": [1, 4], "M": [1, 2], "outcome": ["ok", "singular"],
                         "metrics.n_train_frames": [2685.0, 600.0], "metrics.n_features": [119.0, 119.0],
                         "metrics.singular_by_rank": [0.0, 0.0], "metrics.singular_by_condition": [0.0, 1.0],
                         "params.data.n_train": ["10", "2"]})
    (table,) = views.study("singular_control").tables(_fake_data(runs))
    lines = [line for line in table.markdown().splitlines() if line.startswith("| as encoded")]
    # sorted by frames per component: 600 / 8 = 75 (singular by the condition bound) before 2685 / 1
    assert "| 75 |" in lines[0] and "| singular | condition |" in lines[0]
    assert "| 2685 |" in lines[1] and "| ok | - |" in lines[1]


# -- a study view on a real tracked sweep ------------------------------------------------------------

SEEDS = (0, 1)
METHODS = "keypose,mlpg"          # mlpg_planted is a row of the same code, and the slowest synthesis


@pytest.fixture(scope="module")
def planted_sweep(tmp_path_factory):
    """A walker sweep of experiment=paper over keypose and mlpg with foot_lock, two seeds."""
    tmp = tmp_path_factory.mktemp("study-sweep")
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    overrides = ["experiment=paper", "hmm.n_states=2", "hmm.n_mix=1", "hmm.n_iter=3", "data.n_frames=60",
                 f"synthesis={METHODS}", "synthesis.foot_lock=true", "hmm.seed=" + ",".join(map(str, SEEDS)),
                 # the view reads metrics only: no figures, and two cycles (not the default eight) to measure on
                 "artifacts.plots=false", "synthesis.n_cycles=2",
                 f"tracking.uri={uri}", f"tracking.artifact_location={tmp / 'artifacts'}",
                 f"hydra.sweep.dir={tmp / 'multirun'}"]
    proc = subprocess.run([sys.executable, "-m", "experiments.run", "-m", *overrides], cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return uri, tmp, overrides


@pytest.fixture()
def tiny_view(monkeypatch):
    """The planted-feet view, registered for the sweeps of experiment=paper."""
    from reports.studies import views

    view = views.Study("tiny_planted", "the planted-feet view on a walker sweep", views.planted_feet_tables,
                       preset="paper")
    monkeypatch.setitem(views.STUDIES, view.name, view)
    return view


def _numbers(cell: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e[+-]?\d+)?", cell)]


@pytest.mark.slow
def test_the_planted_feet_view_equals_its_runs_read_back_from_mlflow(planted_sweep, tiny_view):
    from mlflow.tracking import MlflowClient

    from reports.studies import study_tables

    uri = planted_sweep[0]
    client = MlflowClient(tracking_uri=uri)
    runs = [r for e in client.search_experiments() for r in client.search_runs([e.experiment_id])
            if r.data.tags.get("sdtg.role") == "job"]
    assert len(runs) == 2 * len(SEEDS)
    tables, sweeps, n_runs = study_tables(uri, tiny_view.name)
    assert n_runs == len(runs) and len(sweeps) == 1
    summary = tables["summary"]
    rows = {(r[0], r[1]): r for r in summary.rows}
    col = {h: i for i, h in reversed(list(enumerate(summary.header)))}     # the first column of each header
    assert sorted(rows) == [("2", m) for m in sorted(["keypose", "mlpg", "mlpg+lock"])]

    def method(r):
        m = r.data.params["synthesis.method"]
        return m + ("+planted" if r.data.params["synthesis.planted_feet"] == "True" else "")

    for (_, shown), row in rows.items():
        key = "median_contact_speed_cm_s_synth" + ("_locked" if shown == "mlpg+lock" else "")
        group = [r for r in runs if method(r) == shown.replace("+lock", "")]
        usable = [r for r in group if r.data.metrics.get("fit_failed") == 0]
        assert row[col["usable / runs"]] == f"{len(usable)} / {len(group)}"
        # one training set, two seeds: the mean over seeds, and the bootstrap of two values is their range
        v = np.array([r.data.metrics[key] for r in usable])
        mean, lo, hi = _numbers(row[col["median contact-foot speed cm/s"]])
        assert mean == pytest.approx(v.mean(), rel=5e-3, abs=5e-4)
        assert (lo, hi) == pytest.approx((v.min(), v.max()), rel=5e-3, abs=5e-4)
        assert _numbers(row[col["range over runs"]]) == pytest.approx(sorted({v.min(), v.max()}), rel=5e-3, abs=5e-4)
        errors = [r.data.metrics["speed_relative_error"] for r in usable]
        worst_speed = row[col["speed relative error"] + 1]          # the "worst run" column beside it
        assert _numbers(worst_speed) == pytest.approx([max(errors)], rel=5e-3)
        # the walker's planted feet do not move (~1e-13 cm/s): a ratio to that is refused, never huge
        assert max(r.data.metrics["median_contact_speed_cm_s_train"] for r in usable) < 0.1
        assert row[col["/ captures'"]] == "-" and row[col["runs <= 1.5x captures'"]] == "0 / 0"
    # the mlpg+lock row reads the mlpg runs' locked figure, which foot_lock brings to ~0
    assert rows[("2", "mlpg+lock")][col["usable / runs"]] == rows[("2", "mlpg")][col["usable / runs"]]


@pytest.mark.slow
def test_docs_tables_are_regenerated_from_the_tracked_runs_with_their_command(planted_sweep, tiny_view, tmp_path):
    from mlflow.tracking import MlflowClient

    from reports.studies.__main__ import main

    uri = planted_sweep[0]
    page = tmp_path / "page.md"
    before = "# Page\n\nIntro.\n\n<!-- study:tiny_planted/summary -->\nold\n<!-- /study:tiny_planted/summary -->\n\nEnd.\n"
    page.write_text(before)
    assert main(["--docs", "--docs-dir", str(tmp_path), "--tracking-uri", uri, "--check"]) == 1
    assert page.read_text() == before
    assert main(["--docs", "--docs-dir", str(tmp_path), "--tracking-uri", uri]) == 0
    text = page.read_text()
    assert text.startswith("# Page\n\nIntro.\n\n<!-- study:tiny_planted/summary -->\n| N | synthesis |")
    assert text.endswith("<!-- /study:tiny_planted/summary -->\n\nEnd.\n")
    # the command printed beside the table is the sweep's command line as typed (hydra.* overrides are
    # Hydra's own), shell-quoted, so it runs as it is ...
    overrides = planted_sweep[2]
    want = "python -m experiments.run -m " + shlex.join([o for o in overrides if not o.startswith("hydra.")])
    (command,) = [line for line in text.splitlines() if line.startswith("python -m experiments.run")]
    assert command == want
    # regenerated again from the same runs: nothing to change
    assert main(["--docs", "--docs-dir", str(tmp_path), "--tracking-uri", uri, "--check"]) == 0
    # ... and running it again makes the same study: every configuration found completed, none run again
    client = MlflowClient(tracking_uri=uri)

    def jobs():
        return sorted(r.info.run_id for e in client.search_experiments() for r in client.search_runs([e.experiment_id])
                      if r.data.tags.get("sdtg.role") == "job")

    before = jobs()
    argv = shlex.split(command)
    proc = subprocess.run([sys.executable, *argv[1:], f"hydra.sweep.dir={tmp_path / 'rerun'}"], cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert jobs() == before
    sweeps = [r for e in client.search_experiments() for r in client.search_runs([e.experiment_id])
              if r.data.tags.get("sdtg.role") == "sweep"]
    newest = max(sweeps, key=lambda r: r.info.start_time)
    assert sum(k.startswith("sdtg.reused") for k in newest.data.tags) == len(before)
    # the rerun reused every run, so its command alone makes the table again: the first sweep's is dropped
    from reports.studies import study_tables

    _, sweeps, n_runs = study_tables(uri, tiny_view.name)
    assert [s.run_id for s in sweeps] == [newest.info.run_id] and n_runs == len(before)


def test_walker_prior_rows_count_plausible_runs_and_average_each_prior_apart():
    from support.sweep_tables import sweep_data
    from reports.studies import views

    rows = []
    for i, (prior, seed, implausible, ll) in enumerate([("0.0", 0, 5.0, 230.0), ("0.0", 1, 5.0, 232.0),
                                                        ("0.0", 2, 0.0, 228.0), ("auto", 0, 0.0, 180.0),
                                                        ("auto", 1, 0.0, 186.0), ("auto", 2, 1.0, 183.0)]):
        rows.append({"run_id": f"r{i}", "status": "FINISHED", "start_time": pd.Timestamp("2026-01-01", tz="UTC"),
                     "params.structure.name": "dtg", "params.structure.shrinkage": prior, "params.hmm.n_states": "4",
                     "params.hmm.n_mix": "2", "params.hmm.seed": str(seed), "params.data.seed": str(seed),
                     "params.synthesis.method": "keypose", "tags.sdtg.outcome": "ok", "metrics.fit_failed": 0.0,
                     "metrics.n_features": 100.0, "metrics.n_train_frames": 400.0, "metrics.n_iter": 9.0,
                     "metrics.floor_uses": 0.0 if prior == "auto" else 4000.0, "metrics.implausible_thetas": implausible,
                     "metrics.heldout_loglik_per_frame": ll,
                     **({"metrics.shrinkage_chosen": 10.0 if seed else 3.0} if prior == "auto" else {})})
    table = views.study("walker_prior").tables(sweep_data(rows))[0]
    by_prior = {r[0]: r for r in table.rows}
    assert set(by_prior) == {"0.0", "auto"}
    assert by_prior["0.0"][5] == "1 / 3" and by_prior["auto"][5] == "2 / 3"   # plausible at every theta
    assert by_prior["auto"][1] == "3 to 10"                                   # the kappa auto chose
    assert by_prior["0.0"][6].startswith("230 [") and by_prior["auto"][6].startswith("183 [")
    # floor share: 4000 uses of (9 + 1) x 4 x 2 x 100 updates = 0.5 with no prior, 0 with it
    assert by_prior["0.0"][7].startswith("0.5") and by_prior["auto"][7].startswith("0 ")
