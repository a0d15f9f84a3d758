"""The motion over a long look, under claim 3: each structure's root path over ten cycles against its
training takes, and its ankle heights against theirs (issue 21 item 5).

A claim-3 reader compares structures by skate and penetration; these are the pictures behind the
gait checks that exclude a run from the claim (it glides, stomps, sinks or curves,
:func:`sdtg.metrics.plausibility.gait_checks`).  They are each run's own artifacts,
``root_top_view.png`` and ``ankle_heights.png`` (:mod:`experiments.plots`), of one usable run per
structure of the judged synthesis method (the lowest seed), captioned with the gait figures it
logged.
"""
from __future__ import annotations

import math

from reports.collect import metric
from reports.document import Figure, Heading, Paragraph
from reports.tables import run_groups

#: The artifacts shown, as (artifact, figure id suffix, what it shows).
ARTIFACTS = (("root_top_view.png", "top-view", "root path on the floor over ten cycles (top view, m), the synthesis "
              "at the grid's ends and middle (solid) against the training takes (dashed), every path set off "
              "from the origin along +Z; the legend gives net speed and heading change per 10 m"),
             ("ankle_heights.png", "ankles", "each ankle's height above the training takes' floor over the first "
              "4 s, the takes then the synthesis; contacts shaded, the dotted line 1 cm below the floor"))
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


def long_look_blocks(claim, builder) -> list:
    """Heading, a note, and per structure of the judged method the run's two long-look figures."""
    method = claim.comparison.judged if claim.comparison is not None else builder.judged
    runs = builder.runs[builder.runs["ok"]]
    if "method" in runs:
        runs = runs[runs["method"] == method]
    blocks = [Heading(f"Claim {claim.number}: the motion over a long look", f"claim-{claim.number}-long-look"),
              Paragraph(f"One usable {method} run per structure (the lowest seed): what the gait checks see "
                        "(sdtg.metrics.plausibility.gait_checks; a run that glides, stomps, sinks or curves at some "
                        "theta is left out of claims 3 and 4 and counted). The figures are each run's own "
                        "artifacts, captioned with the mean over the theta grid of the gait figures it logged "
                        "(docs/gait.md).")]
    shown = 0
    for (lab,), g in run_groups(runs, ["label"]):
        row = g.sort_values(["seed", "run_id"]).iloc[0]
        for artifact, suffix, what in ARTIFACTS:
            path = builder.data.artifact(row["run_id"], artifact)
            if path is None or not path.is_file():
                continue
            blocks.append(Figure(f"claim-{claim.number}-{suffix}-{_slug(lab)}",
                                 f"{lab} (run {row['run_name']}, {method}): {what}. {_quoted(row)}.",
                                 path.read_bytes(), alt=f"{lab}: {suffix}"))
            shown += 1
    if not shown:
        blocks.append(Paragraph("Figures omitted: no usable run has the artifacts root_top_view.png and "
                                "ankle_heights.png (runs logged before issue 21's figures, or artifacts.plots=false).",
                                css="omitted"))
    return blocks


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in str(label)).strip("-").lower() or "run"


__all__ = ["ARTIFACTS", "long_look_blocks"]
