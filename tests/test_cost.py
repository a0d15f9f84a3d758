"""sdtg.metrics.cost: the peak-RSS probe, against the kernel's own numbers in /proc/self/status."""
from __future__ import annotations

import re
import resource
from pathlib import Path

import numpy as np
import pytest

from sdtg.metrics import cost

STATUS = Path("/proc/self/status")
pytestmark = pytest.mark.skipif(not STATUS.exists(), reason="needs Linux /proc (VmHWM, clear_refs)")


def _kib(field: str) -> int:
    return int(re.search(rf"{field}:\s+(\d+)\s+kB", STATUS.read_text()).group(1))


def test_peak_is_vmhwm_in_mib():
    before = _kib("VmHWM")
    mb = cost.peak_rss_mb()
    after = _kib("VmHWM")
    assert before / 1024 <= mb <= after / 1024       # equal unless the peak grew between the reads


def test_reset_forgets_a_freed_peak_and_a_new_allocation_shows():
    if not cost.reset_peak_rss():
        pytest.skip("/proc/self/clear_refs is not writable here: the peak cannot be reset")
    base = cost.peak_rss_mb()
    assert base == pytest.approx(_kib("VmRSS") / 1024, abs=8.0)      # just reset: the peak is the current size
    block = np.ones(64 * 2**20 // 8)                                  # 64 MiB, touched
    peak = cost.peak_rss_mb()
    assert peak >= base + 60.0
    del block                                                         # numpy returns it to the system
    assert cost.reset_peak_rss()
    assert cost.peak_rss_mb() <= peak - 60.0


def test_without_proc_status_the_lifetime_peak_is_reported(monkeypatch):
    monkeypatch.setattr(cost, "_STATUS", Path("/nonexistent/status"))
    lifetime = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0    # KiB on Linux
    assert cost.peak_rss_mb() == pytest.approx(lifetime, abs=1.0)
