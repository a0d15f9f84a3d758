"""Issue 21's smooth swings, the stomps left after the phase means (docs/long_walks.md): the jump
chain's cycle (a long-held landing state is not skipped), the phase means from whole passes
(no take-end runs, no returns j-k-j) and the contact probabilities as lines in the style."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sdtg.synthesis import PhaseMeans, StateContacts, best_path, hold_bins
from sdtg.synthesis.contacts import passing_frames
from sdtg.synthesis.state_path import jump_chain


# -- the jump chain's cycle ----------------------------------------------------------------------

def _ring_with_a_long_hold():
    """0 -> 1 -> {2, 3}, 2 -> 3 -> 0; state 2 held long (a_22 = 0.9)."""
    return np.array([[0.5, 0.5, 0.0, 0.0],
                     [0.0, 0.5, 0.3, 0.2],
                     [0.0, 0.0, 0.9, 0.1],
                     [0.5, 0.0, 0.0, 0.5]])


def test_jump_cycle_keeps_the_long_held_state_the_mean_cycle_skips():
    """Closed form: the mean cycle's 0-1-3 costs (log 2 + log 5 + log 2) / 3 = 0.998 nats per
    transition against 0-1-2-3's (log 2 + log(10/3) + log 10 + log 2) / 4 = 1.223: it skips state 2,
    whose exit 0.1 is small only because it is held long.  On the jump chain (rows without their
    self-loop, renormalised) 0-1-3 costs log(5/2) / 3 = 0.305 and 0-1-2-3 log(5/3) / 4 = 0.128."""
    A = _ring_with_a_long_hold()
    assert best_path(A, 0, cycle="mean") == [0, 1, 3]
    assert best_path(A, 0, cycle="jump") == [0, 1, 2, 3]
    assert best_path(A, 2, cycle="jump") == [2, 3, 0, 1]
    mean_cost = lambda c, p: np.mean([-np.log(p[a, b]) for a, b in zip(c, c[1:] + c[:1])])  # noqa: E731
    assert mean_cost([0, 1, 3], A) == pytest.approx((np.log(2) + np.log(5) + np.log(2)) / 3)
    J = A / (1 - np.diag(A))[:, None]
    np.fill_diagonal(J, 0.0)
    assert mean_cost([0, 1, 2, 3], J) == pytest.approx(np.log(5 / 3) / 4)
    np.testing.assert_allclose(jump_chain(A), J)


def test_a_ring_whose_jumps_are_all_certain_still_has_its_cycle():
    """A left-to-right ring (each state's one exit: jump probability 1, cost 0) keeps every state;
    csgraph's dense input read those zero costs as missing edges."""
    A = np.zeros((5, 5))
    for i in range(5):
        A[i, i], A[i, (i + 1) % 5] = 0.6 + 0.05 * i, 0.4 - 0.05 * i
    np.testing.assert_allclose(jump_chain(A)[np.arange(5), (np.arange(5) + 1) % 5], 1.0)
    assert best_path(A, 2, cycle="jump") == [2, 3, 4, 0, 1]
    assert best_path(A, 2, cycle="mean") == [2, 3, 4, 0, 1]
    assert best_path(jump_chain(A), 0) == [0, 1, 2, 3, 4]


def test_jump_cycle_is_the_mean_cycle_of_the_jump_chain_on_random_chains():
    """Independent reference: the jump chain built here (zero diagonal, rows over 1 - a_jj) given to
    the mean cycle gives the same cycle; and where every state has one self-loop probability the
    jump chain only rescales each row's exits by one factor, which can change the choice; a start off
    the cycle begins it at the cycle's state nearest on the jump chain too."""
    rng = np.random.default_rng(3)
    for _ in range(40):
        N = int(rng.integers(3, 9))
        A = rng.uniform(size=(N, N)) * (rng.uniform(size=(N, N)) < 0.5)
        A[np.arange(N), (np.arange(N) + 1) % N] += 0.05          # a ring: some cycle exists
        A += np.diag(rng.uniform(0.2, 5.0, size=N))
        A /= A.sum(axis=1, keepdims=True)
        J = A / (1 - np.diag(A))[:, None]
        np.fill_diagonal(J, 0.0)
        start = int(rng.integers(N))
        assert best_path(A, start, cycle="jump") == best_path(J, start, cycle="mean")


# -- whole passes ----------------------------------------------------------------------------------

def test_passing_frames_drop_take_ends_and_returns():
    """Runs (0,2) first: cut; (1,3) 0 -> 1 -> 2: a pass; (2,1) 1 -> 2 -> 1: a return; (1,2) 2 -> 1 -> 3:
    a pass; (3,2) 1 -> 3 -> 0: a pass; (0,1) last: cut."""
    q = np.array([0, 0, 1, 1, 1, 2, 1, 1, 3, 3, 0])
    np.testing.assert_array_equal(passing_frames(q), [0, 0, 1, 1, 1, 0, 1, 1, 1, 1, 0])
    assert not passing_frames(np.array([4, 4, 5, 5])).any()        # two runs: both cut by the ends
    # a two-state cycle goes j, k, j on every pass: only the cut ends are left out
    np.testing.assert_array_equal(passing_frames(np.array([0, 1, 1, 0, 0, 1, 0])), [0, 1, 1, 1, 1, 1, 0])
    assert passing_frames(np.array([], dtype=int)).shape == (0,)


def _one_state_model(n_states, D):
    """A stand-in StyleHMM for PhaseMeans: every state's one component mean 0 (residual = the frame)."""
    return SimpleNamespace(n_states=n_states, means_=np.zeros((n_states, 1, D, 2)), weights_=np.ones((n_states, 1)))


def test_phase_means_from_passes_leave_out_the_return_into_a_state():
    """Closed form, one take of one style, 3 parts per hold, state 1's runs: (frames 2-4) a pass
    0 -> 1 -> 2, (frame 7) a return 2 -> 1 -> 2, (frames 12-14) a pass.  Each of the passes' frames is
    its own third; the return's one frame is a middle third.  From passes state 1's first third is the
    mean of frames 2 and 12; from every run also frame 7's."""
    q = np.array([0, 0, 1, 1, 1, 2, 2, 1, 2, 2, 0, 0, 1, 1, 1, 2])
    x = np.arange(q.size, dtype=float)[:, None] ** 2
    model = _one_state_model(3, 1)
    passes = PhaseMeans.from_paths(model, [q], [x], [[0.0]], phase_bins=3, min_frames=1)
    every = PhaseMeans.from_paths(model, [q], [x], [[0.0]], phase_bins=3, min_frames=1, passes_only=False)
    r_pass, r_all = passes.residuals([0.0])[1, :, 0], every.residuals([0.0])[1, :, 0]
    assert hold_bins(q, 3)[7] == 1                       # a one-frame run's frame is its middle third
    np.testing.assert_allclose(r_pass, [(4 + 144) / 2, (9 + 169) / 2, (16 + 196) / 2])
    np.testing.assert_allclose(r_all, [(4 + 144) / 2, (9 + 49 + 169) / 3, (16 + 196) / 2])
    # state 0: only its middle run (frames 10-11) is a pass; the first run is cut by the take's start
    np.testing.assert_allclose(passes.residuals([0.0])[0, [0, 2], 0], [100, 121])
    np.testing.assert_allclose(every.residuals([0.0])[0, [0, 2], 0], [(0 + 100) / 2, (1 + 121) / 2])


# -- contacts as lines in the style ---------------------------------------------------------------

def test_phase_lines_give_each_style_its_own_landing():
    """Closed form: state 0's first half has the left foot down with probability 0.2 + 0.6 theta
    (a style that lands later plants later), the right foot 1 - theta; the pool (phase_probabilities)
    is used without a style.  Clipped to [0, 1] outside the styles; a never-visited state stays 0."""
    pooled = np.array([[0.5, 0.5], [np.nan, np.nan]])
    phase = np.array([[[0.5, 0.5], [1.0, 0.0]], [[np.nan] * 2] * 2])
    lines = np.zeros((2, 2, 2, 2))
    lines[0, 0, 0], lines[0, 0, 1] = [0.6, 0.2], [-1.0, 1.0]
    lines[0, 1, 0], lines[0, 1, 1] = [0.0, 1.0], [0.0, 0.0]
    lines[1] = 0.7
    sc = StateContacts(pooled, ("Foot_L", "Foot_R"), phase_probabilities=phase, phase_lines=lines)
    q = np.array([0, 0, 0, 0, 1])                        # state 0: parts 0 0 1 1; state 1 never visited
    np.testing.assert_allclose(sc.frame_probabilities(q), [[.5, .5], [.5, .5], [1, 0], [1, 0], [0, 0]])
    np.testing.assert_allclose(sc.frame_probabilities(q, style=[0.5]), [[.5, .5], [.5, .5], [1, 0], [1, 0], [0, 0]])
    np.testing.assert_allclose(sc.frame_probabilities(q, style=[1.0])[:2], [[.8, 0.0]] * 2)
    np.testing.assert_allclose(sc.frame_probabilities(q, style=[2.0])[:2], [[1.0, 0.0]] * 2)
    per_frame = np.array([[0.0], [1.0], [0.0], [0.0], [0.0]])
    np.testing.assert_allclose(sc.frame_probabilities(q, style=per_frame)[:2], [[.2, 1.0], [.8, 0.0]])
    np.testing.assert_array_equal(sc.frame_weights(q, style=[1.0]), [[1, 0], [1, 0], [1, 0], [0, 0]])
    with pytest.raises(ValueError, match="style must be 1 value"):
        sc.frame_probabilities(q, style=[0.0, 1.0])
    with pytest.raises(ValueError, match="phase_lines must be"):
        StateContacts(pooled, ("Foot_L", "Foot_R"), phase_lines=np.zeros((2, 2, 3, 2)))


@pytest.mark.slow
def test_real_pair_contact_lines_pass_through_each_takes_contacts(bandai):
    """Dense reference on two real takes of two styles (N = 4 DTG, 33.3 fps): at each take's style the
    learned line of every visited (state, third, foot) equals that take's share of frames in contact
    there (two styles: the line through both points), recomputed here from the detector and the
    Viterbi paths; between them it is the average of the two."""
    from sdtg.model import StyleHMM
    from sdtg.motion.contact import foot_contacts
    from sdtg.motion.features import PoseEncoder

    takes = [bandai[n] for n in ("dataset-1_walk_tired_001.bvh", "dataset-1_walk_happy_002.bvh")]
    enc = PoseEncoder(joints="paper19", root="heading", fps=1000 / 30).fit(takes)
    X = enc.transform(takes)
    model = StyleHMM(n_states=4, n_mix=2, structure="dtg", init="phase", random_state=0).fit(X, [0.0, 1.0])
    sc = StateContacts.learn(model, enc, takes, [0.0, 1.0])
    shares = []
    for m, x, s in zip(takes, X, (0.0, 1.0)):
        c = foot_contacts(enc.inverse_transform(x, **enc.initial_state(m)), feet=list(sc.feet))
        down = np.column_stack([c[f] for f in sc.feet]).astype(float)
        q = np.asarray(model.predict(x, [s]))
        share = np.full((4, 3, len(sc.feet)), np.nan)
        for j in range(4):
            for b in range(3):
                at = (q == j) & (hold_bins(q, 3) == b)
                if at.sum() >= 3:
                    share[j, b] = down[at].mean(axis=0)
        shares.append(share)
    both = np.isfinite(shares[0]) & np.isfinite(shares[1])
    assert both.sum() >= 12
    for s, share in zip((0.0, 1.0), shares):
        at = np.clip(sc.phase_lines @ np.array([s, 1.0]), 0, 1)
        np.testing.assert_allclose(at[both], share[both], atol=1e-9)
    mid = np.clip(sc.phase_lines @ np.array([0.5, 1.0]), 0, 1)
    np.testing.assert_allclose(mid[both], 0.5 * (shares[0] + shares[1])[both], atol=1e-9)
    assert np.abs(shares[0] - shares[1])[both].max() > 0.3    # the styles do land at different parts
