"""Direct and cross effects of style dimensions on their measures over a grid (P >= 2)."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.metrics.style_axes import cross_effect_ratios, style_effects


def test_the_effects_of_a_known_linear_map_are_recovered():
    S = np.array([[0.6, 0.05], [-0.02, 0.12]])          # speed: 0.6 m/s per theta_0; hand: 12 cm per theta_1
    g = np.array([(a, b) for a in np.linspace(0, 1, 3) for b in np.linspace(0, 1, 3)])
    measured = g @ S.T + np.array([0.9, 0.3])
    np.testing.assert_allclose(style_effects(g, measured), S, atol=1e-12)
    r = cross_effect_ratios(S)
    assert r[0, 1] == pytest.approx(0.05 / 0.6) and r[1, 0] == pytest.approx(0.02 / 0.12)
    assert np.isnan(np.diag(r)).all()


def test_a_nonlinear_response_gives_the_least_squares_slope():
    # measure 0 = theta_0^2 on theta_0 in {0, .5, 1}: the least-squares slope through (0,0), (.5,.25), (1,1) is 1
    g = np.array([(a, b) for a in (0.0, 0.5, 1.0) for b in (0.0, 1.0)])
    measured = np.column_stack([g[:, 0] ** 2, 2.0 * g[:, 1]])
    S = style_effects(g, measured)
    assert S[0, 0] == pytest.approx(1.0) and S[0, 1] == pytest.approx(0.0, abs=1e-12)
    assert S[1, 1] == pytest.approx(2.0)


def test_a_grid_along_one_dimension_only_is_refused():
    g = np.column_stack([np.linspace(0, 1, 5), np.zeros(5)])
    with pytest.raises(ValueError, match="do not span"):
        style_effects(g, g)
