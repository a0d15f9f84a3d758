"""Intervals over seeds, and the one aggregation rule every number of the report follows.

Aggregation rule (stated in the report): a quantity of a group of runs (e.g. "skate ratio
of the DTG runs") is first averaged, per seed, over that seed's runs in the group (the
configurations the group spans: states, mixture sizes, ...); the report then gives the
mean of those per-seed values and a two-sided Student-t interval over seeds,

    mean +/- t_{(1+level)/2, n-1} * s / sqrt(n),   s the sample standard deviation,

so every interval is "over seeds", as the paper's claims are checked against seed noise.
With fewer than two seeds there is no interval (NaN bounds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

#: Confidence level of every interval in the report.
LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """Mean over seeds with its t-interval.

    Attributes
    ----------
    mean : float
        Mean of the per-seed values (NaN when there is none).
    lo, hi : float
        Interval bounds (NaN with fewer than two seeds).
    n : int
        Number of seeds that contributed a finite value.
    values : tuple of float
        The per-seed values, in seed order.
    """

    mean: float
    lo: float
    hi: float
    n: int
    values: tuple = ()

    @property
    def has_interval(self) -> bool:
        return self.n >= 2 and math.isfinite(self.lo) and math.isfinite(self.hi)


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
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1); got {level}")
    a = np.asarray(values, dtype=float).ravel()
    a = a[np.isfinite(a)]
    n = int(a.size)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0, ())
    mean = float(a.mean())
    if n < 2:
        return Estimate(mean, math.nan, math.nan, n, tuple(a.tolist()))
    half = float(stats.t.ppf(0.5 + level / 2.0, n - 1) * a.std(ddof=1) / math.sqrt(n))
    return Estimate(mean, mean - half, mean + half, n, tuple(a.tolist()))


def per_seed(df: pd.DataFrame, column: str, seed_column: str = "seed") -> pd.Series:
    """Per-seed mean of ``column`` over the rows of ``df`` (NaN rows ignored), sorted by seed."""
    if df.empty or column not in df:
        return pd.Series(dtype=float)
    values = pd.to_numeric(df[column], errors="coerce")
    return values.groupby(df[seed_column]).mean().dropna().sort_index()


def seed_estimate(df: pd.DataFrame, column: str, seed_column: str = "seed",
                  level: float = LEVEL) -> Estimate:
    """:func:`t_interval` over the per-seed means of ``column`` (the report's aggregation rule)."""
    return t_interval(per_seed(df, column, seed_column).to_numpy(), level)


def paired_difference(a: pd.Series, b: pd.Series, level: float = LEVEL) -> Estimate:
    """Interval of ``a - b`` over the seeds both per-seed series have (paired by seed)."""
    common = a.index.intersection(b.index).sort_values()
    return t_interval((a.loc[common] - b.loc[common]).to_numpy(), level)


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
    if not est.has_interval:
        return f"{format_number(est.mean, digits)} (1 seed)"
    return f"{format_number(est.mean, digits)} [{format_number(est.lo, digits)}, {format_number(est.hi, digits)}]"
