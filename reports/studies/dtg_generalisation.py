"""The DTG's generalisation study: held-out log-likelihood within style, and its decomposition.

Reads the runs of ``experiment=dtg_generalisation`` (conf/experiment/dtg_generalisation.yaml) from a
tracking store and writes the Markdown of ``docs/dtg_generalisation.md``:

    python -m reports.studies --study dtg_generalisation --tracking-uri sqlite:////abs/studies.db
    python -m reports.studies --docs --tracking-uri sqlite:////abs/studies.db   # docs/dtg_generalisation.md's block

The unit of replication is the training pair: a quantity is averaged over the EM seeds of a pair
first, then the mean and a Student-t 95 % interval are taken over pairs.  The decomposition reads
each DTG run's ``heldout_attribution.json`` (:mod:`experiments.attribution_record`): the held-out
emission of covariance variants at that run's own responsibilities and means, so each row differs
from the fitted DTG in one respect only.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from reports.collect import collect, metric, param
from reports.stats import format_number, t_interval
from reports.studies.tables import StudyText

WITHIN = "heldout_loglik_per_frame/within_style"
OTHER = "heldout_loglik_per_frame/other_style"
#: Decomposition rows: variant of heldout_attribution.json -> what it changes against the fitted DTG.
VARIANTS = (
    ("fitted", "the run's DTG (its own EM fit)"),
    ("dtg", "DTG refitted to the training scatters at the run's responsibilities"),
    ("dtg_greedy", "the greedy search's graph only"),
    ("dtg_tree_embedded", "the tree-embedded graph only"),
    ("dtg_no_floor", "no variance floor"),
    ("dtg_oracle_graph", "graph learned on the held-out scatters, blocks on the training ones"),
    ("dtg_oracle_blocks", "the training graph, blocks estimated on the held-out scatters"),
    ("tree", "Chow-Liu tree"),
    ("diag", "diagonal"),
    ("dtg_prior_10", "DTG with a prior of 10 pseudo-frames"),
    ("dtg_prior_100", "DTG with a prior of 100 pseudo-frames"),
    ("diag_prior_10", "diagonal with a prior of 10 pseudo-frames"),
    ("diag_prior_100", "diagonal with a prior of 100 pseudo-frames"),
    ("full_prior_10", "full with a prior of 10 pseudo-frames"),
    ("full_prior_100", "full with a prior of 100 pseudo-frames"),
)
#: Joint -> body part, for the per-dimension table.
BODY_PARTS = {"Hips": "root (hips)", "Spine": "torso", "Chest": "torso", "Neck": "head", "Head": "head",
              "Shoulder_L": "arms", "UpperArm_L": "arms", "LowerArm_L": "arms", "Hand_L": "arms",
              "Shoulder_R": "arms", "UpperArm_R": "arms", "LowerArm_R": "arms", "Hand_R": "arms",
              "UpperLeg_L": "legs", "LowerLeg_L": "legs", "Foot_L": "legs",
              "UpperLeg_R": "legs", "LowerLeg_R": "legs", "Foot_R": "legs"}


def study_frame(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per run: label, prior setting, pair, seed, outcome and the held-out metrics."""
    def col(name):
        return runs[name] if name in runs else pd.Series([np.nan] * len(runs), index=runs.index)

    shrink = col(param("structure.shrinkage")).astype(object).fillna("0.0").astype(str)
    pair = col(param("data.pair_label")).astype(object)
    pair = pair.where(pair.notna(), col(param("data.pair")).astype(object)).fillna("?").astype(str)
    out = pd.DataFrame({
        "run_id": runs["run_id"], "label": runs["label"],
        "prior": shrink.map(lambda s: "auto" if s == "auto" else f"{float(s):g}"),
        "pair": pair, "seed": runs["seed"], "ok": runs["ok"], "outcome": runs["outcome"],
        "within": pd.to_numeric(col(metric(WITHIN)), errors="coerce"),
        "other": pd.to_numeric(col(metric(OTHER)), errors="coerce"),
        "chosen": pd.to_numeric(col(metric("shrinkage_chosen")), errors="coerce"),
        "floor_uses": pd.to_numeric(col(metric("floor_uses")), errors="coerce"),
    })
    out.loc[~out["ok"], ["within", "other"]] = np.nan
    return out


def per_pair(df: pd.DataFrame, column: str) -> pd.DataFrame:
    """Mean over each pair's seeds of ``column``, one column per (label, prior), one row per pair."""
    return df.pivot_table(index="pair", columns=["label", "prior"], values=column, aggfunc="mean")


def _estimate(values) -> str:
    est = t_interval(np.asarray(values, dtype=float))
    if est.n == 0:
        return "-"
    if not est.has_interval:
        return f"{format_number(est.mean, 4)} ({est.n} pair{'s' if est.n != 1 else ''})"
    return f"{format_number(est.mean, 4)} [{format_number(est.lo, 4)}, {format_number(est.hi, 4)}]"


def _order(labels) -> list:
    rank = {"full": 0, "diag": 1, "tree": 2, "dtg": 3}
    return sorted(labels, key=lambda s: (rank.get(s, 4), int(s[3:]) if s.startswith("pca") and s[3:].isdigit() else 0, s))


def heldout_table(df: pd.DataFrame, column: str = "within") -> list[str]:
    """Markdown rows: per (structure, prior), held-out log-likelihood per frame over pairs, runs ok,
    and the median kappa chosen."""
    table = per_pair(df, column)
    lines = ["| structure | prior (kappa) | held-out log-likelihood per frame, mean over pairs [95 % t] | "
             "pairs | runs ok | kappa chosen (median, range) |", "|---|---|---:|---:|---:|---|"]
    for label in _order(df["label"].unique()):
        for prior in sorted(df.loc[df["label"] == label, "prior"].unique(), key=lambda p: (p == "auto", p)):
            g = df[(df["label"] == label) & (df["prior"] == prior)]
            values = table[(label, prior)].dropna() if (label, prior) in table else pd.Series(dtype=float)
            chosen = g["chosen"].dropna()
            kappa = "-" if chosen.empty else (f"{format_number(chosen.median())} "
                                               f"({format_number(chosen.min())} to {format_number(chosen.max())})")
            lines.append(f"| {label} | {prior} | {_estimate(values)} | {len(values)} | "
                         f"{int(g['ok'].sum())} / {len(g)} | {kappa} |")
    return lines


def comparison_table(df: pd.DataFrame, column: str = "within") -> list[str]:
    """Markdown rows: the DTG against diag and the best PCA of the same prior setting, pair by pair."""
    table = per_pair(df, column)
    lines = ["| DTG prior | against | pairs where the DTG is at least as good | DTG minus it, mean over pairs [95 % t] |",
             "|---|---|---:|---:|"]
    for prior in sorted({p for _, p in table.columns}, key=lambda p: (p == "auto", p)):
        if ("dtg", prior) not in table:
            continue
        dtg = table[("dtg", prior)]
        rivals = {}
        if ("diag", prior) in table:
            rivals[f"diag, prior {prior}"] = table[("diag", prior)]
        pcas = [c for c in table.columns if c[0].startswith("pca") and c[1] == prior]
        if pcas:
            rivals[f"best PCA per pair ({', '.join(c[0] for c in pcas)}), prior {prior}"] = table[pcas].max(axis=1)
        if prior != "0" and ("diag", "0") in table:
            rivals["diag, prior 0 (today's default)"] = table[("diag", "0")]
        for name, rival in rivals.items():
            both = pd.concat([dtg, rival], axis=1).dropna()
            wins = int((both.iloc[:, 0] >= both.iloc[:, 1]).sum())
            lines.append(f"| {prior} | {name} | {wins} / {len(both)} | {_estimate(both.iloc[:, 0] - both.iloc[:, 1])} |")
    return lines


def _attribution(data, run_id: str) -> dict | None:
    path = data.artifact(run_id, "heldout_attribution.json")
    return None if path is None else json.loads(Path(path).read_text())


def _group(record: dict, kind: str) -> dict | None:
    groups = record.get("groups", {})
    return groups.get(kind) or (groups.get("all") if kind == "within_style" and len(groups) == 1 else None)


def decomposition(data, df: pd.DataFrame, prior: str = "0", kind: str = "within_style"):
    """Per pair (seeds averaged): each variant's held-out emission per frame minus the diagonal
    variant's, from the DTG runs of ``prior``; and the per-dimension DTG-minus-diag terms."""
    rows, dims, names = [], [], None
    for _, run in df[(df["label"] == "dtg") & (df["prior"] == prior) & df["ok"]].iterrows():
        record = _attribution(data, run["run_id"])
        group = None if record is None else _group(record, kind)
        if group is None:
            continue
        variants = group["variants"]
        base = variants["diag"]["emission_per_frame"]
        rows.append({"pair": run["pair"], "seed": run["seed"],
                     **{k: variants[k]["emission_per_frame"] - base for k, _ in VARIANTS if k in variants}})
        fitted = np.array([np.nan if v is None else v for v in variants["fitted"]["per_dimension"]], dtype=float)
        diag = np.array([np.nan if v is None else v for v in variants["diag"]["per_dimension"]], dtype=float)
        dims.append(pd.Series(fitted - diag, index=record["feature_names"]).rename(run["pair"]))
        names = record["feature_names"]
    if not rows:
        return None, None
    per = pd.DataFrame(rows).groupby("pair").mean(numeric_only=True).drop(columns="seed")
    dim = pd.concat(dims, axis=1).T.groupby(level=0).mean() if names else None
    return per, dim


def decomposition_table(per: pd.DataFrame) -> list[str]:
    lines = ["| covariance at the DTG run's responsibilities | held-out emission per frame minus diagonal's, "
             "mean over pairs [95 % t] |", "|---|---:|"]
    for key, text in VARIANTS:
        if key in per:
            lines.append(f"| `{key}`: {text} | {_estimate(per[key].dropna())} |")
    return lines


def body_part_table(dim: pd.DataFrame, n_worst: int = 8) -> list[str]:
    """Per body part and quantity: the DTG-minus-diag held-out terms summed over the part's dimensions."""
    parts = {}
    for name in dim.columns:
        joint, quantity = name.split(".")[:2]
        kind = "rotation" if quantity == "rot" else "angular velocity" if quantity == "angvel" else "root translation"
        parts.setdefault((BODY_PARTS.get(joint, joint), kind), []).append(name)
    lines = ["| body part | quantity | dims | DTG minus diag, nats per frame (mean over pairs [95 % t]) |",
             "|---|---|---:|---:|"]
    for (part, kind), cols in sorted(parts.items(), key=lambda kv: dim[kv[1]].sum(axis=1).mean()):
        lines.append(f"| {part} | {kind} | {len(cols)} | {_estimate(dim[cols].sum(axis=1))} |")
    worst = dim.mean(axis=0).sort_values()[:n_worst]
    lines += ["", f"The {n_worst} dimensions that lose most (DTG minus diag, mean over pairs): "
              + ", ".join(f"`{k}` {format_number(v, 3)}" for k, v in worst.items()) + "."]
    return lines


def markdown_of(data) -> str:
    """The Markdown of the study from its collected runs (a :class:`reports.collect.SweepData`): the
    tables; the prose around them lives in the docs page."""
    df = study_frame(data.runs)
    pairs = sorted(df["pair"].unique())
    out = [f"Runs: {len(df)} ({int(df['ok'].sum())} usable) in experiment `{data.experiment_name}`"
           + (f", sweep `{data.sweep_id}`" if data.sweep_id else "") + f"; {len(pairs)} training pairs "
           f"({', '.join(pairs)}), seeds {', '.join(str(int(s)) for s in sorted(df['seed'].dropna().unique()))}.",
           "", "### Held-out log-likelihood per frame, same-style held-out takes", "",
           *heldout_table(df, "within"), "", "### The DTG against diag and the best PCA, pair by pair", "",
           *comparison_table(df, "within")]
    if df["other"].notna().any():
        out += ["", "### Held-out log-likelihood per frame, takes of other styles (extrapolation)", "",
                *heldout_table(df, "other")]
    for prior in sorted(df.loc[df["label"] == "dtg", "prior"].unique(), key=lambda p: (p == "auto", p)):
        per, dim = decomposition(data, df, prior)
        if per is None:
            continue
        out += ["", f"### Decomposition of the DTG's held-out deficit (DTG runs with prior {prior})", "",
                *decomposition_table(per)]
        if dim is not None:
            out += ["", f"### Where it is lost: per body part (DTG runs with prior {prior}, fitted DTG against "
                    "the diagonal at the same responsibilities)", "", *body_part_table(dim)]
    if data.artifact_errors:
        out += ["", f"({len(data.artifact_errors)} artifacts could not be read and are left out.)"]
    return "\n".join(out) + "\n"


def tables(data) -> list:
    """The study's view for :mod:`reports.studies` (``python -m reports.studies --study
    dtg_generalisation``; docs block ``<!-- study:dtg_generalisation/tables -->``)."""
    return [StudyText("tables", "Held-out log-likelihood within style, the DTG against diag and PCA, and its "
                                "deficit decomposed", markdown_of(data))]


def build(tracking_uri: str, experiment: str = "dtg_generalisation", sweep_id: str | None = None) -> str:
    """The Markdown of the study from the runs of MLflow experiment ``experiment`` (the newest sweep,
    or ``sweep_id``)."""
    with collect(tracking_uri, experiment, sweep_id, history_keys=()) as data:
        return markdown_of(data)
