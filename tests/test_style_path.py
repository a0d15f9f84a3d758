"""Style over time: a keyframed theta path synthesised in one piece, measured per cycle."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.model import StyleHMM
from sdtg.motion.features import PoseEncoder
from sdtg.motion.styles import hand_height
from sdtg.motion.walker import generate_walk
from sdtg.synthesis import expected_durations, synthesize
from sdtg.synthesis.style_path import cycle_windows, measure_per_cycle, style_at, synthesize_style_path

FPS = 1000 / 30


@pytest.fixture(scope="module")
def walker_fit():
    walks = [generate_walk({"arm_raise": a}, n_frames=n, fps=FPS, seed=s, noise=0.3)
             for a, n, s in [(0.0, 180, 0), (1.0, 160, 1)]]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    model = StyleHMM(n_states=4, n_mix=1, structure="dtg", n_iter=10, random_state=0).fit(enc.transform(walks),
                                                                                         [0.0, 1.0])
    return model, enc


def test_style_at_is_linear_between_keyframes_and_held_beyond():
    got = style_at([0.0, 4.0, 8.0], [0.0, 1.0, 0.5], [-1.0, 0.0, 2.0, 4.0, 6.0, 9.0])
    np.testing.assert_allclose(got[:, 0], [0.0, 0.0, 0.5, 1.0, 0.75, 0.5])
    two = style_at([0.0, 1.0], [[0.0, 1.0], [1.0, 0.0]], [0.25])
    np.testing.assert_allclose(two, [[0.25, 0.75]])
    with pytest.raises(ValueError, match="strictly increasing"):
        style_at([0.0, 0.0], [0.0, 1.0], [0.5])


def test_cycle_windows_cover_the_walk():
    w = cycle_windows(101, 4)
    assert [(s.start, s.stop) for s in w] == [(0, 25), (25, 50), (50, 76), (76, 101)]


def test_cycle_windows_follow_given_edges_and_refuse_bad_ones():
    w = cycle_windows(100, 3, edges=[0, 20, 55, 100])
    assert [(s.start, s.stop) for s in w] == [(0, 20), (20, 55), (55, 100)]
    with pytest.raises(ValueError, match="4 increasing frames from 0 to 100"):
        cycle_windows(100, 3, edges=[0, 20, 55, 90])


def test_holds_that_follow_the_ramp_make_unequal_cycles_and_the_walk_says_where_each_starts(walker_fit):
    from sdtg.synthesis import StateDurations

    model, enc = walker_fit
    N = model.n_states
    # every state held 3 frames at theta = 0 and 9 at theta = 1 (a line): cycles lengthen along the ramp
    holds = StateDurations(intercepts=np.full(N, 3.0), slopes=np.full((N, 1), 6.0), n_passes=np.ones(N, int))
    n = 4
    ramp = synthesize_style_path(model, [0.0, float(n)], [0.0, 1.0], enc, n_cycles=n, durations=holds)
    edges = ramp.cycle_edges
    per = len(ramp.state_path) // n
    want = np.r_[0, np.round(np.cumsum(ramp.durations)[per - 1::per] * len(ramp.poses) / ramp.durations.sum())]
    np.testing.assert_array_equal(edges, want.astype(int))
    assert edges[-1] == len(ramp.poses) and np.all(np.diff(np.diff(edges)) > 0)     # each cycle longer than the last
    # a cycle's holds are those of the style at its visits' times: the last cycle's states near theta = 7/8
    last = ramp.durations[-per:]
    assert np.all((last > 3.0 + 6.0 * 0.75) & (last < 9.0 + 1e-9))
    # equal windows would cut the first cycles late and the last early; the cycles' own edges do not
    assert [w.stop for w in cycle_windows(len(ramp.poses), n, edges)] == list(edges[1:])
    assert cycle_windows(len(ramp.poses), n)[0].stop > edges[1]


def test_a_constant_path_is_the_synthesis_at_that_theta(walker_fit):
    model, enc = walker_fit
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    path = synthesize_style_path(model, [0.0, 3.0], [0.4, 0.4], enc, n_cycles=3, durations=dur)
    fixed = synthesize(model, [0.4], enc, n_cycles=3, durations=dur, cyclic=False)
    np.testing.assert_allclose(path.poses, fixed.poses, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_a_ramp_over_eight_cycles_raises_the_hand_cycle_by_cycle_without_a_seam(walker_fit):
    model, enc = walker_fit
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    n = 8
    ramp = synthesize_style_path(model, [0.0, float(n)], [0.0, 1.0], enc, n_cycles=n, durations=dur)
    per_cycle = measure_per_cycle(ramp.motion, hand_height, n)
    assert np.all(np.diff(per_cycle) > 0)                      # the hand rises cycle by cycle
    # each cycle against a whole synthesis at that cycle's mean theta on the ramp
    mid = (np.arange(n) + 0.5) / n
    const = np.array([measure_per_cycle(synthesize(model, [t], enc, n_cycles=1, durations=dur, cyclic=False).motion,
                                        hand_height, 1)[0] for t in mid])
    span = const.max() - const.min()
    assert np.abs(per_cycle - const).max() < 0.15 * span
    # no seam: no frame-to-frame jump larger than the constant-style walks' own
    def max_step(motion):
        x = motion.world_positions()
        return np.linalg.norm(np.diff(x, axis=0), axis=-1).max()

    ends = max(max_step(synthesize(model, [t], enc, n_cycles=n, durations=dur, cyclic=False).motion) for t in (0, 1))
    assert max_step(ramp.motion) <= 1.05 * ends


def _walker_accelerations(model, enc):
    from sdtg.synthesis import StateAccelerations

    walks = [generate_walk({"arm_raise": a}, n_frames=n, fps=FPS, seed=s, noise=0.3)
             for a, n, s in [(0.0, 180, 0), (1.0, 160, 1)]]
    return StateAccelerations.learn(model, enc, enc.transform(walks), [[0.0], [1.0]])


@pytest.mark.slow
def test_a_constant_path_by_the_ml_trajectory_is_the_ml_synthesis_at_that_theta(walker_fit):
    """method="mlpg": the path's per-frame means at a constant theta (and the accelerations' per-frame
    means) give the ML trajectory at that one theta."""
    model, enc = walker_fit
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    acc = _walker_accelerations(model, enc)
    for side in ({}, {"accelerations": acc}):
        path = synthesize_style_path(model, [0.0, 3.0], [0.4, 0.4], enc, n_cycles=3, durations=dur, method="mlpg",
                                     **side)
        fixed = synthesize(model, [0.4], enc, n_cycles=3, durations=dur, method="mlpg", **side)
        np.testing.assert_allclose(path.poses, fixed.poses, rtol=0, atol=1e-8 * np.abs(fixed.poses).max())
        np.testing.assert_allclose(path.style, [0.4])
    with pytest.raises(ValueError, match="use method='mlpg'"):
        synthesize_style_path(model, [0.0, 3.0], [0.4, 0.4], enc, n_cycles=3, durations=dur, accelerations=acc)


def _max_steps(motion) -> np.ndarray:
    """Per frame t, the largest joint displacement between frames t and t+1 (cm)."""
    x = motion.world_positions()
    return np.linalg.norm(np.diff(x, axis=0), axis=-1).max(axis=1)


@pytest.mark.slow
def test_an_ml_trajectory_path_follows_the_requested_style_per_cycle_without_a_seam(walker_fit):
    """Walker ground truth: the hand rises with theta.  A path that rises and turns (keyframes 0 -> 1 ->
    0.5 at cycles 0, 2, 4) by the ML trajectory moves the hand cycle by cycle as the path does (up, up,
    down); each cycle's hand height is within 5 % of the span of the constant-theta ML walk at that
    cycle's mean theta; and there is no seam: the per-frame pose jump at the interior keyframe is no
    larger than elsewhere, and no jump exceeds the constant-style walks' own."""
    model, enc = walker_fit
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    n = 4
    times, thetas = [0.0, 2.0, float(n)], [0.0, 1.0, 0.5]
    turn = synthesize_style_path(model, times, thetas, enc, n_cycles=n, durations=dur, method="mlpg")
    per_cycle = measure_per_cycle(turn.motion, hand_height, n)
    mid = style_at(times, thetas, np.arange(n) + 0.5)[:, 0]                 # 0.25, 0.75, 0.875, 0.625
    np.testing.assert_array_equal(np.sign(np.diff(per_cycle)), np.sign(np.diff(mid)))
    const = {t: synthesize(model, [t], enc, n_cycles=1, durations=dur, method="mlpg").motion
             for t in (0.0, 1.0, *mid)}
    expected = np.array([hand_height(const[t]) for t in mid])
    span = hand_height(const[1.0]) - hand_height(const[0.0])
    assert span > 0.1                                                    # m: the knob moves the hand
    assert np.abs(per_cycle - expected).max() < 0.05 * span
    steps = _max_steps(turn.motion)
    cycle_frames = float(dur[np.asarray(turn.state_path[:len(turn.state_path) // n])].sum())
    at_key = int(round(2.0 * cycle_frames))
    near = np.zeros(steps.size, bool)
    near[max(0, at_key - 2):at_key + 2] = True
    assert steps[near].max() <= steps[~near].max()
    assert steps.max() <= 1.05 * max(_max_steps(m).max() for m in const.values())


@pytest.mark.parametrize("method", ["keypose", "mlpg"])
def test_heading_hold_along_a_path_turns_as_the_target_at_each_frames_style(walker_fit, method):
    from sdtg.metrics.gait import path_turning
    from sdtg.synthesis import TurningTarget

    model, enc = walker_fit
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    # a target of 0 deg per 10 m at theta 0 and 60 at theta 1 (rad per cm): on a ramp 0 -> 1 the walk turns
    # 30 deg per 10 m on the whole, and more in its second half than its first
    per_cm = np.radians(60.0) / 1000.0
    target = TurningTarget(np.array([per_cm, 0.0]), np.array([0.0, per_cm]), enc.unit_)
    walk = synthesize_style_path(model, [0.0, 8.0], [0.0, 1.0], enc, n_cycles=8, durations=dur, method=method,
                                 heading=target)
    root = walk.motion.world_positions()[:, 0]
    fps = 1.0 / walk.frame_time
    half = len(root) // 2
    whole, first, second = (path_turning(r, fps, walk.motion.unit)["heading_change_deg_per_10m"]
                            for r in (root, root[:half], root[half:]))
    assert whole == pytest.approx(30.0, abs=3.0)
    assert first == pytest.approx(15.0, abs=4.0) and second == pytest.approx(45.0, abs=4.0)
    assert walk.heading["turning_deg_per_10m_target"] == pytest.approx(30.0, abs=1.5)
    # a constant style gives the synthesis' own hold: the same correction as synthesize(heading=...)
    fixed = synthesize(model, [0.4], enc, n_cycles=3, durations=dur, cyclic=False, method=method, heading=target)
    path = synthesize_style_path(model, [0.0, 3.0], [0.4, 0.4], enc, n_cycles=3, durations=dur, method=method,
                                 heading=target)
    np.testing.assert_allclose(path.poses, fixed.poses, rtol=0, atol=1e-9)
