"""The sections on the synthesised motion: foot skate, interpolation accuracy (with plausibility), penetration."""
from __future__ import annotations

import pandas as pd

from reports import run_figures
from reports.collect import metric, param, thetas_of
from reports.document import Figure, Heading, Paragraph, Section, Table, est, text
from reports.stats import METHODS, kind_of, seed_estimate
from reports.tables import (figure_or_reason, has_values, numeric_column, run_groups, several_methods,
                            single_value, summary_table)
from reports.units import measure_display


def skate_section(builder) -> Section:
    """Foot skate of the synthesised motion per structure and against PCA k, beside the training takes'."""
    s = Section("skate", "Foot skate")
    s.add(Paragraph("Feet in contact (within the configured height of the floor, estimated from the data) that "
                    "still slide: the skating-frame ratio (contact in two consecutive frames and horizontal "
                    "speed above the threshold) and the mean sliding speed in contact, of the motion "
                    "synthesised over the theta grid, beside the same figures for the training motion itself "
                    "(decoded through the same features)."))
    s.add(figure_or_reason(run_figures.skate_omission(builder.one), lambda: Figure(
        "skate", "Foot skate per structure (and against PCA k where the sweep has two or more k), beside the "
        "training takes' own (dashed)" + builder.one_note, run_figures.skate(builder.one), alt="foot skate bars")))
    s.add(summary_table(builder.runs, "skate-table", "Foot skate per structure", [
        ("skate ratio (synthesised)", metric("skate_ratio_synth")),
        ("sliding speed cm/s (synthesised)", metric("slide_speed_cm_s_synth")),
        ("skate ratio (training)", metric("skate_ratio_train"), "all"),
        ("sliding speed cm/s (training)", metric("slide_speed_cm_s_train"), "all")]))
    pca = builder.runs[builder.runs["structure"] == "pca"]
    if not pca.empty:
        s.add(summary_table(pca, "skate-pca-table", "Foot skate against PCA k", [
            ("skate ratio (synthesised)", metric("skate_ratio_synth")),
            ("skate ratio (training)", metric("skate_ratio_train"), "all"),
            ("sliding speed cm/s (synthesised)", metric("slide_speed_cm_s_synth")),
            ("sliding speed cm/s (training)", metric("slide_speed_cm_s_train"), "all"),
            ("max penetration cm", metric("penetration_max_cm")),
            ("max penetration cm (training)", metric("penetration_max_cm_train"), "all")]))
    return s


def interpolation_section(builder) -> Section:
    """The style measure against theta (the paper's test), plausibility, held-out styles, style estimation."""
    runs = builder.runs
    s = Section("interpolation", "Interpolation accuracy")
    measure = single_value(runs, param("metrics.style_measure")) or "style measure"
    scale, unit = measure_display(measure)
    shown = f"{measure} ({unit})" if unit else measure
    s.add(Paragraph(f"The paper's test (Figure 7c): the style measure ({shown}) of motion synthesised at each "
                    "theta of the grid against the linear interpolation of the training values (dashed). Runs "
                    "whose synthesis fails the plausibility checks at some theta (implausible_thetas > 0) are "
                    "flagged and drawn grey: their measure is not scored (claim 4)."))
    s.add(plausibility_table(builder))
    s.add(Figure("style-vs-theta", "Style measure and forward speed against theta per structure, beside the "
                 "linear targets (dashed); grey: runs with implausible synthesis" + builder.one_note,
                 run_figures.style_vs_theta(builder.one, measure, scale, unit), alt="style measure against theta"))
    u = f" ({unit})" if unit else ""
    cols = [(f"mean |error|{u}", "interp_mae_shown"), (f"max |error|{u}", "interp_max_error_shown"),
            ("relative error", metric("interp_relative_error")), ("R²", metric("interp_r2"))]
    if has_values(runs, metric("speed_relative_error")):
        cols.append(("speed: max relative error", metric("speed_relative_error")))
    if has_values(runs, metric("walker_style_mae")):
        cols += [(f"walker: style error vs truth{u}", "walker_style_mae_shown"),
                 ("walker: DTW MPJPE cm vs truth", metric("walker_mpjpe_cm"))]
    scaled = runs.assign(interp_mae_shown=numeric_column(runs, metric("interp_mae")) * scale,
                         interp_max_error_shown=numeric_column(runs, metric("interp_max_error")) * scale,
                         walker_style_mae_shown=numeric_column(runs, metric("walker_style_mae")) * scale)
    s.add(summary_table(scaled, "interp-table", "Interpolation against the linear target", cols))
    for prefix, tprefix, name, sc, un, tid in (
            ("synth_measure/", "synth_target/", measure, scale, unit, "measure-by-theta"),
            ("synth_speed/", "synth_speed_target/", "forward speed", 1.0, "m/s", "speed-by-theta")):
        grid = thetas_of(runs, prefix)
        if not grid:
            continue
        header = ["structure"] + [f"theta = {t:g}" for t, _ in grid]
        rows = []
        targets = dict(thetas_of(runs, tprefix))
        ok = runs[runs["ok"]]
        scaled = ok.assign(**{f"_{i}": pd.to_numeric(ok[c], errors="coerce") * sc for i, (_, c) in enumerate(grid)},
                           **{f"_t{i}": pd.to_numeric(ok[targets[t]], errors="coerce") * sc
                              for i, (t, _) in enumerate(grid) if t in targets})
        if targets:
            rows.append([text("linear target")] + [est(seed_estimate(scaled, f"_t{i}", kind=kind_of(prefix)))
                                                   if t in targets else text("-") for i, (t, _) in enumerate(grid)])
        several = several_methods(scaled)
        for key, g in run_groups(scaled, ["label", "method"] if several else ["label"]):
            rows.append([text(" ".join(key))] + [est(seed_estimate(g, f"_{i}", kind=kind_of(prefix)))
                                                 for i in range(len(grid))])
        s.add(Table(tid, f"{name}{f' ({un})' if un else ''} of the synthesised motion at each theta, all usable "
                    "runs (plausible or not)" + (", per structure and synthesis method" if several else ""),
                    header, rows,
                    METHODS["bootstrap" if kind_of(prefix) != "real" else "t"] + "."))
    s.add(Heading("Held-out styles", "heldout"))
    if has_values(runs, metric("heldout_dtw_mpjpe_cm")):
        s.add(Paragraph("Training without a style, then synthesising at its measured theta: mean per-joint "
                        "position error after dynamic time warping (cm), and the style-measure error."))
        held = runs.assign(heldout_style_error_shown=numeric_column(runs, metric("heldout_style_error")) * scale)
        s.add(summary_table(held, "heldout-dtw-table", "Held-out DTW error", [
            ("DTW MPJPE cm", metric("heldout_dtw_mpjpe_cm")),
            (f"style-measure error{u}", "heldout_style_error_shown")], by=("label", "holdout", "N", "M")))
    else:
        s.add(Paragraph("No run has held-out takes (metric heldout_dtw_mpjpe_cm absent)."))
    s.add(Heading("Style estimation error", "style-estimation"))
    if has_values(runs, metric("heldout_style_estimate_error")):
        s.add(summary_table(runs, "style-estimation-table", "Style estimated from a held-out take "
                             "(|theta_hat - theta|)", [("estimation error", metric("heldout_style_estimate_error"))]))
    else:
        s.add(Paragraph("Not tracked: no run logged heldout_style_estimate_error (the experiment logs it only "
                        "when the model offers style estimation). The closest tracked number is the "
                        "style-measure error of motion synthesised at the held-out style, in the table above."))
    return s


def plausibility_table(builder) -> Table:
    """Per structure: the checks that catch broken motion (issue 10), over the usable fits."""
    runs = builder.runs
    cols = [(h, metric(c)) for h, c in (
        ("runs with implausible synthesis", "_implausible"), ("implausible thetas", "implausible_thetas"),
        ("rotation out of training range (max frame share)", "rotation_out_of_range_max"),
        ("speed: max relative error", "speed_relative_error"),
        ("theta = training: style error (fraction of span)", "reproduce_style_error"),
        ("theta = training: DTW cm", "reproduce_dtw_mpjpe_cm"),
        ("unidentified components", "unidentified_components"))]
    n_bad = numeric_column(runs, metric("implausible_thetas"))
    flagged = runs.assign(**{metric("_implausible"): (n_bad > 0).astype(float).where(n_bad.notna())})
    present = [c for c in cols if c[1] == metric("_implausible") or has_values(runs, c[1])]
    if not has_values(runs, metric("implausible_thetas")):
        return Paragraph("No run carries the plausibility checks (implausible_thetas): these runs predate them.")
    table = summary_table(flagged, "plausibility-table", "Checks that catch broken motion", present)
    split = table.header[1] == "synthesis"          # rows per structure and synthesis method
    flag = table.header.index("runs with implausible synthesis")
    for row in table.rows:     # the flag column is a rate: Wilson over runs, not a mean over seeds
        g = flagged[(flagged["label"] == row[0].text) & flagged["ok"]]
        if split:
            g = g[g["method"] == row[1].text]
        row[flag] = est(seed_estimate(g, metric("_implausible"), kind="rate"))
    return table


def penetration_section(builder) -> Section:
    """Arm-leg capsule penetration of the synthesised motion per structure, beside the training takes'."""
    s = Section("penetration", "Penetration")
    s.add(Paragraph("Limb segments as capsules; depth max(0, r_u + r_v - distance) for arm-leg pairs, of the "
                    "synthesised motion and of the training motion."))
    s.add(figure_or_reason(run_figures.penetration_omission(builder.one), lambda: Figure(
        "penetration", "Penetration per structure, beside the training takes' own (dashed)" + builder.one_note,
        run_figures.penetration(builder.one), alt="penetration bars")))
    s.add(summary_table(builder.runs, "penetration-table", "Penetration per structure", [
        ("max depth cm", metric("penetration_max_cm")), ("mean depth cm", metric("penetration_mean_cm")),
        ("frames penetrating", metric("penetration_ratio")),
        ("max depth cm (training)", metric("penetration_max_cm_train"), "all"),
        ("frames penetrating (training)", metric("penetration_ratio_train"), "all")]))
    return s
