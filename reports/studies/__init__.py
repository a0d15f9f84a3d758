"""Studies run by the framework they test: a study is an experiment preset, its tables a view of its tracked runs.

A study is a preset ``conf/experiment/<name>.yaml`` run by the experiment app like any sweep
(``python -m experiments.run experiment=<name>``): its runs are tracked in MLflow and reused on a
rerun.  Its *view* (:mod:`reports.studies.views`) writes its tables from those runs, and the
docs pages show them in marked blocks that one command regenerates::

    python -m reports.studies --list                           # the study views
    python -m reports.studies --study planted_feet             # its tables (Markdown), from its tracked runs
    python -m reports.build --study planted_feet               # the same
    python -m reports.studies --docs                           # regenerate every docs/ table from tracked runs
    python -m reports.studies --docs --check                   # exit 1 if a docs table is not what its runs give

Pass ``--tracking-uri`` for a store other than the project's ``mlflow.db``.  Each table is
printed with the exact commands that made its runs (the recorded overrides of each sweep).

- :mod:`reports.studies.runs`: a study's sweeps and runs in the store;
- :mod:`reports.studies.views`: the views, one per study;
- :mod:`reports.studies.tables`: a table's cells and its Markdown;
- :mod:`reports.studies.docs`: the marked blocks of docs pages, replaced;
- :mod:`reports.studies.dtg_generalisation`, :mod:`reports.studies.singular_control`: two studies'
  readers that write their own Markdown (views ``dtg_generalisation`` and ``singular_control``; their
  blocks are ``study:`` blocks like every other view's).
"""
from __future__ import annotations

from reports.redaction import redacted
from reports.studies.runs import StudySweep, collect_study
from reports.studies.views import STUDIES, Study, study

__all__ = ["STUDIES", "Study", "StudySweep", "collect_study", "render_study", "study", "study_tables"]


def study_tables(tracking_uri: str, name: str, sweep_id: str | None = None) -> tuple[dict, list, int]:
    """``({table name: StudyTable}, sweeps, number of runs)`` of study ``name`` from its tracked runs.

    Raises
    ------
    KeyError
        No such view.
    reports.collect.CollectError
        No tracked sweep of the study (the message gives the command that makes one).
    """
    view = study(name)
    data, sweeps = collect_study(tracking_uri, view.experiment_preset, sweep_id)
    with data:
        tables = {t.name: t for t in view.tables(data)}
        n_runs = len(data.runs)
    return tables, sweeps, n_runs


def provenance(name: str, sweeps: list, n_runs: int) -> str:
    """The lines under a study's table: how many runs, from which experiment, made by which commands."""
    experiments = ", ".join(sorted({s.experiment for s in sweeps}))
    lines = [f"From {n_runs} tracked run(s) of {len(sweeps)} sweep(s) of experiment={study(name).experiment_preset} "
             f"(MLflow experiment "
             f"{experiments}); the runs were made by:", "", "```bash"]
    shown = set()
    for s in sorted(sweeps, key=lambda s: (s.start_time, s.run_id)):
        if s.command in shown:
            continue
        shown.add(s.command)
        if not s.command_known:
            lines.append(f"# sweep {s.run_id} did not record its command line apart: its overrides as expanded "
                         "(the preset's sweeper params first, then the command line's)")
        lines.append(s.command)
    lines += ["```", "", f"Table written by `python -m reports.studies --study {name}` (regenerate the docs: "
              "`python -m reports.studies --docs`)."]
    return redacted("\n".join(lines))


def render_study(tracking_uri: str, name: str, sweep_id: str | None = None) -> str:
    """Every table of study ``name`` as Markdown, each with its caption, note and provenance."""
    tables, sweeps, n_runs = study_tables(tracking_uri, name, sweep_id)
    parts = [f"# Study {name}: {study(name).summary}", ""]
    for t in tables.values():
        parts += [f"## {t.caption} (`{name}/{t.name}`)", "", t.markdown(), ""]
    parts.append(provenance(name, sweeps, n_runs))
    return redacted("\n".join(parts)) + "\n"
