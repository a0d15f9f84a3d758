"""Shared fixtures: locating the shared motion capture without copying it.

Real data is found the one way :mod:`sdtg.datasets` lays it out: a *data root* holding
``<data set name>/<file>``, verified against the registry's checksums. The roots tried, in
order: ``$SDTG_MOCAP_DIR``, ``../shared/data/mocap`` beside the repository, and the download
cache (``$SDTG_DATA_DIR`` or the user cache dir, filled by ``python -m sdtg.datasets fetch
bandai1``). No network is used here.

CI's no-skip rule: outside CI a test whose missing piece is absent (the shared mocap, pybvh,
Chromium, the scale-out stack) skips with its reason.  ``.ci/run`` sets ``SDTG_REQUIRE_ALL=1``:
every piece should then be installed, and any skip -- at collection or in a test -- is reported
as a failure naming what was missing.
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


#: The registered data set the shared-data tests use.
BANDAI = "bandai_dataset1_walk"


def mocap_roots() -> list[Path]:
    """Data roots that may hold the Bandai takes, in the order they are tried."""
    from sdtg.datasets import data_dir

    env = os.environ.get("SDTG_MOCAP_DIR")
    return [*([Path(env)] if env else []), REPO_ROOT.parent / "shared" / "data" / "mocap", data_dir()]


def find_mocap_dir() -> Path | None:
    """The first data root holding every Bandai take with its registered checksum."""
    from sdtg.datasets import locate

    folder = locate(BANDAI, mocap_roots())
    return None if folder is None else folder.parent


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    d = find_mocap_dir()
    if d is None:
        shown = ", ".join(map(str, mocap_roots()))
        pytest.skip(f"Bandai takes not found verified in {shown}: set SDTG_MOCAP_DIR, or run "
                    "`python -m sdtg.datasets fetch bandai1` (8.6 MB)")
    return d


@pytest.fixture(scope="session")
def bandai_files(mocap_dir) -> list[Path]:
    """The registered Bandai takes (30 files), in the data root found."""
    from sdtg.datasets import get_spec

    return sorted(mocap_dir / BANDAI / name for name in get_spec(BANDAI).files)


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


@pytest.fixture(scope="session")
def mocap_manifest(mocap_dir) -> Path:
    """``manifest.csv`` of the shared folder (measured per-take values); a fetched cache has none."""
    path = mocap_dir / "manifest.csv"
    if not path.is_file():
        pytest.skip(f"{path} not found: the measured manifest comes with the shared folder only")
    return path


@pytest.fixture(scope="session")
def tired_happy_pair(bandai):
    """The shared pair tired_001 (theta 0) / happy_002 (theta 1) the side models' real-take tests fit."""
    wanted = ["dataset-1_walk_tired_001.bvh", "dataset-1_walk_happy_002.bvh"]
    missing = [w for w in wanted if w not in bandai]
    if missing:
        pytest.skip(f"Bandai takes {missing} not found")
    return [bandai[w] for w in wanted]


@pytest.fixture(scope="session")
def slid_take(bandai):
    """normal_001 with the whole body gliding forward at an extra 30 cm/s, and its detected contacts: its
    planted feet slide (the foot lock's and the keypose pin's real-take tests)."""
    import numpy as np

    from sdtg.motion.contact import foot_contacts

    m = bandai["dataset-1_walk_normal_001.bvh"]
    contacts = foot_contacts(m, use_toes=False)
    out = m.slice()
    P = m.world_positions()
    hips = m.skeleton.index("Hips")
    fwd = P[-1, hips, [0, 2]] - P[0, hips, [0, 2]]
    fwd /= np.linalg.norm(fwd)
    t = np.arange(m.n_frames) / m.fps
    out.translations[:, 0, 0] += fwd[0] * 30.0 * t
    out.translations[:, 0, 2] += fwd[1] * 30.0 * t
    return out, contacts


@pytest.fixture(scope="session")
def arm_raise_walks():
    """Two walker walks with arm_raise 0 and 1 at the paper's 33.3 fps, their encoder and encoded frames."""
    from sdtg.motion.features import PoseEncoder
    from sdtg.motion.walker import generate_walk

    walks = [generate_walk({"arm_raise": a}, n_frames=n, fps=1000 / 30, seed=s, noise=0.3)
             for a, n, s in [(0.0, 180, 0), (1.0, 160, 1)]]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    return walks, enc, enc.transform(walks)


@pytest.fixture(scope="session")
def arm_raise_dtg(arm_raise_walks):
    """A paper-sized model (N = 4, M = 2, DTG, 10 EM iterations) on :func:`arm_raise_walks` (read only)."""
    from sdtg.model import StyleHMM

    walks, enc, X = arm_raise_walks
    return StyleHMM(n_states=4, n_mix=2, structure="dtg", n_iter=10, random_state=0).fit(X, [0.0, 1.0])
