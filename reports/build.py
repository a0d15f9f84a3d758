"""``python -m reports.build``: the ablation report of a sweep, as HTML + Markdown, logged to MLflow.

    python -m reports.build                                   # newest sweep in ./mlflow.db
    python -m reports.build --tracking-uri sqlite:////abs/mlflow.db --sweep-id <parent run id>
    python -m reports.build --experiment sdtg --out outputs/report

Reads the sweep's runs (:mod:`reports.collect`), checks the paper's claims
(:mod:`reports.claims`), draws the figures (:mod:`reports.figures`) and writes
``<out>/report.html`` (self-contained: images embedded) and ``<out>/report.md`` (figures
under ``<out>/figures/``).  Both, with the figures, are then logged as artifacts of the
sweep's parent run under ``report/`` (unless ``--no-log``).

The same runs give the same files, apart from the one "Generated ..." line; set
``SOURCE_DATE_EPOCH`` to fix that line too.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
#: Artifact folder of the parent run the report is logged under.
ARTIFACT_PATH = "report"
EXIT_NOTHING_TO_REPORT = 2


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


def build(tracking_uri: str, experiment: str = "sdtg", sweep_id: str | None = None, out=None,
          log: bool = True, precision_checks=None) -> BuildResult:
    """Build the report of one sweep (see the module docstring).

    Parameters
    ----------
    tracking_uri, experiment, sweep_id
        As :func:`reports.collect.collect`.
    out : path, optional
        Output folder; default ``<project root>/outputs/report-<sweep id>``.
    log : bool
        Log the report as artifacts of the sweep's parent run.
    precision_checks : list, optional
        Claim 5's comparisons, if already computed (default: computed here).

    Returns
    -------
    BuildResult
    """
    from reports import html, markdown
    from reports.collect import collect
    from reports.content import build_report

    with collect(tracking_uri, experiment, sweep_id) as data:
        report, claims = build_report(data, timestamp_line(), precision_checks)
        name = data.sweep_id or f"experiment-{data.experiment_id}"
        folder = Path(out) if out is not None else PROJECT_ROOT / "outputs" / f"report-{name}"
        html_path = html.write(report, folder / "report.html")
        md_path = markdown.write(report, folder / "report.md")
        logged = False
        if log and data.sweep_id is not None:
            from mlflow.tracking import MlflowClient

            client = MlflowClient(tracking_uri=tracking_uri)
            client.log_artifact(data.sweep_id, str(html_path), ARTIFACT_PATH)
            client.log_artifact(data.sweep_id, str(md_path), ARTIFACT_PATH)
            client.log_artifacts(data.sweep_id, str(folder / markdown.FIGURE_DIR),
                                 f"{ARTIFACT_PATH}/{markdown.FIGURE_DIR}")
            logged = True
        return BuildResult(html_path, md_path, folder / markdown.FIGURE_DIR, data.sweep_id, claims, logged)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m reports.build", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else sqlite:///<project root>/mlflow.db)")
    p.add_argument("--experiment", default="sdtg", help="experiment name or id (default: sdtg)")
    p.add_argument("--sweep-id", default=None,
                   help="run id of the sweep's parent run (default: the newest sweep of the experiment)")
    p.add_argument("--out", default=None, help="output folder (default: outputs/report-<sweep id>)")
    p.add_argument("--no-log", action="store_true", help="do not log the report to the sweep's parent run")
    return p.parse_args(argv)


def main(argv=None) -> int:
    from reports.collect import CollectError

    args = parse_args(argv)
    uri = args.tracking_uri or default_tracking_uri()
    try:
        result = build(uri, args.experiment, args.sweep_id, args.out, log=not args.no_log)
    except CollectError as e:
        print(f"reports.build: {e}", file=sys.stderr)
        return EXIT_NOTHING_TO_REPORT
    for c in result.claims:
        print(f"claim {c.number}: {c.verdict:<12} {c.statement}")
    print(f"HTML:     {result.html}")
    print(f"Markdown: {result.markdown}")
    if result.logged:
        print(f"logged as artifacts '{ARTIFACT_PATH}/' of sweep parent run {result.sweep_id}")
    elif result.sweep_id is None:
        print("not logged: the runs belong to no sweep (no parent run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
