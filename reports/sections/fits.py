"""The sections on the fits themselves: singularity failures, held-out log-likelihood, cost, learning curves."""
from __future__ import annotations

import pandas as pd

from reports import run_figures
from reports.collect import metric, tag
from reports.document import Cell, Figure, Paragraph, Section, Table, est, text
from reports.redaction import redacted_cut
from reports.stats import seed_estimate
from reports.tables import INTERVAL_NOTE, figure_or_reason, run_cell, run_groups, summary_table

#: Characters of a failure reason shown in the reasons table (the full text is the cell's data-value).
DETAIL_LIMIT = 240


def singularity_section(builder) -> Section:
    """Fit failures per structure x N x M (heatmaps), outcome counts with the failure rate, each failed run's reason."""
    runs = builder.one
    s = Section("singularity", "Singularity failures")
    s.add(Paragraph("A fit fails when a covariance block is not positive definite or too ill-conditioned "
                    "('singular'), its log-likelihood turns NaN/inf ('nan') or falls ('non-monotone'). "
                    "Cells: failed / runs over all seeds" + (builder.one_note or ".")))
    s.add(figure_or_reason(run_figures.heatmap_omission(runs), lambda: Figure(
        "singularity-heatmaps", "Fit-failure rate per structure x n_states x n_mix",
        run_figures.singularity_heatmaps(runs), alt="heatmaps of the fit-failure rate")))
    outcomes = sorted(set(runs["outcome"]))
    header = ["structure", "runs"] + outcomes + ["failure rate, Wilson interval over runs"]
    rows = []
    for (lab,), g in run_groups(runs, ["label"]):
        g = g.copy()
        g["failed_f"] = g["failed"].astype(float)
        rows.append([text(lab), Cell(str(len(g)), len(g))]
                    + [Cell(str(int((g["outcome"] == o).sum())), int((g["outcome"] == o).sum())) for o in outcomes]
                    + [est(seed_estimate(g[~g["crashed"]], "failed_f", kind="rate"))])
    s.add(Table("singularity-table", "Outcomes per structure", header, rows, "Failure rate: " + INTERVAL_NOTE))
    failed = runs[runs["failed"] | runs["crashed"]]
    rows = []
    for _, r in failed.iterrows():
        detail = redacted_cut(r["detail"], DETAIL_LIMIT)       # redacted first: a cut must not split a secret
        rows.append([run_cell(r, "run_name"), run_cell(r, tag("sdtg.outcome")),
                     run_cell(r, metric("failure_iteration")), run_cell(r, metric("min_eigenvalue")),
                     run_cell(r, metric("condition_number")), Cell(detail, r["detail"])])
    s.add(Table("failure-reasons", "Failed runs and their reasons",
                ["run", "outcome", "EM iteration", "min eigenvalue", "condition number", "reason"],
                rows or [[text("-")] * 6]))
    return s


def density_section(builder) -> Section:
    """Training and held-out log-likelihood per frame per structure (each fit once)."""
    runs = builder.one         # a fit's likelihood does not depend on the synthesis: each fit once
    s = Section("density", "Held-out log-likelihood")
    s.add(Paragraph("Log-likelihood per frame of the training and held-out takes (the fair density comparison "
                    "across structures: every structure's likelihood is over all D dimensions)."))
    s.add(Figure("loglik", "Log-likelihood per frame per structure (dots: runs; bars: mean over seeds)",
                 run_figures.strip(runs, [metric("train_loglik_per_frame"), metric("heldout_loglik_per_frame")],
                               ["training", "held-out"], "log-likelihood per frame (nats)"), alt="log-likelihood"))
    s.add(summary_table(runs, "loglik-table", "Log-likelihood per frame", [
        ("training", metric("train_loglik_per_frame")), ("held-out", metric("heldout_loglik_per_frame"))],
        by=("label", "N", "M")))
    return s


def cost_section(builder) -> Section:
    """Seconds per EM iteration and per fit, iterations and peak memory, against N (and D, T where they vary)."""
    runs = builder.one
    s = Section("cost", "Cost")
    D = sorted(set(pd.to_numeric(runs.get(metric("n_features")), errors="coerce").dropna().astype(int)))
    T = sorted(set(pd.to_numeric(runs.get(metric("n_train_frames")), errors="coerce").dropna().astype(int)))
    s.add(Paragraph(f"Seconds per EM iteration and per fit, and peak memory. D in this sweep: "
                    f"{', '.join(map(str, D)) or '-'}; T (training frames): {', '.join(map(str, T)) or '-'}"
                    + (" (the figure plots against D and T only where the sweep varies them)."
                       if len(D) < 2 or len(T) < 2 else ".")))
    s.add(figure_or_reason(run_figures.cost_omission(runs), lambda: Figure(
        "cost", "Seconds per EM iteration against N (and D, T where they vary)", run_figures.cost(runs),
        alt="cost scatter")))
    s.add(summary_table(runs, "cost-table", "Cost per structure and configuration", [
        ("s / iteration", metric("seconds_per_iter")), ("s / fit", metric("fit_seconds")),
        ("EM iterations", metric("n_iter")), ("peak memory MiB", metric("peak_memory_mb"))],
        by=("label", "N", "M"), ok_only=False))
    return s


def learning_section(builder) -> Section:
    """The EM learning curves of every run (tracked history em.log_likelihood_per_frame)."""
    s = Section("learning", "Learning curves")
    s.add(Paragraph("Training log-likelihood per frame after each EM iteration (iteration 0: the "
                    "initialisation), from the tracked metric history em.log_likelihood_per_frame. "
                    "A red cross ends a failed fit."))
    s.add(Figure("learning-curves", "EM learning curves per structure" + builder.one_note, run_figures.learning_curves(
        builder.one, builder.data.histories), alt="learning curves"))
    return s
