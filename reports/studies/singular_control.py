"""Claim 1's control: is a full covariance singular for lack of data, or for its features?

Reads the runs of ``experiment=singular_control`` (conf/experiment/singular_control.yaml: full
covariances along a training-size axis -- takes x states x mixture components, so frames per
component run from below D to far above it -- on the encoded features as they are, without their
near-constant dimensions, and without their dependent ones) and writes one Markdown table row per
configuration: the outcome, which test failed (the rank test or the unit-dependent condition
bound, :mod:`sdtg.structure.diagnostics`), the block's rank deficiency and condition numbers, and
whether the failure is singular for lack of data.

    python -m reports.studies --study singular_control --tracking-uri sqlite:////abs/studies.db
    python -m reports.studies --docs --tracking-uri sqlite:////abs/studies.db   # docs/singular_control.md's block
"""
from __future__ import annotations


import numpy as np
import pandas as pd

from reports.collect import collect, metric, param
from reports.control import encodings
from reports.stats import format_number
from reports.studies.tables import StudyText


def control_frame(runs: pd.DataFrame) -> pd.DataFrame:
    def num(name):
        return pd.to_numeric(runs[metric(name)], errors="coerce") if metric(name) in runs else np.nan

    df = pd.DataFrame({
        "encoding": encodings(runs), "takes": num("n_train_takes") if metric("n_train_takes") in runs
        else pd.to_numeric(runs.get(param("data.n_train")), errors="coerce"),
        "N": runs["N"], "M": runs["M"], "frames": num("n_train_frames"), "D": num("n_features"),
        "outcome": runs["outcome"], "rank_deficiency": num("rank_deficiency"),
        "condition": num("condition_number"), "corr_condition": num("correlation_condition_number"),
        "by_rank": num("singular_by_rank"), "by_condition": num("singular_by_condition"),
        "lack_of_data": num("singular_for_lack_of_data"), "effective": num("failure_effective_frames"),
        "iteration": num("failure_iteration"),
    })
    df["per_component"] = df["frames"] / (df["N"] * df["M"])
    return df.sort_values(["encoding", "per_component", "takes"]).reset_index(drop=True)


def control_table(df: pd.DataFrame) -> list[str]:
    lines = ["| encoding | takes | N x M | frames | D | frames per component | outcome | test failed | "
             "rank deficiency | condition number | correlations' condition number | effective frames of the "
             "failing component | singular for lack of data |",
             "|---|---:|---|---:|---:|---:|---|---|---:|---:|---:|---:|---|"]
    for _, r in df.iterrows():
        test = "-" if r["outcome"] != "singular" else ("rank" if r["by_rank"] == 1 else
                                                        "condition" if r["by_condition"] == 1 else "indefinite")
        lack = "-" if not np.isfinite(r["lack_of_data"]) else ("yes" if r["lack_of_data"] == 1 else "no")
        lines.append(f"| {r['encoding']} | {format_number(r['takes'])} | {int(r['N'])} x {int(r['M'])} | "
                     f"{format_number(r['frames'])} | {format_number(r['D'])} | "
                     f"{format_number(r['per_component'], 3)} | {r['outcome']} | {test} | "
                     f"{format_number(r['rank_deficiency'])} | {format_number(r['condition'], 3)} | "
                     f"{format_number(r['corr_condition'], 3)} | {format_number(r['effective'], 3)} | {lack} |")
    return lines


def markdown_of(data) -> str:
    """The control table from the study's collected runs (a :class:`reports.collect.SweepData`)."""
    df = control_frame(data.runs)
    head = (f"Runs: {len(df)} in experiment `{data.experiment_name}`"
            + (f", sweep `{data.sweep_id}`" if data.sweep_id else "") + ".")
    return "\n".join([head, "", *control_table(df)]) + "\n"


def tables(data) -> list:
    """The study's view for :mod:`reports.studies` (``python -m reports.studies --study
    singular_control``; docs block ``<!-- study:singular_control/control -->``)."""
    return [StudyText("control", "Claim 1's control: full covariances along a training-size axis, the rank test "
                                 "and the condition bound apart", markdown_of(data))]


def build(tracking_uri: str, experiment: str = "singular_control", sweep_id: str | None = None) -> str:
    """The control table from the runs of MLflow experiment ``experiment`` (the newest sweep, or ``sweep_id``)."""
    with collect(tracking_uri, experiment, sweep_id, history_keys=()) as data:
        return markdown_of(data)
