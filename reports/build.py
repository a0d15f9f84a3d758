"""``python -m reports.build``: the ablation report of a sweep (or one run), as HTML + Markdown, logged to MLflow.

    python -m reports.build --out report                      # the newest sweep, when one experiment has sweeps
    python -m reports.build --experiment walker --out report  # newest sweep of experiment "walker"
    python -m reports.build --tracking-uri sqlite:////abs/mlflow.db --sweep-id <parent run id>
    python -m reports.build --run-id <run id> --out report-one   # one run's report
    python -m reports.build --study planted_feet                 # a study's tables (reports.studies)

Without ``--experiment`` or ``--sweep-id`` the store must hold sweeps of one experiment only:
walker and real-data sweeps land in different experiments (one per data set), and a report
that silently took "the newest sweep of any" would switch between them as sweeps finish.  With
sweeps in several experiments the build refuses, listing each with its sweeps
(:class:`AmbiguousExperiment`, exit status :data:`EXIT_AMBIGUOUS`); with one, it says which it chose.
``--study NAME`` writes a study's tables instead (:mod:`reports.studies`).

Reads the sweep's runs (:mod:`reports.collect`), checks the paper's claims
(:mod:`reports.claims`), lays out the sections and figures (:mod:`reports.assembly`) and writes
``<out>/report.html`` (self-contained: images embedded) and ``<out>/report.md`` (figures
under ``<out>/figures/``).  Both, with the figures, are then logged as artifacts of the
sweep's parent run under ``report/`` (unless ``--no-log``); a single run's report is logged
under that run.  Each step is printed as it starts, with the seconds since the start.

The same runs give the same files, apart from the one "Generated ..." line; set
``SOURCE_DATE_EPOCH`` to fix that line too.

No credential of the tracking URI (``http://user:password@host``, a bare token, a
``?token=`` query) reaches the report, a printed line, a log record or an exception raised
by :func:`build`: each goes through :func:`reports.redaction.redacted`.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

# Only the standard library at import: ``--help`` and a store with nothing to report answer without
# numpy, the experiments package or MLflow (:func:`_load_numpy_first`).

PROJECT_ROOT = Path(__file__).resolve().parents[1]
#: Artifact folder of the parent run the report is logged under.
ARTIFACT_PATH = "report"
#: Exit status when the store has nothing to report on (:class:`reports.collect.CollectError`).
EXIT_NOTHING_TO_REPORT = 2
#: Exit status when the build failed otherwise (:class:`ReportBuildError`; its traceback is printed).
EXIT_BUILD_FAILED = 1
#: Exit status when no experiment was named and several have sweeps (:class:`AmbiguousExperiment`).
EXIT_AMBIGUOUS = 3


def _load_numpy_first() -> None:
    """numpy before the experiments package (which reports.redaction imports): importing
    ``experiments`` first pins BLAS to one thread (experiments/__init__.py), and the report's
    float64 scores (claim 5) and Figure 7b are computed with numpy's default BLAS threads, as they
    always were; the thread count changes their last digits."""
    import numpy  # noqa: F401


def redacted(text: str) -> str:
    """:func:`reports.redaction.redacted` (imported on first use; see :func:`_load_numpy_first`)."""
    _load_numpy_first()
    from reports.redaction import redacted as redact

    return redact(text)


def register_store(uri: str) -> None:
    """:func:`reports.redaction.register_store` (imported on first use)."""
    _load_numpy_first()
    from reports.redaction import register_store as register

    register(uri)


def default_tracking_uri() -> str:
    """``$MLFLOW_TRACKING_URI``, else the experiments' default store ``sqlite:///<project root>/mlflow.db``."""
    return os.environ.get("MLFLOW_TRACKING_URI") or f"sqlite:///{PROJECT_ROOT / 'mlflow.db'}"


def timestamp_line() -> str:
    """``Generated <UTC time>``; ``SOURCE_DATE_EPOCH`` (seconds) fixes the time for reproducible builds."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    t = time.gmtime(int(epoch)) if epoch and epoch.isdigit() else time.gmtime()
    return "Generated " + time.strftime("%Y-%m-%d %H:%M:%S UTC", t)


@dataclass
class BuildResult:
    html: Path
    markdown: Path
    figures: Path
    sweep_id: str | None
    claims: list
    logged: bool


class ReportBuildError(RuntimeError):
    """A build failed for a reason other than :class:`reports.collect.CollectError`.

    The message is ``<original type>: <original message>``, redacted; the original exception is not
    chained (MLflow's messages quote the tracking URI, credentials included), but its traceback is kept.
    """


def _sweep_time(ms: int) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(ms / 1000)) if ms else "unknown time"


class AmbiguousExperiment(LookupError):
    """No experiment was named and several experiments of the store have sweeps.

    Walker and real-data sweeps land in different experiments; the build never picks one of them
    for the user.  The message lists every experiment with its sweeps and the command to name one.

    Attributes
    ----------
    found : list of (str, int, str, int)
        :func:`sweeps_by_experiment`.
    """

    def __init__(self, found):
        self.found = list(found)
        listed = "; ".join(f"{name!r}: {n} sweep{'s' if n != 1 else ''}, newest {rid} ({_sweep_time(ms)})"
                           for name, n, rid, ms in self.found)
        super().__init__(redacted(f"{len(self.found)} experiments have sweeps ({listed}); name one with "
                                  f"--experiment NAME (e.g. --experiment {self.found[0][0]}) or pass --sweep-id"))


class Steps:
    """Prints each step of a build as it starts (``[  3.2 s] reading runs ...``), to stderr, redacted."""

    def __init__(self, stream=None, quiet: bool = False):
        self.t0 = time.perf_counter()
        self.stream = stream
        self.quiet = quiet

    def __call__(self, text: str) -> None:
        if not self.quiet:
            print(redacted(f"[{time.perf_counter() - self.t0:6.1f} s] {text}"), file=self.stream or sys.stderr,
                  flush=True)


def sweeps_by_experiment(tracking_uri: str) -> list[tuple[str, int, str, int]]:
    """``(experiment name, number of sweeps, newest sweep's run id, its start time in ms)`` of every
    active experiment that has a sweep parent run, newest first (ties by name)."""
    from mlflow.entities import ViewType
    from mlflow.tracking import MlflowClient

    from experiments.tracking import TAG_ROLE

    client = MlflowClient(tracking_uri=tracking_uri)
    found = []
    for exp in client.search_experiments(view_type=ViewType.ACTIVE_ONLY):
        runs = client.search_runs([exp.experiment_id], filter_string=f"tags.`{TAG_ROLE}` = 'sweep'",
                                  order_by=["attributes.start_time DESC", "attributes.run_id ASC"], max_results=5000)
        if runs:
            found.append((exp.name, len(runs), runs[0].info.run_id, int(runs[0].info.start_time or 0)))
    return sorted(found, key=lambda f: (-f[3], f[0]))


def newest_sweep(tracking_uri: str) -> tuple[str, str] | None:
    """``(experiment name, parent run id)`` of the newest sweep when only one experiment has sweeps, or None
    when none has.

    Raises
    ------
    AmbiguousExperiment
        Several experiments have sweeps: the caller must name one.
    """
    found = sweeps_by_experiment(tracking_uri)
    if len(found) > 1:
        raise AmbiguousExperiment(found)
    return (found[0][0], found[0][2]) if found else None


def _check_store(tracking_uri: str) -> None:
    """Refuse a store with nothing to report before MLflow loads (its import and the SQLAlchemy
    store take seconds): a missing SQLite file, one without MLflow's tables, one without a run,
    or a ``file://`` store (the project's runs never use MLflow's file store)."""
    from reports.errors import CollectError

    hint = "run a sweep first (python -m experiments.run -m ...) or pass --tracking-uri"
    if tracking_uri.startswith("file:") or "://" not in tracking_uri:
        raise CollectError(f"--tracking-uri {tracking_uri}: a file:// or plain-path store (MLflow's file store) is not "
                           "supported; expected sqlite:////abs/path/mlflow.db or an http:// tracking server")
    if not tracking_uri.startswith("sqlite:///"):
        return
    path = Path(tracking_uri[len("sqlite:///"):].split("?", 1)[0])
    if not path.is_file():
        raise CollectError(f"tracking store {path} does not exist; {hint}")
    import sqlite3

    try:
        con = sqlite3.connect(f"{path.as_uri()}?mode=ro", uri=True)
        try:
            (n,) = con.execute("SELECT COUNT(*) FROM runs WHERE lifecycle_stage = 'active'").fetchone()
        finally:
            con.close()
    except sqlite3.Error as e:
        if "no such table" in str(e):
            raise CollectError(f"tracking store {path} holds no MLflow runs table (an empty or foreign "
                               f"SQLite file); {hint}") from None
        return                       # locked, or a schema MLflow reads otherwise: MLflow decides
    if n == 0:
        raise CollectError(f"tracking store {path} holds no runs; {hint}")


def select(tracking_uri: str, experiment: str | None = None, sweep_id: str | None = None) -> tuple[str, str | None]:
    """The ``(experiment, sweep id)`` a build reports on.

    No experiment and no sweep id: the newest sweep of the one experiment that has sweeps (an
    experiment's own runs if the store has no sweep at all: the ``sdtg`` experiment); refused
    when several experiments have sweeps (:class:`AmbiguousExperiment`).  A sweep id alone: its
    experiment.  An experiment alone: its newest sweep (chosen by :func:`reports.collect.collect`).
    """
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    from reports.collect import CollectError

    _check_store(tracking_uri)
    if experiment is not None:
        return experiment, sweep_id
    if sweep_id is not None:
        try:
            return MlflowClient(tracking_uri=tracking_uri).get_run(sweep_id).info.experiment_id, sweep_id
        except MlflowException as e:
            raise CollectError(f"sweep id {sweep_id!r}: {_lookup_failure(e, tracking_uri)}") from None
    found = newest_sweep(tracking_uri)
    return (found[0], found[1]) if found else ("sdtg", None)


def _lookup_failure(error, tracking_uri: str) -> str:
    """Why a run could not be read: not in the store, or the store's own error (e.g. unreachable)."""
    if error.error_code == "RESOURCE_DOES_NOT_EXIST":
        return f"no such run in {tracking_uri} ({error.error_code})"
    first = (str(error.message).splitlines() or [""])[0]
    return f"could not be read from {tracking_uri} ({error.error_code}: {first})"


def collect_run(tracking_uri: str, run_id: str):
    """The :class:`reports.collect.SweepData` of one run (a report of that run alone)."""
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    from reports import collect as rc

    _check_store(tracking_uri)
    client = MlflowClient(tracking_uri=tracking_uri)
    try:
        run = client.get_run(run_id)
    except MlflowException as e:
        raise rc.CollectError(f"run id {run_id!r}: {_lookup_failure(e, tracking_uri)}") from None
    exp = client.get_experiment(run.info.experiment_id)
    runs = rc.derive(rc._search(tracking_uri, exp.experiment_id, f"attributes.run_id = '{run_id}'"))
    done = runs["status"].isin(rc.DONE_STATUSES)
    if not done.any():
        raise rc.CollectError(f"run {run_id} is {run.info.status}: a report needs a finished or failed run")
    finished = runs[done].reset_index(drop=True)
    hist = rc.histories(client, finished["run_id"], rc.REPORT_HISTORIES)
    return rc.SweepData(tracking_uri, exp.experiment_id, exp.name, None, finished, runs[~done].reset_index(drop=True),
                        hist, 0)


def build(tracking_uri: str, experiment: str | None = None, sweep_id: str | None = None, out=None,
          log: bool = True, float64_checks=None, run_id: str | None = None, steps=None) -> BuildResult:
    """Build the report of one sweep, or of one run (see the module docstring).

    Parameters
    ----------
    tracking_uri, experiment, sweep_id
        As :func:`reports.collect.collect`; no experiment and no sweep id: the newest sweep of
        any experiment (:func:`select`).
    out : path, optional
        Output folder; default ``<project root>/outputs/report-<sweep id>`` (``report-run-<run id>``).
    log : bool
        Log the report as artifacts of the sweep's parent run (of the run, with ``run_id``).
    float64_checks : list, optional
        Claim 5's comparisons (:mod:`reports.float64_vs_mpmath`), if already computed (default: computed here).
    run_id : str, optional
        Report this one run instead of a sweep (``experiment`` and ``sweep_id`` are ignored).
    steps : callable, optional
        Called with a line per step (default: :class:`Steps`, printing to stderr).

    Returns
    -------
    BuildResult

    Raises
    ------
    reports.collect.CollectError
        Nothing to report on (no store, experiment, sweep or finished run).
    ReportBuildError
        Anything else that failed; its message is redacted.
    """
    from reports.collect import CollectError

    sink = steps or Steps()
    register_store(tracking_uri)
    try:
        return _build(tracking_uri, experiment, sweep_id, out, log, float64_checks, run_id,
                      lambda text: sink(redacted(text)))
    except (CollectError, AmbiguousExperiment):
        raise                   # redacted when made
    except Exception as e:      # noqa: BLE001 -- any failure: its message may quote the credentials
        error, trace = ReportBuildError(redacted(f"{type(e).__name__}: {e}")), e.__traceback__
    raise error.with_traceback(trace)      # outside the handler: the raw exception is not chained


def _build(tracking_uri, experiment, sweep_id, out, log, float64_checks, run_id, say) -> BuildResult:
    from reports import html, markdown
    from reports.assembly import build_report
    from reports.collect import collect
    from reports.control import CONTROL_PRESETS, collect_control

    say(f"opening the tracking store {tracking_uri}")
    if run_id is not None:
        say(f"reading run {run_id}")
        data = collect_run(tracking_uri, run_id)
        name, target = f"run-{run_id}", run_id
    else:
        how = ("--sweep-id" if sweep_id else f"the newest sweep of --experiment {experiment}" if experiment
               else "the newest sweep of any experiment; --experiment or --sweep-id chooses another")
        experiment, sweep_id = select(tracking_uri, experiment, sweep_id)
        say(f"reading {'sweep ' + sweep_id if sweep_id else 'the newest sweep'} of experiment {experiment!r} to build "
            f"its report ({how})")
        data = collect(tracking_uri, experiment, sweep_id)
        name = data.sweep_id or f"experiment-{data.experiment_id}"
        target = data.sweep_id
    with data:
        say(f"{len(data.runs)} run(s) of experiment {data.experiment_name!r}"
            + (f", sweep {data.sweep_id}" if data.sweep_id else "")
            + "; checking the claims, drawing the figures (reads each run's artifacts)")
        control = collect_control(tracking_uri, data) if run_id is None else None
        if control is not None:
            say(f"claim 1's control: {len(control)} full-covariance run(s) of the store's training-size studies "
                f"({', '.join(CONTROL_PRESETS)}) on the same data set")
        report, claims = build_report(data, timestamp_line(), float64_checks, control)
        folder = Path(out) if out is not None else PROJECT_ROOT / "outputs" / f"report-{name}"
        say(f"writing {folder / 'report.html'} and report.md")
        html_path = html.write(report, folder / "report.html")
        md_path = markdown.write(report, folder / "report.md")
        logged = False
        if log and target is not None:
            from mlflow.tracking import MlflowClient

            say(f"logging the report as artifacts '{ARTIFACT_PATH}/' of run {target}")
            client = MlflowClient(tracking_uri=tracking_uri)
            client.log_artifact(target, str(html_path), ARTIFACT_PATH)
            client.log_artifact(target, str(md_path), ARTIFACT_PATH)
            client.log_artifacts(target, str(folder / markdown.FIGURE_DIR), f"{ARTIFACT_PATH}/{markdown.FIGURE_DIR}")
            logged = True
        say("done")
        return BuildResult(html_path, md_path, folder / markdown.FIGURE_DIR, target, claims, logged)


#: ``--help``'s text (plain: the module docstring is reST).
HELP = """The ablation report of a sweep (or of one run): report.html (self-contained) and report.md.

By default the report is also written into the tracking store: logged as artifacts 'report/'
of the sweep's parent run (of the run itself with --run-id), so the MLflow UI shows it beside
the runs; --no-log writes the files only.

examples:
  python -m reports.build --out report                      # newest sweep of any experiment in ./mlflow.db
  python -m reports.build --experiment paper --out report   # newest sweep of experiment "paper"
  python -m reports.build --tracking-uri sqlite:////abs/mlflow.db --sweep-id <parent run id>
  python -m reports.build --run-id <run id> --out report-one   # one run's report
"""


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m reports.build", description=HELP,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else sqlite:///<project root>/mlflow.db)")
    p.add_argument("--experiment", default=None,
                   help="experiment name or id (default: the one experiment with sweeps; refused when several have)")
    target = p.add_mutually_exclusive_group()
    target.add_argument("--sweep-id", default=None,
                        help="run id of the sweep's parent run (default: the newest sweep of the experiment)")
    target.add_argument("--run-id", default=None, help="report one run (a job of a sweep or a single run)")
    p.add_argument("--out", default=None, help="output folder (default: outputs/report-<sweep id>); with --study "
                                               "the Markdown file (default: printed)")
    p.add_argument("--study", default=None,
                   help="write a study's tables (Markdown) from its tracked runs instead of the report "
                        "(python -m reports.studies --list names them)")
    p.add_argument("--no-log", action="store_true",
                   help="write the files only; do not log the report into the tracking store")
    p.add_argument("--quiet", action="store_true", help="do not print the steps")
    return p.parse_args(argv)


def _say(text, stream=None) -> None:
    print(redacted(text), file=stream or sys.stdout)


def main(argv=None) -> int:
    """The command line (see the module docstring); returns the exit status."""
    from reports.errors import CollectError

    args = parse_args(argv)          # --help answers here: nothing but argparse loaded
    uri = args.tracking_uri or default_tracking_uri()
    try:
        _check_store(uri)            # an empty or missing store answers before numpy and MLflow load
    except CollectError as e:
        _say(f"reports.build: {e}", sys.stderr)
        return EXIT_NOTHING_TO_REPORT
    _load_numpy_first()

    from experiments.redact import install_log_redaction

    install_log_redaction()          # MLflow and urllib3 log the tracking URI they talk to
    register_store(uri)
    if args.study is not None:
        from reports.studies.__main__ import main as studies_main

        return studies_main(["--tracking-uri", uri, "--study", args.study]
                            + (["--sweep-id", args.sweep_id] if args.sweep_id else [])
                            + (["--out", args.out] if args.out else []))
    try:
        result = build(uri, args.experiment, args.sweep_id, args.out, log=not args.no_log, run_id=args.run_id,
                       steps=Steps(quiet=args.quiet))
    except AmbiguousExperiment as e:
        _say(f"reports.build: {e}", sys.stderr)
        return EXIT_AMBIGUOUS
    except CollectError as e:
        _say(f"reports.build: {e}", sys.stderr)
        return EXIT_NOTHING_TO_REPORT
    except ReportBuildError as e:
        _say("".join(traceback.format_exception(e)).rstrip("\n"), sys.stderr)
        _say(f"reports.build: failed: {e}", sys.stderr)
        return EXIT_BUILD_FAILED
    for c in result.claims:
        _say(f"claim {c.number}: {c.verdict:<12} {c.statement}")
    _say(f"HTML:     {result.html}")
    _say(f"Markdown: {result.markdown}")
    if result.logged:
        _say(f"logged as artifacts '{ARTIFACT_PATH}/' of run {result.sweep_id}")
    elif result.sweep_id is None:
        _say("not logged: the runs belong to no sweep (no parent run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
