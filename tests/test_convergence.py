"""The EM convergence monitor: history records, stopping rule, monotonicity check, callback."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.exceptions import LikelihoodDecreaseError, NonFiniteLikelihoodError
from sdtg.model.convergence import COUNTERS, ConvergenceMonitor


def test_records_deltas_counters_and_stops_below_tol():
    seen = []
    owner = object()
    mon = ConvergenceMonitor(tol=0.5, monotone_tolerance=1e-8, n_frames=10,
                             callback=lambda o, rec: seen.append((o, rec["iter"])), owner=owner)
    mon.report(-100.0, 0.1, {"ridge_uses": 2})
    assert not mon.converged and mon.iter == 0
    mon.report(-90.0, 0.1, {"floor_uses": 3})
    assert not mon.converged and mon.iter == 1
    mon.report(-89.75, 0.1)                     # gain 0.25 < tol 0.5
    assert mon.converged and mon.iter == 2
    h = mon.history
    assert [r["iter"] for r in h] == [0, 1, 2]
    assert np.isnan(h[0]["delta"]) and h[1]["delta"] == 10.0 and h[2]["delta"] == 0.25
    assert (h[0]["ridge_uses"], h[1]["floor_uses"], h[2]["covariance_keeps"]) == (2, 3, 0)
    assert all(set(COUNTERS) <= set(r) for r in h)
    assert seen == [(owner, 0), (owner, 1), (owner, 2)]


def test_a_drop_beyond_round_off_raises_and_within_it_does_not():
    # allowance = 1e-8 * (|LL| + n_frames) = 1e-8 * (1000 + 1000) = 2e-5 nats
    mon = ConvergenceMonitor(tol=-np.inf, monotone_tolerance=1e-8, n_frames=1000)
    mon.report(-1000.0, 0.0)
    mon.report(-1000.0 - 1e-5, 0.0)             # within round-off: accepted, never converged
    assert not mon.converged
    with pytest.raises(LikelihoodDecreaseError):
        mon.report(-1000.0 - 1e-5 - 3e-5, 0.0)
    assert len(mon.history) == 3                # the failing record is kept


def test_an_exempt_iteration_neither_fails_nor_stops():
    mon = ConvergenceMonitor(tol=1.0, monotone_tolerance=0.0, n_frames=5)
    mon.report(-10.0, 0.0)
    mon.report(-50.0, 0.0, exempt=True)         # a drop of 40 nats, exempt
    assert not mon.converged
    mon.report(-49.9, 0.0)                      # gain 0.1 < tol 1.0
    assert mon.converged


def test_non_finite_log_likelihood_raises_after_the_callback():
    seen = []
    mon = ConvergenceMonitor(tol=1e-4, monotone_tolerance=1e-8, n_frames=5,
                             callback=lambda o, rec: seen.append(rec["log_likelihood"]))
    with pytest.raises(NonFiniteLikelihoodError):
        mon.report(np.nan, 0.0)
    assert len(seen) == 1 and np.isnan(seen[0])


def test_verbose_prints_one_line_per_record(capsys):
    mon = ConvergenceMonitor(tol=1e-4, monotone_tolerance=1e-8, n_frames=5, verbose=True, label="X[dtg]")
    mon.report(-3.0, 0.25, {"floor_uses": 7})
    err = capsys.readouterr().err
    assert err.startswith("X[dtg] iter    0  log-likelihood -3") and "floor_uses 7" in err
