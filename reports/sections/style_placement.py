"""The section on where the model places held-out takes on the style axes (issue 23 item 4), and on
requests in physical units met through the calibration (item 3).

Reads the runs' metrics ``heldout_style_spearman[/<measure>][/<kind>]`` and ``heldout_style_not_placeable``
and their artifact ``style_estimates.json`` (:mod:`experiments.heldout_styles`): a table per
structure, and a figure of theta_hat against the measured value per structure, takes that are
not placeable drawn apart on the axis's edge (never as a value).  Where the runs have them, also
the style-path walks (``style_path.json``: requested against measured along the walk) and, for a
two-dimensional grid with BVH artifacts, stick figures over the theta plane
(:mod:`reports.style_figures`).
"""
from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from reports.collect import metric  # noqa: E402
from reports.document import Figure, Paragraph, Section  # noqa: E402
from reports.figure_style import STYLE, empty_figure, palette, panel_grid, png  # noqa: E402
from reports.style_figures import style_path_figure, theta_plane_figure  # noqa: E402
from reports.tables import has_values, summary_table  # noqa: E402
from reports.units import measure_display  # noqa: E402

ARTIFACT = "style_estimates.json"
STYLE_PATH_ARTIFACT = "style_path.json"


def placement_rows(builder) -> list[dict]:
    """Every usable run's per-take rows of ``style_estimates.json``, each with its run's ``label`` and ``run_id``;
    one synthesis method's runs (``builder.one``): the placement depends on the fit alone, so a sweep over
    methods would draw each fit's takes once per method and count its runs twice."""
    rows = []
    runs = builder.one[builder.one["ok"]]
    if metric("heldout_style_not_placeable") not in runs:
        return rows
    # only the runs that recorded placements: an older run's missing artifact is no error
    recorded = runs[pd.to_numeric(runs[metric("heldout_style_not_placeable")], errors="coerce").notna()]
    for _, run in recorded.iterrows():
        path = builder.data.artifact(run["run_id"], ARTIFACT)
        if path is None or not path.is_file():
            continue
        for row in json.loads(path.read_text())["takes"]:
            rows.append({**row, "label": run["label"], "run_id": run["run_id"]})
    return rows


def placement_figure(rows: list[dict]) -> bytes:
    """theta_hat against the measured value, one panel per structure and style dimension; the
    takes that are not placeable as crosses on the panel's lower edge."""
    if not rows:
        return empty_figure("no usable run recorded style estimates of held-out takes (style_estimates.json)")
    labels = list(dict.fromkeys(r["label"] for r in rows))
    dims = list(dict.fromkeys(r["dimension"] for r in rows))
    colors = palette(labels)
    panels = [(lab, dim) for lab in labels for dim in dims]
    with plt.rc_context(STYLE):
        fig, axes = panel_grid(len(panels), ncols=4, size=(3.4, 2.9))
        for ax, (lab, dim) in zip(axes, panels):
            mine = [r for r in rows if r["label"] == lab and r["dimension"] == dim]
            scale, unit = measure_display(dim)
            placed = [r for r in mine if r["placeable"] and r["measured"] is not None]
            lost = [r for r in mine if not r["placeable"] and r["measured"] is not None]
            x = np.array([r["measured"] for r in placed], dtype=float) * scale
            y = np.array([r["theta_hat"] for r in placed], dtype=float)
            ax.scatter(x, y, s=14, color=colors[lab], alpha=0.7, label="placed")
            if lost:
                bottom = min([*y.tolist(), 0.0]) - 0.1
                ax.scatter(np.array([r["measured"] for r in lost], dtype=float) * scale, np.full(len(lost), bottom),
                           marker="x", s=22, color="0.35", label="not placeable")
            n_runs = len({r["run_id"] for r in mine})
            ax.set_title(f"{lab}: {n_runs} runs, {len(lost)} not placeable", fontsize=10)
            ax.set_xlabel(f"measured {dim.replace('_', ' ')}" + (f" ({unit})" if unit else ""))
            ax.set_ylabel("theta_hat")
        handles, names = axes[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="lower center", ncol=len(names), frameon=False)
        fig.tight_layout(rect=(0, 0.07, 1, 1))
        return png(fig)


def style_placement_section(builder) -> Section:
    """Spearman of theta_hat with the held-out takes' measured style per structure, and the figure."""
    runs = builder.runs
    s = Section("style-placement", "Where held-out takes sit on the style axes")
    if not has_values(runs, metric("heldout_style_not_placeable")):
        s.add(Paragraph("No run recorded style placements of held-out takes (heldout_style_not_placeable absent): "
                        "the runs have no held-out takes or predate the record."))
        return s
    s.add(Paragraph("Each held-out take placed by StyleHMM.estimate_style, against its measured style value: "
                    "Spearman's rank correlation over the placeable takes, per style dimension (the plain "
                    "column is the lowest over the dimensions). A take is not placeable when its log-likelihood "
                    "varies by less than 1.92 nats (chi2(1, .95)/2) along that axis over the whole search box, "
                    "as when a state whose style slope is zero absorbs it; it is counted, not ranked."))
    from experiments.data import HELDOUT_KINDS
    from experiments.heldout_styles import spearman_parts

    parts = [spearman_parts(c, metric("heldout_style_spearman")) for c in runs.columns]
    dims = sorted({p[0] for p in parts if p and p[0]})
    kinds = [k for k in HELDOUT_KINDS if any(p and p[1] == k for p in parts)]
    cols = [("Spearman (lowest dimension)", metric("heldout_style_spearman"))]
    cols += [(f"Spearman {d}", metric(f"heldout_style_spearman/{d}")) for d in dims]
    # the same over each kind of held-out take (another take of a training style, or a style that never trained)
    cols += [(f"Spearman {k}", metric(f"heldout_style_spearman/{k}")) for k in kinds]
    if len(dims) > 1:
        cols += [(f"Spearman {d} {k}", metric(f"heldout_style_spearman/{d}/{k}")) for k in kinds for d in dims]
    cols.append(("takes not placeable", metric("heldout_style_not_placeable")))
    s.add(summary_table(runs, "style-placement-table", "Held-out takes' estimated style against measured", cols))
    if has_values(runs, metric("calibrated_style_error")):
        s.add(Paragraph("Requests in the measure's unit (synthesis.targets): the worst miss over the requests as a "
                        "fraction of the training takes' measured range, with theta from the calibration fitted on "
                        "the synthesised grid (calibrated) beside theta read off the training takes' straight line "
                        "(raw theta control)."))
        s.add(summary_table(runs, "calibrated-requests-table", "Requests in physical units: calibrated against raw "
                            "theta control", [("calibrated: worst miss", metric("calibrated_style_error")),
                                              ("raw theta: worst miss", metric("uncalibrated_style_error")),
                                              ("requests out of reach", metric("calibrated_unreachable"))]
                            + [(h, metric(c)) for h, c in (("theta ramp: worst cycle miss", "style_path_error"),
                                                           ("calibrated ramp: worst cycle miss",
                                                            "calibrated_style_path_error"))
                               if has_values(runs, metric(c))]))
    s.add(Figure("style-placement", "theta_hat of each held-out take against its measured style, per structure "
                 "and dimension (every usable run's takes; crosses on the lower edge: not placeable)" + builder.one_note,
                 placement_figure(placement_rows(builder)), alt="estimated against measured style"))
    records = style_path_records(builder)
    if records:
        s.add(Figure("style-path", "Style over time (synthesis.style_path): the measured style of each gait cycle "
                     "along one walk whose theta follows the keyframes, against the requested curve (dashed: the "
                     "training takes' straight line at each cycle's theta), per structure and measure, one line "
                     "per run; dotted: the same curve requested in the measure's unit through the calibration",
                     style_path_figure(records), alt="requested against measured style along the walk"))
    plane = theta_plane(builder)
    if plane is not None:
        (lab, run_name), thetas, motions, names = plane
        s.add(Figure("theta-plane", f"Stick figures over the theta plane: the walk synthesised at each theta of the "
                     f"two-dimensional grid ({names[0]}, {names[1]}), three poses of its middle second, side view, "
                     f"right arm in red; run {run_name} ({lab}, lowest seed)",
                     theta_plane_figure(thetas, motions, names), alt="stick figures over the theta plane"))
    return s


def style_path_records(builder) -> list[dict]:
    """Every usable run's ``style_path.json``, each with its run's ``label`` and ``run_id``."""
    records = []
    runs = builder.runs[builder.runs["ok"]]
    if metric("style_path_error") not in runs:
        return records
    walked = runs[pd.to_numeric(runs[metric("style_path_error")], errors="coerce").notna()]
    for _, run in walked.sort_values(["label", "seed", "run_id"]).iterrows():
        path = builder.data.artifact(run["run_id"], STYLE_PATH_ARTIFACT)
        if path is not None and path.is_file():
            records.append({**json.loads(path.read_text()), "label": run["label"], "run_id": run["run_id"]})
    return records


def theta_plane(builder):
    """((label, run name), thetas, motions, dimension names) of the lowest-seed usable run of the first
    structure whose synthesis has a two-dimensional grid of BVH artifacts, or None."""
    runs = builder.runs[builder.runs["ok"]]
    for _, run in runs.sort_values(["label", "seed", "run_id"]).iterrows():
        thetas, motions = builder.synthesised_plane(run["run_id"])
        if motions and len(thetas[0]) == 2:
            names = ("theta 1", "theta 2")
            estimates = builder.data.artifact(run["run_id"], ARTIFACT)
            if estimates is not None and estimates.is_file():
                dims = json.loads(estimates.read_text()).get("dimensions") or []
                names = tuple(dims) if len(dims) == 2 else names
            return (run["label"], run["run_name"]), thetas, motions, names
    return None
