"""How long each state is held: the training paths' frames per pass, pooled or as lines in the style."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.synthesis import StateDurations, expected_durations, pass_holds, pass_runs

#: a cyclic chain 0 -> 1 -> 2 -> 0 with the self-loops a_jj (and a start/end state 3)
A = np.array([[0.5, 0.5, 0.0, 0.0],
              [0.0, 0.75, 0.25, 0.0],
              [0.2, 0.0, 0.8, 0.0],
              [0.5, 0.0, 0.0, 0.5]])


def _take(holds, n_cycles):
    """State 3, then ``n_cycles`` passes 0 1 2 held ``holds`` frames each, then state 3 again."""
    labels = [3] + [0, 1, 2] * n_cycles + [3]
    return np.repeat(labels, [5] + list(holds) * n_cycles + [5])


def test_passes_leave_out_the_take_ends_and_returns_and_holds_keep_the_returns_frames():
    # runs 0(2) 1(3) 2(2) 3(1) 2(1) 3(2) 0(2) 1(1): the first and last are cut, 3(1) and 2(1) return
    q = np.repeat([0, 1, 2, 3, 2, 3, 0, 1], [2, 3, 2, 1, 1, 2, 2, 1])
    labels, lengths = pass_runs(q)
    assert labels.tolist() == [1, 2, 3, 0] and lengths.tolist() == [3, 2, 2, 2]
    holds, passes = pass_holds(q, 5)
    # state 2: its pass (2) and its return (1); state 3: its return (1) and its pass (2); state 4 unseen
    np.testing.assert_array_equal(holds, [2.0, 3.0, 3.0, 3.0, 0.0])
    np.testing.assert_array_equal(passes, [1, 1, 1, 1, 0])


def test_a_line_through_two_styles_holds_is_their_mean_halfway_and_the_pool_weighs_their_passes():
    paths = [_take([2, 4, 3], 4), _take([6, 2, 3], 3)]            # theta 0: 4 passes each; theta 1: 3
    d = StateDurations.from_paths(paths, [[0.0], [1.0]], A)
    np.testing.assert_allclose(d.at([0.0]), [2.0, 4.0, 3.0, 2.0])  # state 3 never passed: 1 / (1 - 0.5)
    np.testing.assert_allclose(d.at([1.0]), [6.0, 2.0, 3.0, 2.0])
    np.testing.assert_allclose(d.at([0.5]), [4.0, 3.0, 3.0, 2.0])
    np.testing.assert_array_equal(d.n_passes, [7, 7, 7, 0])
    np.testing.assert_allclose(d.at([[0.25], [2.0], [-1.0]])[:, 0], [3.0, 10.0, 1.0])   # clipped at 1 frame
    pooled = StateDurations.from_paths(paths, [[0.0], [1.0]], A, by_style=False)
    np.testing.assert_allclose(pooled.at([0.0]), [(4 * 2 + 3 * 6) / 7, (4 * 4 + 3 * 2) / 7, 3.0, 2.0])
    np.testing.assert_allclose(pooled.at([1.0]), pooled.at([0.0]))
    np.testing.assert_allclose(d.capped(5.0).at([1.0]), [5.0, 2.0, 3.0, 2.0])
    np.testing.assert_allclose(d.along([0, 1, 0], [[0.0], [0.5], [1.0]]), [2.0, 3.0, 6.0])


def test_a_plane_in_two_style_dimensions_and_no_slope_along_a_direction_the_takes_do_not_vary_in():
    paths = [_take([2, 4, 3], 2), _take([5, 4, 3], 2), _take([3, 4, 3], 2)]
    d = StateDurations.from_paths(paths, [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], A)
    np.testing.assert_allclose(d.slopes[0], [3.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(d.at([1.0, 1.0])[0], 6.0)
    # two takes on the diagonal: the line runs along it; across it (1, 0) sits half-way
    diag = StateDurations.from_paths(paths[:2], [[0.0, 0.0], [1.0, 1.0]], A)
    np.testing.assert_allclose(diag.at([1.0, 0.0])[0], 3.5)
    np.testing.assert_allclose(diag.at([1.0, 1.0])[0], 5.0)


def test_on_a_chain_that_holds_its_states_geometrically_the_pooled_holds_are_the_expected_ones():
    rng = np.random.default_rng(0)
    stay = np.diag(A)[:3]
    n_cycles = 3000
    holds = rng.geometric(1.0 - stay, size=(n_cycles, 3))          # P(d) = a^(d-1) (1 - a)
    q = np.r_[np.full(5, 3), np.repeat(np.tile([0, 1, 2], n_cycles), holds.ravel()), np.full(5, 3)]
    d = StateDurations.from_paths([q], [[0.0]], A, by_style=False)
    expected = expected_durations(A)[:3]                          # 2, 4, 5 frames
    np.testing.assert_allclose(d.at([0.0])[:3], holds.mean(axis=0))
    # standard error of a geometric mean over 3000 passes: sqrt(a) / (1 - a) / sqrt(3000) <= 0.09
    np.testing.assert_allclose(d.at([0.0])[:3], expected, atol=0.3)


def test_a_style_with_no_takes_of_its_own_keeps_the_pool():
    d = StateDurations.from_paths([_take([2, 4, 3], 3), _take([4, 2, 3], 3)], [[0.5], [0.5]], A)
    np.testing.assert_allclose(d.slopes, 0.0)
    np.testing.assert_allclose(d.at([1.0]), [3.0, 3.0, 3.0, 2.0])
    with pytest.raises(ValueError, match="1 value"):
        d.at([0.0, 1.0])


# -- on the walker, whose gait cycle is known: stride_length / speed seconds ------------------------------

FPS = 1000 / 30
SPEED = 1.2
STRIDES = (1.0, 1.6)          # metres per cycle at theta = 0 and 1: cycles of 27.8 and 44.4 frames


@pytest.fixture(scope="module")
def cadence_fit():
    from sdtg.model import StyleHMM
    from sdtg.motion.features import PoseEncoder
    from sdtg.motion.walker import generate_walk

    walks = [generate_walk({"stride_length": s, "speed": SPEED}, n_frames=260, fps=FPS, seed=k)
             for k, s in enumerate(STRIDES)]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    X = enc.transform(walks)
    model = StyleHMM(n_states=4, n_mix=1, structure="dtg", n_iter=10, random_state=0).fit(X, [0.0, 1.0])
    return model, enc, X


@pytest.mark.slow
def test_on_the_walker_the_holds_by_style_sum_to_each_styles_gait_cycle(cadence_fit):
    from sdtg.synthesis import best_path, synthesize

    model, enc, X = cadence_fit
    cycle = best_path(model.transmat_, int(np.argmax(model.startprob_)), None, cycle="jump")
    truth = np.array([FPS * s / SPEED for s in STRIDES])                      # 27.8, 44.4 frames
    d = StateDurations.learn(model, X, [[0.0], [1.0]])
    got = np.array([d.at([t])[cycle].sum() for t in (0.0, 1.0)])
    np.testing.assert_allclose(got, truth, rtol=0.08)
    np.testing.assert_allclose(d.at([0.5])[cycle].sum(), truth.mean(), rtol=0.08)
    # the expected holds are one cycle for both styles, so at least one is a fifth off
    expected = expected_durations(model.transmat_)[cycle].sum()
    assert np.max(np.abs(expected - truth) / truth) > 0.2
    # the synthesis holds each state for its hold at the requested style
    for t, frames in zip((0.0, 1.0), truth):
        result = synthesize(model, [t], enc, n_cycles=3, durations=d, cyclic=False)
        np.testing.assert_allclose(result.durations, d.at([t])[result.state_path], rtol=1e-12)
        np.testing.assert_allclose(np.sum(result.durations), 3 * frames, rtol=0.08)


@pytest.mark.slow
def test_a_style_path_holds_each_visit_at_its_own_style(cadence_fit):
    from sdtg.synthesis import synthesize, synthesize_style_path

    model, enc, X = cadence_fit
    d = StateDurations.learn(model, X, [[0.0], [1.0]])
    const = synthesize_style_path(model, [0.0, 3.0], [0.4, 0.4], enc, n_cycles=3, durations=d)
    fixed = synthesize(model, [0.4], enc, n_cycles=3, durations=d, cyclic=False)
    np.testing.assert_allclose(const.poses, fixed.poses, rtol=0, atol=1e-12)
    ramp = synthesize_style_path(model, [0.0, 6.0], [0.0, 1.0], enc, n_cycles=6, durations=d)
    per_cycle = np.asarray(ramp.durations).reshape(6, -1).sum(axis=1)
    # each cycle is held as long as that cycle's middle style asks (its visits' styles vary within it)
    one_pass = ramp.state_path[:len(ramp.durations) // 6]
    want = np.array([d.at([(c + 0.5) / 6])[one_pass].sum() for c in range(6)])
    np.testing.assert_allclose(per_cycle, want, rtol=0.03)
    assert np.all(np.diff(per_cycle) > 0)
