"""Figure 7c's stick figures: a side view and a front view, checked on the walker's known geometry.

The walker walks along +Z with Y up, its hips swaying sideways (world X) by exactly ``hip_sway`` cm
and its right side at -X (sdtg.motion.walker), so what each view must show is known.
"""
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from reports import motion_figures as mf  # noqa: E402
from sdtg.motion.presets import role_map  # noqa: E402
from sdtg.motion.walker import generate_walk  # noqa: E402


def walk(n_frames=90, **knobs):
    return generate_walk(knobs, n_frames=n_frames, fps=30, seed=0)


#: Frames of exactly two gait cycles at the default stride and speed (30 fps * 1.3 m / 1.2 m/s = 32.5
#: frames a cycle): the first and last frames sway alike, so the travel direction is exactly +Z.
TWO_CYCLES = 66


@pytest.mark.parametrize("sway", [0.0, 8.0])
def test_the_front_view_shows_the_hip_sway_the_side_view_cannot(sway):
    m = walk(TWO_CYCLES, hip_sway=sway)
    across, up = mf._front_view(m)
    fwd, up_side = mf._side_view(m)
    np.testing.assert_array_equal(up, up_side)
    pos = m.world_positions()
    # the two horizontal coordinates are an orthonormal pair of the floor plane: lengths are kept
    np.testing.assert_allclose(across ** 2 + fwd ** 2, pos[..., 0] ** 2 + pos[..., 2] ** 2, rtol=1e-9, atol=1e-9)
    # walking along +Z, the front view's horizontal is world X (the walker's left), the side view's Z;
    # the hips sway along X by +-sway cm (sampled 32.5 times a cycle: the peaks within 0.5 %)
    np.testing.assert_allclose(across, pos[..., 0], atol=1e-9)
    np.testing.assert_allclose(fwd, pos[..., 2], atol=1e-9)
    assert np.ptp(across[:, 0]) == pytest.approx(2 * sway, abs=0.01 * sway)


def test_the_right_arm_is_on_the_pictures_left_in_the_front_view():
    m = walk(arm_raise=1.0)
    roles = role_map(m.joint_names)
    across, up = mf._front_view(m)
    right, left = (m.joint_names.index(roles[r]) for r in ("r_hand", "l_hand"))
    assert np.all(across[:, right] < across[:, 0]) and np.all(across[:, left] > across[:, 0])
    # the raised hand is above the shoulders in both views; its height is the front view's too
    shoulder = m.joint_names.index(roles["r_upperarm"])
    assert np.all(up[:, right] > up[:, shoulder])


def test_every_row_has_a_side_and_a_front_panel_with_the_right_arm_in_red():
    motions = [walk(arm_raise=r) for r in (0.0, 1.0)]
    fig = mf.filmstrip_figure(motions, ["theta = 0", "theta = 1"], n_poses=6, n_front=3)
    try:
        assert len(fig.axes) == 4
        arm = len(mf._arm_segments(motions[0]))
        bones = sum(p >= 0 for p in motions[0].skeleton.parents)
        assert arm == 3
        for i in range(2):
            side, front = fig.axes[2 * i], fig.axes[2 * i + 1]
            assert [ax.get_title(loc="left") for ax in (side, front)] == [f"theta = {i}: side", "front"]
            for ax, poses in ((side, 6), (front, 3)):
                red = [ln for ln in ax.lines if ln.get_color() == "tab:red"]
                assert len(red) == arm * poses and len(ax.lines) == bones * poses + 1     # + the floor
                assert ax.get_aspect() == 1.0
        # the front panel at theta = 1: its leftmost point is on the raised right arm (red), the walker's right
        first_red = min(min(ln.get_xdata()) for ln in fig.axes[3].lines[:-1] if ln.get_color() == "tab:red")
        first_blue = min(min(ln.get_xdata()) for ln in fig.axes[3].lines[:-1] if ln.get_color() == "tab:blue")
        assert first_red < first_blue - 10.0          # cm: the elbow of the arm raised sideways-forward
    finally:
        matplotlib.pyplot.close(fig)


def test_a_walk_in_place_is_seen_from_the_side_the_hips_face():
    """The walker on a treadmill (its root's horizontal travel removed): no travel to take the direction
    from, so the hips say it faces +Z; the body's widest horizontal spread (the legs' stride, along Z,
    against the shoulders' width) must not be taken for the side axis."""
    import dataclasses

    m = walk(TWO_CYCLES)
    t = m.translations.copy()
    t[:, 0, 0] = t[:, 0, 0].mean()
    t[:, 0, 2] = 0.0
    in_place = dataclasses.replace(m, translations=t)
    pos, forward, left = mf._floor_axes(in_place)
    np.testing.assert_allclose(forward, [0.0, 1.0], atol=0.01)
    np.testing.assert_allclose(left, [1.0, 0.0], atol=0.01)
    fwd, _ = mf._side_view(in_place)
    np.testing.assert_allclose(fwd, pos[..., 2], atol=0.01 * np.abs(pos[..., [0, 2]]).max())
