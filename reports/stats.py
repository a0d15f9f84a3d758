"""Intervals over replicates, and the one aggregation rule every number of the report follows.

Aggregation rule (stated in the report): a quantity of a group of runs (e.g. "skate ratio
of the DTG runs") is first averaged, per seed, over that seed's runs in the group (the
configurations the group spans: states, mixture sizes, ...).  When the runs come from several
training data units (pairs of takes, data sets: :mod:`reports.replication`), the seeds are
nested inside units: each unit's value is the mean of its seeds' values, and the interval is
over units; with one data unit it is over seeds (and says that it then measures the optimiser,
not the data, unless each seed also draws new data).  The report gives the mean of those
replicate values and an interval whose method respects the quantity's range
(:data:`KINDS` says which quantity is which; the method and the replicates are named beside
every interval):

- ``real`` (unbounded: log-likelihoods, paired differences): two-sided Student-t over the
  replicates, ``mean +/- t_{(1+level)/2, n-1} * s / sqrt(n)``;
- ``positive`` (>= 0: seconds, cm, errors) and ``fraction`` (in [0, 1]: skate ratio) and
  ``r2`` (<= 1): percentile bootstrap of the mean over the replicates (:data:`N_BOOTSTRAP`
  resamples, fixed seed), so both bounds lie inside the range of the replicate values and hence
  inside the quantity's range (with few replicates it cannot be wider than their own spread);
- ``rate`` (a 0/1 outcome per run): with one data unit, the Wilson score interval of k
  successes in n runs, pooled over the group's runs (:func:`wilson_interval`), inside [0, 1] by
  construction, and a difference of two rates by Newcombe's hybrid score interval
  (:func:`newcombe_difference`); with several data units, each unit's rate over its runs first,
  then the bootstrap over units (a difference: Student-t over the units' paired differences,
  :func:`rate_difference`).

With fewer than two replicates (or runs, for a rate) there is no interval (NaN bounds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
from scipy import stats

from reports.replication import (UNIT_COLUMN, UNIT_KIND_COLUMN, Replication, frame_of, nested_means, plural,
                                 seeds_draw_data)

#: Confidence level of every interval in the report.
LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """Mean over replicates (seeds, or data units) with its interval.

    Attributes
    ----------
    mean : float
        Mean of the replicate values (NaN when there is none).
    lo, hi : float
        Interval bounds (NaN with fewer than two replicates).
    n : int
        Number of replicates that contributed a finite value (runs, for a Wilson rate).
    values : tuple of float
        The replicate values, in seed (or unit) order.
    method : str
        Key of :data:`METHODS`: how the interval was computed.
    replication : Replication or None
        What the interval is over (:mod:`reports.replication`); None: ``n`` seeds (runs for a
        Wilson or Newcombe rate), nothing more known.
    """

    mean: float
    lo: float
    hi: float
    n: int
    values: tuple = ()
    method: str = "t"
    replication: Replication | None = None

    @property
    def has_interval(self) -> bool:
        return self.n >= 2 and math.isfinite(self.lo) and math.isfinite(self.hi)

    @property
    def unit(self) -> str:
        """What one replicate is: ``seed``, ``run``, ``pair``, ``data set``."""
        if self.replication is not None:
            return self.replication.unit
        return "run" if self.method in ("wilson", "newcombe") else "seed"

    @property
    def over(self) -> str:
        """What the interval is over, in words (``5 pairs, 3 seeds each (...)``; ``3 seeds``)."""
        return self.replication.describe() if self.replication is not None else plural(self.unit, self.n)

    def replicated(self, replication: Replication | None) -> "Estimate":
        """This estimate, saying it is over ``replication``."""
        return replace(self, replication=replication)


def _finite_values(values, level: float) -> tuple[np.ndarray, int]:
    """The finite entries of ``values`` (flattened) and their count; ``level`` checked."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1); got {level}")
    a = np.asarray(values, dtype=float).ravel()
    a = a[np.isfinite(a)]
    return a, int(a.size)


def t_interval(values, level: float = LEVEL) -> Estimate:
    """Mean and two-sided Student-t interval of ``values`` (non-finite entries dropped).

    Parameters
    ----------
    values : array_like
        One value per seed.
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    Estimate
    """
    a, n = _finite_values(values, level)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0, ())
    mean = float(a.mean())
    if n < 2:
        return Estimate(mean, math.nan, math.nan, n, tuple(a.tolist()))
    half = float(stats.t.ppf(0.5 + level / 2.0, n - 1) * a.std(ddof=1) / math.sqrt(n))
    return Estimate(mean, mean - half, mean + half, n, tuple(a.tolist()))


#: Interval methods, as named in the report (what they are over is the estimate's :attr:`Estimate.over`).
METHODS = {"t": "Student-t", "bootstrap": "percentile bootstrap",
           "wilson": "Wilson score", "newcombe": "Newcombe hybrid score",
           "max": "worst case (deterministic)"}
#: Resamples of the percentile bootstrap, and its fixed seed (the report is reproducible).
N_BOOTSTRAP = 4000
BOOTSTRAP_SEED = 0

#: Range of each tracked quantity (metric name or per-theta prefix) -> interval kind.
KINDS = {
    **{m: "positive" for m in (
        "fit_seconds", "compile_seconds", "seconds_per_iter", "peak_memory_mb", "n_iter", "floor_uses", "ridge_uses",
        "covariance_keeps", "unidentified_components", "implausible_thetas",
        "penetration_max_cm", "penetration_mean_cm", "penetration_max_cm_train",
        "slide_speed_cm_s_synth", "slide_speed_cm_s_train", "median_contact_speed_cm_s_synth",
        "median_contact_speed_cm_s_train", "median_contact_speed_cm_s_synth_locked", "contact_speed_ratio",
        "contact_speed_ratio_locked", "interp_mae", "interp_max_error",
        "interp_relative_error", "speed_relative_error", "reproduce_style_error", "reproduce_dtw_mpjpe_cm",
        "walker_mpjpe_cm", "walker_style_mae", "heldout_dtw_mpjpe_cm", "heldout_style_error",
        "heldout_style_estimate_error", "synth_frames", "synth_speed/", "synth_speed_target/",
        "interior_error", "rel_error",
        # gait over a long look (sdtg.metrics.gait_reference.GAIT_KEYS, mean over the theta grid)
        "heading_change_deg_per_10m", "net_speed_relative_error", "ankle_accel_peak_ratio", "ankle_accel_p95_ratio",
        "ankle_jerk_p95_ratio", "floor_penetration_depth_cm", "swing_clearance_ratio", "cadence_steps_per_s",
        # the same shown in the report's unit (hand height in cm)
        "interp_mae_shown", "interp_max_error_shown", "walker_style_mae_shown")},
    **{m: "fraction" for m in ("skate_ratio_synth", "skate_ratio_train", "skate_ratio_synth_locked",
                               "penetration_ratio",
                               "penetration_ratio_train", "rotation_out_of_range_max",
                               "straightness", "floor_penetration_share", "steps", "lateral_crossing_share")},
    "interp_r2": "r2",
}


def kind_of(column: str) -> str:
    """Interval kind of a column (``metrics.<name>`` or a bare name; ``real`` if unknown)."""
    name = column[len("metrics."):] if column.startswith("metrics.") else column
    if name in KINDS:
        return KINDS[name]
    for prefix, kind in KINDS.items():
        if prefix.endswith("/") and name.startswith(prefix):
            return kind
    return "real"


def bootstrap_interval(values, level: float = LEVEL, n_boot: int = N_BOOTSTRAP,
                       seed: int = BOOTSTRAP_SEED) -> Estimate:
    """Mean and percentile-bootstrap interval of the mean of ``values`` (non-finite dropped).

    Resamples with replacement ``n_boot`` times (numpy ``default_rng(seed)``); the bounds are
    the ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of the resampled means, so they
    lie within [min, max] of the values (the valid range of any bounded quantity).
    """
    a, n = _finite_values(values, level)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0, (), "bootstrap")
    mean = float(a.mean())
    if n < 2:
        return Estimate(mean, math.nan, math.nan, n, tuple(a.tolist()), "bootstrap")
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, n, size=(n_boot, n))].mean(axis=1)
    lo, hi = np.quantile(means, [0.5 - level / 2.0, 0.5 + level / 2.0])
    # Round-off of the resampled means must not step outside the values' own range.
    lo, hi = float(np.clip(lo, a.min(), a.max())), float(np.clip(hi, a.min(), a.max()))
    return Estimate(mean, lo, hi, n, tuple(a.tolist()), "bootstrap")


def wilson_interval(successes: int, n: int, level: float = LEVEL) -> Estimate:
    """Rate ``successes / n`` with its Wilson score interval (Wilson 1927).

    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``, z the standard normal
    ``(1 + level) / 2`` quantile; inside [0, 1] by construction.  No interval for n < 2.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1); got {level}")
    n, k = int(n), float(successes)
    if n <= 0:
        return Estimate(math.nan, math.nan, math.nan, 0, (), "wilson")
    if not 0 <= k <= n:
        raise ValueError(f"successes must lie in [0, n = {n}]; got {successes}")
    p = k / n
    if n < 2:
        return Estimate(p, math.nan, math.nan, n, (p,), "wilson")
    lo, hi = _wilson_bounds(k, n, float(stats.norm.ppf(0.5 + level / 2.0)))
    return Estimate(p, lo, hi, n, (p,), "wilson")


def _wilson_bounds(k: float, n: int, z: float) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # Exactly 0 (1) when no (every) run succeeded: the closed form's round-off must not hide it.
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def newcombe_difference(k1: int, n1: int, k2: int, n2: int, level: float = LEVEL) -> Estimate:
    """Difference of two independent rates ``k1/n1 - k2/n2`` with Newcombe's hybrid score interval.

    Newcombe (1998), method 10: with Wilson bounds (l_i, u_i) of each rate,
    ``d - sqrt((p1 - l1)^2 + (u2 - p2)^2)`` and ``d + sqrt((u1 - p1)^2 + (p2 - l2)^2)``;
    inside [-1, 1].  No interval when either rate has fewer than two runs.
    """
    if min(n1, n2) <= 0:
        return Estimate(math.nan, math.nan, math.nan, 0, (), "newcombe")
    p1, p2 = k1 / n1, k2 / n2
    d = p1 - p2
    if min(n1, n2) < 2:
        return Estimate(d, math.nan, math.nan, min(n1, n2), (p1, p2), "newcombe")
    z = float(stats.norm.ppf(0.5 + level / 2.0))
    l1, u1 = _wilson_bounds(k1, n1, z)
    l2, u2 = _wilson_bounds(k2, n2, z)
    lo = d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2)
    hi = d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)
    return Estimate(d, max(-1.0, lo), min(1.0, hi), min(n1, n2), (p1, p2), "newcombe")


def interval(values, kind: str = "real", level: float = LEVEL) -> Estimate:
    """The interval of :data:`KINDS` kind ``kind`` over per-seed ``values`` (not for rates)."""
    if kind in ("positive", "fraction", "r2"):
        return bootstrap_interval(values, level)
    return t_interval(values, level)


def per_seed(df: pd.DataFrame, column: str, seed_column: str = "seed") -> pd.Series:
    """Per-seed mean of ``column`` over the rows of ``df`` (NaN rows ignored), sorted by seed.

    Ignores data units: :func:`per_replicate` nests seeds inside them.
    """
    if df.empty or column not in df:
        return pd.Series(dtype=float)
    values = pd.to_numeric(df[column], errors="coerce")
    return values.groupby(df[seed_column]).mean().dropna().sort_index()


def per_replicate(df: pd.DataFrame, column: str, seed_column: str = "seed") -> tuple[pd.Series, Replication]:
    """The replicate values of ``column`` over the rows of ``df`` and what they are
    (:func:`reports.replication.nested_means`): per-unit means of per-seed means with several
    data units, else per-seed means."""
    if df.empty or column not in df:
        return pd.Series(dtype=float), Replication("seed", 0)
    return nested_means(frame_of(df, df[column], seed_column))


def seed_estimate(df: pd.DataFrame, column: str, seed_column: str = "seed",
                  level: float = LEVEL, kind: str | None = None) -> Estimate:
    """The interval over the replicate values of ``column`` (the report's aggregation rule):
    over data units when the rows span several (seeds nested inside), else over seeds.

    ``kind`` (default :func:`kind_of` the column) picks the method: ``rate`` gives
    :func:`rate_estimate`; ``positive``/``fraction``/``r2`` the bootstrap; else t.
    """
    kind = kind_of(column) if kind is None else kind
    if kind == "rate":
        return rate_estimate(df, column, level)
    values, rep = per_replicate(df, column, seed_column)
    return interval(values.to_numpy(), kind, level).replicated(rep)


def _rates_per_unit(df: pd.DataFrame, column: str) -> tuple[pd.Series, pd.Series]:
    """(0/1 outcomes of ``column`` as floats, each row's data unit) over the rows with a value."""
    v = pd.to_numeric(df[column], errors="coerce") if column in df else pd.Series(math.nan, index=df.index)
    unit = df[UNIT_COLUMN].astype(str) if UNIT_COLUMN in df else pd.Series("", index=df.index)
    keep = v.notna()
    return (v[keep] > 0.5).astype(float), unit[keep]


def _unit_kind(df: pd.DataFrame) -> str:
    kinds = sorted(set(df[UNIT_KIND_COLUMN].astype(str)) - {""}) if UNIT_KIND_COLUMN in df else []
    if len(kinds) == 1:
        return kinds[0]
    # pairs among larger take sets (claim 1's training-size control) are all training sets of one data set
    return "training set" if kinds and set(kinds) <= {"pair", "training set"} else "data set"


def rate_estimate(df: pd.DataFrame, column: str, level: float = LEVEL) -> Estimate:
    """The rate of a 0/1 ``column`` over the rows (runs) of ``df``, with its interval.

    One data unit: the Wilson interval over the runs.  Several: each unit's rate over its runs,
    then the percentile bootstrap over the units (runs of one unit share their data: they are
    not independent draws of the rate).
    """
    if df.empty or column not in df:
        return Estimate(math.nan, math.nan, math.nan, 0, (), "wilson")
    v, unit = _rates_per_unit(df, column)
    units = sorted(set(unit))
    if len(units) > 1:
        rates = v.groupby(unit, sort=True).mean()
        counts = tuple(int(n) for n in v.groupby(unit, sort=True).size())
        rep = Replication(_unit_kind(df), int(rates.size), counts, member="run")
        return bootstrap_interval(rates.to_numpy(), level).replicated(rep)
    est = wilson_interval(int(v.sum()), len(v), level)
    return est.replicated(Replication("run", est.n, data_from_seed=seeds_draw_data(df),
                                      only_unit=units[0] if units else ""))


def rate_difference(a: pd.DataFrame, b: pd.DataFrame, column: str, column_b: str | None = None,
                    level: float = LEVEL) -> Estimate:
    """The rate of 0/1 ``column`` over runs ``a`` minus that of ``column_b`` (default the same) over runs ``b``.

    One data unit (over both): Newcombe's hybrid score interval over the runs.  Several: per data
    unit present on both sides, the unit's rate in ``a`` minus its rate in ``b``, then the
    Student-t interval over those paired differences, clipped to [-1, 1].
    """
    column_b = column if column_b is None else column_b
    va, ua = _rates_per_unit(a, column)
    vb, ub = _rates_per_unit(b, column_b)
    units = sorted(set(ua) | set(ub))
    if len(units) > 1:
        ra, rb = va.groupby(ua, sort=True).mean(), vb.groupby(ub, sort=True).mean()
        common = ra.index.intersection(rb.index).sort_values()
        d = (ra.loc[common] - rb.loc[common]).to_numpy()
        counts = tuple(int(n) for n in (va.groupby(ua).size().loc[common] + vb.groupby(ub).size().loc[common]))
        e = t_interval(d, level)
        if e.has_interval:
            e = replace(e, lo=max(-1.0, e.lo), hi=min(1.0, e.hi))
        # named by the units it is over: those on both sides (a unit on one side only drops out)
        paired = pd.concat([a.loc[ua.index[ua.isin(common)]], b.loc[ub.index[ub.isin(common)]]])
        return e.replicated(Replication(_unit_kind(paired if len(paired) else pd.concat([a, b])), e.n, counts,
                                        member="run"))
    est = newcombe_difference(int(va.sum()), len(va), int(vb.sum()), len(vb), level)
    both = pd.concat([a, b])
    return est.replicated(Replication("run", len(va) + len(vb), data_from_seed=seeds_draw_data(both),
                                      only_unit=units[0] if units else ""))


def paired_replicates(a: pd.DataFrame, b: pd.DataFrame, column: str, keys, level: float = LEVEL) -> Estimate:
    """``column`` of runs ``a`` minus runs ``b``, matched on ``keys`` (columns both carry, e.g. the
    configuration) plus data unit and seed; the differences then follow the aggregation rule
    (averaged per seed, per unit) and get a Student-t interval over the replicates."""
    keys = list(keys)

    def side(df):
        f = frame_of(df, df[column] if column in df else pd.Series(math.nan, index=df.index))
        for k in keys:
            f[k] = df[k].to_numpy()
        return f.dropna(subset=["value"]).groupby(["unit", "kind", "seed", "seeded", *keys], as_index=False)[
            "value"].mean()

    if a.empty or b.empty:
        return t_interval([])
    m = side(a).merge(side(b), on=["unit", "kind", "seed", "seeded", *keys], suffixes=("_a", "_b"))
    m["value"] = m["value_a"] - m["value_b"]
    values, rep = nested_means(m)
    return t_interval(values.to_numpy(), level).replicated(rep)


def paired_difference(a: pd.Series, b: pd.Series, level: float = LEVEL,
                      replication: Replication | None = None) -> Estimate:
    """Interval of ``a - b`` over the replicates both series have (paired by index: seed, or unit)."""
    common = a.index.intersection(b.index).sort_values()
    e = t_interval((a.loc[common] - b.loc[common]).to_numpy(), level)
    return e if replication is None else e.replicated(replace(replication, n=e.n))


def format_number(value, digits: int = 4) -> str:
    """``value`` to ``digits`` significant digits; ``-`` for a missing value."""
    if value is None:
        return "-"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(v):
        return "-"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v == 0:
        return "0"
    return f"{v:.{digits}g}"


def format_estimate(est: Estimate, digits: int = 4) -> str:
    """``mean [lo, hi]`` (or just the mean without an interval; ``-`` when empty)."""
    if est.n == 0:
        return "-"
    if est.method == "max":
        return f"{format_number(est.mean, digits)} (worst of {est.n})"
    if not est.has_interval:
        return f"{format_number(est.mean, digits)} ({plural(est.unit, est.n)})"
    return f"{format_number(est.mean, digits)} [{format_number(est.lo, digits)}, {format_number(est.hi, digits)}]"



def format_range(values) -> str:
    """``lo to hi`` of the finite ``values`` (one number when they are all equal; ``-`` when none is)."""
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    if not a.size:
        return "-"
    lo, hi = a.min(), a.max()
    return format_number(lo) if lo == hi else f"{format_number(lo)} to {format_number(hi)}"
