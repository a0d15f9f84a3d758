"""The unit of replication: what a number's interval is over, and the nested mean that feeds it.

An interval says how far a number would move if the study were done again; what "again" means
depends on what differs between the runs of a group:

- **several training data units** -- pairs of takes (the run param ``data.pair_label``, e.g.
  ``normal_001+musical_002``, or the training takes' names ``data.train.<i>.name``), other
  training sets, or data sets (``data.label``): the interval is over the units.
  Seeds are nested inside units: a group's runs are first averaged per (unit, seed) over the
  configurations the group spans, then per unit over its seeds, and the interval is over those
  per-unit means ("over 5 pairs, 3 seeds each");
- **one data unit whose data follow the seed** (the procedural walker: ``data.seed`` is
  ``hmm.seed``, so each seed draws new walker noise): over seeds, each a new draw of the data and
  of EM's start;
- **one data unit, fixed data** (one pair of real takes): over EM seeds only -- the seeds change
  the optimiser's start, not the data, so the interval measures the optimiser, not the data.

:func:`unit_columns` derives the columns :func:`reports.collect.derive` adds (:data:`UNIT_COLUMN`,
:data:`UNIT_KIND_COLUMN`, :data:`SEEDED_DATA_COLUMN`); :func:`nested_means` is the nested mean;
:class:`Replication` says in words what the interval is over (every verdict and table note
carries it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

#: Derived column: the training data unit of each run ("" when the run names none).
UNIT_COLUMN = "data_unit"
#: Derived column: what a unit is -- "pair" (``data.pair_label``, or two training takes), "training set"
#: (the training takes' names), "data set" (``data.label`` only) or "".
UNIT_KIND_COLUMN = "data_unit_kind"
#: Derived column: True where the run's data are drawn from its seed (``data.seed`` = ``hmm.seed``).
SEEDED_DATA_COLUMN = "data_from_seed"
_PLURAL = {"pair": "pairs", "data set": "data sets", "training set": "training sets", "seed": "seeds", "run": "runs"}
_SEPARATORS = "_-. "


def plural(word: str, n: int) -> str:
    """``word`` for ``n`` of it: ``1 pair``, ``5 pairs``."""
    return f"{n} {word if n == 1 else _PLURAL.get(word, word + 's')}"


def _text(series: pd.Series) -> pd.Series:
    """Param values as text, "" where absent (MLflow stores a missing param as NaN or 'None')."""
    s = series.astype(object)
    return s.where(s.notna() & ~s.isin(["None", "null", "nan", ""]), "").astype(str)


def _short_names(names: list[str]) -> list[str]:
    """Take names without their extension and the prefix every one of them shares (cut at a separator)."""
    stems = [n[:-4] if n.lower().endswith(".bvh") else n for n in names]
    if len(set(stems)) < 2:
        return stems
    prefix = ""
    for chars in zip(*stems):
        if len(set(chars)) > 1:
            break
        prefix += chars[0]
    cut = max(prefix.rfind(c) for c in _SEPARATORS)
    prefix = prefix[:cut + 1] if cut >= 0 else ""
    return [st[len(prefix):] for st in stems]


def _training_takes(df: pd.DataFrame) -> tuple[pd.Series, pd.Series]:
    """(each run's training takes as ``a+b`` in training order, how many), from ``data.train.<i>.name``."""
    cols = sorted((int(c.split(".")[3]), c) for c in df.columns
                  if c.startswith("params.data.train.") and c.endswith(".name") and c.split(".")[3].isdigit())
    if not cols:
        return pd.Series("", index=df.index, dtype=object), pd.Series(0, index=df.index)
    names = pd.DataFrame({i: _text(df[c]) for i, c in cols}, index=df.index)
    every = sorted({v for v in names.to_numpy().ravel() if v})
    short = dict(zip(every, _short_names(every)))
    joined = names.apply(lambda r: "+".join(short[v] for v in r if v), axis=1)
    return joined.astype(str), (names != "").sum(axis=1)


def unit_columns(df: pd.DataFrame) -> pd.DataFrame:
    """The three derived replication columns of a ``mlflow.search_runs`` frame (same index).

    A run's unit is its ``data.pair_label`` when it has one, else its training takes' short names
    joined (``normal_001+musical_002``), else its ``data.label``, else "".  When the runs span
    several data sets the unit is prefixed ``<label>/`` so that units of two data sets never merge.
    The kind is "pair" for a pair label or two training takes, "training set" for other take sets,
    "data set" when only the data set's label names the data.  ``data_from_seed`` is True where the
    run's ``data.seed`` param equals its ``hmm.seed`` (the walker's noise follows the EM seed).
    """
    def param(key):
        col = f"params.{key}"
        return _text(df[col]) if col in df else pd.Series("", index=df.index, dtype=object)

    pair, label = param("data.pair_label"), param("data.label")
    takes, n_takes = _training_takes(df)
    unit = pair.where(pair != "", takes)
    kind = pd.Series("", index=df.index, dtype=object)
    kind[label != ""] = "data set"
    kind[(unit != "")] = "training set"
    kind[(pair != "") | ((pair == "") & (n_takes == 2))] = "pair"
    kind[unit == ""] = kind[unit == ""].where(label[unit == ""] == "", "data set")
    if label[label != ""].nunique() > 1:
        unit = label + "/" + unit
    unit = unit.where(unit != "", label)
    data_seed, hmm_seed = (pd.to_numeric(param(k), errors="coerce") for k in ("data.seed", "hmm.seed"))
    seeded = data_seed.notna() & (data_seed == hmm_seed)
    return pd.DataFrame({UNIT_COLUMN: unit.astype(str), UNIT_KIND_COLUMN: kind.astype(str),
                         SEEDED_DATA_COLUMN: seeded.astype(bool)}, index=df.index)


@dataclass(frozen=True)
class Replication:
    """What an interval is over.

    Attributes
    ----------
    unit : str
        ``"pair"``, ``"training set"``, ``"data set"`` (intervals over data units), ``"seed"``
        (over seeds) or ``"run"`` (a rate over runs).
    n : int
        How many of them the interval is over.
    per_unit : tuple of int
        With data units: how many seeds (``member``) each unit contributed.
    member : str
        What a unit's values are averaged over first: ``"seed"``, or ``"run"`` for a rate.
    data_from_seed : bool
        Over seeds: each seed drew new data as well as a new EM start (the walker).
    only_unit : str
        The one data unit's name when there is a single one ("" if unnamed or several).
    """

    unit: str
    n: int
    per_unit: tuple = ()
    member: str = "seed"
    data_from_seed: bool = False
    only_unit: str = ""

    @property
    def over_data(self) -> bool:
        """True when the interval is over training data units (pairs, data sets)."""
        return self.unit in ("pair", "training set", "data set")

    def describe(self) -> str:
        """What follows "over" in a verdict: ``5 pairs, 3 seeds each (each pair's seeds averaged
        first)``, ``3 EM seeds of one training set (...): the interval measures the optimiser, not the data``."""
        if self.over_data:
            counts = sorted(set(self.per_unit)) or [0]
            each = (f"{plural(self.member, counts[0])} each" if len(counts) == 1
                    else f"{counts[0]}-{counts[-1]} {_PLURAL[self.member]} each")
            first = "rate taken first" if self.member == "run" else f"{_PLURAL[self.member]} averaged first"
            return f"{plural(self.unit, self.n)}, {each} (each {self.unit}'s {first})"
        named = f" ({self.only_unit})" if self.only_unit else ""
        if self.unit == "run":
            if self.data_from_seed:
                return f"{plural('run', self.n)}, each seed a new draw of the data (data.seed follows hmm.seed)"
            return (f"{plural('run', self.n)} of one training set{named}: runs that share their data, so the "
                    "interval measures the optimiser, not the data")
        if self.data_from_seed:
            return f"{plural('seed', self.n)}, each a new draw of the data (data.seed follows hmm.seed) and of EM's start"
        return (f"{self.n} EM seed{'s' if self.n != 1 else ''} of one training set{named}: the seeds change EM's "
                "start, not the data, so the interval measures the optimiser, not the data")


def nested_means(frame: pd.DataFrame) -> tuple[pd.Series, Replication]:
    """The values an interval is computed over, and what they are.

    Parameters
    ----------
    frame : pandas.DataFrame
        Columns ``unit`` (str), ``seed``, ``value`` (float; NaN rows are dropped), and
        optionally ``seeded`` (bool: the run's data follow its seed).

    Returns
    -------
    values : pandas.Series
        With two or more units: one mean per unit (the mean over the unit's seeds of each seed's
        mean over its rows), indexed by unit.  Else one mean per seed (over its rows), indexed by seed.
    replication : Replication
    """
    f = frame.loc[np.isfinite(pd.to_numeric(frame["value"], errors="coerce").astype(float))].copy()
    f["value"] = f["value"].astype(float)
    f["unit"] = f["unit"].astype(str)
    units = sorted(set(f["unit"]))
    if len(units) > 1:
        per_seed = f.groupby(["unit", "seed"], sort=True)["value"].mean()
        values = per_seed.groupby(level="unit", sort=True).mean()
        seeds = tuple(int(per_seed.loc[u].size) for u in values.index)
        kinds = sorted(set(f["kind"].astype(str)) - {""}) if "kind" in f else []
        return values, Replication(kinds[0] if len(kinds) == 1 else "data set", int(values.size), seeds)
    values = f.groupby("seed", sort=True)["value"].mean()
    seeded = bool("seeded" in f and len(f) and f["seeded"].all() and values.size > 1)
    return values, Replication("seed", int(values.size), data_from_seed=seeded,
                               only_unit=units[0] if units else "")


def frame_of(df: pd.DataFrame, values: pd.Series, seed_column: str = "seed") -> pd.DataFrame:
    """The ``unit, kind, seed, seeded, value`` frame of :func:`nested_means` for rows ``df`` and ``values``."""
    def col(name, default):
        return df[name] if name in df else pd.Series(default, index=df.index)

    return pd.DataFrame({"unit": col(UNIT_COLUMN, "").astype(str), "kind": col(UNIT_KIND_COLUMN, "").astype(str),
                         "seed": df[seed_column] if seed_column in df else 0,
                         "seeded": col(SEEDED_DATA_COLUMN, False).astype(bool),
                         "value": pd.to_numeric(values, errors="coerce")}, index=df.index)


def seeds_draw_data(df: pd.DataFrame) -> bool:
    """True when every run's data follow its seed and the runs have more than one seed (the walker)."""
    return bool(SEEDED_DATA_COLUMN in df and len(df) and df[SEEDED_DATA_COLUMN].all()
                and "seed" in df and df["seed"].nunique() > 1)


def units_of(df: pd.DataFrame) -> list[str]:
    """The distinct data units of the runs, sorted ("" when they name none)."""
    return sorted(set(df[UNIT_COLUMN].astype(str))) if UNIT_COLUMN in df and len(df) else []


def replication_of(df: pd.DataFrame) -> Replication:
    """What an interval over the runs of ``df`` is over (every run counted, values ignored)."""
    return nested_means(frame_of(df, pd.Series(0.0, index=df.index)))[1]


def replication_line(runs: pd.DataFrame) -> str:
    """One sentence on what the intervals over ``runs`` are over: their data units and seeds."""
    units = [u for u in units_of(runs) if u]
    seeds = sorted(set(runs["seed"].dropna().astype(int))) if "seed" in runs and len(runs) else []
    kinds = sorted(set(runs[UNIT_KIND_COLUMN].astype(str)) - {""}) if UNIT_KIND_COLUMN in runs else []
    kind = kinds[0] if len(kinds) == 1 else "data set"
    if len(units) > 1:
        shown = ", ".join(units[:6]) + (f", and {len(units) - 6} more" if len(units) > 6 else "")
        return (f"These runs come from {plural(kind, len(units))} ({shown}) with {plural('seed', len(seeds))} "
                f"each at most: every interval is over the {_PLURAL[kind]}.")
    named = f" ({units[0]})" if units else ""
    if SEEDED_DATA_COLUMN in runs and len(runs) and runs[SEEDED_DATA_COLUMN].all() and len(seeds) > 1:
        return (f"These runs come from one data source{named} whose data each seed draws anew "
                f"({plural('seed', len(seeds))}): intervals are over seeds, each a new draw of the data and of EM's start.")
    return (f"These runs come from one training set{named} and {plural('seed', len(seeds))}: intervals are over EM "
            "seeds, which change the optimiser's start, not the data, so they measure the optimiser, not the data.")
