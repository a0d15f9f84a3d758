"""Shared fixtures (locating the shared motion capture without copying it), and CI's no-skip rule.

Outside CI a test whose missing piece is absent (the shared mocap, pybvh, Chromium, the
scale-out stack) skips with its reason.  ``.ci/run`` sets ``SDTG_REQUIRE_ALL=1``: every piece
should then be installed, and any skip -- at collection or in a test -- is reported as a
failure naming what was missing.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest
from threadpoolctl import threadpool_limits

REPO_ROOT = Path(__file__).resolve().parents[1]
#: Set (to 1) by .ci/run: a skipped test fails instead.
REQUIRE_ALL_ENV = "SDTG_REQUIRE_ALL"


def require_all() -> bool:
    return os.environ.get(REQUIRE_ALL_ENV, "") not in ("", "0")


def _skip_reason(longrepr) -> str:
    # a skip's longrepr is (file, line, "Skipped: reason")
    return longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)


def _fail_skip(report) -> None:
    report.outcome = "failed"
    report.longrepr = (f"skipped, but ${REQUIRE_ALL_ENV} is set (CI: everything must run): "
                       f"{_skip_reason(report.longrepr)}")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    report = (yield).get_result()
    if report.skipped and require_all() and not hasattr(report, "wasxfail"):
        _fail_skip(report)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    report = (yield).get_result()
    if report.skipped and require_all():      # a whole module skipped (importorskip at import time)
        _fail_skip(report)


def find_mocap_dir() -> Path | None:
    """The shared mocap folder: $SDTG_MOCAP_DIR, else ../shared/data/mocap beside the repo."""
    env = os.environ.get("SDTG_MOCAP_DIR")
    candidates = [Path(env)] if env else []
    candidates.append(REPO_ROOT.parent / "shared" / "data" / "mocap")
    for c in candidates:
        if (c / "bandai_dataset1_walk").is_dir():
            return c
    return None


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    d = find_mocap_dir()
    if d is None:
        pytest.skip("shared mocap not found: set SDTG_MOCAP_DIR or place it at ../shared/data/mocap")
    return d


@pytest.fixture(scope="session")
def bandai_files(mocap_dir) -> list[Path]:
    return sorted((mocap_dir / "bandai_dataset1_walk").glob("*.bvh"))


@pytest.fixture(scope="session")
def bandai(bandai_files):
    """Every shared Bandai take, read once per test session: file name -> Motion."""
    from sdtg.motion import read_bvh

    if not bandai_files:
        pytest.skip("no BVH files in the shared mocap folder")
    return {p.name: read_bvh(p) for p in bandai_files}


@pytest.fixture(autouse=True, scope="session")
def _single_threaded_blas():
    """Every matrix in the tests is small: BLAS threads only add contention (on a loaded
    2-core machine OpenBLAS threading made the model tests 100x slower)."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield
