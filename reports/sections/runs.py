"""The last section: every run the report is built from, and the artifacts that could not be read."""
from __future__ import annotations

from reports.collect import metric, param, tag
from reports.document import Bullets, Paragraph, Section, Table, text
from reports.tables import run_cell

#: Metrics of the all-runs appendix table.
APPENDIX_METRICS = ("n_iter", "fit_seconds", "train_loglik_per_frame", "heldout_loglik_per_frame",
                    "skate_ratio_synth", "skate_ratio_train", "penetration_max_cm", "interp_mae", "interp_r2",
                    "heldout_dtw_mpjpe_cm", "heldout_style_error",
                    "implausible_thetas", "speed_relative_error", "reproduce_style_error", "floor_uses")
#: Unreadable artifacts listed one by one (the rest are counted).
ARTIFACT_ERRORS_SHOWN = 20


def runs_section(builder) -> Section:
    """Every run with its tracked values (and the runs not finished, listed and not counted)."""
    runs = builder.runs
    s = Section("runs", "All runs")
    s.add(Paragraph("Every run the report is built from, with its tracked values (exact values in the HTML's "
                    "data-value attributes)."))
    cols = [c for c in APPENDIX_METRICS if metric(c) in runs]
    header = ["run", "run id", "status", "outcome", "failed step", "structure", "synthesis", "N", "M",
              "seed"] + cols
    rows = []
    for _, r in runs.iterrows():
        rows.append([run_cell(r, "run_name"), text(r["run_id"]), run_cell(r, "status"),
                     run_cell(r, tag("sdtg.outcome")), run_cell(r, tag("sdtg.failed_step")), text(r["label"]),
                     text(r.get("method", "keypose")),
                     run_cell(r, param("hmm.n_states")), run_cell(r, param("hmm.n_mix")),
                     run_cell(r, param("hmm.seed"))] + [run_cell(r, metric(c)) for c in cols])
    s.add(Table("runs-table", "Runs", header, rows))
    if not builder.data.incomplete.empty:
        inc = builder.data.incomplete
        s.add(Table("incomplete-table", "Runs not finished (not counted)", ["run", "run id", "status"],
                    [[text(r.get("run_name")), text(r["run_id"]), text(r["status"])] for _, r in inc.iterrows()]))
    return s


def unreadable_artifacts(data) -> list:
    """What could not be read (``data.artifact_errors``), so a reader knows which figure fell back or was
    left out: a paragraph and a list (none when every artifact was read).  Called once every other
    section is built, since building them is what reads the artifacts."""
    errors = sorted(set(data.artifact_errors))
    if not errors:
        return []
    shown = [f"run {rid[:8]}: {path} ({why})" for rid, path, why in errors[:ARTIFACT_ERRORS_SHOWN]]
    more = [f"... and {len(errors) - ARTIFACT_ERRORS_SHOWN} more"] if len(errors) > ARTIFACT_ERRORS_SHOWN else []
    return [Paragraph(f"{len(errors)} artifact(s) could not be read; figures that need them fell back (e.g. Figure 7b "
                      "draws from the model instead of the training frames) or were left out:"),
            Bullets(shown + more)]
