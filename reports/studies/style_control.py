"""Style as a physical control (issue 23): the tables of docs/style_control.md as study views.

Reads the runs of ``experiment=style_control`` (P = 1: speed or right-hand height) and
``experiment=style_control_2d`` (P = 2) through :mod:`experiments.style_table`: per structure and
measure, the held-out takes' placement (Spearman of theta_hat with the measured value) and the
requests in physical units (calibrated, raw theta, the ramps).

    python -m reports.studies --study style_control --tracking-uri sqlite:////abs/mlflow.db
    python -m reports.studies --docs --tracking-uri sqlite:////abs/mlflow.db   # docs/style_control.md's blocks
"""
from __future__ import annotations

from reports.studies.tables import StudyText

#: Each block's columns (words of their headers, as ``python -m experiments.style_table --columns``).
PLACEMENT_1D = ("Spearman", "not placeable")
REQUESTS_1D = ("calibrated request", "raw", "requests out of reach", "θ ramp over", "calibrated ramp: worst",
               "unidentified")
PLACEMENT_2D = ("Spearman", "cross", "not placeable")
REQUESTS_2D = ("miss hand", "miss speed", "requests out of reach", "out of its reach", "quadric's reach", "raw",
               "hull", "grid-calibrated ramp")
#: Why a request or a ramp cycle misses: the grid's reach and turnover, ramp cycles beyond it, and the ramp
#: against what constant-theta walks give at each cycle's theta (a lag or a blend would show there).
DIAGNOSIS = ("covers", "turnover", "cycles out of reach", "in reach", "against constant")


#: What makes a fit and its synthesis (requests, calibrations and ramps do not depend on how held-out takes are
#: placed): one run per such configuration and seed in the request blocks.
FIT_PARAMS = ("params.structure.name", "params.data.style_measure", "params.synthesis.method",
              "params.synthesis.calibration_thetas", "params.hmm.seed")
#: Placement settings: they split the placement blocks' rows, not the request blocks'.
PLACEMENT_KEYS = ("estimator", "residuals", "directions", "reading")


def _fits_once(df):
    """The runs that synthesised requests (a placement-only sweep has none), the newest per fit and seed."""
    if "metrics.calibrated_style_error" not in df:
        return df
    df = df[df["metrics.calibrated_style_error"].notna()]
    keys = [k for k in FIT_PARAMS if k in df]
    return df.sort_values("start_time", ascending=False).drop_duplicates(keys) if keys and "start_time" in df else df


def _block(data, words, requests: bool = False) -> str:
    from experiments.style_table import markdown, runs_frame, select_columns, summarise

    df = data.runs[data.runs["status"] == "FINISHED"] if "status" in data.runs else data.runs
    runs = runs_frame(_fits_once(df) if requests else df)
    if requests:
        runs = runs.assign(**{k: "-" for k in PLACEMENT_KEYS if k in runs})
    return markdown(select_columns(summarise(runs), words))


def tables(data) -> list:
    """View ``style_control`` (docs blocks ``<!-- study:style_control/placement -->``, ``.../requests``)."""
    return [StudyText("placement", "Where held-out takes sit on one style axis (P = 1)", _block(data, PLACEMENT_1D)),
            StudyText("requests", "Requests in physical units, raw theta control and the ramps (P = 1)",
                      _block(data, REQUESTS_1D, requests=True)),
            StudyText("diagnosis", "Why requests and ramp cycles miss: reach, turnover, tracking (P = 1)",
                      _block(data, DIAGNOSIS, requests=True))]


def tables_2d(data) -> list:
    """View ``style_control_2d`` (docs blocks ``<!-- study:style_control_2d/placement -->``, ``.../requests``)."""
    return [StudyText("placement", "Placement and cross-effects with two style dimensions (P = 2)",
                      _block(data, PLACEMENT_2D)),
            StudyText("requests", "Requests in physical units with two style dimensions (P = 2)",
                      _block(data, REQUESTS_2D, requests=True)),
            StudyText("diagnosis", "Why requests and ramp cycles miss: reach, turnover, tracking (P = 2)",
                      _block(data, DIAGNOSIS, requests=True))]
