"""A sweep's tracked runs into pandas: ``mlflow.search_runs`` + metric histories + artifacts.

What is read (names from :mod:`experiments.tracking`, documented in ``docs/experiments.md``):

- the sweep's parent run (``sdtg.role = sweep``; its run id is the sweep id);
- its job runs (``sdtg.sweep_id = <id>``, ``sdtg.role = job``) plus the runs an interrupted or
  repeated sweep reused from earlier sweeps (parent tags ``sdtg.reused.<config hash>``);
- per run: every param, metric (final value) and tag, as the columns ``params.*``,
  ``metrics.*`` and ``tags.*`` of ``mlflow.search_runs``; the EM histories
  (:data:`experiments.tracking.HISTORY_METRICS`) with ``MlflowClient.get_metric_history``;
- artifacts on demand (models, synthesised BVH), downloaded into a private cache folder.

Derived columns (the report groups by them): ``run_name``, ``structure``, ``k`` (PCA
components, NaN for other structures), ``label`` (``full``, ``dtg``, ``pca20``, ...),
``N``, ``M``, ``seed``, ``holdout``, ``method`` (``synthesis.method``: ``keypose``, the
paper's, for runs that predate the parameter; ``mlpg``; ``mlpg+planted`` with
``synthesis.planted_feet``), ``outcome``, ``detail``, ``crashed``,
``failed`` (a fit failure: singular, nan, non-monotone), ``ok`` (a usable model), ``reused``.
Rows are sorted (structure, k, hold-out, N, M, method, seed, run id) so the report does not
depend on the order the store returns them in.
"""
from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from reports.errors import CollectError  # noqa: F401  (raised here; defined apart so reports.build can raise it early)
from reports.redaction import redacted, register_store
from reports.replication import UNIT_COLUMN, unit_columns

from experiments.tracking import (ERROR_OUTCOME, HISTORY_METRICS, TAG_CONFIG_HASH, TAG_ERROR, TAG_OUTCOME,
                                  TAG_OUTCOME_DETAIL, TAG_REUSED_PREFIX, TAG_ROLE, TAG_SWEEP_ID)

#: Structures in the order the report shows them (others follow alphabetically).
STRUCTURE_ORDER = ("full", "diag", "tree", "dtg", "pca")
#: Synthesis method of runs that predate ``synthesis.method`` (the paper's two steps).
DEFAULT_METHOD = "keypose"
#: Run statuses whose result is known (a FAILED run is a recorded fit failure or a crash).
DONE_STATUSES = ("FINISHED", "FAILED")


def metric(name: str) -> str:
    """Column of final metric ``name`` in a ``mlflow.search_runs`` frame."""
    return f"metrics.{name}"


def param(name: str) -> str:
    return f"params.{name}"


def tag(name: str) -> str:
    return f"tags.{name}"




@dataclass
class SweepData:
    """Everything the report reads from the tracking store.

    Attributes
    ----------
    tracking_uri : str
    experiment_id, experiment_name : str
    parent : pandas.Series or None
        The sweep's parent run (a row of ``mlflow.search_runs``), None when the report
        covers every run of an experiment that has no sweep.
    runs : pandas.DataFrame
        One row per configuration whose result is known (FINISHED or FAILED).
    incomplete : pandas.DataFrame
        Runs still RUNNING or KILLED (listed, never aggregated).
    histories : pandas.DataFrame
        Columns ``run_id``, ``key``, ``step``, ``value``, sorted.
    n_duplicates : int
        Older runs of a configuration (same config hash) that a newer run replaced.
    """

    tracking_uri: str
    experiment_id: str
    experiment_name: str
    parent: pd.Series | None
    runs: pd.DataFrame
    incomplete: pd.DataFrame
    histories: pd.DataFrame
    n_duplicates: int = 0
    _cache: Path | None = field(default=None, repr=False)
    #: Artifacts that could not be read: (run id, path, reason).  A missing artifact is normal
    #: for older runs; the report lists them all rather than silently using something else.
    artifact_errors: list = field(default_factory=list, repr=False)

    def __post_init__(self):
        # the runs quote their store (parameters, overrides): mask its secret before any rendering
        quoted = [] if self.parent is None else [v for v in self.parent.values if isinstance(v, str)]
        register_store(self.tracking_uri, *quoted)

    @property
    def sweep_id(self) -> str | None:
        return None if self.parent is None else str(self.parent["run_id"])

    # artifacts --------------------------------------------------------------------------
    def artifact(self, run_id: str, path: str) -> Path | None:
        """Local copy of artifact ``path`` (file or folder) of run ``run_id``; None if absent."""
        import mlflow.artifacts
        from mlflow.exceptions import MlflowException

        if self._cache is None:
            self._cache = Path(tempfile.mkdtemp(prefix="sdtg-report-"))
        dst = self._cache / run_id / path
        if dst.exists():
            return dst
        dst.parent.mkdir(parents=True, exist_ok=True)
        try:
            got = mlflow.artifacts.download_artifacts(run_id=run_id, artifact_path=path,
                                                      dst_path=str(self._cache / run_id),
                                                      tracking_uri=self.tracking_uri)
        except (MlflowException, OSError) as exc:
            # redacted before the cut: MLflow's messages quote the tracking URI, credentials included
            first = (redacted(exc).splitlines() or [""])[0]
            self.artifact_errors.append((run_id, path, f"{type(exc).__name__}: {first[:160]}"))
            return None
        got = Path(got)
        if not got.exists():
            self.artifact_errors.append((run_id, path, "not in the run's artifacts"))
            return None
        return got

    def close(self) -> None:
        """Remove the artifact cache."""
        if self._cache is not None:
            shutil.rmtree(self._cache, ignore_errors=True)
            self._cache = None

    def __enter__(self) -> "SweepData":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # views ------------------------------------------------------------------------------
    def ok_runs(self) -> pd.DataFrame:
        """Runs that produced a usable model."""
        return self.runs[self.runs["ok"]]


# -- reading ---------------------------------------------------------------------------------

def _experiment(client, experiment: str):
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        try:
            exp = client.get_experiment(experiment)       # an experiment id
        except Exception:                                 # noqa: BLE001 (mlflow raises several kinds)
            exp = None
    if exp is None:
        names = sorted(e.name for e in client.search_experiments())
        raise CollectError(f"experiment {experiment!r} not found in the tracking store; "
                           f"experiments there: {', '.join(names) or 'none'}")
    return exp


def _search(uri: str, experiment_id: str, filter_string: str) -> pd.DataFrame:
    import mlflow

    previous = mlflow.get_tracking_uri()
    mlflow.set_tracking_uri(uri)
    try:
        df = mlflow.search_runs(experiment_ids=[experiment_id], filter_string=filter_string,
                                output_format="pandas")
    finally:
        mlflow.set_tracking_uri(previous)
    return df


def _parent(uri: str, experiment_id: str, sweep_id: str | None) -> pd.Series | None:
    parents = _search(uri, experiment_id, f"tags.`{TAG_ROLE}` = 'sweep'")
    if sweep_id is not None:
        hit = parents[parents["run_id"] == sweep_id]
        if hit.empty:
            shown = ", ".join(sorted(parents["run_id"])[:8]) if not parents.empty else "none"
            raise CollectError(f"sweep id {sweep_id!r} is not a sweep parent run of this experiment "
                               f"(tag {TAG_ROLE} = sweep); sweep ids there: {shown}")
        return hit.iloc[0]
    if parents.empty:
        return None
    # The newest sweep (ties broken by run id, so the choice never depends on store order).
    parents = parents.sort_values(["start_time", "run_id"], ascending=[False, True], kind="stable")
    return parents.iloc[0]


def _reused_ids(parent: pd.Series) -> list[str]:
    prefix = tag(TAG_REUSED_PREFIX)
    return sorted({str(v) for k, v in parent.items() if k.startswith(prefix) and isinstance(v, str)})


def _in_filter(ids: list[str]) -> str:
    return "attributes.run_id IN (" + ", ".join(f"'{i}'" for i in ids) + ")"


def _num(series: pd.Series) -> pd.Series:
    return pd.to_numeric(series.replace({"null": None, "None": None}), errors="coerce")


def _col(df: pd.DataFrame, name: str) -> pd.Series:
    return df[name] if name in df else pd.Series([None] * len(df), index=df.index, dtype=object)


def derive(df: pd.DataFrame, reused: set | frozenset = frozenset()) -> pd.DataFrame:
    """Add the derived grouping columns (module docstring) and sort the rows."""
    df = df.copy()
    df["run_name"] = _col(df, tag("mlflow.runName")).astype(object)
    df["structure"] = _col(df, param("structure.name")).fillna("?").astype(str)
    k = _num(_col(df, param("structure.n_components")))
    df["k"] = k.where(df["structure"] == "pca")
    block = _col(df, param("structure.block")).fillna("dim").astype(str)
    df["block"] = block
    # PCA on z-scored features (structure.standardize; absent in older runs: the paper's PCA)
    standardized = _col(df, param("structure.standardize")).astype(str) == "True"

    def label(row):
        text = row["structure"]
        if text == "pca" and math.isfinite(row["k"]):
            text += f"{row['k']:g}"
        if text.startswith("pca") and standardized[row.name]:
            text += "z"
        if row["block"] != "dim":
            text += f"[{row['block']}]"
        return text

    df["label"] = df.apply(label, axis=1) if len(df) else pd.Series(dtype=str)
    for col, key in (("N", "hmm.n_states"), ("M", "hmm.n_mix"), ("seed", "hmm.seed")):
        df[col] = _num(_col(df, param(key)))
    holdout = _col(df, param("data.holdout")).astype(object)
    df["holdout"] = holdout.where(~holdout.isin([None, "null", "None"]) & holdout.notna(), "")
    method = _col(df, param("synthesis.method")).astype(object)
    df["method"] = method.where(~method.isin([None, "null", "None"]) & method.notna(), DEFAULT_METHOD).astype(str)
    # planted feet (synthesis.planted_feet) constrain the ML trajectory: a method of its own, never pooled with mlpg
    planted = _col(df, param("synthesis.planted_feet")).astype(str).str.lower().isin(["true", "1"])
    df.loc[planted & (df["method"] == "mlpg"), "method"] = "mlpg+planted"
    df["outcome"] = _col(df, tag(TAG_OUTCOME)).fillna("unknown").astype(str)
    detail = _col(df, tag(TAG_OUTCOME_DETAIL)).astype(object)
    error = _col(df, tag(TAG_ERROR)).astype(object)
    df["detail"] = detail.where(detail.notna(), error).fillna("").astype(str)
    df["crashed"] = df["outcome"] == ERROR_OUTCOME
    fit_failed = _num(_col(df, metric("fit_failed")))
    df["failed"] = (~df["crashed"]) & (fit_failed == 1)
    df["ok"] = (~df["crashed"]) & (fit_failed == 0)
    df["reused"] = df["run_id"].isin(sorted(reused))
    df = pd.concat([df, unit_columns(df)], axis=1) if len(df) else df.assign(
        **{c: pd.Series(dtype=object) for c in unit_columns(df).columns})
    rank = {s: i for i, s in enumerate(STRUCTURE_ORDER)}
    df["_rank"] = df["structure"].map(lambda s: rank.get(s, len(rank)))
    df = df.sort_values(["_rank", "structure", "k", "block", "holdout", "N", "M", "method", UNIT_COLUMN, "seed", "run_id"],
                        na_position="first", kind="stable")
    return df.drop(columns="_rank").reset_index(drop=True)


def _dedupe(df: pd.DataFrame) -> tuple[pd.DataFrame, int]:
    """Keep the newest run of every config hash (a forced rerun replaces the older result)."""
    key = tag(TAG_CONFIG_HASH)
    if key not in df or df.empty:
        return df, 0
    ordered = df.sort_values(["start_time", "run_id"], ascending=[False, True], kind="stable")
    hashes = ordered[key].fillna(ordered["run_id"])
    kept = ordered[~hashes.duplicated()]
    return kept, len(df) - len(kept)


def histories(client, run_ids, keys=HISTORY_METRICS) -> pd.DataFrame:
    """Metric histories of ``run_ids`` as one long frame (run_id, key, step, value), sorted."""
    rows = []
    for rid in sorted(run_ids):
        for key in keys:
            for m in client.get_metric_history(rid, key):
                rows.append((rid, key, int(m.step), int(m.timestamp), float(m.value)))
    df = pd.DataFrame(rows, columns=["run_id", "key", "step", "timestamp", "value"])
    df = df.sort_values(["run_id", "key", "step", "timestamp"], kind="stable")
    return df.drop(columns="timestamp").reset_index(drop=True)


#: Per-iteration histories the report reads (a subset of :data:`experiments.tracking.HISTORY_METRICS`).
REPORT_HISTORIES = ("em.log_likelihood_per_frame", "em.seconds")


def collect(tracking_uri: str, experiment: str = "sdtg", sweep_id: str | None = None,
            history_keys=REPORT_HISTORIES) -> SweepData:
    """Read one sweep (default: the newest) of ``experiment`` from ``tracking_uri``.

    Parameters
    ----------
    tracking_uri : str
        E.g. ``sqlite:////abs/path/mlflow.db`` or ``http://127.0.0.1:5000``.
    experiment : str
        Experiment name (or id).
    sweep_id : str, optional
        Run id of the sweep's parent; default the newest sweep parent.  An experiment
        without any sweep parent is reported as a whole (every job/single run).
    history_keys : sequence of str
        Per-iteration metrics whose histories are read (one query per run and key, so only
        those the report draws).

    Raises
    ------
    CollectError
        No such experiment or sweep, or no finished or failed run to report on.
    """
    from mlflow.tracking import MlflowClient

    if tracking_uri.startswith("sqlite:///"):
        # MLflow would create an empty store at a missing path; a report has nothing to read there.
        db = Path(tracking_uri[len("sqlite:///"):])
        if not db.is_file():
            raise CollectError(f"tracking store {db} does not exist; run a sweep first "
                               "(python -m experiments.run -m ...) or pass --tracking-uri")
    client = MlflowClient(tracking_uri=tracking_uri)
    exp = _experiment(client, experiment)
    parent = _parent(tracking_uri, exp.experiment_id, sweep_id)
    reused: list[str] = []
    if parent is not None:
        sid = str(parent["run_id"])
        runs = _search(tracking_uri, exp.experiment_id,
                       f"tags.`{TAG_SWEEP_ID}` = '{sid}' AND tags.`{TAG_ROLE}` = 'job'")
        reused = _reused_ids(parent)
        if reused:
            extra = pd.concat([_search(tracking_uri, exp.experiment_id, _in_filter(reused[i:i + 100]))
                               for i in range(0, len(reused), 100)], ignore_index=True)
            runs = pd.concat([runs, extra[~extra["run_id"].isin(runs["run_id"])]], ignore_index=True)
    else:
        runs = _search(tracking_uri, exp.experiment_id, f"tags.`{TAG_ROLE}` != 'sweep'")
    if runs.empty:
        where = f"sweep {parent['run_id']}" if parent is not None else f"experiment {exp.name!r}"
        raise CollectError(f"{where} has no runs to report on")
    runs, n_dup = _dedupe(runs)
    runs = derive(runs, set(reused))
    done = runs["status"].isin(DONE_STATUSES)
    finished = runs[done].reset_index(drop=True)
    if finished.empty:
        raise CollectError(f"none of the {len(runs)} runs has finished or failed yet (statuses: "
                           f"{', '.join(sorted(set(runs['status'])))})")
    hist = histories(client, finished["run_id"], history_keys)
    return SweepData(tracking_uri, exp.experiment_id, exp.name, parent, finished,
                     runs[~done].reset_index(drop=True), hist, n_dup)


def thetas_of(df: pd.DataFrame, prefix: str = "synth_measure/") -> list[tuple[float, str]]:
    """Style values of the per-theta metric columns ``metrics.<prefix><theta>``, sorted by value.

    Returns ``(theta, column)`` pairs; only 1-D style labels (``0.25``) are parsed.
    """
    out = []
    lead = metric(prefix)
    for col in df.columns:
        if col.startswith(lead):
            text = col[len(lead):]
            try:
                out.append((float(text), col))
            except ValueError:
                continue
    return sorted(out)
