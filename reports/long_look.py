"""The motion over a long look, under claim 3: each structure's root path over eight or more cycles against its
training takes, and its ankle heights against theirs (issue 21 item 5).

A claim-3 reader compares structures by skate and penetration; these are the pictures behind the
gait checks that exclude a run from the claim (it glides, stomps, sinks or curves,
:func:`sdtg.metrics.plausibility.gait_checks`).  They are each run's own artifacts,
``root_top_view.png`` and ``ankle_heights.png`` (:mod:`experiments.plots`), of one usable run per
structure and synthesis method (the lowest seed), captioned with the gait figures it
logged.

Before them, a table with a row per synthesis method and structure over every usable run: each gait figure
(:data:`sdtg.metrics.gait_reference.GAIT_KEYS`, the run's mean over its theta grid) as the mean
over seeds with its interval, the share of (run, theta) that meets issue 21's targets
(:data:`sdtg.metrics.gait_reference.GAIT_TARGETS`), and how many thetas the gait and pose
checks flagged (:func:`long_look_table`).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from reports.collect import metric
from reports.document import Cell, Figure, Heading, Paragraph, Table, est, text
from reports.stats import seed_estimate
from reports.tables import INTERVAL_NOTE, numeric_column, run_groups
from sdtg.metrics.gait_reference import GAIT_TARGETS

#: The artifacts shown, as (artifact, figure id suffix, what it shows).
ARTIFACTS = (("root_top_view.png", "top-view", "root path on the floor over the run's long synthesis (top view, m; at least "
              "eight cycles, the figure's title gives the count), the synthesis at each theta drawn (solid) against the "
              "training takes (dashed), every path set off "
              "from the origin along +Z; the legend gives net speed and heading change per 10 m"),
             ("ankle_heights.png", "ankles", "each ankle's height above the training takes' floor over the first "
              "4 s, the takes then the synthesis; contacts shaded, the dotted line 1 cm below the floor"))
#: Columns of the long-look table: (header, gait figure), in sdtg.metrics.gait_reference.GAIT_KEYS' order.
COLUMNS = (("heading change deg/10 m", "heading_change_deg_per_10m"),
           ("straightness", "straightness"),
           ("net speed rel. error", "net_speed_relative_error"),
           ("ankle accel peak / takes'", "ankle_accel_peak_ratio"),
           ("ankle accel p95 / takes'", "ankle_accel_p95_ratio"),
           ("ankle jerk p95 / takes'", "ankle_jerk_p95_ratio"),
           ("frames 1 cm under the floor", "floor_penetration_share"),
           ("deepest cm", "floor_penetration_depth_cm"),
           ("swing clearance / takes'", "swing_clearance_ratio"),
           ("cadence steps/s", "cadence_steps_per_s"),
           ("steps", "steps"),
           ("lateral crossing share", "lateral_crossing_share"))
#: The takes' own figures shown in the table's last row: (gait figure, its ``_train`` metric).
TRAINING = {"heading_change_deg_per_10m": "heading_change_deg_per_10m_train", "straightness": "straightness_train",
            "floor_penetration_share": "floor_penetration_share_train",
            "floor_penetration_depth_cm": "floor_penetration_depth_cm_train",
            "cadence_steps_per_s": "cadence_steps_per_s_train", "lateral_crossing_share": "lateral_crossing_share_train"}
#: Gait figures quoted in each caption: (metric, how it reads).
QUOTED = (("heading_change_deg_per_10m", "heading change {:.1f} deg/10 m"),
          ("ankle_accel_peak_ratio", "peak ankle acceleration {:.2f}x the takes'"),
          ("floor_penetration_share", "{:.0%} of frames 1 cm under the floor"),
          ("swing_clearance_ratio", "swing clearance {:.2f}x"),
          ("steps", "steps {:.0f}"),
          ("implausible_thetas", "{:.0f} thetas implausible"))


def _quoted(row) -> str:
    parts = []
    for col, fmt in QUOTED:
        v = row.get(metric(col))
        try:
            v = float(v)
        except (TypeError, ValueError):
            continue
        if math.isfinite(v):
            parts.append(fmt.format(v))
    return "; ".join(parts) if parts else "no gait figures logged (the run predates them)"


def theta_targets_met(runs: pd.DataFrame) -> tuple[int, int]:
    """(met, judged): over every (run, theta) of ``runs`` with gait figures logged per theta
    (``<name>/<theta>``), how many meet every target of :data:`GAIT_TARGETS` they carry, of how many.

    A figure the run could not measure (NaN, e.g. a refused ratio) neither meets nor fails its target."""
    met = judged = 0
    thetas = sorted({c.split("/", 1)[1] for c in runs.columns if c.startswith(metric("steps/"))})
    for t in thetas:
        ok = pd.Series(True, index=runs.index)
        seen = pd.Series(False, index=runs.index)
        for key, (op, bound) in GAIT_TARGETS.items():
            v = numeric_column(runs, metric(f"{key}/{t}"))
            good = (v <= bound) if op == "<=" else (v >= bound)
            ok &= good | v.isna()
            seen |= v.notna()
        met += int((ok & seen).sum())
        judged += int(seen.sum())
    return met, judged


def long_look_table(runs: pd.DataFrame, number: int = 3) -> Table | None:
    """Per synthesis method and structure (usable runs), each gait figure of :data:`COLUMNS` as the
    mean over seeds [interval] of the runs' means over their theta grid, the share of (run, theta)
    meeting every target of :data:`GAIT_TARGETS`, and the thetas flagged implausible; the takes' own
    figures in a last row.  None when no usable run logged a gait figure."""
    runs = runs[runs["ok"] & ~runs["crashed"]] if "crashed" in runs else runs[runs["ok"]]
    cols = [(h, k) for h, k in COLUMNS if numeric_column(runs, metric(k)).notna().any()]
    if runs.empty or not cols:
        return None
    header = ["synthesis", "structure", "runs"] + [h for h, _ in cols] + ["(run, theta) meeting every target",
                                                                            "thetas implausible"]
    rows = []
    for (method, lab), g in run_groups(runs, ["method", "label"]):
        row = [text(method), text(lab), Cell(str(len(g)), float(len(g)))]
        row += [est(seed_estimate(g, metric(k)), 3) for _, k in cols]
        met, judged = theta_targets_met(g)
        row.append(Cell(f"{met} of {judged}" + (f" ({met / judged:.0%})" if judged else ""),
                        met / judged if judged else None))
        flagged = numeric_column(g, metric("implausible_thetas"))
        checked = g[flagged.notna()]
        per_theta = [c for c in checked.columns if c.startswith(metric("steps/"))]
        n_thetas = int(checked[per_theta].notna().to_numpy().sum()) if per_theta else 0
        row.append(Cell(f"{int(flagged.sum())} of {n_thetas}" if len(checked) else "-",
                        float(flagged.sum()) if len(checked) else None))
        rows.append(row)
    takes = [est(seed_estimate(runs, metric(TRAINING[k])), 3) if k in TRAINING and metric(TRAINING[k]) in runs
             else text("-") for _, k in cols]
    rows.append([text("the training takes"), text(""), Cell(str(len(runs)), float(len(runs)))] + takes
                + [text("-"), text("-")])
    targets = ", ".join(f"{k} {op} {b:g}" for k, (op, b) in GAIT_TARGETS.items())
    note = ("Each run's figure is its mean over the theta grid (sdtg.metrics.gait_reference, docs/gait.md); "
            "mean over seeds of per-seed means [interval] over the usable runs. Ratios are the synthesis over "
            "the training takes' own figure; a ratio to a figure of ~0 is refused (blank; the run's tag "
            f"refused_ratios says why). Issue 21's targets, per (run, theta): {targets}; a figure not measured "
            "neither meets nor fails its target. Thetas implausible: the pose and gait checks "
            "(sdtg.metrics.plausibility) that exclude a run from claims 3 and 4. The last row: the training takes "
            "against their own floor and path (means over runs). " + INTERVAL_NOTE)
    return Table(f"claim-{number}-long-look-table", "Gait over a long look, per synthesis method and structure",
                 header, rows, note)


def long_look_blocks(claim, builder) -> list:
    """Heading, a note, :func:`long_look_table` over every usable run, and per synthesis method and
    structure one run's two long-look figures (:data:`ARTIFACTS`), the judged method first."""
    runs = builder.runs[builder.runs["ok"] & ~builder.runs["crashed"]]
    judged = claim.comparison.judged if claim.comparison is not None else builder.judged
    blocks = [Heading(f"Claim {claim.number}: the motion over a long look", f"claim-{claim.number}-long-look"),
              Paragraph("What the gait checks see (sdtg.metrics.plausibility.gait_checks; a run that glides, stomps, "
                        "sinks or curves at some theta is left out of claims 3 and 4 and counted): the gait figures "
                        "every usable run logged, then one run per synthesis method and structure (the lowest "
                        f"seed; {judged}, the judged synthesis, first). The figures are each run's own artifacts, "
                        "captioned with the mean over the theta grid of the gait figures it logged (docs/gait.md).")]
    table = long_look_table(runs, claim.number)
    blocks.append(table if table is not None else
                  Paragraph("Table omitted: no usable run logged the gait figures (runs logged before issue 21).",
                            css="omitted"))
    order = sorted(run_groups(runs, ["method", "label"]), key=lambda kg: kg[0][0] != judged)   # stable otherwise
    shown = 0
    for (method, lab), g in order:
        row = g.sort_values(["seed", "run_id"]).iloc[0]
        for artifact, suffix, what in ARTIFACTS:
            path = builder.data.artifact(row["run_id"], artifact)
            if path is None or not path.is_file():
                continue
            blocks.append(Figure(f"claim-{claim.number}-{suffix}-{_slug(method)}-{_slug(lab)}",
                                 f"{lab} (run {row['run_name']}, {method}{_takes(row)}): {what}. {_quoted(row)}.",
                                 path.read_bytes(), alt=f"{lab}, {method}: {suffix}"))
            shown += 1
    if not shown:
        blocks.append(Paragraph("Figures omitted: no usable run has the artifacts root_top_view.png and "
                                "ankle_heights.png (runs logged before issue 21's figures, or artifacts.plots=false).",
                                css="omitted"))
    return blocks


def _takes(row) -> str:
    """", trained on A + B" from the run's logged training take names (a sweep over pairs shows which)."""
    names = []
    for i in range(8):
        v = row.get(f"params.data.train.{i}.name")
        if not isinstance(v, str) or not v:
            break
        names.append(v)
    return f", trained on {' + '.join(names)}" if names else ""


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in str(label)).strip("-").lower() or "run"


__all__ = ["ARTIFACTS", "COLUMNS", "long_look_blocks", "long_look_table", "theta_targets_met"]
