"""The heading hold (sdtg.synthesis.heading_hold): a long synthesis turns per metre as its training takes do.

Checked against closed forms (constant yaw rate and speed) and, through the encoder's decode, against the
independent path measure ``sdtg.metrics.gait.path_turning`` of the decoded root.
"""
import numpy as np
import pytest

from sdtg.metrics.gait import path_turning
from sdtg.motion.features import PoseEncoder
from sdtg.motion.walker import WalkStyle, generate_walk
from sdtg.synthesis.heading_hold import TurningTarget, heading_dims, hold_heading


@pytest.fixture(scope="module")
def straight():
    """A straight walker walk (10 s) through the heading root, and its encoder."""
    walk = generate_walk(WalkStyle(speed=1.2), n_frames=333, fps=33.3)
    enc = PoseEncoder(joints="paper19", root="heading", heading_smoothing=0.5).fit(walk)
    return enc, enc.transform(walk), walk


def _curved(enc, X, rad_per_unit):
    """X with a yaw-rate bias that turns the walk by ``rad_per_unit`` per unit of path."""
    yaw, hvel = heading_dims(enc)
    Y = X.copy()
    Y[:, yaw] += rad_per_unit * np.linalg.norm(X[:, hvel], axis=1)
    return Y


def _decoded_turn_deg_per_10m(enc, X):
    m = enc.inverse_transform(X)
    root = m.world_positions()[:, 0]
    return path_turning(root, 1.0 / enc.frame_time_, m.unit)["heading_change_deg_per_10m"]


def test_target_is_each_takes_turning_per_unit_and_a_line_in_style(straight):
    enc, X, _ = straight
    k0, k1 = np.radians(30.0) / 1000.0, np.radians(-10.0) / 1000.0     # 30 and -10 deg per 10 m, in cm
    target = TurningTarget.learn(enc, [_curved(enc, X, k0), _curved(enc, X, k1)], np.array([[0.0], [1.0]]))
    base = target.per_take - np.array([k0, k1])
    # the straight walker turns ~0 itself (its pelvis' periodic yaw averages out of the slope); both takes
    # carry the same residual on top of their bias
    assert abs(base[0] - base[1]) < 1e-12 and abs(base[0]) < np.radians(0.5) / 1000.0
    np.testing.assert_allclose(target.at([0.0]), target.per_take[0], atol=1e-15)
    np.testing.assert_allclose(target.at([0.5]), target.per_take.mean(), atol=1e-15)
    np.testing.assert_allclose(target.at(np.array([[0.0], [1.0]])), target.per_take, atol=1e-15)
    assert target.to_dict()["per_take_deg_per_10m"][0] == pytest.approx(30.0, abs=0.2)


def test_hold_turns_a_curving_synthesis_back_to_the_target_exactly(straight):
    enc, X, _ = straight
    yaw, hvel = heading_dims(enc)
    target = TurningTarget.learn(enc, [X], np.array([[0.5]]))
    curved = _curved(enc, X, np.radians(40.0) / 1000.0)                 # 40 deg per 10 m
    held, info = hold_heading(curved, enc, target, [0.5])
    # the integrated heading's least-squares line against the path length has the target's slope
    h = np.concatenate([[0.0], np.cumsum(held[:-1, yaw])])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(held[:-1][:, hvel], axis=1))])
    assert np.polyfit(s, h, 1)[0] == pytest.approx(float(target.at([0.5])), rel=1e-9, abs=1e-12)
    # only the yaw rate moves, by a multiple of the planar speed
    others = np.delete(np.arange(X.shape[1]), yaw)
    np.testing.assert_array_equal(held[:, others], curved[:, others])
    c = (held[:, yaw] - curved[:, yaw]) / np.linalg.norm(curved[:, hvel], axis=1)
    assert np.ptp(c) < 1e-12
    assert info["turning_deg_per_10m_model"] == pytest.approx(40.0, abs=0.3)
    assert info["correction_deg_per_10m"] == pytest.approx(-40.0, abs=0.3)
    assert info["path_length_m"] == pytest.approx(1.2 * 332 / 33.3, rel=0.02)
    # the decoded root (an independent measure of its world path): curved before, straight after
    assert _decoded_turn_deg_per_10m(enc, curved) > 30.0
    assert _decoded_turn_deg_per_10m(enc, held) < 1.0


def test_hold_reaches_a_curving_target(straight):
    enc, X, _ = straight
    k = np.radians(20.0) / 1000.0
    target = TurningTarget.learn(enc, [_curved(enc, X, k)] * 2, np.array([[0.0], [1.0]]))
    held, _ = hold_heading(X, enc, target, [0.3])
    assert _decoded_turn_deg_per_10m(enc, held) == pytest.approx(20.0, abs=1.0)


def test_a_root_standing_still_is_not_turned(straight):
    enc, X, _ = straight
    yaw, hvel = heading_dims(enc)
    still = X.copy()
    still[:, hvel] = 0.0
    target = TurningTarget.learn(enc, [_curved(enc, X, 0.01)], np.array([[0.0]]))
    held, info = hold_heading(still, enc, target, [0.0])
    np.testing.assert_array_equal(held, still)
    assert np.isnan(info["turning_deg_per_10m_model"])


def test_global_root_has_nothing_to_hold(straight):
    _, _, walk = straight
    enc = PoseEncoder(joints="paper19", root="global").fit(walk)
    assert heading_dims(enc) is None
    with pytest.raises(ValueError, match="root='heading'"):
        TurningTarget.learn(enc, [enc.transform(walk)], np.array([[0.0]]))
