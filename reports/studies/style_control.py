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
#: The readings' placement blocks (views style_reading, style_reading_2d): the Spearman per dimension, no kinds.
READING_1D = ("Spearman held-out", "not placeable", "label alone")
READING_2D = ("Spearman hand_height_right", "Spearman speed", "not placeable")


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


#: The per-take block: the dimension whose residuals it shows.
TAKES_DIMENSION = "hand_height_right"


def takes_block(data, dimension: str = TAKES_DIMENSION) -> str:
    """Per held-out take, its theta_hat - theta on ``dimension`` and its spread distance, over seeds.

    Reads each finished run's ``style_estimates.json`` (runs placed by the between-take estimate reading the
    measures' directions, ``metrics.between_takes_directions=measures``); one column pair per structure and
    reading (``metrics.between_takes_reading``), median (lowest to highest) over the runs.  The spread distance
    (:func:`sdtg.model.between_takes.spread_distance`) is about 1 for a take that strays from the model's line
    as the training takes do.  "-" where a run does not place the take (not placeable) or predates the record.
    """
    import json

    import numpy as np
    import pandas as pd

    from experiments.data_label import short_take_names
    from experiments.style_table import _range

    df = data.runs[data.runs["status"] == "FINISHED"] if "status" in data.runs else data.runs
    directions = df.get("params.metrics.between_takes_directions", pd.Series("all", index=df.index))
    df = df[directions.fillna("all") == "measures"]
    records = []
    for _, run in df.iterrows():
        path = data.artifact(run["run_id"], "style_estimates.json")
        if path is None:
            continue
        reading = run.get("params.metrics.between_takes_reading")
        group = f"{run['params.structure.name']} {reading if isinstance(reading, str) else 'linear'}"
        for row in json.loads(path.read_text())["takes"]:
            if row["dimension"] != dimension:
                continue
            hat, distance = row.get("theta_hat"), row.get("spread_distance")
            records.append({"take": row["take"], "theta": row["theta"], "group": group,
                            "residual": np.nan if hat is None else hat - row["theta"],
                            "distance": np.nan if distance is None else distance})
    if not records:
        return "(no run placed by the measures' directions with per-take records)"
    frame = pd.DataFrame(records)
    groups = sorted(frame["group"].unique())
    lines = ["| take | θ (measured) | " + " | ".join(f"θ̂ − θ {g} | spread distance {g}" for g in groups) + " |",
             "|" + "---|" * (2 + 2 * len(groups))]
    takes = frame.groupby("take")["theta"].median().sort_values()
    short = short_take_names(list(takes.index))
    for take, theta in takes.items():
        cells = []
        for g in groups:
            part = frame[(frame["take"] == take) & (frame["group"] == g)]
            cells += [_range(part["residual"].to_numpy(float)), _range(part["distance"].to_numpy(float))]
        lines.append(f"| {short[take]} | {theta:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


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


def _with_reading(data, synthesised: bool = False):
    """``data`` with only the runs that record ``metrics.between_takes_reading`` (made since the readings were
    a setting: each records its held-out takes' spread distances, and its calibration answers a request beyond
    its reach where the fit first reaches its end level), and among them the placement-only sweeps' runs
    (``synthesis.targets=null``) or, with ``synthesised``, the runs that met requests.  A CollectError
    without any, so that a store of other runs leaves these views' docs blocks as they are."""
    from types import SimpleNamespace

    from reports.collect import CollectError

    column = "params.metrics.between_takes_reading"
    runs = data.runs[data.runs[column].notna()] if column in data.runs else data.runs.iloc[:0]
    requested = (runs["metrics.calibrated_style_error"].notna() if "metrics.calibrated_style_error" in runs
                 else runs["run_id"].isna())
    runs = runs[requested] if synthesised else runs[~requested]
    if runs.empty:
        raise CollectError("no tracked run of the preset records metrics.between_takes_reading "
                           f"{'and met requests' if synthesised else 'in a placement-only sweep'} (the runs of "
                           "docs/style_control.md's section on hand height)")
    return SimpleNamespace(runs=runs, artifact=data.artifact)


def reading_tables(data) -> list:
    """View ``style_reading`` (P = 1): placement per reading of the measures, and each held-out take's residual."""
    data = _with_reading(data)
    return [StudyText("placement", "Placement by the measures' linear or curvature-aware reading (P = 1)",
                      _block(data, READING_1D)),
            StudyText("takes", "Each held-out take's hand-height residual and spread distance (P = 1)", takes_block(data))]


def synthesis_tables(data) -> list:
    """View ``style_synthesis`` (P = 1): requests and their diagnosis, by the runs that record a reading."""
    data = _with_reading(data, synthesised=True)
    return [StudyText("requests", "Requests in physical units and the ramps, keypose and mlpg (P = 1)",
                      _block(data, REQUESTS_1D, requests=True)),
            StudyText("diagnosis", "Why requests and ramp cycles miss, keypose and mlpg (P = 1)",
                      _block(data, DIAGNOSIS, requests=True))]


def reading_tables_2d(data) -> list:
    """View ``style_reading_2d`` (P = 2): as :func:`reading_tables`."""
    data = _with_reading(data)
    return [StudyText("placement", "Placement by the measures' linear or curvature-aware reading (P = 2)",
                      _block(data, READING_2D)),
            StudyText("takes", "Each held-out take's hand-height residual and spread distance (P = 2)", takes_block(data))]
