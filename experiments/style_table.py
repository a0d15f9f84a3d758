"""The style-control tables of docs/style_control.md from tracked runs (``experiment=style_control``, ``_2d``).

    python -m experiments.style_table --tracking-uri sqlite:////tmp/h-style/mlflow.db --experiment style_control

One row per structure and style measure over the finished runs (seeds): Spearman of the held-out
takes' estimated style with their measured value (median, lowest and highest over seeds), the
held-out takes not placeable, and the worst miss of requests in physical units with the calibration
and with raw theta control (fractions of the training range), and the unidentified components.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

#: (column header, metric, how it is summarised over seeds).
COLUMNS = (
    ("Spearman held-out θ̂ vs measured", "heldout_style_spearman", "range"),
    ("not placeable (takes, all seeds)", "heldout_style_not_placeable", "sum"),
    # no estimator: the held-out takes ranked by their style's training take (what the label alone gives)
    ("Spearman by the style label alone", "heldout_style_spearman_by_label", "range"),
    ("calibrated request: worst miss / range", "calibrated_style_error", "range"),
    ("raw θ request: worst miss / range", "uncalibrated_style_error", "range"),
    ("requests out of reach (all seeds)", "calibrated_unreachable", "sum"),
    # synthesis.joint_calibration: the same requests through maps fitted over every dimension at once
    ("joint grid calibration: worst miss / range", "calibrated_style_error_grid", "range"),
    ("out of its reach (all seeds)", "calibrated_unreachable_grid", "sum"),
    ("joint quadric calibration: worst miss / range", "calibrated_style_error_quadratic", "range"),
    ("out of the quadric's reach (all seeds)", "calibrated_unreachable_quadratic", "sum"),
    ("θ ramp over 8 cycles: worst cycle miss / range", "style_path_error", "range"),
    ("calibrated ramp: worst cycle miss / range", "calibrated_style_path_error", "range"),
    # why a request or a ramp cycle misses (experiments.calibrated_requests, experiments.style_path_run)
    ("requests outside the takes' hull (all seeds)", "calibrated_outside_training_hull", "sum"),
    ("grid-calibrated, requests in the hull: worst miss / range", "calibrated_style_error_grid_in_hull", "range"),
    ("grid-calibrated ramp: cycles out of reach (all seeds)", "calibrated_style_path_unreachable_grid", "sum"),
    ("grid-calibrated ramp, cycles in reach: worst miss / range", "calibrated_style_path_error_grid_reachable",
     "range"),
    ("calibration grid covers / range", "calibration_reach", "range"),
    ("calibration turnover / range", "calibration_turnover", "range"),
    ("calibrated ramp: cycles out of reach (all seeds)", "calibrated_style_path_unreachable", "sum"),
    ("calibrated ramp, cycles in reach: worst miss / range", "calibrated_style_path_error_reachable", "range"),
    ("θ ramp against constant-θ walks: worst cycle / range", "style_path_tracking_error", "range"),
    ("calibrated ramp against constant-θ walks: worst cycle / range", "calibrated_style_path_tracking_error",
     "range"),
    ("grid-calibrated ramp: worst cycle miss / range", "calibrated_style_path_error_grid", "range"),
    ("cross-effect / direct effect", "style_cross_effect", "range"),
    ("unidentified components", "unidentified_components", "range"),
    # structure.shrinkage=auto: the covariance prior's strength picked on held-back training frames
    ("prior strength chosen (pseudo-frames)", "shrinkage_chosen", "range"),
)
#: Per-dimension metrics shown as ``<header> <measure>`` columns when a group has several dimensions.
PER_DIMENSION = (("Spearman", "heldout_style_spearman/"), ("Spearman by label", "heldout_style_spearman_by_label/"), ("calibrated miss", "calibrated_style_error/"),
                 ("grid-calibrated miss", "calibrated_style_error_grid/"),
                 ("quadric-calibrated miss", "calibrated_style_error_quadratic/"),
                 ("calibrated ramp miss", "calibrated_style_path_error/"),
                 ("grid-calibrated ramp miss", "calibrated_style_path_error_grid/"),
                 ("calibrated ramp miss in reach", "calibrated_style_path_error_reachable/"),
                 ("grid-calibrated miss in the hull", "calibrated_style_error_grid_in_hull/"),
                 ("calibrated ramp against constant-θ", "calibrated_style_path_tracking_error/"),
                 ("grid covers", "calibration_reach/"), ("turnover", "calibration_turnover/"))
#: The held-out Spearman over each kind of held-out take (experiments.heldout_styles), where a run logged it.
SPEARMAN = "heldout_style_spearman"


def _kind_columns(g: pd.DataFrame) -> list:
    """Columns of the Spearman per held-out kind (``Spearman <kind>``), and per dimension and kind when the
    group has several dimensions (``Spearman <measure> <kind>``), for the kinds the group's runs logged."""
    from experiments.data import HELDOUT_KINDS
    from experiments.heldout_styles import spearman_parts

    parts = {c: spearman_parts(c) for c in g.columns if g[c].notna().any()}
    dims = sorted({p[0] for p in parts.values() if p and p[0]})
    out = []
    for kind in HELDOUT_KINDS:
        if (("", kind) in parts.values()) or any(p == (d, kind) for p in parts.values() for d in dims):
            out.append((f"Spearman {kind}", f"{SPEARMAN}/{kind}", "range"))
            if len(dims) > 1:
                out += [(f"Spearman {d} {kind}", f"{SPEARMAN}/{d}/{kind}", "range") for d in dims]
    return out


def _range(v: np.ndarray) -> str:
    v = v[np.isfinite(v)]
    if not v.size:
        return "-"
    return f"{np.median(v):.2f} ({v.min():.2f} to {v.max():.2f})"


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """Rows per (structure, measure) of the runs (columns ``structure``, ``measure`` and the metric names)."""
    from experiments.heldout_styles import spearman_parts

    rows = []
    # runs with and without the covariance prior (structure.shrinkage) are kept apart where both are tracked
    prior = "shrinkage" in runs and runs["shrinkage"].astype(str).nunique() > 1
    keys = ["structure", "shrinkage", "measure"] if prior else ["structure", "measure"]
    # and runs placed by different estimators (metrics.style_estimator)
    if "estimator" in runs and runs["estimator"].astype(str).nunique() > 1:
        keys.insert(1, "estimator")
    # and runs synthesised by different methods (synthesis.method), spreads (metrics.between_takes_residuals)
    # or readings of the component means (metrics.between_takes_directions)
    for key in ("synthesis", "residuals", "directions", "reading"):
        if key in runs and runs[key].astype(str).nunique() > 1:
            keys.insert(len(keys) - 1, key)
    # and calibrations fitted on grids of different sizes (synthesis.calibration_thetas)
    if "calibration grid" in runs and runs["calibration grid"].astype(str).nunique() > 1:
        keys.insert(len(keys) - 1, "calibration grid")
    for values, g in runs.groupby(keys, sort=True):
        row = dict(zip(keys, values))
        row["runs"] = len(g)
        columns = list(COLUMNS)
        for header, prefix in PER_DIMENSION:
            # a per-dimension name has no further "/" (".../speed/within_style" is the kind's, below)
            dims = [c[len(prefix):] for c in g.columns if c.startswith(prefix) and g[c].notna().any()
                    and "/" not in c[len(prefix):] and (prefix != SPEARMAN + "/" or spearman_parts(c)[0])]
            if len(dims) > 1:
                columns += [(f"{header} {d}", prefix + d, "range") for d in sorted(dims)]
        columns += _kind_columns(g)
        for header, name, how in columns:
            v = pd.to_numeric(g[name], errors="coerce").to_numpy(float) if name in g else np.full(len(g), np.nan)
            row[header] = (_range(v) if how == "range"
                           else (f"{int(np.nansum(v))}" if np.isfinite(v).any() else "-"))
        rows.append(row)
    table = pd.DataFrame(rows).fillna("-")          # a column another group has and this one has not
    # a column no group has a value of says nothing
    return table[[c for c in table.columns if not (table[c] == "-").all()]]


def select_columns(table: pd.DataFrame, words=None) -> pd.DataFrame:
    """The columns whose header contains one of ``words``, besides structure, prior, measure and runs
    (all of them without ``words``)."""
    if not words:
        return table
    return table[[c for c in table.columns if c in ("structure", "estimator", "shrinkage", "calibration grid",
                                                    "synthesis", "residuals", "directions", "reading", "measure", "runs")
                  or any(w in c for w in words)]]


def markdown(table: pd.DataFrame) -> str:
    """GitHub Markdown of a :func:`summarise` table."""
    head = list(table.columns)
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(str(r[c]) for c in head) + " |" for _, r in table.iterrows()]
    return "\n".join(lines)


def tracked_runs(uri: str, experiment) -> pd.DataFrame:
    """The finished runs of an experiment (or of a list of them) with ``structure``, ``shrinkage``, ``measure``
    and their metrics (names without ``metrics.``)."""
    import mlflow

    mlflow.set_tracking_uri(uri)
    names = [experiment] if isinstance(experiment, str) else list(experiment)
    df = mlflow.search_runs(experiment_names=names, filter_string="attributes.status = 'FINISHED'")
    if df.empty:
        return df
    return runs_frame(df)


def _grid_points(value) -> str:
    """``synthesis.calibration_thetas`` as logged (a list's text) -> its number of points and its box, e.g.
    ``25 points, -0.5..1.5`` ("-" for none)."""
    try:
        grid = json.loads(str(value))
    except (TypeError, ValueError):
        return "-"
    if not isinstance(grid, list) or not grid:
        return "-"
    values = np.asarray(grid, dtype=float)
    return f"{len(grid)} points, {values.min():g}..{values.max():g}"


def runs_frame(df: pd.DataFrame) -> pd.DataFrame:
    """``mlflow.search_runs`` rows (job runs; a sweep's parent is dropped) as :func:`summarise` reads them."""
    df = df[df.get("tags.sdtg.role", pd.Series("job", index=df.index)) != "sweep"]
    out = pd.DataFrame({"run_id": df["run_id"], "structure": df["params.structure.name"],
                        "shrinkage": df.get("params.structure.shrinkage", pd.Series("0.0", index=df.index)),
                        "measure": df["params.data.style_measure"],
                        # runs made before metrics.style_estimator existed placed takes by the likelihood
                        "estimator": df.get("params.metrics.style_estimator",
                                            pd.Series("likelihood", index=df.index)).fillna("likelihood"),
                        "calibration grid": df.get("params.synthesis.calibration_thetas",
                                                   pd.Series("", index=df.index)).map(_grid_points),
                        "synthesis": df.get("params.synthesis.method",
                                            pd.Series("keypose", index=df.index)).fillna("keypose"),
                        # runs made before metrics.between_takes_residuals existed took them in sample
                        "residuals": df.get("params.metrics.between_takes_residuals",
                                            pd.Series("in_sample", index=df.index)).fillna("in_sample"),
                        # and before metrics.between_takes_directions, read every dimension
                        "directions": df.get("params.metrics.between_takes_directions",
                                             pd.Series("all", index=df.index)).fillna("all"),
                        # and before metrics.between_takes_reading, read the measures linearly
                        "reading": df.get("params.metrics.between_takes_reading",
                                          pd.Series("linear", index=df.index)).fillna("linear")})
    metrics = df[[c for c in df.columns if c.startswith("metrics.")]]
    return pd.concat([out, metrics.rename(columns=lambda c: c[len("metrics."):])], axis=1)


def placement_rows(runs: pd.DataFrame) -> list[dict]:
    """Every run's per-take rows of ``style_estimates.json``, with ``label`` (structure and measure) and ``run_id``."""
    import mlflow.artifacts

    rows = []
    for _, run in runs.iterrows():
        try:
            path = mlflow.artifacts.download_artifacts(run_id=run["run_id"], artifact_path="style_estimates.json")
        except Exception:  # noqa: BLE001 -- a run without held-out takes has none
            continue
        for row in json.loads(Path(path).read_text())["takes"]:
            rows.append({**row, "label": f"{run['structure']}", "run_id": run["run_id"]})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tracking-uri", required=True)
    p.add_argument("--experiment", nargs="+", default=["style_control"],
                   help="one or more experiments whose runs make the table together")
    p.add_argument("--figure", type=Path, help="also write theta_hat against measured per structure (PNG)")
    p.add_argument("--columns", nargs="+", metavar="WORD",
                   help="only the columns whose header contains one of these words (besides structure, prior, "
                        "measure and runs), e.g. --columns calibrat for the calibrations alone")
    args = p.parse_args(argv)
    runs = tracked_runs(args.tracking_uri, args.experiment)
    if runs.empty:
        from experiments.redact import redact

        print(redact(f"no finished runs in experiment {args.experiment!r} of {args.tracking_uri}"), file=sys.stderr)
        return 1
    table = select_columns(summarise(runs), args.columns)
    print(markdown(table))
    if args.figure is not None:
        from reports.sections.style_placement import placement_figure

        args.figure.write_bytes(placement_figure(placement_rows(runs)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
