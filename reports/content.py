"""The report's sections, built from a collected sweep (:class:`reports.collect.SweepData`).

Every number shown comes from the tracked runs (or, for claim 5 only, from a computation on
their model artifacts at build time, said so where it appears); tables are built from the
sorted run table, so the same runs always give the same report.
"""
from __future__ import annotations

import importlib.metadata
import os
import platform
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from reports import figures
from reports.claims import PAPER_CONFIG, SYNTHESIS_NOTES, all_claims, judged_method, measure_display, representative
from reports.collect import SweepData, metric, param, tag, thetas_of
from reports.document import Bullets, Cell, Figure, Heading, Paragraph, Report, Section, Table, est, num, text
from reports.precision import MPMATH_DPS, N_FRAMES, PrecisionCheck, check_model
from reports.stats import LEVEL, METHODS, format_estimate, format_number, kind_of, seed_estimate

#: How intervals are computed, in one line (every table note refers to it).
INTERVAL_NOTE = (f"{int(LEVEL * 100)}% intervals whose method respects the quantity's range: "
                 "percentile bootstrap over seeds for non-negative and bounded quantities (skate ratios, cm, "
                 "seconds, errors, R²), Wilson score over runs for rates (Newcombe for a difference of rates), "
                 "Student-t over seeds for unbounded ones (log-likelihoods, paired differences).")

#: Packages whose versions the setup section lists.
PACKAGES = ("sdtg", "numpy", "scipy", "pandas", "mpmath", "matplotlib", "mlflow", "hydra-core", "pillow")
#: Characters of a failure reason shown in the reasons table (the full text is the cell's data-value).
DETAIL_LIMIT = 240
#: Metrics of the all-runs appendix table.
APPENDIX_METRICS = ("n_iter", "fit_seconds", "train_loglik_per_frame", "heldout_loglik_per_frame",
                    "skate_ratio_synth", "skate_ratio_train", "penetration_max_cm", "interp_mae", "interp_r2",
                    "heldout_dtw_mpjpe_cm", "heldout_style_error",
                    "implausible_thetas", "speed_relative_error", "reproduce_style_error", "floor_uses")


# -- helpers ---------------------------------------------------------------------------------------

def _groups(runs: pd.DataFrame, keys: list[str]):
    """Groups of ``runs`` by ``keys`` in the run table's (sorted) order."""
    seen = {}
    for _, row in runs.iterrows():
        k = tuple(row[c] for c in keys)
        seen.setdefault(k, []).append(row.name)
    return [(k, runs.loc[idx]) for k, idx in seen.items()]


def _several_methods(runs: pd.DataFrame) -> bool:
    """True when the runs used more than one synthesis method (tables then split by it)."""
    return "method" in runs and runs["method"].nunique() > 1


def _has(runs: pd.DataFrame, column: str) -> bool:
    return column in runs and pd.to_numeric(runs[column], errors="coerce").notna().any()


def _run_cell(row, column: str, digits: int = 4) -> Cell:
    """One run's tracked value; a metric the run did not log shows as ``-``, without a value."""
    value = row.get(column)
    if column.startswith("metrics."):
        v = pd.to_numeric(pd.Series([value]), errors="coerce").iloc[0]
        return num(None if pd.isna(v) else float(v), digits, run_id=row["run_id"], key=column)
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return Cell("-", None, run_id=row["run_id"], key=column)
    return text(value, run_id=row["run_id"], key=column)


def _summary_table(runs: pd.DataFrame, tid: str, caption: str, columns: list, by=("label",),
                   ok_only: bool = True) -> Table:
    """Rows: groups of runs by ``by``; columns: mean [interval] over seeds of a metric column.

    ``columns`` holds ``(header, column)`` pairs, over the usable fits (``ok_only``) or every
    run that did not crash; ``(header, column, "all")`` takes every run that did not crash
    for that column (e.g. the training motion's own skate, logged whatever the fit did).
    A ``holdout`` grouping key is dropped when no run holds a style out.
    """
    by = [k for k in by if k != "holdout" or (runs["holdout"] != "").any()]
    if _several_methods(runs) and "method" not in by:
        by.insert(1 if by and by[0] == "label" else 0, "method")   # never pool two synthesis methods
    done = runs[~runs["crashed"]]
    header = [{"label": "structure", "N": "N", "M": "M", "holdout": "held out", "method": "synthesis"}[k] for k in by]
    header += ["usable / runs"] + [c[0] for c in columns]
    rows = []
    for key, g in _groups(done, list(by)):
        usable = g[g["ok"]] if ok_only else g
        row = [text(v if not isinstance(v, float) else f"{v:g}") for v in key]
        row.append(Cell(f"{int(g['ok'].sum())} / {len(g)}", float(g["ok"].sum())))
        for spec in columns:
            col, pool = spec[1], (g if len(spec) > 2 and spec[2] == "all" else usable)
            row.append(est(seed_estimate(pool, col)) if col in pool else text("-"))
        rows.append(row)
    which = "usable fits" if ok_only else "every run that did not crash"
    note = (f"Mean over seeds of per-seed means [interval], over {which}"
            + ("; training-motion columns over every run that did not crash." if any(len(c) > 2 for c in columns)
               else ".") + " " + INTERVAL_NOTE)
    return Table(tid, caption, header, rows, note)


def seed_identical(runs: pd.DataFrame) -> tuple[int, int]:
    """(configurations with two or more usable seeds, those whose usable seeds all gave the same fit).

    Only usable fits count: a configuration whose seeds all fail the same deterministic way
    (e.g. a full covariance singular at iteration 0 whatever the seed) shows nothing about
    seed variation, and its failure rate is an exact result.  Same fit: same outcome, EM
    iteration count and training log-likelihood per frame.  Where seeds do not change the
    fit, an interval over seeds has zero width and says nothing about certainty; the report
    points this out.
    """
    n_cfg = n_same = 0
    keys = ["label", "N", "M", "holdout"] + (["method"] if "method" in runs else [])
    for _, g in _groups(runs[runs["ok"]], keys):
        if g["seed"].nunique() < 2:
            continue
        n_cfg += 1
        sig = {(r["outcome"], repr(r.get(metric("n_iter"))), repr(r.get(metric("train_loglik_per_frame"))))
               for _, r in g.iterrows()}
        n_same += len(sig) == 1
    return n_cfg, n_same


def _env_versions() -> list:
    rows = [[text("python"), text(platform.python_version())]]
    for name in PACKAGES:
        try:
            v = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            v = "not installed"
        rows.append([text(name), text(v)])
    return rows


# -- sections --------------------------------------------------------------------------------------

class ReportBuilder:
    """Builds the :class:`~reports.document.Report` of one sweep.

    Parameters
    ----------
    data : SweepData
    precision_checks : list of PrecisionCheck, optional
        Claim 5's build-time comparison; computed from the representative models when None.
    generated : str
        The timestamp line (the only part of the report that changes between builds).
    """

    def __init__(self, data: SweepData, generated: str, precision_checks=None):
        self.data = data
        self.runs = data.runs
        self.generated = generated
        self.rep = representative(data)
        # Figures draw one synthesis method (never two pooled in one bar), and fit counts count
        # each fit once: a sweep over synthesis.method repeats every fit once per method.
        self.judged = judged_method(self.runs)
        self.one = self.runs[self.runs["method"] == self.judged] if _several_methods(self.runs) else self.runs
        self.one_note = (f" ({self.judged} synthesis runs only: each fit once, one synthesis method; claim 3 "
                         "compares the methods)" if _several_methods(self.runs) else "")
        self._models = {}
        self.checks = precision_checks if precision_checks is not None else self._precision()
        self.claims = all_claims(data, self.checks)

    # artifacts -------------------------------------------------------------------------------
    def model(self, run_id: str):
        if run_id not in self._models:
            from sdtg.model import load_model

            path = self.data.artifact(run_id, "model")
            self._models[run_id] = None
            if path is not None and (path / "model.npz").is_file():
                self._models[run_id] = load_model(path / "model")
        return self._models[run_id]

    def synthesised(self, run_id: str):
        """(thetas, motions) of a run's ``synth/theta_<value>.bvh`` artifacts, sorted by theta."""
        from sdtg.motion import read_bvh

        folder = self.data.artifact(run_id, "synth")
        if folder is None:
            return [], []
        found = []
        for path in Path(folder).glob("theta_*.bvh"):
            try:
                found.append((float(path.stem[len("theta_"):]), path))
            except ValueError:
                continue       # a multi-dimensional style label: not on the 1-D grid
        found.sort()
        return [t for t, _ in found], [read_bvh(p) for _, p in found]

    def training_features(self, run_id: str):
        """The run's ``features/train.npz`` (:func:`experiments.training_features.read_features`), or None
        for runs logged before the pipeline saved it."""
        from experiments.training_features import FEATURES_ARTIFACT, read_features

        path = self.data.artifact(run_id, FEATURES_ARTIFACT)
        return read_features(path) if path is not None and path.is_file() else None

    def _precision(self) -> list[PrecisionCheck]:
        checks = []
        for rid in self.rep["run_id"]:
            model = self.model(rid)
            if model is not None:
                checks.append(check_model(model, rid))
        return checks

    # the report -----------------------------------------------------------------------------
    def build(self) -> Report:
        d = self.data
        where = f"sweep {d.sweep_id}" if d.sweep_id else f"every run of experiment {d.experiment_name!r}"
        report = Report("sdtg ablation report: the paper's claims, checked",
                        f"Wang, Liu & Zhou, HMM/Mix-SDTG: {where}", self.generated)
        report.sections = [self.claims_section(), self.setup_section(), self.singularity_section(),
                           self.skate_section(), self.interpolation_section(), self.density_section(),
                           self.penetration_section(), self.cost_section(), self.learning_section(),
                           self.paper_figures_section(), self.runs_section()]
        errors = sorted(set(d.artifact_errors))
        if errors:
            # what could not be read, so a reader knows which figure fell back or was left out
            shown = [f"run {rid[:8]}: {path} ({why})" for rid, path, why in errors[:20]]
            more = [f"... and {len(errors) - 20} more"] if len(errors) > 20 else []
            report.sections[-1].add(Paragraph(
                f"{len(errors)} artifact(s) could not be read; figures that need them fell back (e.g. Figure 7b "
                "draws from the model instead of the training frames) or were left out:"))
            report.sections[-1].add(Bullets(shown + more))
        return report

    def claims_section(self) -> Section:
        s = Section("claims", "Claims")
        s.add(Paragraph(
            "Each row quotes its claim's rule (reports/claims.py), with the deciding number and how its "
            f"{int(LEVEL * 100)}% interval is computed. A verdict is supported when the whole interval lies on the "
            "claim's side of the threshold, refuted when it lies on the other side, inconclusive when it straddles "
            "the threshold, when there is no interval or when no run tests the claim; a claim with parts is "
            "supported when every part is and refuted when any part is."))
        n_cfg, n_same = seed_identical(self.runs)
        if n_same:
            s.add(Paragraph(f"Caution: in {n_same} of {n_cfg} configurations with usable fits on several seeds, "
                            "every seed gave the same fit (same outcome, iterations and log-likelihood), so "
                            "intervals over seeds have zero width there: they show no seed variation, not "
                            "certainty. (Fits that fail the same way on every seed are not counted: a "
                            "deterministic failure is an exact result.)", css="note"))
        rows = []
        for c in self.claims:
            rows.append([Cell(str(c.number), c.number), text(c.statement),
                         Cell(c.verdict, c.verdict, css=f"verdict {c.verdict}"),
                         Cell(format_estimate(c.estimate) + ("" if c.estimate.method == "max" else
                                                      f" ({METHODS.get(c.estimate.method, c.estimate.method)})"),
                              c.estimate.mean if c.estimate.n else None) if c.estimate is not None else text("-"),
                         text(c.reason), text(c.rule), text(c.source)])
        s.add(Table("claims-table", "The five claims", ["#", "claim", "verdict", "deciding number, mean [interval]",
                                                          "why", "rule", "numbers from"], rows))
        for c in self.claims:
            s.add(Heading(f"Claim {c.number}: {c.statement}", f"claim-{c.number}"))
            if c.source != "tracked runs":
                s.add(Paragraph(f"These numbers are {c.source} from the runs' model artifacts "
                                f"(reports/precision.py: {N_FRAMES} frames drawn from each model at theta = 0.5, "
                                f"mpmath at {MPMATH_DPS} digits); they are not read from a run.", css="note"))
            rows = [[text(name), text(value)] for name, value in c.evidence]
            if c.estimate is not None and c.estimate.n and c.estimate.method not in ("wilson", "newcombe"):
                rows.insert(0, [text("per-seed values of the deciding number" if c.estimate.method != "max"
                                     else "per-model values of the deciding number"),
                                text(", ".join(format_number(v, 6) for v in c.estimate.values))])
            s.add(Paragraph(f"Verdict: {c.verdict}. {c.reason[:1].upper() + c.reason[1:]}."))
            s.add(Table(f"claim-{c.number}-evidence", "Evidence", ["quantity", "value"], rows,
                        "Intervals: " + INTERVAL_NOTE))
            if c.comparison is not None:
                s.add(*structure_comparison_blocks(c.comparison, c.number))
        return s

    def setup_section(self) -> Section:
        d, runs = self.data, self.runs
        s = Section("setup", "Setup")
        counts = {"runs": len(runs), "usable": int(runs["ok"].sum()), "fit failures": int(runs["failed"].sum()),
                  "crashed": int(runs["crashed"].sum()), "reused from earlier sweeps": int(runs["reused"].sum()),
                  "still running or killed (not counted)": len(d.incomplete),
                  "older duplicates replaced": d.n_duplicates}
        items = [f"Tracking store: {d.tracking_uri}; experiment {d.experiment_name!r} (id {d.experiment_id}).",
                 f"Sweep: {d.sweep_id} ({d.parent.get(tag('mlflow.runName'), '')}, {d.parent.get('status')})"
                 if d.parent is not None else "Sweep: none (every job and single run of the experiment).",
                 "Runs: " + "; ".join(f"{v} {k}" for k, v in counts.items()) + "."]
        n_cfg, n_same = seed_identical(runs)
        if n_cfg == 0:
            items.append("Seeds: no configuration has usable fits on two or more seeds, so the report shows no "
                         "seed variation.")
        elif n_same == 0:
            items.append(f"Seeds: in each of the {n_cfg} configurations with usable fits on several seeds, the seeds "
                         "gave different fits.")
        else:
            items.append(f"Seeds: in {n_same} of the {n_cfg} configurations with usable fits on several seeds, every "
                         "seed gave the same fit (zero-width intervals there show no seed variation, not certainty).")
        if d.parent is not None and isinstance(d.parent.get(param("sweep.overrides")), str):
            items.append(f"Sweep command-line overrides: {d.parent[param('sweep.overrides')]}")
        s.add(Bullets(items))
        params = sorted(c for c in runs.columns if c.startswith("params."))
        fixed, grid = [], []
        for c in params:
            values = sorted({str(v) for v in runs[c] if isinstance(v, str)})
            (fixed if len(values) == 1 else grid).append((c, values))
        s.add(Heading("Training takes", "training-takes"))
        s.add(self.training_takes_table())
        s.add(Heading("Configuration grid", "grid"))
        s.add(Table("grid-table", "Parameters that vary across the runs",
                    ["parameter", "values"], [[text(c[len("params."):]), text(", ".join(_sort_values(v)))]
                                              for c, v in grid] or [[text("-"), text("(one configuration)")]]))
        s.add(Heading("Data and fixed settings", "fixed"))
        s.add(Table("fixed-table", "Parameters shared by every run (data, features, structure, EM, synthesis, "
                    "metrics)", ["parameter", "value"], [[text(c[len("params."):]), text(v[0])] for c, v in fixed]))
        s.add(Heading("Environment", "environment"))
        commits = sorted({str(v) for v in runs.get(tag("sdtg.git_commit"), pd.Series(dtype=object)).dropna()})
        hosts = sorted({str(v) for v in runs.get(tag("sdtg.host"), pd.Series(dtype=object)).dropna()})
        rows = [[text("git commit of the runs"), text(", ".join(commits) or "-")],
                [text("hosts of the runs"), text(", ".join(hosts) or "-")],
                [text("report built on"), text(f"{platform.system()} {platform.release()} {platform.machine()}, "
                                                f"{os.cpu_count()} CPUs, Python {sys.version.split()[0]}")]]
        rows += [[text(f"version at build: {r[0].text}"), r[1]] for r in _env_versions()]
        s.add(Table("environment-table", "Code and machine", ["item", "value"], rows,
                    "Versions are those of the environment that built the report."))
        s.add(Paragraph("Aggregation: a group's value is the mean over seeds of the per-seed means over the "
                        "group's configurations (reports/stats.py). " + INTERVAL_NOTE))
        return s

    def singularity_section(self) -> Section:
        runs = self.one
        s = Section("singularity", "Singularity failures")
        s.add(Paragraph("A fit fails when a covariance block is not positive definite or too ill-conditioned "
                        "('singular'), its log-likelihood turns NaN/inf ('nan') or falls ('non-monotone'). "
                        "Cells: failed / runs over all seeds" + (self.one_note or ".")))
        s.add(_figure_or_reason(figures.heatmap_omission(runs), lambda: Figure(
            "singularity-heatmaps", "Fit-failure rate per structure x n_states x n_mix",
            figures.singularity_heatmaps(runs), alt="heatmaps of the fit-failure rate")))
        outcomes = sorted(set(runs["outcome"]))
        header = ["structure", "runs"] + outcomes + ["failure rate, Wilson interval over runs"]
        rows = []
        for (lab,), g in _groups(runs, ["label"]):
            g = g.copy()
            g["failed_f"] = g["failed"].astype(float)
            rows.append([text(lab), Cell(str(len(g)), len(g))]
                        + [Cell(str(int((g["outcome"] == o).sum())), int((g["outcome"] == o).sum())) for o in outcomes]
                        + [est(seed_estimate(g[~g["crashed"]], "failed_f", kind="rate"))])
        s.add(Table("singularity-table", "Outcomes per structure", header, rows, "Failure rate: " + INTERVAL_NOTE))
        failed = runs[runs["failed"] | runs["crashed"]]
        rows = []
        for _, r in failed.iterrows():
            detail = r["detail"] if len(r["detail"]) <= DETAIL_LIMIT else r["detail"][:DETAIL_LIMIT - 3] + "..."
            rows.append([_run_cell(r, "run_name"), _run_cell(r, tag("sdtg.outcome")),
                         _run_cell(r, metric("failure_iteration")), _run_cell(r, metric("min_eigenvalue")),
                         _run_cell(r, metric("condition_number")), Cell(detail, r["detail"])])
        s.add(Table("failure-reasons", "Failed runs and their reasons",
                    ["run", "outcome", "EM iteration", "min eigenvalue", "condition number", "reason"],
                    rows or [[text("-")] * 6]))
        return s

    def skate_section(self) -> Section:
        s = Section("skate", "Foot skate")
        s.add(Paragraph("Feet in contact (within the configured height of the floor, estimated from the data) that "
                        "still slide: the skating-frame ratio (contact in two consecutive frames and horizontal "
                        "speed above the threshold) and the mean sliding speed in contact, of the motion "
                        "synthesised over the theta grid, beside the same figures for the training motion itself "
                        "(decoded through the same features)."))
        s.add(_figure_or_reason(figures.skate_omission(self.one), lambda: Figure(
            "skate", "Foot skate per structure (and against PCA k where the sweep has two or more k), beside the "
            "training takes' own (dashed)" + self.one_note, figures.skate(self.one), alt="foot skate bars")))
        s.add(_summary_table(self.runs, "skate-table", "Foot skate per structure", [
            ("skate ratio (synthesised)", metric("skate_ratio_synth")),
            ("sliding speed cm/s (synthesised)", metric("slide_speed_cm_s_synth")),
            ("skate ratio (training)", metric("skate_ratio_train"), "all"),
            ("sliding speed cm/s (training)", metric("slide_speed_cm_s_train"), "all")]))
        pca = self.runs[self.runs["structure"] == "pca"]
        if not pca.empty:
            s.add(_summary_table(pca, "skate-pca-table", "Foot skate against PCA k", [
                ("skate ratio (synthesised)", metric("skate_ratio_synth")),
                ("skate ratio (training)", metric("skate_ratio_train"), "all"),
                ("sliding speed cm/s (synthesised)", metric("slide_speed_cm_s_synth")),
                ("sliding speed cm/s (training)", metric("slide_speed_cm_s_train"), "all"),
                ("max penetration cm", metric("penetration_max_cm")),
                ("max penetration cm (training)", metric("penetration_max_cm_train"), "all")]))
        return s

    def interpolation_section(self) -> Section:
        runs = self.runs
        s = Section("interpolation", "Interpolation accuracy")
        measure = _single(runs, param("metrics.style_measure")) or "style measure"
        scale, unit = measure_display(measure)
        shown = f"{measure} ({unit})" if unit else measure
        s.add(Paragraph(f"The paper's test (Figure 7c): the style measure ({shown}) of motion synthesised at each "
                        "theta of the grid against the linear interpolation of the training values (dashed). Runs "
                        "whose synthesis fails the plausibility checks at some theta (implausible_thetas > 0) are "
                        "flagged and drawn grey: their measure is not scored (claim 4)."))
        s.add(self.plausibility_table())
        s.add(Figure("style-vs-theta", "Style measure and forward speed against theta per structure, beside the "
                     "linear targets (dashed); grey: runs with implausible synthesis" + self.one_note,
                     figures.style_vs_theta(self.one, measure, scale, unit), alt="style measure against theta"))
        u = f" ({unit})" if unit else ""
        cols = [(f"mean |error|{u}", "interp_mae_shown"), (f"max |error|{u}", "interp_max_error_shown"),
                ("relative error", metric("interp_relative_error")), ("R²", metric("interp_r2"))]
        if _has(runs, metric("speed_relative_error")):
            cols.append(("speed: max relative error", metric("speed_relative_error")))
        if _has(runs, metric("walker_style_mae")):
            cols += [(f"walker: style error vs truth{u}", "walker_style_mae_shown"),
                     ("walker: DTW MPJPE cm vs truth", metric("walker_mpjpe_cm"))]
        scaled = runs.assign(interp_mae_shown=_numeric(runs, metric("interp_mae")) * scale,
                             interp_max_error_shown=_numeric(runs, metric("interp_max_error")) * scale,
                             walker_style_mae_shown=_numeric(runs, metric("walker_style_mae")) * scale)
        s.add(_summary_table(scaled, "interp-table", "Interpolation against the linear target", cols))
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
            several = _several_methods(scaled)
            for key, g in _groups(scaled, ["label", "method"] if several else ["label"]):
                rows.append([text(" ".join(key))] + [est(seed_estimate(g, f"_{i}", kind=kind_of(prefix)))
                                                     for i in range(len(grid))])
            s.add(Table(tid, f"{name}{f' ({un})' if un else ''} of the synthesised motion at each theta, all usable "
                        "runs (plausible or not)" + (", per structure and synthesis method" if several else ""),
                        header, rows,
                        METHODS["bootstrap" if kind_of(prefix) != "real" else "t"] + "."))
        s.add(Heading("Held-out styles", "heldout"))
        if _has(runs, metric("heldout_dtw_mpjpe_cm")):
            s.add(Paragraph("Training without a style, then synthesising at its measured theta: mean per-joint "
                            "position error after dynamic time warping (cm), and the style-measure error."))
            held = runs.assign(heldout_style_error_shown=_numeric(runs, metric("heldout_style_error")) * scale)
            s.add(_summary_table(held, "heldout-dtw-table", "Held-out DTW error", [
                ("DTW MPJPE cm", metric("heldout_dtw_mpjpe_cm")),
                (f"style-measure error{u}", "heldout_style_error_shown")], by=("label", "holdout", "N", "M")))
        else:
            s.add(Paragraph("No run has held-out takes (metric heldout_dtw_mpjpe_cm absent)."))
        s.add(Heading("Style estimation error", "style-estimation"))
        if _has(runs, metric("heldout_style_estimate_error")):
            s.add(_summary_table(runs, "style-estimation-table", "Style estimated from a held-out take "
                                 "(|theta_hat - theta|)", [("estimation error", metric("heldout_style_estimate_error"))]))
        else:
            s.add(Paragraph("Not tracked: no run logged heldout_style_estimate_error (the experiment logs it only "
                            "when the model offers style estimation). The closest tracked number is the "
                            "style-measure error of motion synthesised at the held-out style, in the table above."))
        return s

    def plausibility_table(self) -> Table:
        """Per structure: the checks that catch broken motion (issue 10), over the usable fits."""
        runs = self.runs
        cols = [(h, metric(c)) for h, c in (
            ("runs with implausible synthesis", "_implausible"), ("implausible thetas", "implausible_thetas"),
            ("rotation out of training range (max frame share)", "rotation_out_of_range_max"),
            ("speed: max relative error", "speed_relative_error"),
            ("theta = training: style error (fraction of span)", "reproduce_style_error"),
            ("theta = training: DTW cm", "reproduce_dtw_mpjpe_cm"),
            ("unidentified components", "unidentified_components"))]
        n_bad = _numeric(runs, metric("implausible_thetas"))
        flagged = runs.assign(**{metric("_implausible"): (n_bad > 0).astype(float).where(n_bad.notna())})
        present = [c for c in cols if c[1] == metric("_implausible") or _has(runs, c[1])]
        if not _has(runs, metric("implausible_thetas")):
            return Paragraph("No run carries the plausibility checks (implausible_thetas): these runs predate them.")
        table = _summary_table(flagged, "plausibility-table", "Checks that catch broken motion", present)
        split = table.header[1] == "synthesis"          # rows per structure and synthesis method
        flag = table.header.index("runs with implausible synthesis")
        for row in table.rows:     # the flag column is a rate: Wilson over runs, not a mean over seeds
            g = flagged[(flagged["label"] == row[0].text) & flagged["ok"]]
            if split:
                g = g[g["method"] == row[1].text]
            row[flag] = est(seed_estimate(g, metric("_implausible"), kind="rate"))
        return table

    def density_section(self) -> Section:
        runs = self.one         # a fit's likelihood does not depend on the synthesis: each fit once
        s = Section("density", "Held-out log-likelihood")
        s.add(Paragraph("Log-likelihood per frame of the training and held-out takes (the fair density comparison "
                        "across structures: every structure's likelihood is over all D dimensions)."))
        s.add(Figure("loglik", "Log-likelihood per frame per structure (dots: runs; bars: mean over seeds)",
                     figures.strip(runs, [metric("train_loglik_per_frame"), metric("heldout_loglik_per_frame")],
                                   ["training", "held-out"], "log-likelihood per frame (nats)"), alt="log-likelihood"))
        s.add(_summary_table(runs, "loglik-table", "Log-likelihood per frame", [
            ("training", metric("train_loglik_per_frame")), ("held-out", metric("heldout_loglik_per_frame"))],
            by=("label", "N", "M")))
        return s

    def penetration_section(self) -> Section:
        s = Section("penetration", "Penetration")
        s.add(Paragraph("Limb segments as capsules; depth max(0, r_u + r_v - distance) for arm-leg pairs, of the "
                        "synthesised motion and of the training motion."))
        s.add(_figure_or_reason(figures.penetration_omission(self.one), lambda: Figure(
            "penetration", "Penetration per structure, beside the training takes' own (dashed)" + self.one_note,
            figures.penetration(self.one), alt="penetration bars")))
        s.add(_summary_table(self.runs, "penetration-table", "Penetration per structure", [
            ("max depth cm", metric("penetration_max_cm")), ("mean depth cm", metric("penetration_mean_cm")),
            ("frames penetrating", metric("penetration_ratio")),
            ("max depth cm (training)", metric("penetration_max_cm_train"), "all"),
            ("frames penetrating (training)", metric("penetration_ratio_train"), "all")]))
        return s

    def cost_section(self) -> Section:
        runs = self.one
        s = Section("cost", "Cost")
        D = sorted(set(pd.to_numeric(runs.get(metric("n_features")), errors="coerce").dropna().astype(int)))
        T = sorted(set(pd.to_numeric(runs.get(metric("n_train_frames")), errors="coerce").dropna().astype(int)))
        s.add(Paragraph(f"Seconds per EM iteration and per fit, and peak memory. D in this sweep: "
                        f"{', '.join(map(str, D)) or '-'}; T (training frames): {', '.join(map(str, T)) or '-'}"
                        + (" (the figure plots against D and T only where the sweep varies them)."
                           if len(D) < 2 or len(T) < 2 else ".")))
        s.add(_figure_or_reason(figures.cost_omission(runs), lambda: Figure(
            "cost", "Seconds per EM iteration against N (and D, T where they vary)", figures.cost(runs),
            alt="cost scatter")))
        s.add(_summary_table(runs, "cost-table", "Cost per structure and configuration", [
            ("s / iteration", metric("seconds_per_iter")), ("s / fit", metric("fit_seconds")),
            ("EM iterations", metric("n_iter")), ("peak memory MiB", metric("peak_memory_mb"))],
            by=("label", "N", "M"), ok_only=False))
        return s

    def learning_section(self) -> Section:
        s = Section("learning", "Learning curves")
        s.add(Paragraph("Training log-likelihood per frame after each EM iteration (iteration 0: the "
                        "initialisation), from the tracked metric history em.log_likelihood_per_frame. "
                        "A red cross ends a failed fit."))
        s.add(Figure("learning-curves", "EM learning curves per structure" + self.one_note, figures.learning_curves(
            self.one, self.data.histories), alt="learning curves"))
        return s

    def paper_figures_section(self) -> Section:
        s = Section("paper-figures", "The paper's figures, regenerated")
        if self.rep.empty:
            return s.add(Paragraph("No usable run: nothing to draw."))
        row = self.rep.iloc[0]
        paper = (int(row["N"]), int(row["M"])) == PAPER_CONFIG and row["structure"] == "dtg"
        s.add(Paragraph(f"From run {row['run_name']} ({row['run_id']})"
                        + (", the paper's setting (DTG, N = 4, M = 2)." if paper else
                           f": the paper's setting (DTG, N = 4, M = 2) is not in this sweep; this is the closest "
                           f"usable configuration ({row['label']}, N = {int(row['N'])}, M = {int(row['M'])}).")
                        + f" Synthesis method: {row.get('method', 'keypose')}."
                        + " Drawn from its artifacts: the saved model (npz + json), the training features "
                          "(features/train.npz, where the run has them) and the synthesised BVH files."))
        model = self.model(row["run_id"])
        if model is not None:
            frames = self.training_features(row["run_id"])
            if frames is not None:
                dots = (f"the run's {len(frames.X)} training frames (artifact features/train.npz), each in "
                        "the panel of its Viterbi state, coloured by its style theta on the contours' scale")
            else:
                dots = ("draws from the model at theta = 0 and 1 (the run predates the training-features "
                        "artifact features/train.npz)")
            s.add(Figure("fig7b-state-densities",
                         "Figure 7b: each state's output density on its two principal (standardised) dimensions; "
                         "1- and 2-sigma contours of each component at theta = 0 and 1, the path of each component "
                         f"mean between them, and {dots}", figures.state_densities(model, frames=frames),
                         alt="state output densities"))
        else:
            s.add(Paragraph("The run has no model artifact: Figure 7b cannot be drawn."))
        thetas, motions = self.synthesised(row["run_id"])
        if motions:
            labels = [f"theta = {t:g}" for t in thetas]
            s.add(Figure("fig7c-filmstrips", "Figure 7c: stick figures synthesised at each theta of the grid (side "
                         "view, right arm in red)", figures.filmstrips(motions, labels), alt="filmstrips"))
            s.add(Figure("walk-animation", "Synthesised walks, animated (GIF)",
                         figures.walk_animation(motions, labels), mime="image/gif", alt="animated walks"))
        else:
            s.add(Paragraph("The run has no synthesised BVH artifacts: Figure 7c cannot be drawn."))
        s.add(Heading("Root path, top view, per structure", "root-top-view"))
        s.add(self.root_top_views())
        s.add(Heading("Foot height and contact over time", "foot-contact"))
        s.add(self.foot_contact(row, thetas, motions))
        return s

    def root_top_views(self):
        """One panel per structure: the root's path on the floor of one usable run's synthesised
        motions (one line per theta), from its synth/ BVH artifacts; a walk that shuttles in place
        shows as a scribble.  The run's own root_top_view.png (with the training takes) is named."""
        panels = []
        for (lab,), g in _groups(self.runs[self.runs["ok"]], ["label"]):
            r = g.sort_values(["seed", "run_id"]).iloc[0]
            thetas, motions = self.synthesised(r["run_id"])
            if motions:
                panels.append((f"{lab} ({r['run_name']})", thetas, motions))
        if not panels:
            return Paragraph("Figure omitted: no usable run has synthesised BVH artifacts (synth/theta_*.bvh).",
                             css="omitted")
        return Figure("root-top-view", "Root path on the floor (top view, m) of the synthesised motion at each theta, "
                      "one usable run per structure (lowest seed), each path starting at the origin; the legend "
                      "gives the net forward speed. Each run's artifact root_top_view.png adds its training takes.",
                      figures.root_paths(panels), alt="root top views")

    def foot_contact(self, row, thetas, motions):
        """Foot height above its own floor and detected contact over time: the representative run's
        motion synthesised at the lowest theta against the training take at that theta."""
        take = self.training_take(row["run_id"])
        if not motions:
            return Paragraph("Figure omitted: the representative run has no synthesised BVH artifacts.", css="omitted")
        if take is None:
            return Paragraph("Figure omitted: the training takes could not be reloaded from the run's config.yaml "
                             "(the data files are not reachable from this machine).", css="omitted")
        name, motion = take
        return Figure("foot-contact", "Foot height above each foot's own floor (cm; its 10% height quantile) over "
                      "time, "
                      f"shaded where a contact is detected (sdtg.motion.styles.footfalls): synthesised at theta = "
                      f"{thetas[0]:g} (run {row['run_name']}) against the training take {name}",
                      figures.foot_contact([(f"synthesised, theta = {thetas[0]:g}", motions[0]),
                                            (f"training take {name}", motion)]), alt="foot height and contact")

    def training_take(self, run_id: str):
        """(name, motion) of the run's training take with the lowest theta, reloaded from its config.yaml
        (:func:`experiments.data.load_dataset`); None when that fails."""
        path = self.data.artifact(run_id, "config.yaml")
        if path is None:
            return None
        try:
            import yaml

            from experiments.data import load_dataset

            cfg = yaml.safe_load(Path(path).read_text())
            data = load_dataset(cfg["data"])
            take = min(data.train, key=lambda t: float(np.atleast_1d(t.theta)[0]))
            return take.name, take.motion
        except Exception:      # noqa: BLE001 -- a missing file or an older config: the figure says so
            return None

    def training_takes_table(self):
        """The training takes of the runs: name, label, measured style and theta, from the params
        ``data.train.<i>.*`` (else the features/train.npz artifact of a run)."""
        runs = self.runs
        parts = [c.split(".") for c in runs.columns if c.startswith("params.data.train.")]
        idx = sorted({int(p[3]) for p in parts if len(p) == 5 and p[3].isdigit()
                      and p[4] in ("name", "label", "theta", "measured")})
        rows, source = [], "params data.train.<i>.*"
        measure = _single(runs, param("metrics.style_measure")) or "style measure"
        scale, unit = measure_display(measure)
        if idx:
            for i in idx:
                vals = {}
                for field in ("name", "label", "theta", "measured"):
                    col = param(f"data.train.{i}.{field}")
                    seen = sorted({str(v) for v in runs.get(col, pd.Series(dtype=object)).dropna()})
                    if field == "measured":
                        seen = [_scaled_text(v, scale) for v in seen]
                    vals[field] = ", ".join(seen) if seen else "-"
                rows.append([text(str(i)), text(vals["name"]), text(vals["label"]), text(vals["theta"]),
                             text(vals["measured"])])
        else:
            for rid in runs["run_id"]:
                frames = self.training_features(rid)
                if frames is not None:
                    source = f"artifact features/train.npz of run {rid}"
                    for i in range(len(frames.lengths)):
                        rows.append([text(str(i)), text(str(frames.names[i])), text(str(frames.labels[i]) or "-"),
                                     text(", ".join(f"{v:g}" for v in np.atleast_1d(frames.theta[i]))), text("-")])
                    break
        if not rows:
            return Paragraph("The runs name no training takes (no data.train.<i> params, no features/train.npz).")
        held = sorted({str(v) for c in runs.columns if c.startswith("params.data.heldout.") and c.endswith(".name")
                       for v in runs[c].dropna()})
        return Table("training-takes", "Training takes" + (f" (held out: {', '.join(held)})" if held else ""),
                     ["#", "take", "label", "theta", f"measured {measure}{f' ({unit})' if unit else ''}"], rows,
                     f"From {source}.")

    def runs_section(self) -> Section:
        runs = self.runs
        s = Section("runs", "All runs")
        s.add(Paragraph("Every run the report is built from, with its tracked values (exact values in the HTML's "
                        "data-value attributes)."))
        cols = [c for c in APPENDIX_METRICS if metric(c) in runs]
        header = ["run", "run id", "status", "outcome", "failed step", "structure", "synthesis", "N", "M",
                  "seed"] + cols
        rows = []
        for _, r in runs.iterrows():
            rows.append([_run_cell(r, "run_name"), text(r["run_id"]), _run_cell(r, "status"),
                         _run_cell(r, tag("sdtg.outcome")), _run_cell(r, tag("sdtg.failed_step")), text(r["label"]),
                         text(r.get("method", "keypose")),
                         _run_cell(r, param("hmm.n_states")), _run_cell(r, param("hmm.n_mix")),
                         _run_cell(r, param("hmm.seed"))] + [_run_cell(r, metric(c)) for c in cols])
        s.add(Table("runs-table", "Runs", header, rows))
        if not self.data.incomplete.empty:
            inc = self.data.incomplete
            s.add(Table("incomplete-table", "Runs not finished (not counted)", ["run", "run id", "status"],
                        [[text(r.get("run_name")), text(r["run_id"]), text(r["status"])] for _, r in inc.iterrows()]))
        return s


def _contact_speed_scale() -> str:
    from sdtg.metrics.ratios import RATIO_SCALES

    s = RATIO_SCALES["median_contact_speed_cm_s"]
    return f"{s.value:g} {s.unit}"


_CONTACT_SPEED_SCALE = _contact_speed_scale()


def structure_comparison_blocks(cmp, number: int = 3) -> list:
    """Claim 3's comparison of structures per synthesis method (:class:`reports.claims.StructureComparison`):
    a sentence per method saying which differences the intervals resolve (or that none does), the
    per-structure table, each structure minus the reference, mlpg minus keypose, and a figure."""
    if not cmp.quantities or not any(cmp.labels.values()):
        return [Paragraph("No usable run carries the synthesis quantities claim 3 compares (skate, contact-foot "
                          "speed, penetration, interpolation and held-out error).", css="omitted")]
    names = [n for n, _ in cmp.quantities]
    blocks = [Heading(f"Claim {number}: structures compared per synthesis method", f"claim-{number}-structures"),
              Paragraph(f"The verdict above is judged on the {cmp.judged} synthesis "
                        f"({SYNTHESIS_NOTES.get(cmp.judged, '')})"
                        + (f"; the sweep also has {', '.join(m for m in cmp.methods if m != cmp.judged)}, shown "
                           "beside and never pooled with it." if len(cmp.methods) > 1 else "; it is the only "
                           "synthesis method in the sweep.")
                        + " " + " ".join(_sentence(cmp.summary(m)) for m in _judged_first(cmp)))]
    rows = []
    for m in _judged_first(cmp):
        for lab in cmp.labels.get(m, []):
            rows.append([text(m), text(lab)] + [est(cmp.values[(m, lab, col)]) for _, col in cmp.quantities])
    if cmp.training:
        rows.append([text("captures"), text("training takes")]
                    + [est(cmp.training[col]) if col in cmp.training else text("-") for _, col in cmp.quantities])
    missing = sorted({f"{lab} (0 of {n} runs usable)" for m in cmp.methods for lab, n in cmp.unusable.get(m, [])})
    blocks.append(Table(f"claim-{number}-table", "Synthesis quality per synthesis method and structure (usable fits)",
                        ["synthesis", "structure"] + names, rows,
                        "Mean over seeds of per-seed means [interval]; the contact-speed ratio divides each run's "
                        "median contact-foot speed by that of its training takes, and is refused (no value) where "
                        f"the takes' is below {_CONTACT_SPEED_SCALE} (their feet do not move: a ratio to ~0 means "
                        "nothing). "
                        + (f"No usable fit, so no row, per synthesis method: {', '.join(missing)}. " if missing else "")
                        + INTERVAL_NOTE))
    if cmp.reference is not None and cmp.vs_reference:
        rows = []
        for m in _judged_first(cmp):
            for lab in cmp.labels.get(m, []):
                if lab == cmp.reference:
                    continue
                rows.append([text(m), text(f"{lab} minus {cmp.reference}")]
                            + [_contrast(cmp.vs_reference.get((m, lab, col))) for _, col in cmp.quantities])
        n = sum(1 for m in cmp.methods for c in cmp.contrasts(m) if c[2].has_interval)
        blocks.append(Table(f"claim-{number}-vs-{cmp.reference}", f"Each structure minus {cmp.reference}, paired "
                            "over configuration and seed", ["synthesis", "contrast"] + names, rows,
                            f"Student-t interval over seeds of the per-seed mean paired difference; '(resolved)' "
                            f"marks an interval that excludes 0. Each is a {int(LEVEL * 100)}% interval on its own, "
                            f"not adjusted for the {n} contrasts shown: about {n * (1 - LEVEL):.1f} of them would "
                            "exclude 0 by chance alone if no structure differed."))
    if cmp.vs_keypose:
        rows = [[text(lab)] + [_contrast(cmp.vs_keypose.get((lab, col))) for _, col in cmp.quantities]
                for lab in cmp.labels.get("mlpg", []) if any((lab, col) in cmp.vs_keypose for _, col in cmp.quantities)]
        blocks.append(Table(f"claim-{number}-mlpg-vs-keypose", "mlpg minus keypose for the same fit, per structure",
                            ["structure"] + names, rows,
                            "Paired over configuration and seed (the two methods synthesise from the same fitted "
                            "model); Student-t interval over seeds; '(resolved)' marks an interval that excludes 0."))
    reason = figures.structure_methods_omission(cmp)
    blocks.append(_figure_or_reason(reason, lambda: Figure(
        f"claim-{number}-figure", "Claim 3: skate, contact-foot speed, penetration, interpolation and held-out error "
        "per structure, one bar per synthesis method (error bars: the intervals of the table; dashed: the training "
        "takes' own)", figures.structure_methods(cmp), alt="synthesis quality per structure and method")))
    return blocks


def _judged_first(cmp) -> list:
    return [cmp.judged] + [m for m in cmp.methods if m != cmp.judged]


def _sentence(text_: str) -> str:
    return text_[:1].upper() + text_[1:] + "."


def _contrast(e) -> Cell:
    """A paired difference with its interval, marked when the interval excludes 0."""
    if e is None or not e.n:
        return text("-")
    cell = est(e)
    if e.has_interval and (e.lo > 0 or e.hi < 0):
        cell.text += " (resolved)"
        cell.css = "resolved"
    return cell


def _scaled_text(value: str, scale: float) -> str:
    try:
        return format_number(float(value) * scale)
    except ValueError:
        return value


def _numeric(runs: pd.DataFrame, column: str) -> pd.Series:
    """``column`` as numbers (NaN where absent)."""
    return pd.to_numeric(runs[column], errors="coerce") if column in runs else pd.Series(np.nan, index=runs.index)


def _figure_or_reason(reason, make):
    """The figure ``make()`` builds, or one line saying why it is omitted (``reason`` not None)."""
    return Paragraph(f"Figure omitted: {reason}", css="omitted") if reason else make()


def _single(runs: pd.DataFrame, column: str):
    if column not in runs:
        return None
    values = sorted({str(v) for v in runs[column].dropna()})
    return values[0] if len(values) == 1 else None


def _sort_values(values: list[str]) -> list[str]:
    """Numbers numerically, the rest alphabetically after them."""
    def key(v):
        try:
            return (0, float(v), v)
        except ValueError:
            return (1, 0.0, v)
    return sorted(values, key=key)


def build_report(data: SweepData, generated: str, precision_checks=None) -> tuple[Report, list]:
    """The :class:`Report` of ``data`` and its claims."""
    builder = ReportBuilder(data, generated, precision_checks)
    return builder.build(), builder.claims


