"""Claim 3: too few PCA dimensions cause foot skate or penetration, too many turn singular.

Judged on one synthesis method, never two pooled: the maximum-likelihood trajectory, which
uses each structure's covariance (``mlpg+planted`` -- with the states' planted feet -- when the
sweep has it, else ``mlpg``: :data:`reports.selection.ML_SYNTHESES`); the paper's ``keypose``
(the curve through the state means, which the covariance never touches) is shown beside.  The
claim's reason names the method.  On the ``pca`` runs of that method whose synthesis is plausible
(``implausible_thetas == 0``: a synthesis that glides, stomps, sinks or curves is left out, and the
excluded runs are counted): (a) the synthesised skate ratio, the maximum limb penetration depth or
the deepest ankle under the captures' floor at the smallest k minus that at the largest k that
still fits, paired over configuration, data unit and seed (t-interval over the replicates: data
units with seeds nested inside, else seeds), > 0 for any of them -- a quantity that is zero or
undefined in every run is *not measurable* (it can neither support nor refute) and leaves the
others to decide, one the runs do not log is left out; (b) the singular rate at the largest k minus
that at the smallest k (Newcombe interval over runs with one data unit, Student-t over the units'
paired differences with several) > 0.  Supported when (a) and (b) are.  The grid must hold k on
both sides of the point where PCA turns singular (e.g. 5, 10, 20, 40).  A sweep without an ML
trajectory leaves (a) inconclusive: its motion is not the evidence the claim is about (its keypose
figures are shown, not judged).

Shown beside, not judged (:func:`compare_structures`, its tables and figure under the claim):
per synthesis method and structure the skate ratio raw and foot-locked, the median
contact-foot speed (and its ratio to the captures'), penetration, interpolation error and
held-out per-joint error; each structure minus the DTG, and the ML trajectory minus keypose,
paired over configuration, data unit and seed (t-interval).  A difference is *resolved* when its
interval excludes 0; the reason says which are, or plainly that none is.  Quantities zero or
undefined in every usable run are left out of the contrasts and named.
"""
from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass, field

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from reports.collect import SweepData, metric  # noqa: E402
from sdtg.metrics.ratios import RATIO_SCALES, ratios_to_captures  # noqa: E402
from reports.document import Cell, Figure, Heading, Paragraph, Table, est, text  # noqa: E402
from reports.figure_style import STYLE, TRAIN_COLOR, panel_grid, png  # noqa: E402
from reports.selection import (IMPLAUSIBLE_EVIDENCE, ML_SYNTHESES, PAPER_SYNTHESIS, SYNTHESIS_NOTES,  # noqa: E402
                               config_key, is_ml_trajectory, judged_method, methods_present, one_method,
                               plausible_mask)
from reports.stats import (LEVEL, Estimate, format_estimate, paired_replicates, rate_difference,  # noqa: E402
                           seed_estimate)
from reports.tables import INTERVAL_NOTE, claim_subsection, figure_or_reason, numeric_column  # noqa: E402
from reports.verdicts import (INCONCLUSIVE, NOT_MEASURABLE, REFUTED, SUPPORTED, Claim, ClaimSources,  # noqa: E402
                              combine, threshold_verdict, unmeasurable)

#: Row of the claims table.
NUMBER = 3
#: below this captures' median contact-foot speed the ratio to it is refused (sdtg.metrics.ratios)
_CONTACT_SPEED_SCALE = RATIO_SCALES["median_contact_speed_cm_s"]
#: the structure every other is contrasted with (the paper's model).
REFERENCE = "dtg"
#: quantities compared per synthesis method and structure, as (name, column).  The
#: contact-speed ratios are derived per run (synthesised over the captures' own median speed).
QUANTITIES = (
    ("skate ratio, raw", metric("skate_ratio_synth")),
    ("skate ratio, foot-locked", metric("skate_ratio_synth_locked")),
    ("median contact-foot speed cm/s", metric("median_contact_speed_cm_s_synth")),
    ("median contact-foot speed / captures'", "contact_speed_ratio"),
    ("median contact-foot speed / captures', foot-locked", "contact_speed_ratio_locked"),
    ("max penetration cm", metric("penetration_max_cm")),
    ("interpolation error (fraction of span)", metric("interp_relative_error")),
    ("held-out DTW per-joint error cm", metric("heldout_dtw_mpjpe_cm")),
)
#: Claim 3 (a)'s artifacts, as (name, column): a synthesis at the smallest k shows more of one of them
#: than at the largest k that fits.  Penetration of limbs into each other and of the feet into the
#: floor (issue 21: the first reads 0 on walks that never cross their limbs; the second is what a
#: viewer sees of diag and PCA synthesis).
ARTIFACT_MEASURES = (("skate ratio", metric("skate_ratio_synth")),
                     ("max penetration (cm)", metric("penetration_max_cm")),
                     ("deepest ankle under the floor (cm)", metric("floor_penetration_depth_cm")))
#: the captures' own value of a quantity (training motion through the same features).
TRAINING = {metric("skate_ratio_synth"): metric("skate_ratio_train"),
                   metric("median_contact_speed_cm_s_synth"): metric("median_contact_speed_cm_s_train"),
                   metric("penetration_max_cm"): metric("penetration_max_cm_train")}



# -- the comparison of structures ---------------------------------------------------------------------

@dataclass
class StructureComparison:
    """Claim 3's comparison of structures per synthesis method (:func:`compare_structures`).

    Attributes
    ----------
    judged : str
        The synthesis method the verdict uses.
    methods : list of str
        Methods in the sweep (keypose, mlpg, ...).
    reference : str or None
        The structure label every other is contrasted with (``dtg`` when it has usable runs).
    quantities : list of (str, str)
        (name, column) of :data:`QUANTITIES` that some run carries.
    labels : dict
        method -> structure labels with usable runs, in report order.
    values : dict
        (method, label, column) -> Estimate over seeds (usable runs).
    training : dict
        column -> Estimate of the captures' own value (every run that did not crash, all methods:
        it does not depend on the synthesis).
    vs_reference : dict
        (method, label, column) -> Estimate of label minus the reference, paired over
        configuration and seed (t-interval over seeds).
    vs_keypose : dict
        (label, column) -> Estimate of the ML trajectory (:attr:`ml_method`) minus keypose for the
        same fit, paired likewise.
    unusable : dict
        method -> [(label, runs)] of the structures with runs but no usable fit (absent from the table).
    ml_method : str or None
        The ML trajectory :attr:`vs_keypose` contrasts with keypose (the judged one when it is one).
    unmeasurable : list of (str, str)
        (quantity name, reason) of the quantities zero or undefined in every usable run: shown in no
        contrast.
    """

    judged: str
    methods: list
    reference: str | None
    quantities: list
    labels: dict
    values: dict
    training: dict
    vs_reference: dict
    vs_keypose: dict
    unusable: dict = field(default_factory=dict)
    ml_method: str | None = None
    unmeasurable: list = field(default_factory=list)

    def resolved(self, method: str | None = None) -> list:
        """(label, quantity name, Estimate) of the contrasts with the reference whose interval excludes 0."""
        method = self.judged if method is None else method
        out = []
        for lab in self.labels.get(method, []):
            for name, col in self.quantities:
                e = self.vs_reference.get((method, lab, col))
                if e is not None and e.has_interval and (e.lo > 0 or e.hi < 0):
                    out.append((lab, name, e))
        return out

    def contrasts(self, method: str | None = None) -> list:
        """Every contrast with the reference that has a value: (label, quantity name, Estimate)."""
        method = self.judged if method is None else method
        return [(lab, name, self.vs_reference[(method, lab, col)]) for lab in self.labels.get(method, [])
                for name, col in self.quantities
                if (method, lab, col) in self.vs_reference and self.vs_reference[(method, lab, col)].n]

    def summary(self, method: str | None = None) -> str:
        """One plain sentence: which differences from the reference the intervals resolve, or that none does."""
        method = self.judged if method is None else method
        head = f"between structures ({method} synthesis, each minus {self.reference}, paired over replicates)"
        if self.reference is None or not [lab for lab in self.labels.get(method, []) if lab != self.reference]:
            return f"between structures ({method} synthesis): only one structure has usable runs, nothing to compare"
        every = self.contrasts(method)
        with_interval = [c for c in every if c[2].has_interval]
        over = f" (over {with_interval[0][2].over})" if with_interval else ""
        head += over
        if not with_interval:
            return (f"{head}: no difference can be resolved: none of the {len(every)} contrasts has an interval "
                    "(fewer than two replicates paired)")
        found = self.resolved(method)
        if not found:
            return (f"{head}: no difference is resolved: every one of the {len(with_interval)} intervals contains 0"
                    + (f" ({len(every) - len(with_interval)} more contrasts have no interval)"
                       if len(every) > len(with_interval) else ""))
        shown = "; ".join(f"{lab} {name} {_signed(e)}" + (" (zero width: every seed gave the same difference)"
                                                          if e.lo == e.hi else "")
                          for lab, name, e in found[:8])
        more = f"; and {len(found) - 8} more" if len(found) > 8 else ""
        return f"{head}: {len(found)} of {len(with_interval)} differences resolved (interval excludes 0): {shown}{more}"


def _signed(e: Estimate) -> str:
    return ("+" if e.mean > 0 else "") + format_estimate(e)


def _with_ratios(runs: pd.DataFrame) -> pd.DataFrame:
    """``runs`` plus the per-run contact-speed ratios of :data:`QUANTITIES` (synthesised over the
    captures' own median contact-foot speed; NaN where either is missing or the captures' is below
    the scale of :data:`sdtg.metrics.ratios.RATIO_SCALES` -- the walker's planted feet read 3.8e-13 cm/s,
    and a ratio to that is refused, never printed)."""
    def num(col):
        return pd.to_numeric(runs[col], errors="coerce") if col in runs else pd.Series(math.nan, index=runs.index)

    train = num(metric("median_contact_speed_cm_s_train"))
    stem = "median_contact_speed_cm_s"
    return runs.assign(contact_speed_ratio=ratios_to_captures(num(metric(f"{stem}_synth")), train, stem),
                       contact_speed_ratio_locked=ratios_to_captures(num(metric(f"{stem}_synth_locked")), train, stem))


def paired_by_config(a: pd.DataFrame, b: pd.DataFrame, column: str, with_method: bool = True) -> Estimate:
    """``column`` of runs ``a`` minus runs ``b`` matched on configuration (:func:`config_key`, which
    holds the data unit) and seed; the differences follow the report's aggregation rule (per seed,
    per data unit), t-interval over the replicates (:func:`reports.stats.paired_replicates`)."""
    if a.empty or b.empty:
        return paired_replicates(a, b, column, [])
    return paired_replicates(a.assign(_cfg=config_key(a, with_method)), b.assign(_cfg=config_key(b, with_method)),
                             column, ["_cfg"])


def compare_structures(runs: pd.DataFrame) -> StructureComparison:
    """Claim 3's table: per synthesis method and structure (usable runs), each of
    :data:`QUANTITIES` with its interval over replicates; each structure minus the reference
    (the DTG), and the ML trajectory minus keypose, paired over configuration, data unit and seed."""
    runs = _with_ratios(runs[~runs["crashed"]])
    ok = runs[runs["ok"]]
    judged = judged_method(runs)
    methods = methods_present(runs)
    carried = [(n, c) for n, c in QUANTITIES if c in ok and pd.to_numeric(ok[c], errors="coerce").notna().any()]
    unmeasured = [(n, unmeasurable(ok, c, n)) for n, c in carried]
    quantities = [(n, c) for (n, c), (_, why) in zip(carried, unmeasured) if why is None]
    unmeasured = [(n, why) for n, why in unmeasured if why is not None]
    labels = {m: list(dict.fromkeys(ok.loc[ok["method"] == m, "label"])) for m in methods}
    judged_labels = labels.get(judged, [])
    reference = REFERENCE if REFERENCE in judged_labels else (judged_labels[0] if judged_labels
                                                                             else None)
    values, vs_ref, vs_key = {}, {}, {}
    for m in methods:
        for lab in labels[m]:
            g = ok[(ok["method"] == m) & (ok["label"] == lab)]
            ref = ok[(ok["method"] == m) & (ok["label"] == reference)]
            for _, col in quantities:
                values[(m, lab, col)] = seed_estimate(g, col)
                if reference is not None and lab != reference:
                    vs_ref[(m, lab, col)] = paired_by_config(g, ref, col)
    ml = judged if is_ml_trajectory(judged) else next((m for m in ML_SYNTHESES if m in methods), None)
    if ml is not None and PAPER_SYNTHESIS in methods:
        for lab in labels[ml]:
            a = ok[(ok["method"] == ml) & (ok["label"] == lab)]
            b = ok[(ok["method"] == PAPER_SYNTHESIS) & (ok["label"] == lab)]
            for _, col in quantities:
                e = paired_by_config(a, b, col, with_method=False)
                if e.n:
                    vs_key[(lab, col)] = e
    training = {col: seed_estimate(runs, tcol) for col, tcol in TRAINING.items() if tcol in runs}
    unusable = {m: [(lab, int((g["label"] == lab).sum())) for lab in dict.fromkeys(g["label"]) if lab not in labels[m]]
                for m in methods for g in [runs[runs["method"] == m]]}
    return StructureComparison(judged, methods, reference, quantities, labels, values, training, vs_ref, vs_key,
                               unusable, ml, unmeasured)


# -- the verdict --------------------------------------------------------------------------------------

def claim_pca_tradeoff(data: SweepData) -> Claim:
    """The claim checked on the runs of ``data`` by the rule of the module docstring."""
    statement = "Too few PCA dimensions cause foot skate or penetration; too many turn singular."
    rule = ("Judged on one synthesis method, never two pooled: the maximum-likelihood trajectory, which uses each "
            "structure's covariance (mlpg+planted, with the states' planted feet, when the sweep has it, else mlpg); "
            "without one, (a) is inconclusive (keypose's motion is not the evidence) and keypose is shown beside. On "
            "the pca runs of that method whose synthesis is plausible (implausible_thetas = 0; the excluded are "
            "counted): (a) skate ratio, maximum limb penetration or deepest ankle under the takes' floor "
            "(synthesised) at the smallest k minus at the largest k that still fits, paired over configuration, data "
            "unit and seed, t-interval over the replicates (data units, seeds nested inside; else seeds), > 0 for "
            "any of them (a quantity zero or undefined in every run is not measurable and leaves the others to "
            "decide); (b) singular rate at the largest k minus at the smallest k > 0 (Newcombe over runs with one "
            "data unit; Student-t over the units' paired differences with several). Supported if (a) and (b) are; "
            "refuted if either is. Needs k on both sides of where PCA turns singular (e.g. 5, 10, 20, 40). Shown "
            "beside, not judged: per method and structure skate (raw, foot-locked), median contact-foot speed, "
            f"penetration, interpolation and held-out error, each structure minus {REFERENCE} and the ML trajectory "
            "minus keypose paired over configuration, data unit and seed (t-interval); a difference is resolved "
            "when its interval excludes 0.")
    comparison = compare_structures(data.runs)
    method = comparison.judged
    ml_judged = is_ml_trajectory(method)
    others = [m for m in comparison.methods if m != method]
    judged_note = (f"judged on the {method} synthesis ({SYNTHESIS_NOTES.get(method, 'as configured')}"
                   + (f"; the sweep also has {', '.join(others)}, shown beside" if others else
                      "; the sweep has no mlpg runs, so the covariance structure does not shape the judged motion"
                      if not ml_judged else "") + ")")
    data = one_method(data, method)
    runs = data.runs[(data.runs["structure"] == "pca") & ~data.runs["crashed"]].copy()
    ks = sorted(set(runs["k"].dropna()))
    evidence = [("synthesis judged", f"{method}: {SYNTHESIS_NOTES.get(method, 'as configured')}"
                 + (f" (also in the sweep, shown beside: {', '.join(others)})" if others else ""))]
    if len(ks) < 2:
        return Claim(NUMBER, statement, rule, INCONCLUSIVE,
                     f"{judged_note}; needs PCA runs at two or more k; the sweep has {len(ks)}; "
                     f"{comparison.summary()}", evidence=evidence, runs=sorted(runs["run_id"]),
                     method=method, comparison=comparison)
    runs["singular"] = (runs["outcome"] == "singular").astype(float)
    k_min, k_max = ks[0], ks[-1]
    fitted = [k for k in ks if runs[(runs["k"] == k)]["ok"].any()]
    k_ref = fitted[-1] if fitted else None
    parts, reasons = [], [judged_note]
    # (a) artifacts at the smallest k
    if k_ref is None or k_ref == k_min:
        parts.append(INCONCLUSIVE)
        reasons.append(f"(a) needs a k above the smallest ({k_min:g}) that still fits; the grid has "
                       f"{', '.join(f'{k:g}' for k in ks)}, and only "
                       f"{', '.join(f'{k:g}' for k in fitted) or 'none'} fit")
        est_a = None
    else:
        ok = runs[runs["ok"]]
        plausible = plausible_mask(ok)
        n_bad, n_unchecked = int((plausible == False).sum()), int(plausible.isna().sum())  # noqa: E712
        evidence.append((IMPLAUSIBLE_EVIDENCE, f"{n_bad} of {len(ok)} usable pca runs"
                         + (f"; {n_unchecked} carry no plausibility check and are kept" if n_unchecked else "")))
        if n_bad:
            reasons.append(f"(a) {n_bad} of {len(ok)} usable pca runs excluded as implausible")
        ok = ok[plausible != False]                                                          # noqa: E712
        lo_k, hi_k = ok[ok["k"] == k_min], ok[ok["k"] == k_ref]
        sub = []
        for name, col in ARTIFACT_MEASURES:
            values = pd.concat([numeric_column(lo_k, col), numeric_column(hi_k, col)]).dropna()
            if values.empty:       # older runs without the measure: it neither supports nor refutes
                evidence.append((f"(a) {name}: k={k_min:g} minus k={k_ref:g}", "not logged by these runs"))
                continue
            # a measure that reads 0 on every run cannot show a difference (limb penetration is 0 on every
            # walker and shared-take run and once "refuted" the claim): not measurable, with the reason
            why = unmeasurable(pd.concat([lo_k, hi_k]), col, name)
            d = paired_by_config(lo_k, hi_k, col)
            v, r = (NOT_MEASURABLE, why) if why else threshold_verdict(d, 0.0, ">")
            sub.append((v, d))
            evidence.append((f"(a) {name}: k={k_min:g} minus k={k_ref:g}", format_estimate(d)
                             + (f" (not measurable: {why})" if why else "")))
            reasons.append(f"(a) {name}: {v} ({r})")
        measured = [v for v, _ in sub if v != NOT_MEASURABLE]
        part_a = (NOT_MEASURABLE if not measured else SUPPORTED if SUPPORTED in measured
                  else REFUTED if all(v == REFUTED for v in measured) else INCONCLUSIVE)
        if not ml_judged and part_a != NOT_MEASURABLE:
            reasons.append(f"(a) taken as inconclusive, not {part_a}: the sweep has no maximum-likelihood trajectory "
                           "(synthesis.method=mlpg, planted feet with synthesis=mlpg_planted), and the keypose motion "
                           "is not the evidence the claim is about; its figures are shown, not judged")
            part_a = INCONCLUSIVE
        parts.append(part_a)
        est_a = next((d for v, d in sub if v != NOT_MEASURABLE), sub[0][1] if sub else None)
    # (b) singularity at the largest k
    hi_runs, lo_runs = runs[runs["k"] == k_max], runs[runs["k"] == k_min]
    d = rate_difference(hi_runs, lo_runs, "singular")
    v, r = threshold_verdict(d, 0.0, ">")
    parts.append(v)
    reasons.append(f"(b) singular rate: {v} ({r})")
    evidence.append((f"(b) singular rate: k={k_max:g} minus k={k_min:g}", format_estimate(d)))
    for k in ks:
        g = runs[runs["k"] == k]
        evidence.append((f"k={k:g}: singular / runs; skate ratio synthesised (training takes)",
                         f"{int(g['singular'].sum())} / {len(g)}; "
                         + format_estimate(seed_estimate(g[g['ok']], metric('skate_ratio_synth')))
                         + f" ({format_estimate(seed_estimate(g, metric('skate_ratio_train')))})"))
    reasons.append(comparison.summary())
    if comparison.unmeasurable:
        reasons.append("not measurable, left out of the comparison: "
                       + "; ".join(why for _, why in comparison.unmeasurable))
    return Claim(NUMBER, statement, rule, combine(parts), "; ".join(reasons), est_a if est_a is not None else d,
                 evidence, runs=sorted(runs["run_id"]), method=method, comparison=comparison)


def check(sources: ClaimSources) -> Claim:
    """The claim checked against the tracked runs."""
    return claim_pca_tradeoff(sources.data)


# -- the claim's tables and figure --------------------------------------------------------------------

def blocks(claim: Claim) -> list:
    """The claim's subsection: its evidence, then the comparison of structures per synthesis method."""
    after = structure_comparison_blocks(claim.comparison, claim.number) if claim.comparison is not None else []
    return claim_subsection(claim, after=after)


def run_blocks(claim: Claim, builder) -> list:
    """What a claim-3 reader looks at next, drawn from the runs' artifacts: each structure's motion over a
    long look (:func:`reports.long_look.long_look_blocks`)."""
    from reports.long_look import long_look_blocks

    return long_look_blocks(claim, builder)


def structure_comparison_blocks(cmp, number: int = 3) -> list:
    """Claim 3's comparison of structures per synthesis method (:class:`StructureComparison`):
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
                        f"the takes' is below {_CONTACT_SPEED_SCALE.value:g} {_CONTACT_SPEED_SCALE.unit} (their feet "
                        "do not move: a ratio to ~0 means nothing). "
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
                            "over configuration, data unit and seed", ["synthesis", "contrast"] + names, rows,
                            f"Student-t interval over the replicates (data units with their seeds averaged first; "
                            f"else seeds) of the paired differences; '(resolved)' "
                            f"marks an interval that excludes 0. Each is a {int(LEVEL * 100)}% interval on its own, "
                            f"not adjusted for the {n} contrasts shown: about {n * (1 - LEVEL):.1f} of them would "
                            "exclude 0 by chance alone if no structure differed."))
    if cmp.vs_keypose:
        ml = cmp.ml_method or "mlpg"
        rows = [[text(lab)] + [_contrast(cmp.vs_keypose.get((lab, col))) for _, col in cmp.quantities]
                for lab in cmp.labels.get(ml, []) if any((lab, col) in cmp.vs_keypose for _, col in cmp.quantities)]
        blocks.append(Table(f"claim-{number}-mlpg-vs-keypose", f"{ml} minus keypose for the same fit, per structure",
                            ["structure"] + names, rows,
                            "Paired over configuration, data unit and seed (the two methods synthesise from the same "
                            "fitted model); Student-t interval over the replicates; '(resolved)' marks an interval "
                            "that excludes 0."))
    if cmp.unmeasurable:
        blocks.append(Paragraph("Not measurable, so in no contrast: " + "; ".join(why for _, why in cmp.unmeasurable)
                                + ".", css="omitted"))
    reason = structure_methods_omission(cmp)
    blocks.append(figure_or_reason(reason, lambda: Figure(
        f"claim-{number}-figure", "Claim 3: skate, contact-foot speed, penetration, interpolation and held-out error "
        "per structure, one bar per synthesis method (error bars: the intervals of the table; dashed: the training "
        "takes' own)", structure_methods(cmp), alt="synthesis quality per structure and method")))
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


def structure_methods_omission(cmp):
    """Why claim 3's figure is left out (None to draw it)."""
    if not cmp.quantities or not any(cmp.labels.values()):
        return "no usable run carries the synthesis quantities claim 3 compares."
    return None


def structure_methods(cmp) -> bytes:
    """One panel per quantity of :class:`StructureComparison`: a bar per structure and
    synthesis method (mean over seeds, error bar its interval), the training takes' own value dashed."""
    labels = list(dict.fromkeys(lab for m in cmp.methods for lab in cmp.labels.get(m, [])))
    methods = [m for m in cmp.methods if cmp.labels.get(m)]
    colors = {m: plt.get_cmap("tab10")(i) for i, m in enumerate(methods)}
    width = 0.8 / max(len(methods), 1)
    with plt.rc_context(STYLE):
        fig, axes = panel_grid(len(cmp.quantities), 4, size=(3.3, 2.9), layout="constrained")
        for ax, (name, col) in zip(axes, cmp.quantities):
            for j, m in enumerate(methods):
                xs, means, errs = [], [], []
                for i, lab in enumerate(labels):
                    e = cmp.values.get((m, lab, col))
                    if e is None or not e.n:
                        continue
                    xs.append(i + (j - (len(methods) - 1) / 2) * width)
                    means.append(e.mean)
                    errs.append([e.mean - e.lo, e.hi - e.mean] if e.has_interval else [0.0, 0.0])
                if xs:
                    ax.bar(xs, means, width=width, yerr=np.array(errs).T, capsize=2, color=colors[m],
                           label=f"{m} synthesis" + (" (judged)" if m == cmp.judged else ""))
            tr = cmp.training.get(col)
            if tr is not None and tr.n:
                ax.axhline(tr.mean, color=TRAIN_COLOR, ls="--", lw=1.2, label="training takes")
            ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
            ax.set_title(textwrap.fill(name, 30), fontsize=10)
        handles = {}
        for ax in axes:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(lab, h)
        fig.legend(list(handles.values()), list(handles), loc="outside upper center", ncol=len(handles))
        return png(fig)
