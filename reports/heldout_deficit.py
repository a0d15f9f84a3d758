"""Claim 2's follow-up in the report: where the DTG's held-out log-likelihood is lost, when it loses.

Issue 20's judging point: the DTG's held-out log-likelihood per frame is at least diag's and the best
PCA's, *or the report shows why not with the decomposition*.  Each run made with
``metrics.heldout_attribution=true`` (the real-data study sets it) writes ``heldout_attribution.json``:
the held-out emission of covariance variants at that run's own responsibilities and means
(:mod:`sdtg.metrics.density_attribution`), so each variant differs from the fitted DTG in one respect
only (its graph search, its floor, its blocks' estimation, a prior, or no correlations at all).
:func:`deficit_blocks` draws the study's decomposition (:mod:`reports.studies.dtg_generalisation`)
for the report's DTG runs: per variant, its held-out emission per frame minus the diagonal's, and per
body part the fitted DTG minus the diagonal, each averaged over a pair's seeds first and then over
pairs (Student-t).
"""
from __future__ import annotations

from reports.document import Cell, Heading, Paragraph, Table, text
from reports.selection import judged_method, one_method
from reports.stats import format_number, t_interval
from reports.studies.dtg_generalisation import BODY_PARTS, VARIANTS, decomposition, study_frame

#: The held-out kind the decomposition reads (claim 2 judges the within-style held-out takes).
KIND = "within_style"


def _cell(values) -> Cell:
    """Mean [Student-t interval] over the pairs of ``values`` (a Series indexed by pair)."""
    e = t_interval(values.dropna().to_numpy(dtype=float))
    if e.n == 0:
        return text("-")
    shown = format_number(e.mean, 4) + (f" [{format_number(e.lo, 4)}, {format_number(e.hi, 4)}]"
                                        if e.has_interval else f" ({e.n} pair)")
    return Cell(shown, e.mean)


def body_parts(dim) -> list[tuple[str, str, list[str]]]:
    """(body part, quantity, its dimensions) of the per-dimension table's columns (``Joint.rot.x`` ...)."""
    parts = {}
    for name in dim.columns:
        joint, quantity = (name.split(".") + ["", ""])[:2]
        kind = "rotation" if quantity == "rot" else "angular velocity" if quantity == "angvel" else "root translation"
        parts.setdefault((BODY_PARTS.get(joint, joint), kind), []).append(name)
    return [(p, k, cols) for (p, k), cols in parts.items()]


def deficit_blocks(claim, builder, number: int = 2) -> list:
    """The decomposition of the DTG's held-out deficit (module docstring), shown when ``claim`` (claim 2)
    has the DTG behind its best baseline (deciding number below 0) or is not supported; a paragraph
    says why it is missing when no DTG run wrote ``heldout_attribution.json``."""
    est = claim.estimate
    loses = est is not None and est.n and est.mean < 0
    if not loses and claim.verdict == "supported":
        return []
    anchor = f"claim-{number}-deficit"
    head = [Heading(f"Claim {number}: where the DTG's held-out likelihood is lost", anchor)]
    runs = one_method(builder.data, judged_method(builder.runs)).runs
    df = study_frame(runs[~runs["crashed"]])
    per, dim = decomposition(builder.data, df, prior="0", kind=KIND)
    if per is None:
        return head + [Paragraph("Decomposition omitted: no usable DTG run without a prior wrote "
                                 "heldout_attribution.json for within-style held-out takes (run with "
                                 "metrics.heldout_attribution=true; experiment=real_pairs sets it).", css="omitted")]
    n = len(per)
    blocks = head + [Paragraph(
        f"Each DTG run's held-out emission on the within-style held-out takes, with covariance variants put in "
        f"place of its own at its own responsibilities and means (heldout_attribution.json; "
        f"sdtg.metrics.density_attribution): a row differs from the fitted DTG in one respect only. Numbers are "
        f"nats per frame minus the diagonal variant's, each pair's seeds averaged first, mean over {n} pair"
        f"{'s' if n != 1 else ''} [95 % Student-t]. A row above 0 beats the diagonal; the fitted DTG's row is "
        f"the deficit to explain, the others say which choice (graph search, floor, block estimation, a prior) "
        f"would close it.")]
    rows = [[text(f"{key}: {what}"), _cell(per[key])] for key, what in VARIANTS if key in per]
    blocks.append(Table(f"{anchor}-variants", "Held-out emission per frame minus the diagonal's, per covariance "
                        "variant (DTG runs without a prior)", ["covariance at the DTG run's responsibilities",
                                                              "minus diagonal, nats per frame"], rows,
                        "Variants: sdtg.metrics.density_attribution.covariance_variants; oracle rows use the "
                        "held-out scatters and bound what any training-side choice could reach."))
    if dim is not None and not dim.empty:
        parts = sorted(body_parts(dim), key=lambda pkc: dim[pkc[2]].sum(axis=1).mean())
        rows = [[text(p), text(k), Cell(str(len(cols)), len(cols)), _cell(dim[cols].sum(axis=1))]
                for p, k, cols in parts]
        worst = dim.mean(axis=0).sort_values()[:8]
        blocks.append(Table(f"{anchor}-parts", "Where it is lost: the fitted DTG minus the diagonal at the same "
                            "responsibilities, summed over each body part's dimensions",
                            ["body part", "quantity", "dims", "DTG minus diag, nats per frame"], rows,
                            "The dimensions that lose most (mean over pairs): "
                            + ", ".join(f"{k} {format_number(v, 3)}" for k, v in worst.items()) + "."))
    return blocks
