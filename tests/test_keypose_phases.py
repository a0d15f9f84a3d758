"""Key poses per part of a state's hold (sdtg.synthesis.PhaseKeyPoses): the keypose method's feet lift.

Checked against per-group means computed by a loop over the frames, the line through two styles'
means, the Hermite curve passing through every key at its time, and a real pair whose state-mean
keypose barely lifts a foot.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.model import StyleHMM
from sdtg.motion.features import PoseEncoder
from sdtg.synthesis import PhaseKeyPoses, drifting_pairs, hold_bins, synthesize

FPS = 1000 / 30


class _FixedPaths:
    """A stand-in model whose Viterbi paths are given: the statistics are then known by a loop."""

    def __init__(self, paths, n_states):
        self._paths, self.n_states = {id(x): q for x, q in paths}, n_states

    def predict(self, x, style):
        return self._paths[id(x)]


def test_key_poses_are_the_means_of_each_part_of_each_hold():
    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(60, 4)), rng.normal(size=(45, 4))]
    paths = [np.repeat(rng.integers(0, 3, size=12), 5)[:60], np.repeat(rng.integers(0, 3, size=9), 5)[:45]]
    model = _FixedPaths(list(zip(seqs, paths)), 3)
    keys = PhaseKeyPoses.learn(model, seqs, [[0.0], [0.0]], phase_bins=2, min_frames=1)
    groups = {}
    for q, x in zip(paths, seqs):
        for t, (j, b) in enumerate(zip(q, hold_bins(q, 2))):
            groups.setdefault((j, b), []).append(x[t])
    assert len(groups) == 6
    for (j, b), frames in groups.items():
        np.testing.assert_allclose(keys.poses([0.7])[j, b], np.mean(frames, axis=0), rtol=1e-9, atol=1e-12)
        assert keys.counts[j, b] == len(frames)


def test_key_poses_are_the_line_through_each_styles_mean():
    q = np.repeat([0, 1, 0, 1], 9)
    x0 = np.tile([[1.0, 2.0]], (q.size, 1))
    x1 = np.tile([[3.0, -2.0]], (q.size, 1))
    keys = PhaseKeyPoses.learn(_FixedPaths([(x0, q), (x1, q)], 2), [x0, x1], [[0.0], [1.0]], phase_bins=3)
    np.testing.assert_allclose(keys.poses([0.0]), np.broadcast_to([1.0, 2.0], (2, 3, 2)), atol=1e-9)
    np.testing.assert_allclose(keys.poses([0.25]), np.broadcast_to([1.5, 1.0], (2, 3, 2)), atol=1e-9)
    with pytest.raises(ValueError, match="1 value"):
        keys.poses([0.0, 1.0])


def test_a_sparse_part_takes_its_states_key_pose():
    x = np.arange(20.0)[:, None]
    q = np.r_[np.zeros(16, int), np.ones(4, int)]          # state 1: 4 frames, 1-2 per third
    keys = PhaseKeyPoses.learn(_FixedPaths([(x, q)], 2), [x], [[0.0]], phase_bins=3, min_frames=3)
    np.testing.assert_allclose(keys.poses([0.0])[1, :, 0], 17.5)              # mean of frames 16-19
    np.testing.assert_allclose(keys.poses([0.0])[0, :, 0], [2.0, 7.5, 13.0], rtol=1e-12)  # frames 0-4, 5-10, 11-15


@pytest.fixture(scope="module")
def walker_fit(arm_raise_walks, arm_raise_dtg):
    _, enc, X = arm_raise_walks
    return arm_raise_dtg, enc, X


def test_the_curve_passes_through_every_key_at_the_middle_of_its_part(walker_fit):
    model, enc, X = walker_fit
    B = 3
    keys = PhaseKeyPoses.learn(model, X, [0.0, 1.0], phase_bins=B)
    dur = np.full(model.n_states, 3.0 * 4)                 # 4 frames per part: every key on a frame
    res = synthesize(model, [0.5], enc, n_cycles=2, durations=dur, phase_keys=keys)
    static_idx, _ = (np.asarray(a) for a in enc.velocity_pairs())
    drift, _ = drifting_pairs(enc)
    dims = static_idx[~np.isin(static_idx, drift)]
    n_keys = len(res.state_path)                          # B per path entry, the closing entry's first only
    expected = keys.poses([0.5])[res.state_path, np.arange(n_keys) % B]
    frames = np.arange(n_keys - 1) * 4                     # key i at frame 4 i (key 0 at 0; parts 4 frames)
    np.testing.assert_allclose(res.poses[frames][:, dims], expected[:-1][:, dims], atol=1e-9)
    np.testing.assert_allclose(expected[-1], expected[0])  # the loop closes on the first key
    assert len(res.poses) == (n_keys - 1) * 4 and (n_keys - 1) % (2 * B) == 0
    assert len(res.key_times) == len(res.state_path) == len(res.durations) == len(res.key_poses)


def test_phase_keys_are_validated(walker_fit):
    model, enc, X = walker_fit
    keys = PhaseKeyPoses.learn(model, X, [0.0, 1.0])
    with pytest.raises(ValueError, match="method='keypose'"):
        synthesize(model, [0.5], enc, method="mlpg", phase_keys=keys)
    other = PhaseKeyPoses(keys.coefficients[:3], keys.counts[:3])
    with pytest.raises(ValueError, match="3 states; the model has 4"):
        synthesize(model, [0.5], enc, phase_keys=other)
    with pytest.raises(ValueError, match="phase_bins"):
        PhaseKeyPoses.learn(model, X, [0.0, 1.0], phase_bins=0)
    with pytest.raises(ValueError, match=r"\(N, B, D, P\+1\)"):
        PhaseKeyPoses(keys.coefficients[0], keys.counts)


@pytest.mark.slow
def test_keypose_feet_lift_as_the_captures_with_phase_keys(tired_happy_pair):
    """dtg N = 4 on tired_001/happy_002 at theta = 0: with the states' means the right ankle rises
    3.4 cm over 4 cycles (the captures 13-14 cm); with a key pose per third of each hold, 12.8 cm."""
    from sdtg.synthesis import expected_durations

    enc = PoseEncoder(joints="paper19", root="heading", fps=FPS, heading_smoothing=0.5).fit(tired_happy_pair)
    X = enc.transform(tired_happy_pair)
    th = np.array([[0.0], [1.0]])
    model = StyleHMM(n_states=4, n_mix=2, structure="dtg", init="phase", random_state=0, tol=1e-3).fit(X, th)
    feet = [enc.joints_.index(f) for f in ("Foot_L", "Foot_R")]
    captured = min(np.ptp(enc.inverse_transform(x, **enc.initial_state(m)).world_positions()[:, feet, 1], axis=0).min()
                   for x, m in zip(X, tired_happy_pair))
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    lift = {}
    for keys in (None, PhaseKeyPoses.learn(model, X, th)):
        h = synthesize(model, [0.0], enc, n_cycles=4, durations=dur, cycle="mean",
                       phase_keys=keys).motion.world_positions()[:, feet, 1]
        lift[keys is None] = np.ptp(h, axis=0).min() / captured
    assert lift[True] < 0.3                # the paper's key poses: one foot barely leaves the floor
    assert lift[False] > 0.8


def test_phase_key_poses_per_visit_context_give_each_visit_its_own_key():
    """State 1 of the cycle 0 1 2 1 is +5 on the way up and -5 on the way down (test_phase_means'
    takes): per state its key is their blend (0); per visit context each visit's, also for the first
    entry of a cyclic path, whose predecessor is the cycle's last visit."""
    from test_phase_means import _two_visit_takes

    model, x, _ = _two_visit_takes()
    plain = PhaseKeyPoses.learn(model, [x], [[0.0]], phase_bins=1)
    ctx = PhaseKeyPoses.learn(model, [x], [[0.0]], phase_bins=1, context=True)
    path = [1, 2, 1, 0, 1]                       # closed: up, then down, then up again
    np.testing.assert_allclose(plain.poses_along(path, [0.0])[:, 0, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(ctx.poses_along(path, [0.0], cyclic=True)[:, 0, 0], [5, 0, -5, 0, 5], atol=1e-12)
    # not cyclic, the first entry knows only its successor (0): the down visits
    np.testing.assert_allclose(ctx.poses_along([1, 0], [0.0])[:, 0, 0], [-5, 0], atol=1e-12)


def test_key_spacing_merges_a_short_holds_parts_into_fewer_keys():
    """B = 3 keys 0, 3, 6 (state 0) and 9, 12, 15 (state 1): with keys at least 2 frames apart a 6-frame hold
    keeps its three keys (2 frames each), a 4-frame hold gets 2 (parts [0, 1] and [2] of np.array_split:
    (9 + 12) / 2 and 15, 2 frames each) and a 1-frame hold one key, the mean of its three (1 frame)."""
    coef = np.zeros((2, 3, 1, 2))
    coef[:, :, 0, 1] = np.arange(6.0).reshape(2, 3) * 3.0
    pk = PhaseKeyPoses(coef, np.ones((2, 3)), min_key_frames=2.0)
    keys, held, entry = pk.keys_along([0, 1, 0], [6.0, 4.0, 1.0], [0.5])
    np.testing.assert_allclose(keys[:, 0], [0.0, 3.0, 6.0, 10.5, 15.0, 3.0])
    np.testing.assert_allclose(held, [2.0, 2.0, 2.0, 2.0, 2.0, 1.0])
    np.testing.assert_array_equal(entry, [0, 0, 0, 1, 1, 2])
    # no spacing: every hold keeps its B keys
    keys, held, entry = PhaseKeyPoses(coef, np.ones((2, 3))).keys_along([0, 1, 0], [6.0, 4.0, 1.0], [0.5])
    assert len(keys) == 9 and held[3] == pytest.approx(4.0 / 3)
    with pytest.raises(ValueError, match="min_key_frames"):
        PhaseKeyPoses(coef, np.ones((2, 3)), min_key_frames=-1.0)
