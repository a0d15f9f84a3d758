"""Feet on the floor (sdtg.synthesis.floor): the floor and contact-height terms of the ML trajectory.

A two-joint body whose model puts its foot under the floor has a closed-form answer (a weighted
mean of the model's height and the terms' targets); real takes check the captures' levels and that
a fitted model's feet stay on the floor.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdtg.model import StyleHMM
from sdtg.motion.features import PoseEncoder
from sdtg.motion.motion import Motion, Skeleton
from sdtg.synthesis import FloorContact, FloorLevels, encoder_exp_maps, mlpg_trajectory

LEG = 90.0          # cm from the root down to the foot
FLOOR = 10.0        # cm


def stilt(root: str):
    """A root walking forward at 1 m/s with a foot LEG below it, the encoder fitted on it."""
    T, dt = 30, 1 / 30
    sk = Skeleton(["hips", "foot"], [-1, 0], np.array([[0.0, 0.0, 0.0], [0.0, -LEG, 0.0]]),
                  [("Zrotation", "Xrotation", "Yrotation")] * 2)
    trans = np.broadcast_to(sk.offsets, (T, 2, 3)).copy()
    trans[:, 0] = np.column_stack([np.zeros(T), np.full(T, 100.0), 100.0 * dt * np.arange(T)])
    q = np.tile(Rotation.identity().as_quat(), (T, 2, 1))
    m = Motion(sk, dt, q, trans, "cm")
    enc = PoseEncoder(joints=None, root=root, forward=[0.0, 0.0, 1.0]).fit(m)
    return enc, enc.transform(m)


def one_state_model(enc, X, height_mean, height_var=1.0):
    """Every dim pinned at the take's mean (variance 1e-8) but the root height: mean ``height_mean``."""
    D = X.shape[1]
    h = enc._dims("height")[0] if enc.root == "heading" else enc._dims("pos")[1]
    means = np.zeros((1, 1, D, 2))
    means[0, 0, :, 1] = X.mean(axis=0)
    means[0, 0, h, 1] = height_mean
    var = np.full((1, 1, D), 1e-8)
    var[0, 0, h] = height_var
    return StyleHMM.from_params(np.ones(1), np.ones((1, 1)), np.ones((1, 1)), means, var, structure="diag"), h


def solve(enc, model, T, penalty):
    s, v = (np.asarray(a) for a in enc.velocity_pairs())
    free = enc.drifting_pairs()[0]
    return mlpg_trajectory(model, [0.0], np.zeros(T, dtype=int), s, v, enc.frame_time_,
                           free_static=tuple(int(i) for i in free), exp_maps=encoder_exp_maps(enc), penalty=penalty)


@pytest.mark.parametrize("root", ["heading", "global"])
def test_a_foot_under_the_floor_is_lifted_to_the_closed_form_height(root):
    enc, X = stilt(root)
    levels = FloorLevels(("foot",), [FLOOR], [FLOOR + 0.5], "cm")
    model, h = one_state_model(enc, X, height_mean=LEG + FLOOR - 2.0)     # the model's foot: 2 cm under
    plain = solve(enc, model, len(X), None)
    np.testing.assert_allclose(plain[:, h], LEG + FLOOR - 2.0, atol=1e-6)
    term = FloorContact(enc, levels, sigma_floor=0.001)                   # 1 mm: weight 100 per cm^2
    Y = solve(enc, model, len(X), term)
    # argmin of (y - mu)^2 / 1 + (y - LEG - FLOOR)^2 / 0.1^2: the weighted mean
    expected = ((LEG + FLOOR - 2.0) + 100.0 * (LEG + FLOOR)) / 101.0
    np.testing.assert_allclose(Y[:, h], expected, atol=1e-6)
    np.testing.assert_allclose(term.heights(Y), expected - LEG, atol=1e-6)
    # planted too: the contact height (sigma 1 cm, weight 1) joins the floor, which is still active
    planted = FloorContact(enc, levels, planted=np.ones((len(X), 1)), sigma_floor=0.001, sigma_contact=0.01)
    Yp = solve(enc, model, len(X), planted)
    expected = ((LEG + FLOOR - 2.0) + (LEG + FLOOR + 0.5) + 100.0 * (LEG + FLOOR)) / 102.0
    np.testing.assert_allclose(Yp[:, h], expected, atol=1e-6)


def test_a_foot_above_the_floor_is_left_alone_unless_planted():
    enc, X = stilt("heading")
    levels = FloorLevels(("foot",), [FLOOR], [FLOOR + 0.5], "cm")
    model, h = one_state_model(enc, X, height_mean=LEG + FLOOR + 3.0)
    Y = solve(enc, model, len(X), FloorContact(enc, levels))
    np.testing.assert_allclose(Y[:, h], LEG + FLOOR + 3.0, atol=1e-6)
    planted = np.zeros((len(X), 1))
    planted[10:20] = 1.0                                               # down in frames 10-19 only
    Yp = solve(enc, model, len(X), FloorContact(enc, levels, planted=planted, sigma_contact=0.01))
    # the height's velocity is pinned at 0, so one height for all 30 frames, 10 of them planted
    np.testing.assert_allclose(Yp[:, h], (30 * (LEG + FLOOR + 3.0) + 10 * (LEG + FLOOR + 0.5)) / 40, atol=1e-6)


def test_floor_terms_are_validated():
    enc, X = stilt("heading")
    with pytest.raises(ValueError, match="not joints"):
        FloorContact(enc, FloorLevels(("toe",), [1.0], [1.0], "cm"))
    with pytest.raises(ValueError, match="levels are in 'm'"):
        FloorContact(enc, FloorLevels(("foot",), [0.1], [0.1], "m"))
    with pytest.raises(ValueError, match="planted"):
        FloorContact(enc, FloorLevels(("foot",), [1.0], [1.0], "cm"), planted=np.ones((5, 2)))
    with pytest.raises(ValueError, match="one height per foot"):
        FloorLevels(("a", "b"), [1.0], [1.0, 2.0], "cm")


def test_the_captures_levels(tired_happy_pair):
    """Bandai's ankles rest 11.7 cm up (the takes are cleaned); in contact they sit at most a few mm higher
    (tired_001's left heel rises while its foot is still down: median 12.45 cm)."""
    enc = PoseEncoder(joints="paper19", root="heading", fps=1000 / 30, heading_smoothing=0.5).fit(tired_happy_pair)
    levels = FloorLevels.learn(enc, tired_happy_pair)
    assert levels.feet == ("Foot_L", "Foot_R")
    heights = np.concatenate([enc.inverse_transform(enc.transform(m), **enc.initial_state(m)).world_positions()
                              [:, [enc.joints_.index("Foot_L"), enc.joints_.index("Foot_R")], 1] for m in tired_happy_pair])
    np.testing.assert_allclose(levels.floor, np.percentile(heights, 5, axis=0), rtol=1e-12)
    np.testing.assert_allclose(levels.floor, 11.7, atol=0.1)
    assert np.all(levels.contact >= levels.floor) and np.all(levels.contact - levels.floor < 1.0)


@pytest.mark.slow
def test_a_real_fit_keeps_its_feet_on_the_floor(tired_happy_pair):
    """diag N = 4 puts an ankle more than 1 cm under the captures' floor in many frames; the floor term
    brings that to none (and at most 3 mm under)."""
    from sdtg.synthesis import StateContacts, expected_durations, synthesize

    enc = PoseEncoder(joints="paper19", root="heading", fps=1000 / 30, heading_smoothing=0.5).fit(tired_happy_pair)
    X = enc.transform(tired_happy_pair)
    th = np.array([[0.0], [1.0]])
    model = StyleHMM(n_states=4, n_mix=2, structure="diag", init="phase", random_state=0, tol=1e-3).fit(X, th)
    contacts = StateContacts.learn(model, enc, tired_happy_pair, th)
    levels = FloorLevels.learn(enc, tired_happy_pair)
    feet = [enc.joints_.index(f) for f in levels.feet]
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    under = {}
    for floor in (None, levels):
        res = synthesize(model, [1.0], enc, n_cycles=4, durations=dur, method="mlpg", cycle="mean",
                         contacts=contacts, floor=floor)
        h = res.motion.world_positions()[:, feet, 1]
        under[floor is None] = (np.mean((h < levels.floor - 1.0).any(axis=1)), (levels.floor - h).max())
    assert under[True][0] > 0.02                       # the defect is there without the term
    assert under[False][0] == 0.0 and under[False][1] < 0.3
