"""Planted feet in the ML trajectory (sdtg.synthesis.planted_feet): exact displacements, the Gauss-Newton
model's gradient, and on real takes, feet that stay down."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from sdtg.model import StyleHMM
from sdtg.motion.features import PoseEncoder
from sdtg.synthesis import PlantedFeet, StateContacts

FPS = 1000 / 30
PAIR = ("dataset-1_walk_normal_001.bvh", "dataset-1_walk_musical_002.bvh")
FEET = ["Foot_L", "Foot_R"]


@pytest.fixture(scope="module", params=["heading", "global"])
def encoded(request, bandai):
    takes = [bandai[n] for n in PAIR]
    enc = PoseEncoder(joints="paper19", root=request.param, fps=FPS).fit(takes)
    return enc, enc.transform(takes[0])[:60]


def test_displacements_are_the_decoded_feet_world_steps(encoded):
    """|d_tf| equals the horizontal step of the foot in the decoded world motion, and for the
    global root d is that step itself (the heading formula is exact for the decoder's integration)."""
    enc, X = encoded
    pen = PlantedFeet(enc, np.ones((len(X) - 1, 2)), FEET)
    d = pen.displacements(X)
    m = enc.inverse_transform(X)
    idx = [m.skeleton.index(f) for f in FEET]
    step = np.diff(m.world_positions()[:, idx][..., [0, 2]], axis=0)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), np.linalg.norm(step, axis=-1), rtol=1e-9, atol=1e-9)
    if enc.root == "global":
        np.testing.assert_allclose(d, step, atol=1e-9)
    assert np.median(np.linalg.norm(step, axis=-1)) > 0.1      # cm: the take does walk


def test_gauss_newton_model_has_the_penalty_gradient(encoded):
    """grad of sum c |d|^2 / (2 s^2) in the unknowns = H x0 - g, against central differences of the
    exact (nonlinear) cost along random directions."""
    enc, X = encoded
    rng = np.random.default_rng(0)
    w = rng.uniform(0, 1, size=(len(X) - 1, 2))
    pen = PlantedFeet(enc, w, FEET, sigma=0.05)
    s, v = enc.velocity_pairs()
    free = np.setdiff1d(np.arange(X.shape[1]), v)
    H, g = pen(X, free)
    x0 = X[:, free].ravel()
    grad = H @ x0 - g
    assert abs(H - H.T).max() < 1e-9 * abs(H).max()
    for _ in range(4):
        u = rng.normal(size=x0.size)
        u /= np.linalg.norm(u)
        h = 1e-5
        Yp, Ym = X.copy(), X.copy()
        Yp[:, free] += h * u.reshape(len(X), -1)
        Ym[:, free] -= h * u.reshape(len(X), -1)
        numeric = (pen.cost(Yp) - pen.cost(Ym)) / (2 * h)
        assert numeric == pytest.approx(grad @ u, rel=1e-4, abs=1e-6 * np.abs(grad).sum())
    # H couples frame t with t+1 at most: banded in time
    nF = free.size
    Hc = H.tocoo()
    assert np.abs(Hc.row // nF - Hc.col // nF).max() <= 1


def test_state_contacts_frame_weights_and_validation():
    sc = StateContacts(np.array([[0.9, 0.1], [0.6, 0.5], [np.nan, 0.2]]), ("Foot_L", "Foot_R"))
    w = sc.frame_weights(np.array([0, 0, 1, 2, 1]))
    np.testing.assert_array_equal(w, [[1, 0], [1, 0], [0, 0], [0, 0]])
    sc.soft = True
    np.testing.assert_allclose(sc.frame_weights(np.array([0, 0, 1, 2, 1])), [[.9, .1], [.6, .1], [0, .2], [0, .2]])
    assert sc.to_dict()["probabilities"][2][0] is None
    with pytest.raises(ValueError, match=r"\(n_states, 2\)"):
        StateContacts(np.zeros((3, 3)), ("a", "b"))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        StateContacts(np.full((2, 2), 1.5), ("a", "b"))
    with pytest.raises(ValueError, match="states must lie"):
        sc.frame_weights([0, 3])


def test_planted_feet_bad_inputs_are_named(bandai):
    enc = PoseEncoder(joints="paper19", root="heading", fps=FPS).fit([bandai[PAIR[0]]])
    with pytest.raises(ValueError, match="not joints"):
        PlantedFeet(enc, np.ones((5, 1)), ["Toe_L"])
    with pytest.raises(ValueError, match="sigma"):
        PlantedFeet(enc, np.ones((5, 2)), FEET, sigma=0.0)
    with pytest.raises(ValueError, match=r"\(T - 1, 2\)"):
        PlantedFeet(enc, np.ones((5, 3)), FEET)


@pytest.mark.slow
def test_real_pair_planted_feet_slide_no_faster_than_the_captures(bandai):
    """Issue 12's bound on two real takes, paper setting (N = 4, M = 2, DTG, 33.3 fps): with the
    states' planted feet the synthesised walk's median contact-foot speed is at most 1.5x the
    captures' own, where the model alone slides several times faster; the forward speed stays
    within 15 % of the interpolation of the takes, and the likelihood drops by little."""
    from sdtg.metrics.skate import motion_foot_skate
    from sdtg.synthesis import state_sequence, trajectory_log_likelihood
    from sdtg.motion.styles import STYLE_MEASURES
    from sdtg.synthesis import expected_durations, synthesize

    takes = [bandai[n] for n in PAIR]
    enc = PoseEncoder(joints="paper19", root="heading", fps=FPS).fit(takes)
    X = enc.transform(takes)
    decoded = [enc.inverse_transform(x, **enc.initial_state(m)) for x, m in zip(X, takes)]
    captures = np.mean([motion_foot_skate(d)["median_contact_speed_cm_s"] for d in decoded])
    model = StyleHMM(n_states=4, n_mix=2, structure="dtg", init="phase", random_state=0).fit(X, [0.0, 1.0])
    contacts = StateContacts.learn(model, enc, takes, [0.0, 1.0])
    assert contacts.feet == tuple(FEET)
    # a walk: every state has a foot down most of the time, and each foot is down in some state
    assert np.all(np.nanmax(contacts.probabilities, axis=1) > 0.5)
    assert np.all(np.nanmax(contacts.probabilities, axis=0) > 0.8)
    speed = STYLE_MEASURES["speed"]
    v = np.array([speed(m) for m in takes])
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raw = synthesize(model, [0.5], enc, durations=dur, method="mlpg")
        planted = synthesize(model, [0.5], enc, durations=dur, method="mlpg", contacts=contacts)
    slide_raw = motion_foot_skate(raw.motion)["median_contact_speed_cm_s"]
    slide = motion_foot_skate(planted.motion)["median_contact_speed_cm_s"]
    assert slide <= 1.5 * captures < slide_raw / 2
    assert abs(speed(planted.motion) - v.mean()) <= 0.15 * v.mean()
    q = state_sequence(planted.state_path, planted.durations)
    ll = [trajectory_log_likelihood(model, [0.5], q, r.poses) / len(q) for r in (raw, planted)]
    assert ll[0] - 10.0 < ll[1] <= ll[0] + 1e-6      # MLPG alone is the likelihood's maximum
    # keypose takes the same contacts as a pin after its curve (sdtg.synthesis.keypose_planting): its feet
    # slide several times the captures' without it and within the same bound with it
    kp_raw, kp = (synthesize(model, [0.5], enc, durations=dur, contacts=c) for c in (None, contacts))
    kp_slide = [motion_foot_skate(r.motion)["median_contact_speed_cm_s"] for r in (kp_raw, kp)]
    assert kp_slide[1] <= 1.5 * captures < kp_slide[0] / 2


def test_hold_bins_and_phase_probabilities_split_a_double_support_state():
    """Closed forms: frames binned by their position in their run of a state; a state whose first
    half has the left foot down and second half the right weighs each foot only where it is down,
    and an unvisited bin falls back to the state's overall probability."""
    from sdtg.synthesis import hold_bins

    q = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2])
    np.testing.assert_array_equal(hold_bins(q, 2), [0, 1, 1, 0, 1, 0, 0, 1, 1])
    np.testing.assert_array_equal(hold_bins(q, 1), np.zeros(9))
    overall = np.array([[0.5, 0.5], [0.9, 0.0], [0.0, 0.9]])
    phase = np.array([[[1.0, 0.0], [0.0, 1.0]],
                      [[np.nan, np.nan], [np.nan, np.nan]],
                      [[0.0, 0.9], [0.0, 0.9]]])
    sc = StateContacts(overall, ("Foot_L", "Foot_R"), phase_probabilities=phase)
    states = np.array([0, 0, 0, 0, 1, 1])           # state 0: bins 0 0 1 1; state 1: overall
    np.testing.assert_array_equal(sc.frame_weights(states), [[1, 0], [0, 0], [0, 1], [0, 0], [1, 0]])
    assert sc.to_dict()["phase_probabilities"][1][0][0] is None
    with pytest.raises(ValueError, match="phase_probabilities must be"):
        StateContacts(overall, ("Foot_L", "Foot_R"), phase_probabilities=np.zeros((3, 2, 3)))
