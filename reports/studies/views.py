"""The study views: for each study preset (``conf/experiment/<name>.yaml``), its tables from its tracked runs.

Each :class:`Study` turns a study's collected runs (:func:`reports.studies.runs.collect_study`)
into :class:`~reports.studies.tables.StudyTable` s; :data:`STUDIES` names them.  A view never
reads anything but the tracked runs (params, metrics, tags): what a table shows is what the
pipeline logged, aggregated by the report's rules (:mod:`reports.stats`).

- ``real_pairs`` -- training pairs drawn by measured style x structures x seeds x synthesis: the
  claims as the report judges them on these runs (intervals over pairs), and each structure's
  figures per synthesis method and per pair;
- ``planted_feet`` -- pairs x N = 4, 8, 16 x synthesis keypose, mlpg, mlpg with planted feet (and
  mlpg cleaned by foot_lock, measured beside the raw figure): contact-foot speed against the
  captures', forward-speed and hand-height errors (docs/mlpg.md);
- ``mlpg_takes`` -- keypose against the ML trajectory (dominant component, EM over components) on
  two pairs, N = 4, 8, heading and global root (docs/mlpg.md);
- ``training_size`` -- claim 1's control: training takes K x structures x N x M against D;
- ``dtg_generalisation`` -- the DTG against diag and PCA on same-style held-out takes, with and
  without the covariance prior, its deficit decomposed (:mod:`reports.studies.dtg_generalisation`);
- ``singular_control`` -- full covariances along a training-size axis, as encoded and without
  near-constant or dependent dimensions, the rank test and the condition bound apart
  (:mod:`reports.studies.singular_control`);
- ``long_walks`` -- issue 21's judging grid: the gait figures logged per (run, theta) against the
  issue's bounds, per data, structure, N and synthesis (:mod:`reports.studies.long_walks`).

A reader that writes its own Markdown (the last two) gives its view a
:class:`~reports.studies.tables.StudyText`; it keeps its own command
(``python -m reports.studies.<name>``) for a store read by MLflow experiment name.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import pandas as pd

from reports.claims import claim_modules
from reports.claims.claim_linear_interpolation import interior_relative_error
from reports.claims.claim_dtg_learns import floor_share
from reports.claims.claim_full_singular import frames_per_dim
from reports.collect import SweepData, metric, param
from reports.control import collect_control
from reports.replication import UNIT_COLUMN, replication_line
from reports.studies import dtg_generalisation, long_walks, singular_control, style_control
from reports.stats import format_estimate
from reports.selection import judged_method, one_method
from reports.studies.tables import (StudyTable, StudyText, count_cell, estimate_cell, first_estimates, numbers,
                                    over_note, range_cell, worst_cell)
from reports.tables import run_groups
from reports.units import measure_display
from reports.verdicts import ClaimSources, no_models

#: The bound of issue 12 the planted-feet study reads: contact-foot speed at most this times the captures'.
CAPTURES_FACTOR = 1.5
#: The least captures' median contact-foot speed a ratio is taken against (cm/s): the walker's planted
#: feet read ~1e-13 (round-off), real takes 0.7-9 cm/s; below it the ratio is refused (NaN), never huge
#: (the same scale as helper "gait"'s sdtg.metrics.ratios.RATIO_SCALES, which should replace this when it lands).
CONTACT_SPEED_SCALE_CM_S = 0.1


@dataclass(frozen=True)
class Study:
    """A study view.

    Attributes
    ----------
    name : str
        The view's name.
    summary : str
        One line: what the study varies and measures.
    tables : callable
        ``tables(data: SweepData) -> list[StudyTable]``.
    preset : str
        The experiment preset whose sweeps are the study's runs (``experiment=<preset>``; default
        the view's name).
    """

    name: str
    summary: str
    tables: Callable
    preset: str = ""

    @property
    def experiment_preset(self) -> str:
        return self.preset or self.name


# -- shared columns ----------------------------------------------------------------------------------

def with_derived(runs: pd.DataFrame) -> pd.DataFrame:
    """``runs`` plus the per-run figures the views show: the interior hand-height error over the
    span, the contact-foot speed over the captures' (raw and foot-locked), the mean forward speed."""
    train = numbers(runs, metric("median_contact_speed_cm_s_train"))
    train = train.where(train.abs() >= CONTACT_SPEED_SCALE_CM_S)
    speeds = [c for c in runs.columns if c.startswith(metric("synth_speed/"))]
    return runs.assign(
        interior_error=interior_relative_error(runs),
        contact_ratio=numbers(runs, metric("median_contact_speed_cm_s_synth")) / train,
        contact_ratio_locked=numbers(runs, metric("median_contact_speed_cm_s_synth_locked")) / train,
        forward_speed=runs[speeds].apply(pd.to_numeric, errors="coerce").mean(axis=1) if speeds else float("nan"))


def claims_table(data: SweepData, name: str = "claims") -> StudyTable:
    """The report's claims judged on the study's runs (those decided from tracked runs alone: a claim
    computed at build time from the models, claim 5, is the report's); claim 1 with its control runs
    from the same store (:func:`reports.control.collect_control`)."""
    control = collect_control(data.tracking_uri, data)
    rows = []
    for module in claim_modules():
        claim = module.check(ClaimSources(data, no_models, [], control))
        if claim.source != "tracked runs":
            continue
        number = format_estimate(claim.estimate) if claim.estimate is not None else "-"
        rows.append([str(claim.number), claim.statement, claim.verdict, number, claim.reason])
    return StudyTable(name, "The paper's claims judged on this study's runs (python -m reports.build gives the full "
                            "report)", ["#", "claim", "verdict", "deciding number", "why"], rows,
                      replication_line(data.runs))


def _usable(g: pd.DataFrame) -> str:
    return f"{int(g['ok'].sum())} / {len(g)}"


# -- real_pairs -------------------------------------------------------------------------------------

#: (header, column, interval kind or None) of the real_pairs tables.
REAL_PAIRS_COLUMNS = (
    ("held-out log-lik / frame, within style", metric("heldout_loglik_per_frame/within_style"), "real"),
    ("held-out log-lik / frame, other styles", metric("heldout_loglik_per_frame/other_style"), "real"),
    ("hand height interior error / span", "interior_error", "positive"),
    ("speed relative error (max over theta)", metric("speed_relative_error"), None),
    ("contact-foot speed / captures'", "contact_ratio", "positive"),
    ("skate ratio", metric("skate_ratio_synth"), None),
    ("implausible thetas", metric("implausible_thetas"), None),
)


def real_pairs_tables(data: SweepData) -> list[StudyTable]:
    runs = with_derived(data.runs[~data.runs["crashed"]])
    ok = runs[runs["ok"]]
    header = [h for h, _, _ in REAL_PAIRS_COLUMNS]
    rows = []
    for (method, label), g in run_groups(runs, ["method", "label"]):
        u = g[g["ok"]]
        rows.append([method, label, _usable(g)] + [estimate_cell(u, c, k) for _, c, k in REAL_PAIRS_COLUMNS])
    structures = StudyTable("structures", "Per synthesis method and structure: mean over pairs [interval]",
                            ["synthesis", "structure", "usable / runs"] + header, rows,
                            over_note(first_estimates(ok, [c for _, c, _ in REAL_PAIRS_COLUMNS[:1]]))
                            + " Held-out takes within style: the other take of each training style; other styles: "
                            "takes of styles not trained on. The interior error is against the linear "
                            "interpolation of the pair's measured hand heights; the contact-foot speed is over the "
                            "training takes' own.")
    rows = []
    for (unit, method), g in run_groups(ok[ok["structure"] == "dtg"].sort_values([UNIT_COLUMN, "method", "seed"]),
                                        [UNIT_COLUMN, "method"]):
        rows.append([unit, method, str(g["seed"].nunique())]
                    + [estimate_cell(g, c, k) for _, c, k in REAL_PAIRS_COLUMNS])
    pairs = StudyTable("pairs", "The DTG per training pair and synthesis method: mean over seeds [interval]",
                       ["pair", "synthesis", "seeds"] + header, rows,
                       "Each pair's own figures: intervals over its EM seeds, which measure the optimiser, not the "
                       "data.")
    return [claims_table(data), structures, pairs, deficit_text(data)]


def deficit_text(data: SweepData) -> StudyText:
    """The DTG's held-out deficit on the within-style takes, decomposed from its runs'
    ``heldout_attribution.json`` (:mod:`reports.studies.dtg_generalisation`'s tables; one synthesis
    method's runs, since the fit, and so the attribution, does not depend on it)."""
    judged = one_method(data, judged_method(data.runs))
    df = dtg_generalisation.study_frame(judged.runs[~judged.runs["crashed"]])
    per, dim = dtg_generalisation.decomposition(judged, df, prior="0")
    if per is None:
        return StudyText("deficit", "The DTG's held-out deficit decomposed",
                         "No usable DTG run wrote heldout_attribution.json (metrics.heldout_attribution=true).")
    lines = [f"Over {len(per)} pairs (each pair's seeds averaged first), DTG runs without a prior:", "",
             *dtg_generalisation.decomposition_table(per)]
    if dim is not None:
        lines += ["", "Per body part, the fitted DTG minus the diagonal at the same responsibilities:", "",
                  *dtg_generalisation.body_part_table(dim)]
    return StudyText("deficit", "The DTG's held-out deficit decomposed", "\n".join(lines))


# -- planted_feet -----------------------------------------------------------------------------------

#: The rows of the planted-feet table: (shown method, the runs' synthesis method, locked figures?).
PLANTED_ROWS = (("keypose", "keypose", False), ("mlpg", "mlpg", False), ("mlpg+lock", "mlpg", True),
                ("mlpg+planted", "mlpg+planted", False))


def planted_feet_tables(data: SweepData) -> list[StudyTable]:
    runs = with_derived(data.runs[~data.runs["crashed"]])
    rows, estimates = [], []
    for N in sorted(set(runs["N"].dropna().astype(int))):
        for shown, method, locked in PLANTED_ROWS:
            g = runs[(runs["N"] == N) & (runs["method"] == method)]
            if g.empty or (locked and numbers(g, metric("median_contact_speed_cm_s_synth_locked")).isna().all()):
                continue
            u = g[g["ok"]]
            speed = metric("median_contact_speed_cm_s_synth_locked" if locked else "median_contact_speed_cm_s_synth")
            ratio = "contact_ratio_locked" if locked else "contact_ratio"
            within = (numbers(u, ratio) <= CAPTURES_FACTOR).where(numbers(u, ratio).notna())
            estimates += first_estimates(u, [ratio])
            rows.append([str(N), shown, _usable(g), estimate_cell(u, speed, "positive"), range_cell(u, speed),
                         estimate_cell(u, ratio, "positive"), worst_cell(u, ratio), count_cell(u, within),
                         estimate_cell(u, metric("speed_relative_error")), worst_cell(u, metric("speed_relative_error")),
                         estimate_cell(u, "interior_error", "positive"), worst_cell(u, "interior_error")])
    summary = StudyTable(
        "summary", "Planted feet in the ML trajectory: per N and synthesis",
        ["N", "synthesis", "usable / runs", "median contact-foot speed cm/s", "range over runs",
         "/ captures'", "worst run", f"runs <= {CAPTURES_FACTOR:g}x captures'", "speed relative error",
         "worst run", "hand interior error / span", "worst run"], rows,
        over_note(estimates) + " The contact-foot speed of a run is its mean over the theta grid of each "
        "synthesised motion's median contact-foot speed (calibrated contacts, docs/contacts.md); '/ captures'' divides "
        "it by the training takes' own figure; mlpg+lock is the mlpg runs' synthesis after foot_lock (two-bone IK), "
        "measured beside the raw figure; the speed error is the largest over theta of |forward speed - linear target| "
        "/ target; the hand error the mean interior |hand height - linear target| / span.")
    rows = []
    ok = runs[runs["ok"]]
    for (unit, N, method), g in run_groups(ok.sort_values([UNIT_COLUMN, "N", "method", "seed"]),
                                           [UNIT_COLUMN, "N", "method"]):
        rows.append([unit, str(int(N)), method, str(len(g)), estimate_cell(g, "contact_ratio", "positive"),
                     estimate_cell(g, metric("speed_relative_error")), estimate_cell(g, "interior_error", "positive")])
    pairs = StudyTable("pairs", "Per pair, N and synthesis: mean over seeds [interval]",
                       ["pair", "N", "synthesis", "runs", "contact-foot speed / captures'", "speed relative error",
                        "hand interior error / span"], rows,
                       "Each pair's own figures: intervals over its EM seeds, which measure the optimiser, not the data.")
    return [summary, pairs]


# -- mlpg_takes -------------------------------------------------------------------------------------

def mlpg_takes_tables(data: SweepData) -> list[StudyTable]:
    runs = with_derived(data.runs[~data.runs["crashed"]])
    root = param("features.root")
    mixture = param("synthesis.mixture")
    runs = runs.assign(_root=runs[root].astype(str) if root in runs else "?",
                       _shown=runs["method"].astype(str) + runs[mixture].astype(str).map(
                           lambda m: f" ({m})" if m not in ("", "nan", "None") else "") if mixture in runs
                       else runs["method"])
    rows = []
    for (unit, r, N, shown), g in run_groups(runs.sort_values([UNIT_COLUMN, "_root", "N", "_shown", "seed"]),
                                             [UNIT_COLUMN, "_root", "N", "_shown"]):
        u = g[g["ok"]]
        rows.append([unit, r, str(int(N)), shown, _usable(g),
                     estimate_cell(u, metric("median_contact_speed_cm_s_synth"), "positive"),
                     estimate_cell(u, "contact_ratio", "positive"), estimate_cell(u, metric("skate_ratio_synth")),
                     estimate_cell(u, "forward_speed", "positive"), estimate_cell(u, metric("speed_relative_error"))])
    summary = StudyTable(
        "summary", "Keypose against the ML trajectory on the shared takes",
        ["pair", "root", "N", "synthesis (mixture)", "usable / runs", "median contact-foot speed cm/s",
         "/ captures'", "skate ratio", "forward speed m/s", "speed relative error"], rows,
        "Each row is one pair's: its cells are the mean over that pair's EM seeds with an interval over them, which "
        "measures the optimiser, not the data (one seed: no interval). Each figure is the mean over the theta "
        "grid (0, .25, .5, .75, 1) of the run's synthesised motions; the contact-foot speed is the calibrated "
        "median (docs/contacts.md); the forward speed is the mean of synth_speed over the grid.")
    return [summary]


# -- training_size ----------------------------------------------------------------------------------

def training_size_tables(data: SweepData) -> list[StudyTable]:
    runs = data.runs[~data.runs["crashed"]].copy()
    runs["fpd"] = frames_per_dim(runs)
    runs["singular"] = (runs["outcome"] == "singular").astype(float)
    k = param("data.n_train_takes")
    runs["_K"] = runs[k].astype(str).replace({"None": "all", "null": "all", "nan": "all"}) if k in runs else "all"
    rows = []
    for (label, K, N, M), g in run_groups(runs, ["label", "_K", "N", "M"]):
        tests = []
        for col, what in ((metric("singular_by_rank"), "rank"), (metric("singular_by_condition"), "condition")):
            if numbers(g, col).notna().any():
                tests.append(f"{int((numbers(g, col) > 0).sum())} {what}")
        rows.append([label, K, f"{int(N)}", f"{int(M)}", range_cell(g, metric("n_train_frames"), 4),
                     range_cell(g, "fpd"), f"{int(g['singular'].sum())} / {len(g)}",
                     ", ".join(sorted(set(g["outcome"]))), "; ".join(tests) or "-"])
    control = StudyTable(
        "control", "Claim 1's control: training size against the dimension",
        ["structure", "training takes K", "N", "M", "training frames T", "frames per component / D",
         "singular / runs", "outcomes", "singular by test"], rows,
        "Frames per component is T / (N M) over the pose dimension D (below 1 a full covariance cannot be "
        "estimated from the frames alone); 'singular by test' counts the runs whose failing block was exactly "
        "rank-deficient (rank) or of full rank with a condition number above the bound (condition), where the "
        "runs record it.")
    return [claims_table(data), control]


# -- walker_prior -----------------------------------------------------------------------------------

#: (header, metric, interval kind) of the walker_prior table: the held-out likelihood beside the motion.
WALKER_PRIOR_COLUMNS = (
    ("held-out log-lik / frame", "heldout_loglik_per_frame", "real"),
    ("variance-floor share", "_floor_share", "fraction"),
    ("thetas implausible (of 5)", "implausible_thetas", "positive"),
    ("frames 1 cm under the floor", "floor_penetration_share", "positive"),
    ("ankle accel peak / takes'", "ankle_accel_peak_ratio", "positive"),
    ("swing clearance / takes'", "swing_clearance_ratio", "positive"),
    ("style error against the walker's truth (hand height: cm)", "_walker_style_cm", "positive"),
)


def walker_prior_tables(data: SweepData) -> list[StudyTable]:
    """The DTG with and without its prior on the walker: per (prior, N, synthesis) the held-out
    likelihood and what the synthesis does (the gait checks that make it implausible)."""
    runs = data.runs[~data.runs["crashed"]]
    shrink = param("structure.shrinkage")
    measure = param("data.style_measure")     # tracked in SI units (m); shown as the report shows it (cm)
    scale = runs[measure].map(lambda m: measure_display(m)[0]) if measure in runs else 1.0
    runs = runs.assign(_prior=runs[shrink].astype(str) if shrink in runs else "0.0", _floor_share=floor_share(runs),
                       _walker_style_cm=numbers(runs, metric("walker_style_mae")) * scale)
    rows, estimates = [], []
    for (prior, N, method), g in run_groups(runs.sort_values(["_prior", "N", "method", "seed"]),
                                            ["_prior", "N", "method"]):
        u = g[g["ok"]]
        cols = [m if m.startswith("_") else metric(m) for _, m, _ in WALKER_PRIOR_COLUMNS]
        estimates += first_estimates(u, cols)
        plausible = (numbers(u, metric("implausible_thetas")) == 0).where(numbers(u, metric("implausible_thetas")).notna())
        chosen = range_cell(u, metric("shrinkage_chosen")) if prior == "auto" else prior
        rows.append([prior, chosen, str(int(N)), method, _usable(g), count_cell(u, plausible)]
                    + [estimate_cell(u, c, kind) for c, (_, _, kind) in zip(cols, WALKER_PRIOR_COLUMNS)])
    table = StudyTable(
        "tables", "The DTG on the walker, fitted as the paper does (prior 0) and with its prior (auto)",
        ["prior", "kappa (chosen)", "N", "synthesis", "usable / runs", "runs plausible at every theta"]
        + [h for h, _, _ in WALKER_PRIOR_COLUMNS], rows,
        over_note(estimates) + " A run is plausible when no theta of its grid fails the gait checks "
        "(sdtg.metrics.plausibility: a pose outside the takes' ranges, no steps, stomping, sinking, curving); "
        "the variance-floor share is the report's (claim 2: floored variances over all); the hand height error is "
        "the mean over the theta grid of |synthesised - the walker's exact truth at that theta| (claim 4's yardstick).")
    return [table, claims_table(data)]


STUDIES = {s.name: s for s in (
    Study("real_pairs", "training pairs x structures x seeds x synthesis (issue 20): the claims over pairs",
          real_pairs_tables),
    Study("planted_feet", "pairs x N = 4, 8, 16 x keypose / mlpg / mlpg+planted (+ foot_lock): contact-foot speed",
          planted_feet_tables),
    Study("mlpg_takes", "keypose against the ML trajectory on two pairs, N = 4, 8, heading and global root",
          mlpg_takes_tables),
    Study("training_size", "claim 1's control: training takes x structures x N x M against the dimension",
          training_size_tables),
    Study("dtg_generalisation", "the DTG against diag and PCA on same-style held-out takes, prior or none, its "
          "deficit decomposed", dtg_generalisation.tables),
    Study("singular_control", "full covariances from below D to far above it, as encoded and reduced: rank test "
          "and condition bound apart", singular_control.tables),
    Study("long_walks", "issue 21's judging grid: pairs x DTG / diag / PCA-10 x N x seeds, 10 cycles: gait figures "
          "per (run, theta) against the issue's bounds", long_walks.tables),
    Study("style_control", "issue 23, P = 1: held-out takes placed on the speed / hand-height axis, requests in "
          "physical units, the ramps", style_control.tables),
    Study("style_control_2d", "issue 23, P = 2 (speed, hand height): placement, cross-effects, requests",
          style_control.tables_2d),
    Study("style_reading", "issue 23, P = 1: held-out takes' hand height by the measures' linear or curvature-aware "
          "reading, each take's residual and spread distance", style_control.reading_tables, preset="style_control"),
    Study("style_reading_2d", "issue 23, P = 2: as style_reading with speed and hand height",
          style_control.reading_tables_2d, preset="style_control_2d"),
    Study("style_synthesis", "issue 23, P = 1: requests, ramps and why they miss, keypose against mlpg, the "
          "calibration answering beyond its reach at the fit's peak", style_control.synthesis_tables,
          preset="style_control"),
    Study("walker_prior", "the DTG on the walker with and without its covariance prior: held-out likelihood "
          "against what its synthesis does", walker_prior_tables),
)}


def study(name: str) -> Study:
    """The study view ``name``; a KeyError lists the views."""
    if name not in STUDIES:
        raise KeyError(f"no study view {name!r}; views: {', '.join(sorted(STUDIES))}")
    return STUDIES[name]
