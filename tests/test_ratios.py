"""Ratios to the captures are refused, never printed, when the captures' figure is ~0 (issue 21)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from sdtg.metrics.ratios import RATIO_SCALES, RatioScale, ratio_to_captures, ratios_to_captures


def test_a_ratio_to_a_real_figure_is_the_quotient():
    assert ratio_to_captures(57.0, 19.0, "ankle_accel_peak_m_s2") == (3.0, None)
    assert ratio_to_captures(-2.0, 0.5, "x", scale=0.1) == (-4.0, None)


def test_a_ratio_to_round_off_is_refused_with_what_and_why():
    """The walker's captures' median contact-foot speed, 3.8e-13 cm/s: NaN, and the reason names the
    figure, its value and the 0.1 cm/s scale."""
    r, why = ratio_to_captures(2.4, 3.8e-13, "median_contact_speed_cm_s")
    assert math.isnan(r)
    assert why.startswith("median_contact_speed_cm_s: the captures' figure 3.8e-13 cm/s is below 0.1 cm/s")
    assert why.endswith("ratio refused")
    r, why = ratio_to_captures(2.4, -0.05, "median_contact_speed_cm_s")     # the magnitude counts
    assert math.isnan(r) and why


def test_a_missing_figure_is_nan_without_a_reason():
    assert math.isnan(ratio_to_captures(float("nan"), 5.0, "swing_clearance_cm")[0])
    assert ratio_to_captures(3.0, float("nan"), "swing_clearance_cm")[1] is None


def test_arrays_and_series_are_refused_element_wise():
    captured = pd.Series([5.0, 3.8e-13, 0.1, float("nan")], index=list("abcd"))
    out = ratios_to_captures(pd.Series([10.0, 2.0, 0.3, 1.0], index=list("abcd")), captured,
                             "median_contact_speed_cm_s")
    assert list(out.index) == list("abcd")
    np.testing.assert_allclose(out.to_numpy(), [2.0, np.nan, 3.0, np.nan], rtol=1e-15)
    np.testing.assert_array_equal(ratios_to_captures(np.array([4.0, 4.0]), np.array([2.0, 0.5]), "x", scale=1.0),
                                  [2.0, np.nan])


def test_every_scale_is_positive_and_unknown_names_are_refused():
    assert all(isinstance(s, RatioScale) and s.value > 0 and s.unit for s in RATIO_SCALES.values())
    with pytest.raises(KeyError, match="no ratio scale for 'speed'"):
        ratio_to_captures(1.0, 1.0, "speed")
    with pytest.raises(ValueError, match="positive"):
        RatioScale(0.0, "cm", "")
