"""Sweep data from hand-made run tables, for tests of the report's rules and claims."""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from reports.collect import SweepData, derive


def sweep_data(rows) -> SweepData:
    """A :class:`SweepData` of the given run rows (dicts of ``params.*``/``metrics.*``/``tags.*``),
    derived as the report derives tracked runs, with no history."""
    df = derive(pd.DataFrame(rows))
    return SweepData("sqlite://", "1", "test", None, df, df.iloc[0:0],
                     pd.DataFrame(columns=["run_id", "key", "step", "value"]))


def t_interval(values):
    """The 95 % Student-t interval of the mean, computed here by scipy (the tests' reference)."""
    v = np.asarray(values, dtype=float)
    return stats.t.interval(0.95, len(v) - 1, loc=v.mean(), scale=stats.sem(v))
