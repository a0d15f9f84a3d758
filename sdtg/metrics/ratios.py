"""Ratios of a synthesis' figure to the captures' own, refused when the captures' figure is ~0.

A ratio "synthesis / captures" reads as "how many times the captures' amount": it means
nothing when the captures have (almost) none of the quantity.  On the procedural walker, whose
planted feet never move, the captures' median contact-foot speed is 3.8e-13 cm/s (round-off),
and the ratio of a synthesis sliding at 2 cm/s to it printed as 5e12.  Every ratio against the
captures goes through :func:`ratio_to_captures` (one value) or :func:`ratios_to_captures`
(arrays, pandas columns): where the captures' figure is below a stated scale the ratio is NaN,
and the reason says which figure, how small, and below what.

The scales (:data:`RATIO_SCALES`) are the smallest captures' figure a ratio is taken against,
in the figure's physical unit; each is far below what real captures show and far above
round-off.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["RATIO_SCALES", "RatioScale", "ratio_to_captures", "ratios_to_captures", "refusal_reason"]


class RatioScale:
    """The smallest captures' figure a ratio is taken against.

    Parameters
    ----------
    value : float
        In ``unit``; a captures' figure whose magnitude is below it refuses the ratio.
    unit : str
        The figure's physical unit, for the reason string.
    why : str
        What the real captures show beside it (the scale's justification).
    """

    def __init__(self, value: float, unit: str, why: str):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"a ratio scale must be a positive number; got {value!r}")
        self.value, self.unit, self.why = float(value), unit, why

    def __repr__(self) -> str:
        return f"RatioScale({self.value:g} {self.unit})"


#: Per figure (the metric stem), the scale below which its captures' value refuses a ratio.
RATIO_SCALES = {
    # the shared Bandai takes: 1-9 cm/s; the walker's planted feet: 0 (round-off, 1e-13 cm/s)
    "median_contact_speed_cm_s": RatioScale(0.1, "cm/s", "real planted feet move 0.7-9 cm/s (Bandai takes); "
                                                         "1 mm/s is stillness to within capture noise"),
    # the shared takes' peak vertical ankle acceleration: 9-24 m/s^2, 95th percentile 5-17
    "ankle_accel_peak_m_s2": RatioScale(1.0, "m/s^2", "real walks peak at 9-24 m/s^2"),
    "ankle_accel_p95_m_s2": RatioScale(0.5, "m/s^2", "real walks' 95th percentile is 5-17 m/s^2"),
    # 95th-percentile vertical ankle jerk of the shared takes: 90-420 m/s^3
    "ankle_jerk_p95_m_s3": RatioScale(10.0, "m/s^3", "real walks' 95th percentile is 90-420 m/s^3"),
    # median swing peak above the foot's floor: 10-18 cm on the shared takes, 12 cm on the walker
    "swing_clearance_cm": RatioScale(1.0, "cm", "real swings lift the ankle 10-18 cm"),
}


def refusal_reason(name: str, captured: float, scale: "RatioScale | float") -> str:
    """Why the ratio of ``name`` to the captures' figure ``captured`` is not given."""
    s = scale if isinstance(scale, RatioScale) else RatioScale(float(scale), "", "")
    unit = f" {s.unit}" if s.unit else ""
    why = f" ({s.why})" if s.why else ""
    return (f"{name}: the captures' figure {captured:.3g}{unit} is below {s.value:g}{unit}, the least a ratio "
            f"is taken against{why}: ratio refused")


def _scale_of(name: str, scale) -> RatioScale:
    if scale is not None:
        return scale if isinstance(scale, RatioScale) else RatioScale(float(scale), "", "")
    if name not in RATIO_SCALES:
        raise KeyError(f"no ratio scale for {name!r}; pass scale= or use one of {sorted(RATIO_SCALES)}")
    return RATIO_SCALES[name]


def ratio_to_captures(value: float, captured: float, name: str, scale=None) -> tuple[float, str | None]:
    """``value / captured``, or NaN with the reason when the captures' figure is ~0.

    Parameters
    ----------
    value : float
        The synthesis' figure.
    captured : float
        The captures' figure of the same quantity, same unit.
    name : str
        The figure's name (a key of :data:`RATIO_SCALES` unless ``scale`` is given).
    scale : RatioScale or float, optional
        Overrides :data:`RATIO_SCALES` ``[name]``.

    Returns
    -------
    ratio : float
        NaN when either figure is missing (NaN) or ``|captured| < scale``.
    reason : str or None
        Set when the ratio is refused because the captures' figure is below the scale
        (a missing figure gives NaN without a reason: there is nothing to refuse).

    Examples
    --------
    >>> ratio_to_captures(2.0, 3.8e-13, "median_contact_speed_cm_s")[0]
    nan
    >>> ratio_to_captures(6.0, 2.0, "median_contact_speed_cm_s")
    (3.0, None)
    """
    s = _scale_of(name, scale)
    v, c = float(value), float(captured)
    if not (math.isfinite(v) and math.isfinite(c)):
        return math.nan, None
    if abs(c) < s.value:
        return math.nan, refusal_reason(name, c, s)
    return v / c, None


def ratios_to_captures(values, captured, name: str, scale=None):
    """Element-wise :func:`ratio_to_captures` without reasons (arrays or pandas Series).

    Parameters
    ----------
    values, captured : array_like or pandas.Series
        Broadcastable; a Series keeps its index.
    name : str
    scale : RatioScale or float, optional

    Returns
    -------
    ndarray or pandas.Series
        ``values / captured``, NaN where ``|captured|`` is below the scale or either is NaN.
    """
    s = _scale_of(name, scale)
    den = captured.where(abs(captured) >= s.value) if hasattr(captured, "where") else \
        np.where(np.abs(np.asarray(captured, dtype=float)) >= s.value, np.asarray(captured, dtype=float), np.nan)
    return values / den
