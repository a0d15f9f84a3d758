"""Issue 21, N = 16: the least frames per part of a state's hold (``synthesis.min_part_frames``).

A hold of h frames has ``clip(floor(h / s), 1, B)`` parts, each reported as the bin at its middle,
in the phase means, the states' accelerations and the contact probabilities alike, so a state held
1-2 frames gets one value, not a different "third" on every frame.  Checked against closed forms.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sdtg.synthesis import PhaseMeans, StateAccelerations, StateContacts, hold_bins

DT = 1 / 30


def test_hold_bins_give_a_short_hold_fewer_parts_each_at_its_middle_bin():
    """Runs of 1, 2, 3, 4, 6, 9 frames, B = 3.  s = 2: parts 1, 1, 1, 2, 3, 3 (floor(h / 2) clipped);
    one part is bin 1, two parts bins floor(0.5 * 3 / 2) = 0 and floor(1.5 * 3 / 2) = 2.
    s = 3: parts 1, 1, 1, 1, 2, 3.  s = 0 is the plain thirds."""
    q = np.repeat([0, 1, 2, 3, 4, 5], [1, 2, 3, 4, 6, 9])
    thirds = [1, 0, 2, 0, 1, 2, 0, 1, 1, 2, 0, 0, 1, 1, 2, 2, 0, 0, 0, 1, 1, 1, 2, 2, 2]
    np.testing.assert_array_equal(hold_bins(q, 3), thirds)
    np.testing.assert_array_equal(hold_bins(q, 3, 0), thirds)
    np.testing.assert_array_equal(hold_bins(q, 3, 2),
                                  [1, 1, 1, 1, 1, 1, 0, 0, 2, 2, 0, 0, 1, 1, 2, 2] + thirds[16:])
    np.testing.assert_array_equal(hold_bins(q, 3, 3),
                                  [1] * 10 + [0, 0, 0, 2, 2, 2] + thirds[16:])
    # spacing 1 never merges: every hold of h >= B frames keeps its thirds, shorter ones as many parts as frames
    np.testing.assert_array_equal(hold_bins(np.repeat([0, 1], [2, 5]), 3, 1), [0, 2, 0, 0, 1, 2, 2])


def _one_state_model(n_states, D):
    """A stand-in StyleHMM for PhaseMeans: every state's one component mean 0 (residual = the frame)."""
    return SimpleNamespace(n_states=n_states, means_=np.zeros((n_states, 1, D, 2)), weights_=np.ones((n_states, 1)))


def test_phase_means_of_two_frame_holds_are_one_mean_per_hold():
    """Closed form: a cycle 0, 1, 2 of two-frame holds, x = frame index squared.  Thirds: each hold's
    first frame is part 0, its second part 2, so a synthesised two-frame hold steps between them.
    With s = 2 every frame of a pass is state j's middle part, whose mean is the mean of its frames;
    the parts 0 and 2, never seen, take the state's (the same mean) and the lookup is flat per hold."""
    q = np.tile(np.repeat([0, 1, 2], 2), 4)                       # 24 frames
    x = np.arange(q.size, dtype=float)[:, None] ** 2
    model = _one_state_model(3, 1)
    thirds = PhaseMeans.from_paths(model, [q], [x], [[0.0]], phase_bins=3, min_frames=1, passes_only=False)
    merged = PhaseMeans.from_paths(model, [q], [x], [[0.0]], phase_bins=3, min_frames=1, passes_only=False,
                                   min_part_frames=2)
    first, second = np.flatnonzero((q == 1) & (np.r_[-1, q[:-1]] != 1)), np.flatnonzero((q == 1) & (np.r_[q[1:], -1] != 1))
    r3, r2 = thirds.residuals([0.0])[1, :, 0], merged.residuals([0.0])[1, :, 0]
    assert r3[0] == pytest.approx(np.mean(first.astype(float) ** 2))
    assert r3[2] == pytest.approx(np.mean(second.astype(float) ** 2))
    state_mean = np.mean(np.r_[first, second].astype(float) ** 2)
    np.testing.assert_allclose(r2, state_mean)
    assert merged.to_dict()["min_part_frames"] == 2.0
    path = np.repeat([0, 1, 2], 2)
    steps = merged.frame_offsets(path, [0.0])[:, 0]
    np.testing.assert_allclose(steps[0::2], steps[1::2])          # one value per two-frame hold
    assert not np.allclose(thirds.frame_offsets(path, [0.0])[0::2, 0], thirds.frame_offsets(path, [0.0])[1::2, 0])


def test_accelerations_of_short_holds_pool_the_holds_frames():
    """Closed form: state 1 held 2 frames at a time, x = t^3 (second difference 6 t dt at frame t).
    With s = 2 its one part (bin 1) is the mean and variance of all of its frames' second differences,
    and :meth:`prior` gives both of a hold's frames that mean."""
    q = np.tile(np.repeat([0, 1], [4, 2]), 5)                     # 30 frames
    t = np.arange(q.size, dtype=float)
    x = (t * DT)[:, None] ** 3
    acc = StateAccelerations.from_paths([q], [x], [[0.0]], [0], DT, 2, phase_bins=3, min_samples=1,
                                        min_part_frames=2)
    inner = np.arange(1, q.size - 1)
    a = 6 * t[inner] * DT                                        # (x[t+1] - 2 x[t] + x[t-1]) / dt^2 = 6 t dt
    ones = inner[q[inner] == 1]
    assert acc.means([0.0])[1, 1, 0] == pytest.approx(np.mean(a[q[inner] == 1]), rel=1e-9)
    assert acc.counts[1].tolist() == [0, ones.size, 0]
    prior = acc.prior(np.repeat([0, 1, 1, 0], [2, 1, 1, 2]), [0.0])
    np.testing.assert_allclose(prior.mean[1:3, 0], np.mean(a[q[inner] == 1]), rtol=1e-9)
    assert StateAccelerations.from_paths([q], [x], [[0.0]], [0], DT, 2, phase_bins=3,
                                         min_samples=1).counts[1].tolist() == [5, 0, ones.size - 5]


def test_contacts_of_a_short_hold_are_the_holds_share_not_a_foot_switched_per_frame():
    """Closed form: a foot down on the first frame of each two-frame hold of state 1 only.  Thirds put
    it down 100 % in part 0, 0 % in part 2 (a switch every frame); with s = 2 state 1's one part is
    down 50 % on both frames."""
    q = np.tile(np.repeat([0, 1], [4, 2]), 5)
    down = ((q == 1) & (np.r_[-1, q[:-1]] != 1)).astype(float)[:, None]
    N, B = 2, 3
    for s, expected in ((0, [1.0, 0.0]), (2, [0.5, 0.5])):
        b = hold_bins(q, B, s)
        counts, hits = np.zeros((N, B)), np.zeros((N, B, 1))
        np.add.at(counts, (q, b), 1.0)
        np.add.at(hits, (q, b), down)
        with np.errstate(invalid="ignore", divide="ignore"):
            phase = np.where(counts[..., None] > 0, hits / counts[..., None], np.nan)
        contacts = StateContacts(np.array([[0.0], [0.5]]), ("foot",), phase_probabilities=phase, min_part_frames=s)
        np.testing.assert_allclose(contacts.frame_probabilities(np.array([0, 1, 1, 0]))[1:3, 0], expected)
