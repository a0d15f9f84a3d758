"""Which runs a number is taken from: configurations, synthesis methods, the representative runs.

Shared by the claims (:mod:`reports.claims`) and the report's fixed sections
(:mod:`reports.sections`): a sweep over ``synthesis.method`` repeats every fit once per
method, so fit numbers count each fit once and no number pools two methods.
"""
from __future__ import annotations

from dataclasses import replace

import pandas as pd

from reports.collect import DEFAULT_METHOD, SweepData, metric, param
from reports.replication import UNIT_COLUMN

#: The paper's configuration (N states, M components), preferred for the representative runs.
PAPER_CONFIG = (4, 2)
#: The synthesis that uses the covariance structure (sdtg.synthesis.mlpg).
STRUCTURED_SYNTHESIS = "mlpg"
#: The ML trajectory with the states' planted feet (synthesis.planted_feet): the most complete synthesis.
PLANTED_SYNTHESIS = "mlpg+planted"
#: The syntheses that are maximum-likelihood trajectories (use each structure's covariance), in the
#: order the claims prefer them: with planted feet when the sweep has them.
ML_SYNTHESES = (PLANTED_SYNTHESIS, STRUCTURED_SYNTHESIS)
#: The paper's synthesis (Hermite curve through the state means), judged on when there is no ML trajectory.
PAPER_SYNTHESIS = DEFAULT_METHOD
#: What each synthesis method uses, as the report says it.
SYNTHESIS_NOTES = {"mlpg": "the maximum-likelihood trajectory, which uses each structure's covariance",
                   "mlpg+planted": "the maximum-likelihood trajectory with the contact feet planted, which uses "
                                   "each structure's covariance",
                   "keypose": "the paper's Hermite curve through the state means, which the covariance never "
                              "touches"}


def _param_text(df: pd.DataFrame, key: str) -> pd.Series:
    col = param(key)
    if col not in df:
        return pd.Series("", index=df.index)
    return df[col].astype(object).where(df[col].notna(), "").astype(str)


def config_key(df: pd.DataFrame, with_method: bool = True) -> pd.Series:
    """(N, M, hold-out, EM initialisation, covariance tying, training takes, data unit[, synthesis
    method]) of each run as one string, for matching configurations across structures.

    The training data unit (:data:`reports.replication.UNIT_COLUMN`: the pair, the data set) and
    the training size (``data.n_train_takes``) are part of it, so that a run is only ever paired
    with runs trained on the same takes.  The synthesis method is part of the configuration (runs
    of different methods are never one configuration); ``with_method=False`` leaves it out, to
    pair each method's run of the same fit.
    """
    unit = df[UNIT_COLUMN].astype(str) if UNIT_COLUMN in df else pd.Series("", index=df.index)
    key = df["N"].astype("Int64").astype(str) + "/" + df["M"].astype("Int64").astype(str) + "/" + \
        df["holdout"].astype(str) + "/" + _param_text(df, "hmm.init") + "/" + _param_text(df, "hmm.covariance_tying") \
        + "/" + _param_text(df, "data.n_train_takes") + "/" + unit
    if with_method:
        key = key + "/" + (df["method"].astype(str) if "method" in df else DEFAULT_METHOD)
    return key


def methods_present(runs: pd.DataFrame) -> list[str]:
    """Synthesis methods of the runs that did not crash: keypose, mlpg, mlpg+planted, then others alphabetically."""
    if "method" not in runs:
        return [DEFAULT_METHOD] if len(runs) else []
    found = set(runs.loc[~runs["crashed"], "method"].astype(str)) if "crashed" in runs else set(runs["method"])
    order = [PAPER_SYNTHESIS, STRUCTURED_SYNTHESIS, PLANTED_SYNTHESIS]
    return [m for m in order if m in found] + sorted(found - set(order))


def judged_method(runs: pd.DataFrame) -> str:
    """The synthesis method the claims are judged on: the ML trajectory when the sweep has it (the
    synthesis that uses the covariance structure; with planted feet when present, :data:`ML_SYNTHESES`),
    else keypose, else the only method present."""
    present = methods_present(runs)
    for m in (*ML_SYNTHESES, PAPER_SYNTHESIS):
        if m in present:
            return m
    return present[0] if present else PAPER_SYNTHESIS


def is_ml_trajectory(method: str) -> bool:
    """True for the syntheses that solve for the maximum-likelihood trajectory (:data:`ML_SYNTHESES`)."""
    return method in ML_SYNTHESES


def one_method(data: SweepData, method: str | None = None) -> SweepData:
    """``data`` with the runs of one synthesis method only (default :func:`judged_method`).

    A sweep over ``synthesis.method`` repeats every fit once per method (the fit does not depend
    on it): the fit claims count each fit once this way, and no number pools two methods.
    """
    if "method" not in data.runs:
        return data
    method = judged_method(data.runs) if method is None else method
    return replace(data, runs=data.runs[data.runs["method"] == method])


def method_scope(data: SweepData, method: str, what: str = "runs counted") -> tuple[str, str]:
    """Evidence line naming the synthesis method a claim's runs were taken from."""
    present = methods_present(data.runs)
    if len(present) > 1:
        return (what, f"synthesis.method = {method} only (the sweep has {', '.join(present)}: it repeats each fit "
                      "once per method, and no number pools two methods)")
    return (what, f"synthesis.method = {method} (the only method in the sweep)")


def representative(data: SweepData) -> pd.DataFrame:
    """Usable runs of one configuration, one per seed, for the regenerated paper figures.

    The DTG (the paper's model) at the paper's N = 4, M = 2 if present; else the DTG
    configuration with the most seeds, nearest to N M = 8; else the same among all usable
    runs.  One synthesis method: the judged one (:func:`judged_method`).  Returns the runs
    sorted by seed (empty when nothing fitted).
    """
    ok = data.ok_runs()
    ok = ok[ok["holdout"] == ""] if (ok["holdout"] == "").any() else ok
    if "method" in ok and len(ok):
        judged = judged_method(data.runs)
        ok = ok[ok["method"] == judged] if (ok["method"] == judged).any() else ok
    pool = ok[ok["structure"] == "dtg"] if (ok["structure"] == "dtg").any() else ok
    if pool.empty:
        return pool
    pool = pool.assign(_cfg=config_key(pool))
    groups = []
    for (label, n, m, cfg), g in pool.groupby(["label", "N", "M", "_cfg"], sort=True):
        paper = (int(n), int(m)) == PAPER_CONFIG
        groups.append((not paper, -g["seed"].nunique(), abs(n * m - 8), str(label), n, m, str(cfg), g))
    best = sorted(groups, key=lambda t: t[:7])[0][-1]
    return best.drop(columns="_cfg").sort_values(["seed", "run_id"]).drop_duplicates("seed")


#: The evidence row of a claim that leaves out runs whose synthesis is implausible.
IMPLAUSIBLE_EVIDENCE = ("runs excluded: synthesis implausible at some theta (implausible_thetas > 0: a pose outside "
                        "the takes' ranges, or it does not step, stomps, sinks or curves, sdtg.metrics.plausibility)")


def plausible_mask(runs: pd.DataFrame) -> pd.Series:
    """True for runs whose synthesis passed the plausibility checks (``implausible_thetas == 0``: the
    pose ranges and, since issue 21, the gait checks), False where some theta failed them, NA where
    the run predates the check."""
    v = pd.to_numeric(runs.get(metric("implausible_thetas"), pd.Series(float("nan"), index=runs.index)),
                      errors="coerce")
    return (v == 0).where(v.notna())
