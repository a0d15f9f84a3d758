"""The Claims section: one row per claim of :mod:`reports.claims`, then each claim's own subsection."""
from __future__ import annotations

from reports.claims import claim_module
from reports.document import Cell, Paragraph, Section, Table, text
from reports.stats import LEVEL, METHODS, format_estimate
from reports.tables import seed_identical

_COUNTS = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")


def claims_section(builder) -> Section:
    """The verdict rule, the seed caution, the table of every claim, and each claim's subsection
    (its module's ``blocks``)."""
    s = Section("claims", "Claims")
    s.add(Paragraph(
        "Each row quotes its claim's rule (its module in reports/claims/), with the deciding number and how its "
        f"{int(LEVEL * 100)}% interval is computed. A verdict is supported when the whole interval lies on the "
        "claim's side of the threshold, refuted when it lies on the other side, inconclusive when it straddles "
        "the threshold, when there is no interval or when no run tests the claim; a part whose metric is zero or "
        "undefined in every run is not measurable (never supported or refuted); a claim with parts is supported "
        "when every part is, refuted when any part is and not measurable when every part is. Intervals are over "
        "the training data units (pairs of takes) when the runs have several, each unit's seeds averaged first; "
        "with one data unit they are over its seeds, and then measure the optimiser, not the data."))
    n_cfg, n_same = seed_identical(builder.runs)
    if n_same:
        s.add(Paragraph(f"Caution: in {n_same} of {n_cfg} configurations with usable fits on several seeds, "
                        "every seed gave the same fit (same outcome, iterations and log-likelihood), so "
                        "intervals over seeds have zero width there: they show no seed variation, not "
                        "certainty. (Fits that fail the same way on every seed are not counted: a "
                        "deterministic failure is an exact result.)", css="note"))
    rows = []
    for c in builder.claims:
        rows.append([Cell(str(c.number), c.number), text(c.statement),
                     Cell(c.verdict, c.verdict, css=f"verdict {c.verdict}"),
                     Cell(format_estimate(c.estimate) + ("" if c.estimate.method == "max" else
                                                  f" ({METHODS.get(c.estimate.method, c.estimate.method)} over "
                                                  f"{c.estimate.over})"),
                          c.estimate.mean if c.estimate.n else None) if c.estimate is not None else text("-"),
                     text(c.reason), text(c.rule), text(c.source)])
    n = len(builder.claims)
    s.add(Table("claims-table", f"The {_COUNTS[n] if n < len(_COUNTS) else n} claims",
                ["#", "claim", "verdict", "deciding number, mean [interval]", "why", "rule", "numbers from"], rows))
    for c in builder.claims:
        module = claim_module(c.number)
        s.add(*module.blocks(c))
        # a claim may add figures drawn from the runs' artifacts (claim 3: the motion over a long look)
        if hasattr(module, "run_blocks"):
            s.add(*module.run_blocks(c, builder))
    return s

