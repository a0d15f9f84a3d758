"""The states' means per part of their hold (sdtg.synthesis.PhaseMeans) in the ML trajectory.

Checked against per-group mean residuals computed by a loop over the frames, the line through two
styles' residuals, a dense solve of the normal equations with the shifted means, and a swing one
state spans whose peak is known in closed form.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.model import StyleHMM
from sdtg.structure import make_covariance
from sdtg.synthesis import PhaseMeans, hold_bins, mlpg_trajectory

from test_mlpg import D, DT, STATIC, T, VELOCITY, dense_W, _dense_normal_solve, random_model, states_of


class _FixedPaths:
    """A stand-in model with given means and weights whose Viterbi paths are given."""

    def __init__(self, paths, means, weights):
        self._paths = {id(x): q for x, q in paths}
        self.means_, self.weights_ = np.asarray(means, dtype=float), np.asarray(weights, dtype=float)
        self.n_states = self.means_.shape[0]

    def predict(self, x, style):
        return self._paths[id(x)]


def test_residuals_are_the_mean_of_each_part_of_each_hold_less_the_dominant_mean():
    rng = np.random.default_rng(0)
    N, M, d = 3, 2, 4
    means = rng.normal(size=(N, M, d, 2))
    weights = rng.dirichlet(np.ones(M), size=N)
    # rings 0 -> 1 -> 2 with returns (1 2 1, 0 1 0, 2 0 2) among the passes, runs of 2-7 frames
    rings = [[0, 1, 2, 1, 2, 0, 1, 2, 0, 1, 0, 1, 2], [2, 0, 1, 2, 0, 2, 0, 1, 2, 0]]
    paths = [np.repeat(r, rng.integers(2, 8, size=len(r))) for r in rings]
    seqs = [rng.normal(size=(len(q), d)) for q in paths]
    model = _FixedPaths(list(zip(seqs, paths)), means, weights)
    dominant = means[np.arange(N), np.argmax(weights, axis=1), :, 1]        # at theta = 0: the constant column
    for passes_only in (False, True):       # every run (as before), or whole passes only (the default)
        pm = PhaseMeans.learn(model, seqs, [[0.0], [0.0]], phase_bins=2, min_frames=1, passes_only=passes_only)
        groups = {}
        for q, x in zip(paths, seqs):
            runs = np.r_[0, np.flatnonzero(np.diff(q)) + 1, q.size]
            for k, (a, e) in enumerate(zip(runs[:-1], runs[1:])):
                if passes_only and (k == 0 or e == q.size or q[runs[k - 1]] == q[e]):
                    continue                # a cut end, or a return j, k, j (three states are visited)
                for t, (j, b) in zip(range(a, e), zip(q[a:e], hold_bins(q, 2)[a:e])):
                    groups.setdefault((j, b), []).append(x[t] - dominant[j])
        assert len(groups) == 6
        for (j, b), r in groups.items():
            # one style seen: the residual is the group's mean at any theta
            np.testing.assert_allclose(pm.residuals([0.7])[j, b], np.mean(r, axis=0), rtol=1e-9, atol=1e-12)
            assert pm.counts[j, b] == len(r)


def test_residuals_are_the_line_through_each_styles_part_means():
    """Two styles, state mean Z [theta; 1] = 2 theta + 1: the first third of each hold sits 1 above it at
    theta = 0 and 3 above at theta = 1, so the residual there is 1 + 2 theta."""
    q = np.repeat([0, 1, 0, 1], 9)
    first = hold_bins(q, 3) == 0
    means = np.zeros((2, 1, 1, 2))
    means[..., 0], means[..., 1] = 2.0, 1.0
    x0 = np.where(first, 1.0 + 1.0, 1.0)[:, None]
    x1 = np.where(first, 3.0 + 3.0, 3.0)[:, None]
    pm = PhaseMeans.learn(_FixedPaths([(x0, q), (x1, q)], means, np.ones((2, 1))), [x0, x1], [[0.0], [1.0]])
    np.testing.assert_allclose(pm.residuals([0.25])[:, :, 0], [[1.5, 0, 0], [1.5, 0, 0]], atol=1e-9)
    # per frame: at each frame's own style, each frame's part
    th = np.linspace(0, 1, q.size)[:, None]
    np.testing.assert_allclose(pm.frame_offsets(q, th)[:, 0], np.where(first, 1.0 + 2.0 * th[:, 0], 0.0), atol=1e-9)
    with pytest.raises(ValueError, match="1 value"):
        pm.residuals([0.0, 1.0])


def _random_offsets(q, seed=3):
    return np.random.default_rng(seed).normal(size=(q.size, D))


@pytest.mark.parametrize("structure", ["diag", "dtg", "pca"])
@pytest.mark.parametrize("solver", ["banded", "sparse"])
def test_mlpg_with_mean_offsets_is_the_dense_solve_with_the_shifted_means(structure, solver):
    """Each frame's mean is its component's plus its offset, the precisions unchanged: the dense normal
    equations (W' P W) x = W' P (mu + r) with those means stacked; at one style, a style per frame, and
    given components."""
    model = random_model(structure, seed=4)
    q = states_of()
    r = _random_offsets(q)
    W = dense_W()
    dominant = np.argmax(model.weights_, axis=1)[q]
    for theta, comps in (([0.3], dominant), ([0.3], np.random.default_rng(5).integers(0, 2, size=T)),
                         (np.linspace(-0.5, 1.5, T)[:, None], dominant)):
        th = np.asarray(theta, dtype=float)
        frame_theta = th if th.ndim == 2 else np.broadcast_to(th, (T, 1))
        m = np.concatenate([model.means_[q[t], comps[t]] @ np.append(frame_theta[t], 1.0) + r[t] for t in range(T)])
        ref = _dense_normal_solve(model, W, m, q, comps)
        got = mlpg_trajectory(model, th, q, STATIC, VELOCITY, DT, components=comps if comps is not dominant else None,
                              mean_offsets=r, solver=solver)
        np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())
    # zero offsets are the plain solve; nonzero ones move it
    plain = mlpg_trajectory(model, [0.3], q, STATIC, VELOCITY, DT, solver=solver)
    np.testing.assert_allclose(mlpg_trajectory(model, [0.3], q, STATIC, VELOCITY, DT, solver=solver,
                                               mean_offsets=np.zeros((T, D))), plain, rtol=1e-10, atol=1e-12)
    assert np.abs(got - plain).max() > 0.1
    with pytest.raises(ValueError, match="mean_offsets must be finite"):
        mlpg_trajectory(model, [0.3], q, STATIC, VELOCITY, DT, mean_offsets=r[:-1])


def _bump_model(hold, n_cycles):
    """One pose dim and its velocity; state 0 holds a bump sin(pi u) over its hold (u in (0, 1)), state 1
    rests at 0 for as long: the training take and its path, and a model whose means are the states'."""
    u = (np.arange(hold) + 0.5) / hold
    y = np.tile(np.r_[np.sin(np.pi * u), np.zeros(hold)], n_cycles)
    x = np.column_stack([y, np.r_[np.diff(y), y[0] - y[-1]] / DT])     # forward-difference velocity
    q = np.tile(np.repeat([0, 1], hold), n_cycles)
    means = np.zeros((2, 1, 2, 2))
    for j in (0, 1):
        means[j, 0, :, 1] = x[q == j].mean(axis=0)
    covs = []
    for j in (0, 1):
        g = make_covariance("diag")
        g.prepare(x)
        covs.append([g.fit(np.diag([0.1, 100.0]))])   # a loose velocity: the static means shape the curve
    A = np.array([[1 - 1 / hold, 1 / hold], [1 / hold, 1 - 1 / hold]])
    model = StyleHMM.from_params(np.array([1.0, 0.0]), A, np.ones((2, 1)), means, covs, structure="diag")
    return model, x, q


def test_a_swing_one_state_spans_rises_to_its_middle_thirds_mean():
    """The state's mean is the bump's average 2/pi = 0.64, and the ML trajectory along it stays near that:
    a flattened swing.  With the means of each third of the hold, the middle third's mean
    (3/pi) (cos(pi/3) - cos(2 pi/3)) = 3/pi = 0.955 is the peak the trajectory reaches."""
    hold = 30
    model, x, q = _bump_model(hold, 4)
    pm = PhaseMeans.from_paths(model, [q], [x], [[0.0]], phase_bins=3)
    np.testing.assert_allclose(pm.residuals([0.0])[0, :, 0] + 2 / np.pi,
                               [(3 / np.pi) * (1 - np.cos(np.pi / 3)), 3 / np.pi, (3 / np.pi) * (1 - np.cos(np.pi / 3))],
                               rtol=1e-2)
    path = q[: 4 * hold]
    plain = mlpg_trajectory(model, [0.0], path, [0], [1], DT)
    phased = mlpg_trajectory(model, [0.0], path, [0], [1], DT, mean_offsets=pm.frame_offsets(path, [0.0]))
    swing = path == 0
    assert abs(plain[swing, 0].max() - 2 / np.pi) < 0.1
    assert abs(phased[swing, 0].max() - 3 / np.pi) < 0.05
    # rise and fall: below the peak at the hold's ends
    first = np.flatnonzero(swing)[:hold]
    assert phased[first[0], 0] < 0.7 and phased[first[-1], 0] < 0.7


def test_interpolated_means_are_the_lines_between_each_parts_mean_at_its_middle_frame():
    """With interpolate, base + offsets is np.interp (per dim) through each part's mean (base + its residual)
    at the part's middle frame, flat outside the first and last; without, the steps."""
    rng = np.random.default_rng(6)
    N, B, d = 3, 3, 4
    pm = PhaseMeans(rng.normal(size=(N, B, d, 2)), np.ones((N, B)), interpolate=True)
    q = np.repeat([0, 1, 2, 0, 2], [9, 6, 7, 9, 4])
    base = rng.normal(size=(N, d))[q]
    steps = PhaseMeans(pm.coefficients, pm.counts).frame_offsets(q, [0.4])
    part = q * B + hold_bins(q, B)
    starts = np.r_[0, np.flatnonzero(np.diff(part)) + 1]
    ends = np.r_[starts[1:], q.size]
    centres = [(a + e - 1) / 2 for a, e in zip(starts, ends)]
    line = np.column_stack([np.interp(np.arange(q.size), centres, [(base + steps)[a:e, k].mean() for a, e in
                                                                      zip(starts, ends)]) for k in range(d)])
    np.testing.assert_allclose(base + pm.frame_offsets(q, [0.4], base), line, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="needs base"):
        pm.frame_offsets(q, [0.4])


def test_interpolated_means_lift_the_swing_as_high_with_a_smaller_bend():
    """The bump of the test above with the parts' means joined by lines: the peak is still near 3/pi and the
    trajectory's largest second difference smaller than with the steps."""
    hold = 30
    model, x, q = _bump_model(hold, 4)
    path = q[: 4 * hold]
    base = model.means_[path, 0, :, 1]
    curves = {}
    for interpolate in (False, True):
        pm = PhaseMeans.from_paths(model, [q], [x], [[0.0]], phase_bins=3, interpolate=interpolate)
        curves[interpolate] = mlpg_trajectory(model, [0.0], path, [0], [1], DT,
                                              mean_offsets=pm.frame_offsets(path, [0.0], base))[:, 0]
    assert abs(curves[True][path == 0].max() - 3 / np.pi) < 0.1
    bend = {k: np.abs(np.diff(c, 2)).max() for k, c in curves.items()}
    assert bend[True] < 0.5 * bend[False]        # 0.029 against 0.17


def test_phase_means_are_validated():
    model = random_model("diag", seed=2)
    pm = PhaseMeans(np.zeros((2, 3, D, 2)), np.ones((2, 3)))
    with pytest.raises(ValueError, match=r"\(N, B, D, P\+1\)"):
        PhaseMeans(np.zeros((2, D, 2)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="phase_bins"):
        PhaseMeans.from_paths(model, [states_of()], [np.zeros((T, D))], [[0.0]], phase_bins=0)
    with pytest.raises(ValueError, match="states 0..1"):
        pm.frame_offsets(states_of(), [0.0])


@pytest.mark.slow
def test_ml_trajectory_feet_lift_as_the_captures_with_phase_means(tired_happy_pair):
    """diag N = 4 on tired_001/happy_002 at theta = 0.5 (ML trajectory with the states' accelerations): with
    the states' means one ankle's height ranges over 0.25x the captures' lift (a shuffle); with the means
    per third of each hold, 0.72x (both feet)."""
    from sdtg.motion.features import PoseEncoder
    from sdtg.synthesis import StateAccelerations, expected_durations, synthesize

    enc = PoseEncoder(joints="paper19", root="heading", fps=1000 / 30, heading_smoothing=0.5).fit(tired_happy_pair)
    X = enc.transform(tired_happy_pair)
    th = np.array([[0.0], [1.0]])
    model = StyleHMM(n_states=4, n_mix=2, structure="diag", init="phase", random_state=0, tol=1e-3).fit(X, th)
    feet = [enc.joints_.index(f) for f in ("Foot_L", "Foot_R")]
    captured = min(np.ptp(enc.inverse_transform(x, **enc.initial_state(m)).world_positions()[:, feet, 1], axis=0).min()
                   for x, m in zip(X, tired_happy_pair))
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    acc = StateAccelerations.learn(model, enc, X, th)
    lift = {}
    for pm in (None, PhaseMeans.learn(model, X, th)):
        h = synthesize(model, [0.5], enc, n_cycles=4, durations=dur, cycle="mean", method="mlpg", accelerations=acc,
                       phase_means=pm).motion.world_positions()[30:, feet, 1]      # after the first second
        lift[pm is None] = np.ptp(h, axis=0).min() / captured
    assert lift[True] < 0.4
    assert lift[False] > 0.6


def test_run_contexts_are_each_runs_neighbour_states():
    from sdtg.synthesis.visit_context import UNKNOWN, run_contexts

    q = np.array([2, 2, 0, 1, 1, 1, 0, 0])
    expected = [[UNKNOWN, 2, 0]] * 2 + [[2, 0, 1]] + [[0, 1, 0]] * 3 + [[1, 0, UNKNOWN]] * 2
    np.testing.assert_array_equal(run_contexts(q), expected)
    assert run_contexts([]).shape == (0, 3)


def _two_visit_takes():
    """State 1 of a 3-state cycle 0 1 2 1 0 1 2 1 ...: its pose is +5 on the way up (0 -> 1 -> 2), -5 on
    the way down (2 -> 1 -> 0); states 0 and 2 sit at their means (0).  The blend of its two visits is 0."""
    runs = [0, 1, 2, 1] * 6
    q = np.repeat(runs, 4)
    contexts = np.repeat(np.arange(len(runs)) % 4, 4)          # 1: up, 3: down
    x = np.where(contexts == 1, 5.0, np.where(contexts == 3, -5.0, 0.0))[:, None]
    means = np.zeros((3, 1, 1, 2))
    return _FixedPaths([(x, q)], means, np.ones((3, 1))), x, q


def test_phase_means_per_visit_context_give_each_visit_its_own_mean_and_the_state_the_blend():
    model, x, q = _two_visit_takes()
    # every run (passes_only=False): the state's blend is then exactly the two visits' (the takes' cut ends too)
    plain = PhaseMeans.learn(model, [x], [[0.0]], phase_bins=1, passes_only=False)
    ctx = PhaseMeans.learn(model, [x], [[0.0]], phase_bins=1, context=True, passes_only=False)
    np.testing.assert_allclose(plain.residuals([0.0])[1, 0], [0.0], atol=1e-12)      # the blend of +5 and -5
    up, down = np.repeat([0, 1, 2], 4), np.repeat([2, 1, 0], 4)
    np.testing.assert_allclose(plain.frame_offsets(up, [0.0])[4:8, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(ctx.frame_offsets(up, [0.0])[4:8, 0], 5.0, atol=1e-12)
    np.testing.assert_allclose(ctx.frame_offsets(down, [0.0])[4:8, 0], -5.0, atol=1e-12)
    np.testing.assert_allclose(ctx.frame_offsets(down, np.full((12, 1), 0.3)), ctx.frame_offsets(down, [0.3]))
    # a first run knows only its successor: (?, 1, 2) pools the up visits alone
    np.testing.assert_allclose(ctx.frame_offsets(np.repeat([1, 2], 4), [0.0])[:4, 0], 5.0, atol=1e-12)
    # 0 -> 1 -> 0 was never seen, but (0, 1, ?) was, on the way up only; 2 -> 1 -> 2 likewise on the way down
    np.testing.assert_allclose(ctx.frame_offsets(np.repeat([0, 1, 0], 4), [0.0])[4:8, 0], 5.0, atol=1e-12)
    np.testing.assert_allclose(ctx.frame_offsets(np.repeat([2, 1, 2], 4), [0.0])[4:8, 0], -5.0, atol=1e-12)
    # a run with no neighbour has no context: its state's blend; states 0 and 2 give their own mean (0) either way
    np.testing.assert_allclose(ctx.frame_offsets(np.repeat([1], 4), [0.0])[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(ctx.frame_offsets(up, [0.0])[[0, 1, 2, 3, 8, 9, 10, 11], 0], 0.0, atol=1e-12)


def test_a_context_seen_in_fewer_than_min_frames_falls_back_on_its_state():
    model, x, q = _two_visit_takes()
    # the 'up' visits of state 1 each last 4 frames, 24 in all at 6 cycles: with min_frames above that, none is used
    assert PhaseMeans.learn(model, [x], [[0.0]], phase_bins=1, context=True, min_frames=25, passes_only=False) \
        .frame_offsets(np.repeat([0, 1, 2], 4), [0.0])[5, 0] == pytest.approx(0.0, abs=1e-12)
    assert PhaseMeans.learn(model, [x], [[0.0]], phase_bins=1, context=True, min_frames=24, passes_only=False) \
        .frame_offsets(np.repeat([0, 1, 2], 4), [0.0])[5, 0] == pytest.approx(5.0)
