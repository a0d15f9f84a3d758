"""The long-walk table's own measures (experiments.long_walks_table), against closed forms."""
from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.long_walks_table import (ankle_acceleration, floor_penetration, heading_change_deg_per_10m,
                                          synthesis_label, table)


class _Root:
    """A motion whose only joint is a root at given positions (metres)."""

    def __init__(self, xyz, fps):
        self._p, self.fps, self.unit = np.asarray(xyz, dtype=float)[:, None, :], float(fps), "m"

    def world_positions(self):
        return self._p


def _circle_walk(radius, speed, seconds, fps, sway=0.0):
    t = np.arange(int(seconds * fps)) / fps
    a = speed * t / radius
    lateral = sway * np.sin(2 * np.pi * t / 1.0)       # sway toward each foot, one gait cycle per second
    r = radius + lateral
    return _Root(np.column_stack([radius - r * np.cos(a), np.zeros_like(t), r * np.sin(a)]), fps)


def test_a_circle_turns_its_arc_over_its_radius_and_a_swaying_straight_walk_not_at_all():
    # radius 50 m: 10 m of path turn 10 / 50 rad = 11.46 degrees; the sway (5 cm, one per cycle) averages out
    got = heading_change_deg_per_10m(_circle_walk(50.0, 1.2, 20.0, 30.0, sway=0.05))
    assert got == pytest.approx(math.degrees(10.0 / 50.0), rel=0.02)
    straight = _Root(np.column_stack([0.05 * np.sin(2 * np.pi * np.arange(600) / 30.0), np.zeros(600),
                                      1.2 * np.arange(600) / 30.0]), 30.0)
    assert heading_change_deg_per_10m(straight) < 0.05
    assert math.isnan(heading_change_deg_per_10m(_Root(np.zeros((100, 3)), 30.0)))   # standing still


def test_ankle_acceleration_of_a_parabola_and_a_one_frame_drop():
    fps = 30.0
    t = np.arange(60) / fps
    h = np.column_stack([2.5 * t ** 2, np.zeros_like(t)])       # 5 m/s^2 on one foot, still on the other
    peak, p95 = ankle_acceleration(h, fps)
    assert peak == pytest.approx(5.0, rel=1e-9) and p95 == pytest.approx(5.0, rel=1e-9)
    drop = np.zeros((60, 1))
    drop[30:] = -0.1                                             # 10 cm in one frame: 0.1 * fps^2 = 90 m/s^2
    assert ankle_acceleration(drop, fps)[0] == pytest.approx(90.0, rel=1e-9)


def test_floor_penetration_counts_frames_more_than_a_centimetre_under():
    h = np.full((10, 2), 0.12)
    h[2, 0], h[5, 1], h[7, 1] = 0.105, 0.10, 0.111           # 1.5, 2 and 0.9 cm under a 0.12 floor
    share, depth = floor_penetration(h, np.array([0.12, 0.12]))
    assert share == pytest.approx(0.2) and depth == pytest.approx(2.0)
    assert floor_penetration(h + 1.0, np.array([0.12, 0.12])) == (0.0, 0.0)


def test_runs_are_labelled_by_their_synthesis_and_tabled_per_label_and_n():
    import pandas as pd

    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.planted_feet": "True",
                            "synthesis.accelerations": "True", "synthesis.floor": "False"}) == \
        "mlpg + planted + accelerations"
    assert synthesis_label({"synthesis.method": "mlpg", "synthesis.accelerations": "False"}) == \
        "mlpg (no side terms)"
    assert synthesis_label({"synthesis.method": "keypose", "synthesis.keypose_phase_bins": "3"}) == \
        "keypose + 3 key poses per state"
    rows = [{"run_id": r, "synthesis": "x", "N": 4, "heading_change_deg_per_10m": v, "ankle_accel_peak_ratio": 1.0,
             "ankle_accel_p95_ratio": 1.0, "floor_penetration_share": 0.0, "floor_penetration_depth_cm": 0.0,
             "swing_clearance_ratio": c} for r, v, c in [("a", 2.0, 0.5), ("a", 4.0, 0.9), ("b", 30.0, 1.0)]]
    line = table(pd.DataFrame(rows)).splitlines()[2]
    # median 4 [worst 30], 2 of 3 within 10 deg/10 m; clearance median 0.9 [worst 0.5], 2 of 3 >= 0.6
    assert line.startswith("| x | 4 | 2 | 4 [30] 67% |") and "| 0.9 [0.5] 67% |" in line
