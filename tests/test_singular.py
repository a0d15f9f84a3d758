"""What "singular" means: the rank test and the condition bound, measured apart.

Constructed blocks with a known rank and known eigenvalues check the diagnostics (against
numpy's matrix_rank); real fits check that a full covariance fed fewer frames than dimensions
fails the rank test and is flagged as singular for lack of data, while one with plenty of frames
and a tiny-variance dimension (a hinge) fails only the unit-dependent condition bound.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.exceptions import SingularCovarianceError
from sdtg.metrics import classify_fit
from sdtg.model import StyleHMM
from sdtg.structure import StructuredGaussian
from sdtg.structure.diagnostics import covariance_diagnostics


def test_rank_deficiency_matches_numpy_matrix_rank():
    rng = np.random.default_rng(0)
    for D, r in ((6, 6), (6, 4), (10, 3)):
        A = rng.normal(size=(D, r))
        C = A @ A.T
        d = covariance_diagnostics(C)
        assert d.rank == np.linalg.matrix_rank(C, hermitian=True) == r
        assert d.rank_deficiency == D - r
        assert d.failed_test(1e12) == ("rank" if r < D else None)


def test_a_tiny_variance_trips_the_condition_bound_but_not_the_correlations():
    C = np.diag([900.0, 1.0, 1e-11])          # cm/s squared beside a hinge's rad squared
    d = covariance_diagnostics(C)
    assert d.rank_deficiency == 0
    assert d.condition_number == pytest.approx(9e13)
    assert d.correlation_condition_number == pytest.approx(1.0)
    assert d.failed_test(1e12) == "condition"
    with pytest.raises(SingularCovarianceError) as err:
        StructuredGaussian.from_dense(C)
    e = err.value
    assert (e.test, e.rank_deficiency) == ("condition", 0)
    assert e.correlation_condition_number == pytest.approx(1.0)


def test_a_near_dependence_shows_in_the_correlations():
    rho = 1 - 1e-9
    C = np.array([[4.0, 2 * rho], [2 * rho, 1.0]])     # x2 = x1 / 2 up to 1e-9
    d = covariance_diagnostics(C)
    # correlation matrix [[1, rho], [rho, 1]]: eigenvalues 1 +- rho
    assert d.correlation_condition_number == pytest.approx((1 + rho) / (1 - rho), rel=1e-5)
    assert d.rank_deficiency == 0 and d.failed_test(1e6) == "condition"
    with pytest.raises(SingularCovarianceError) as err:
        StructuredGaussian.from_dense(np.array([[4.0, 2.0], [2.0, 1.0]]))
    assert err.value.test == "rank" and err.value.rank_deficiency == 1


def _sequences(n_frames, D, seed=0, tiny=None):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n_frames, D)) * np.linspace(1.0, 5.0, D)
    if tiny is not None:
        X[:, tiny] = 1e-6 * rng.normal(size=n_frames)   # var 1e-12 against 25: cond 2.5e13
    half = n_frames // 2
    return [X[:half], X[half:]], np.array([0.0, 1.0])


def test_full_fit_with_fewer_frames_than_dims_is_singular_for_lack_of_data():
    seqs, styles = _sequences(40, 50)
    with pytest.raises(SingularCovarianceError) as err:
        StyleHMM(n_states=1, n_mix=1, structure="full", n_iter=3, random_state=0).fit(seqs, styles)
    out = classify_fit(err.value)
    assert out.status == "singular" and out.singular_test == "rank"
    # residuals of 40 frames about a mean linear in theta (2 parameters): rank 40 - 2 = 38
    assert out.rank_deficiency == 50 - 38
    assert out.block_size == 50 and out.effective_frames == pytest.approx(40.0)
    assert out.for_lack_of_data is True
    m = out.as_metrics()
    assert m["singular_by_rank"] == 1.0 and m["singular_by_condition"] == 0.0
    assert m["singular_for_lack_of_data"] == 1.0 and m["rank_deficiency"] == 12.0


def test_full_fit_with_plenty_of_frames_and_a_hinge_fails_the_condition_bound_only():
    seqs, styles = _sequences(2000, 10, tiny=3)
    with pytest.raises(SingularCovarianceError) as err:
        StyleHMM(n_states=1, n_mix=1, structure="full", n_iter=3, random_state=0).fit(seqs, styles)
    out = classify_fit(err.value)
    assert out.singular_test == "condition" and out.rank_deficiency == 0
    assert out.for_lack_of_data is False
    assert out.correlation_condition_number < 2.0                    # independent dims: correlations ~ I
    assert out.condition_number > 1e12
    assert out.as_metrics()["singular_by_condition"] == 1.0
    # the same data without the hinge fits
    seqs, styles = _sequences(2000, 10)
    StyleHMM(n_states=1, n_mix=1, structure="full", n_iter=3, random_state=0).fit(seqs, styles)


def test_non_singular_outcomes_leave_the_diagnosis_undefined():
    out = classify_fit(None, history=[-10.0, -9.0])
    m = out.as_metrics()
    assert out.for_lack_of_data is None
    assert all(np.isnan(m[k]) for k in ("rank_deficiency", "singular_by_rank", "singular_for_lack_of_data"))
