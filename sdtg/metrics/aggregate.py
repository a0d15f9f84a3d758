"""Summaries of per-motion (or per-take) values that may be missing.

A measure that cannot exist for one motion (a degenerate synthesis, a failed contact
detection) is NaN or None; the summary over a theta grid or a set of takes is then taken over
the values that exist, so one bad motion does not hide what the others measured.
"""
from __future__ import annotations

import math

import numpy as np


def finite_mean(values) -> float:
    """Mean of the finite values, None and NaN/inf left out; NaN when none is left.

    Parameters
    ----------
    values : iterable of float or None

    Returns
    -------
    float

    Examples
    --------
    >>> finite_mean([1.0, None, float("nan"), 3.0])
    2.0
    """
    a = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    return float(a.mean()) if a.size else math.nan
