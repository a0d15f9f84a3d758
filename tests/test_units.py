"""Length units as a scale in metres per file unit, guessed from the skeleton's standing height."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.motion import read_bvh, write_bvh
from sdtg.motion.motion import UNIT_TO_METRES, metres_per_unit
from sdtg.motion.skeleton import (
    REFERENCE_STANDING_HEIGHT_M,
    guess_unit,
    standing_height,
    to_metres,
)
from sdtg.motion.styles import walking_speed as speed
from sdtg.motion.walker import HIP_DROP, HIP_HALF_WIDTH, SHIN, THIGH, generate_walk

CMU_UNIT_M = 0.0254 / 0.45        # the common CMU conversions: ASF length unit 1/0.45 inch = 5.64 cm


@pytest.fixture(scope="module")
def walk():
    return generate_walk({"arm_raise": 0.0}, n_frames=60, fps=30.0)


def test_metres_per_unit_names_numbers_and_refusals():
    assert metres_per_unit("in") == 0.0254 and metres_per_unit(0.0564) == 0.0564
    for bad in ("ft", 0, -1.0, float("nan"), float("inf"), True, None):
        with pytest.raises(ValueError, match="positive number of metres"):
            metres_per_unit(bad)


def test_a_numeric_unit_converts_like_a_named_one(walk):
    odd = walk.to_unit(CMU_UNIT_M)
    assert odd.unit == CMU_UNIT_M
    # same body in metres either way: every joint position agrees to round-off
    np.testing.assert_allclose(to_metres(odd.world_positions(), odd.unit),
                               to_metres(walk.world_positions(), "cm"), atol=1e-12)
    # a metres-based style measure does not depend on the file unit
    assert speed(odd) == pytest.approx(speed(walk), rel=1e-12)
    back = odd.to_unit("cm")
    np.testing.assert_allclose(back.translations, walk.translations, atol=1e-9)


def test_standing_height_is_scale_equivariant_and_pose_independent(walk):
    h = standing_height(walk)
    # the walker's bones (walker.py, cm): spine 8 + chest 16 + neck 22 + head 10, then the leg
    assert h == pytest.approx(8 + 16 + 22 + 10 + np.hypot(HIP_HALF_WIDTH, HIP_DROP) + THIGH + SHIN, rel=1e-9)
    assert standing_height(walk.to_unit(CMU_UNIT_M)) == pytest.approx(h * 0.01 / CMU_UNIT_M, rel=1e-12)
    raised = generate_walk({"arm_raise": 1.0}, n_frames=60, fps=30.0)
    assert standing_height(raised) == pytest.approx(h, rel=1e-9)        # arms do not enter it


@pytest.mark.parametrize("unit", [CMU_UNIT_M, 0.3048, 0.002, 0.17])
def test_an_odd_unit_is_guessed_within_a_few_percent(walk, unit):
    guess = guess_unit(walk.to_unit(unit))
    assert isinstance(guess, float)
    # the guess is only as good as the body is of reference size: the walker's head joint stands
    # 1.503 m above its ankles against the reference 1.42 m, so the guess is 5.5% low
    h_m = to_metres(standing_height(walk), "cm")
    assert guess == pytest.approx(unit * REFERENCE_STANDING_HEIGHT_M / h_m, rel=1e-9)
    assert abs(guess / unit - 1) < 0.06


def test_named_units_are_still_named(walk):
    for name in UNIT_TO_METRES:
        assert guess_unit(walk.to_unit(name)) == name


def test_an_odd_unit_round_trips_through_bvh(walk, tmp_path):
    odd = walk.to_unit(CMU_UNIT_M)
    write_bvh(odd, tmp_path / "odd.bvh")
    m = read_bvh(tmp_path / "odd.bvh", unit=guess_unit(odd))
    assert m.unit == pytest.approx(guess_unit(odd))
    assert speed(m) == pytest.approx(speed(walk) * m.unit / CMU_UNIT_M, rel=1e-6)


@pytest.mark.shared_data
def test_shared_bandai_takes_are_guessed_as_cm_and_in_an_odd_unit(bandai):
    heights = {name: standing_height(m) for name, m in bandai.items()}
    # proportion-aligned skeleton: one standing height for every take, whatever the style
    assert np.ptp(list(heights.values())) < 1e-3      # cm; the files keep 6 digits
    assert 1.2 < to_metres(next(iter(heights.values())), "cm") < 1.6
    for name, m in bandai.items():
        assert guess_unit(m) == "cm", name
    m = bandai["dataset-1_walk_sad_002.bvh"]      # stooped: body_height is lowest here
    guess = guess_unit(m.to_unit(CMU_UNIT_M))
    assert abs(guess / CMU_UNIT_M - 1) < 0.06


def test_a_body_with_no_extent_is_refused():
    w = generate_walk({}, n_frames=5, fps=30.0)
    flat = w.to_unit("cm")
    flat.skeleton.offsets[:] = 0
    flat.skeleton.end_sites = {k: v * 0 for k, v in flat.skeleton.end_sites.items()}
    flat.translations[:, 1:] = 0
    flat.translations[:, 0, 1] = 0
    with pytest.raises(ValueError, match="no vertical extent"):
        guess_unit(flat)
