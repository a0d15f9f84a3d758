"""Issue 21's long walks judged from the gait figures every run logs per theta (study view ``long_walks``).

Reads the runs of ``experiment=long_walks`` (conf/experiment/long_walks.yaml: three shared pairs x
DTG, diag, PCA-10 x N x seeds, 10 cycles at theta = 0, .25, .5, .75, 1; keypose and a second,
CMU-like skeleton by override) and writes one row per (data, structure, N, synthesis): for each
figure issue 21 judges, the median over (run, theta) [the worst] and the share of (run, theta)
within the issue's bound (:data:`sdtg.metrics.gait_reference.GAIT_TARGETS`), the share meeting
every bound at once, the planted-foot slide against the captures' (per run) and how the
plausibility checks flagged what glides.  Nothing is re-measured: every number is a metric the
pipeline logged (``<figure>/<theta>``, docs/gait.md's definitions).

    python -m reports.studies --study long_walks --tracking-uri sqlite:////abs/long.db
    python -m reports.studies --docs --tracking-uri sqlite:////abs/long.db   # docs/long_walks.md's blocks
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from reports.collect import metric, param
from reports.studies.tables import StudyTable, numbers

from sdtg.metrics.gait_reference import GAIT_TARGETS

#: The planted-foot bound of issue 21: contact-foot speed at most this times the captures'.
SLIDE_FACTOR = 1.5
#: The least captures' median contact-foot speed (cm/s) a slide ratio is taken against
#: (sdtg.metrics.ratios' scale for it): below it the ratio is refused (NaN), never huge.
SLIDE_SCALE_CM_S = 0.1
#: Shown per (run, theta), in order: (column header, logged figure, worst is the max).
JUDGED = (
    ("heading deg/10 m", "heading_change_deg_per_10m", True),
    ("net speed rel. error", "net_speed_relative_error", True),
    ("ankle accel peak / captures'", "ankle_accel_peak_ratio", True),
    ("ankle accel p95 / captures'", "ankle_accel_p95_ratio", True),
    ("frames 1 cm under the floor", "floor_penetration_share", True),
    ("swing clearance / captures'", "swing_clearance_ratio", False),
    ("steps", "steps", False),
)
#: Shown beside them without a bound.
EXTRA = (("deepest cm", "floor_penetration_depth_cm", True), ("ankle jerk p95 / captures'", "ankle_jerk_p95_ratio",
                                                              True),
         # what the model turned before synthesis.heading_hold corrected it (runs with the hold only)
         ("heading before the hold deg/10 m", "heading_unheld_deg_per_10m", True))


def _count_param(params: dict, key: str) -> int:
    """An integer param, 0 where the run did not log it (a run of older code: NaN in the frame)."""
    value = pd.to_numeric(params.get(key), errors="coerce")
    return int(value) if np.isfinite(value) else 0


def synthesis_label(params: dict) -> str:
    """How a run synthesised, from its params (keys without the ``params.`` prefix): the method,
    planted feet and the side terms it used, or the keypose key poses."""
    method = str(params.get("synthesis.method") or "keypose")
    held = " + heading hold" if str(params.get("synthesis.heading_hold")) == "True" else ""
    if method == "keypose":
        bins = _count_param(params, "synthesis.keypose_phase_bins")
        tangents = str(params.get("synthesis.keypose_tangents") or "velocity")
        slopes = "" if tangents in ("velocity", "None", "nan") else f" + {tangents} tangents"
        visits = " per visit" if bins and str(params.get("synthesis.keypose_phase_context")) == "True" else ""
        spacing = pd.to_numeric(params.get("synthesis.keypose_min_key_frames"), errors="coerce")
        spaced = f" >= {spacing:g} frames apart" if bins and np.isfinite(spacing) and spacing > 0 else ""
        return ("keypose" + (f" + {bins} key poses per state{visits}{spaced}" if bins else " (state means)") + slopes
                + _keypose_planting(params) + held)
    planted = str(params.get("synthesis.planted_feet")) == "True"
    label = "mlpg" + (" + planted" if planted else "")
    label += " by style" if planted and str(params.get("synthesis.planted_by_style")) == "True" else ""
    terms = [t for t in ("accelerations", "floor") if str(params.get(f"synthesis.{t}")) == "True"]
    bins = _count_param(params, "synthesis.mean_phase_bins")
    smooth = [w for w, key in (("lines", "mean_phase_interpolate"), ("passes", "mean_phase_passes"))
              if str(params.get(f"synthesis.{key}")) == "True"]
    visits = " per visit" if str(params.get("synthesis.mean_phase_context")) == "True" else ""
    terms += [f"{bins} means per state" + (f" ({', '.join(smooth)})" if smooth else "") + visits] if bins else []
    jump = " + jump cycle" if str(params.get("synthesis.cycle")) == "jump" else ""
    part = pd.to_numeric(params.get("synthesis.min_part_frames"), errors="coerce")
    parts = f" + parts >= {part:g} frames" if np.isfinite(part) and part > 0 else ""
    # runs of a tried, reverted key (the contacts' own spacing; /tmp/h-short/after.db) kept apart
    planted_part = pd.to_numeric(params.get("synthesis.planted_min_part_frames"), errors="coerce")
    if parts and np.isfinite(planted_part) and planted_part != part:
        parts += f" (contacts {planted_part:g})"
    for own, name in (("mean_phase", "means"), ("accelerations", "accelerations")):
        value = pd.to_numeric(params.get(f"synthesis.{own}_min_part_frames"), errors="coerce")
        if np.isfinite(value) and value != (part if np.isfinite(part) else 0):
            parts += f" + {name}' parts >= {value:g} frames"
    return label + (" + " + " + ".join(terms) if terms else " (no side terms)") + held + jump + parts


def _keypose_planting(params: dict) -> str:
    """" + planted (IK ...)" for a keypose run with planted feet (sdtg.synthesis.keypose_planting), else ""."""
    if str(params.get("synthesis.planted_feet")) != "True":
        return ""
    how = ["at the contact height" if str(params.get("synthesis.floor")) == "True" else "own heights"]
    if str(params.get("synthesis.keypose_planted_blend")) == "fade":
        frames = pd.to_numeric(params.get("synthesis.keypose_planted_blend_frames"), errors="coerce")
        how.append(f"faded over {frames:g} frames")
    anchor = str(params.get("synthesis.keypose_planted_anchor"))
    if anchor not in ("landing", "None", "nan"):
        how.append(f"{anchor} anchor")
    return f" + planted by IK ({', '.join(how)})"


def _thetas(runs: pd.DataFrame) -> list[str]:
    prefix = metric("steps/")
    return sorted({c[len(prefix):] for c in runs.columns if c.startswith(prefix)}, key=float)


def theta_frame(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (usable run, theta it logged): the run's grouping and every figure shown."""
    runs = runs[~runs["crashed"] & runs["ok"]] if "ok" in runs else runs
    keys = [k for _, k, _ in JUDGED + EXTRA]
    train = numbers(runs, metric("median_contact_speed_cm_s_train"))
    slide = numbers(runs, metric("median_contact_speed_cm_s_synth")) / train.where(train.abs() >= SLIDE_SCALE_CM_S)
    base = pd.DataFrame({
        "run_id": runs["run_id"],
        "data": runs[param("data.label")].astype(str) if param("data.label") in runs else "?",
        "structure": runs["label"].astype(str), "N": numbers(runs, param("hmm.n_states")),
        "synthesis": [synthesis_label({k[len("params."):]: v for k, v in r.items() if str(k).startswith("params.")})
                      for _, r in runs.iterrows()],
        "pair": runs[param("data.pair_label")].astype(str) if param("data.pair_label") in runs else "?",
        "implausible_thetas": numbers(runs, metric("implausible_thetas")), "slide_ratio": slide})
    frames = []
    for t in _thetas(runs):
        cols = {k: numbers(runs, metric(f"{k}/{t}")) for k in keys}
        frames.append(base.assign(theta=float(t), **cols))
    out = pd.concat(frames, ignore_index=True) if frames else base.iloc[:0].assign(theta=[], **{k: [] for k in keys})
    return out[out["steps"].notna()].reset_index(drop=True)


def _fmt(v: float) -> str:
    if not np.isfinite(v):
        return "-"
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def within(values: pd.Series, key: str) -> pd.Series:
    """Per value: within issue 21's bound of ``key`` (NA where the value is NaN: a refused ratio)."""
    op, bound = GAIT_TARGETS[key]
    v = pd.to_numeric(values, errors="coerce")
    ok = (v <= bound) if op == "<=" else (v >= bound)
    return ok.where(v.notna())


def figure_cell(values: pd.Series, key: str, worst_max: bool) -> str:
    """``median [worst] share%`` of the finite values (the share only for a bounded figure)."""
    v = pd.to_numeric(values, errors="coerce").dropna()
    if v.empty:
        return "-"
    cell = f"{_fmt(float(v.median()))} [{_fmt(float(v.max() if worst_max else v.min()))}]"
    if key in GAIT_TARGETS:
        cell += f" {100.0 * within(v, key).mean():.0f}%"
    return cell


def summary_rows(df: pd.DataFrame) -> list[list[str]]:
    rows = []
    for (data, structure, n, synthesis), g in df.groupby(["data", "structure", "N", "synthesis"], sort=True):
        runs = g.drop_duplicates("run_id")
        cells = [data, structure, str(int(n)), synthesis, str(len(runs))]
        cells += [figure_cell(g[k], k, worst) for _, k, worst in JUDGED]
        every = pd.concat([within(g[k], k) for _, k, _ in JUDGED], axis=1).fillna(False).all(axis=1)
        cells.append(f"{100.0 * every.mean():.0f}%")
        s = runs["slide_ratio"].dropna()
        cells.append(f"{_fmt(float(s.median()))} [{_fmt(float(s.max()))}] {100.0 * (s <= SLIDE_FACTOR).mean():.0f}%"
                     if len(s) else "-")
        gliding = g[g["steps"] < 1]
        per_run = gliding.groupby("run_id").size()
        unflagged = int(sum(max(0, k - int(runs.set_index("run_id").loc[r, "implausible_thetas"]))
                            for r, k in per_run.items()))
        cells.append(f"{len(gliding)} / {unflagged}")
        cells.append(f"{int(runs['implausible_thetas'].sum())} of {len(g)}")
        cells += [figure_cell(g[k], k, worst) for _, k, worst in EXTRA]
        rows.append(cells)
    return rows


def tables(data) -> list:
    """The study's view for :mod:`reports.studies` (``python -m reports.studies --study long_walks``;
    docs blocks ``<!-- study:long_walks/summary -->`` and ``<!-- study:long_walks/keypose -->``, its keypose
    rows alone)."""
    df = theta_frame(data.runs)
    bounds = ", ".join(f"{k} {op} {b:g}" for k, (op, b) in GAIT_TARGETS.items())
    header = (["data", "structure", "N", "synthesis", "runs"] + [h for h, _, _ in JUDGED]
              + ["every bound", f"contact-foot speed / captures' (<= {SLIDE_FACTOR:g}x, per run)",
                 "gliding (run, theta) / unflagged", "implausible thetas"] + [h for h, _, _ in EXTRA])
    n = df["run_id"].nunique()
    note = (f"{n} usable runs, {len(df)} (run, theta). Each cell: the median over (run, theta) [the worst] and the "
            f"share of (run, theta) within issue 21's bound ({bounds}; sdtg.metrics.gait_reference.GAIT_TARGETS); "
            "'every bound' is the share meeting all seven at once (a refused ratio counts as not met). The "
            "contact-foot speed is per run (the mean over its thetas of the calibrated median, over the captures' "
            f"own, refused below {SLIDE_SCALE_CM_S:g} cm/s). Gliding: (run, theta) that do not step (steps 0); "
            "unflagged: those the run's implausible_thetas does not cover. Figures as logged per run and theta "
            "(docs/gait.md).")
    keypose = df[df["synthesis"].str.startswith("keypose")]
    return [StudyTable("summary", "Issue 21's judging grid: per data, structure, N and synthesis", header,
                       summary_rows(df), note),
            # the keypose rows alone (docs block long_walks/keypose: the paper's curve with planted feet)
            StudyTable("keypose", "Issue 21's judging grid, the keypose rows: per data, structure, N and synthesis",
                       header, summary_rows(keypose), note)]


__all__ = ["JUDGED", "SLIDE_FACTOR", "figure_cell", "summary_rows", "synthesis_label", "tables", "theta_frame",
           "within"]
