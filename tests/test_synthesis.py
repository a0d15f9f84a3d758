"""Synthesis and style estimation, checked against the procedural walker's ground truth."""
from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from sdtg.model import StyleHMM, load_model
from sdtg.motion import read_bvh, write_bvh
from sdtg.motion.features import PoseEncoder
from sdtg.motion.styles import hand_height, measure_styles
from sdtg.motion.walker import generate_walk
from sdtg.synthesis import (ExtrapolationWarning, best_path, expected_durations, key_poses,
                            sample_motion, synthesize)

FPS = 1000 / 30  # the paper's 33.3 fps


@pytest.fixture(scope="module")
def walker_fit(arm_raise_walks):
    """A paper-sized model (N=4, M=2, DTG, 15 EM iterations) on two walker walks with arm_raise 0 and 1."""
    walks, enc, X = arm_raise_walks
    model = StyleHMM(n_states=4, n_mix=2, structure="dtg", n_iter=15, random_state=0).fit(X, [0.0, 1.0])
    return model, enc, walks


# -- step 1: the path --------------------------------------------------------
def brute_force_path(A, start, end):
    """Most probable simple path start -> end by enumerating every ordering of states."""
    N = len(A)
    best, best_p = None, -1.0
    others = [s for s in range(N) if s not in (start, end)]
    for r in range(len(others) + 1):
        for mid in itertools.permutations(others, r):
            path = [start, *mid, end]
            p = np.prod([A[a, b] for a, b in zip(path[:-1], path[1:])])
            if p > best_p:
                best, best_p = path, p
    return best, best_p


def test_best_path_matches_brute_force_on_random_chains():
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = rng.random((5, 5)) * (rng.random((5, 5)) < 0.6)
        A += np.eye(5) * 0.5
        A /= A.sum(axis=1, keepdims=True)
        start, end = rng.choice(5, size=2, replace=False)
        expected, p = brute_force_path(A, start, end)
        if p == 0:
            with pytest.raises(ValueError, match="unreachable"):
                best_path(A, start, end)
            continue
        got = best_path(A, start, end)
        p_got = np.prod([A[a, b] for a, b in zip(got[:-1], got[1:])])
        assert got[0] == start and got[-1] == end
        assert p_got == pytest.approx(p, rel=1e-12)


def test_best_cycle_of_a_left_to_right_loop():
    # 0 -> 1 -> 2 -> 0 is the only cycle; a weak shortcut 0 -> 2 has probability .05 * .6 < .45 * .5 * .6.
    A = np.array([[0.5, 0.45, 0.05],
                  [0.0, 0.5, 0.5],
                  [0.4, 0.0, 0.6]])
    assert best_path(A, 0) == [0, 1, 2]


def test_unreachable_end_state_is_an_error():
    A = np.array([[0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="end state 2 is unreachable"):
        best_path(A, 0, 2)


def test_expected_durations_closed_form():
    A = np.array([[0.9, 0.1], [0.25, 0.75]])
    np.testing.assert_allclose(expected_durations(A), [10.0, 4.0])


# -- step 2: the poses ---------------------------------------------------------
def test_end_styles_reproduce_training_style_measures(walker_fit):
    model, enc, walks = walker_fit
    for theta, walk in zip([0.0, 1.0], walks):
        truth = measure_styles(walk)
        got = measure_styles(synthesize(model, [theta], enc, n_cycles=3).motion)
        # Hand height is the styled quantity: within 3 cm; speed within 3 %.
        assert got["hand_height_right"] == pytest.approx(truth["hand_height_right"], abs=0.03)
        assert got["speed"] == pytest.approx(truth["speed"], rel=0.03)


def test_right_hand_height_interpolates_between_training_styles(walker_fit):
    model, enc, walks = walker_fit
    thetas = [0.0, 0.25, 0.5, 0.75, 1.0]
    got = [hand_height(synthesize(model, [t], enc).motion, "right") for t in thetas]
    assert np.all(np.diff(got) > 0), got
    # Ground truth: the walker at the same knob (its arm raise is linear in the knob).
    truth = [hand_height(generate_walk({"arm_raise": t}, n_frames=120, fps=FPS), "right") for t in thetas]
    np.testing.assert_allclose(got, truth, atol=0.04)


def test_synthesised_motion_is_continuous_and_cyclic(walker_fit):
    model, enc, walks = walker_fit
    res = synthesize(model, [0.5], enc, n_cycles=2, cyclic=True)

    def peak_joint_speed(motion):  # m/s, the fastest joint between two frames (root-relative)
        P = motion.world_positions()
        P = P - P[:, :1]
        return (np.linalg.norm(np.diff(P, axis=0), axis=2) / 100.0 / motion.frame_time).max()

    # no joint moves faster than the fastest joint of the walks it was learned from, with a margin
    # for the Hermite overshoot between key poses
    train = max(peak_joint_speed(m) for m in enc.inverse_transform(enc.transform(walks)))
    assert peak_joint_speed(res.motion) < 1.5 * train
    # Cyclic: every cycle is sampled at the same phases, so the second cycle repeats the
    # first frame for frame, and looping the motion continues it without a seam.
    n = len(res.poses) // 2
    assert len(res.poses) == 2 * n
    np.testing.assert_allclose(res.poses[n:], res.poses[:n], atol=1e-9)
    assert len(res.state_path) == 2 * (len(res.state_path) // 2) + 1
    assert res.state_path[0] == res.state_path[-1]


def test_velocity_dims_are_the_derivative_of_the_static_dims(walker_fit):
    model, enc, _ = walker_fit
    res = synthesize(model, [0.3], enc)
    static, velocity = enc.velocity_pairs()
    fd = np.gradient(res.poses[:, static], res.frame_time, axis=0)
    # Central differences of a cubic agree with its derivative to O(dt^2).
    err = np.abs(fd[2:-2] - res.poses[2:-2, velocity])
    scale = np.abs(res.poses[:, velocity]).max(axis=0) + 1e-9
    assert np.median(err / scale) < 0.02


def test_mixture_modes_and_bvh_export(walker_fit, tmp_path):
    model, enc, _ = walker_fit
    dom = key_poses(model, [0.5], "dominant")
    wtd = key_poses(model, [0.5], "weighted")
    np.testing.assert_allclose(wtd, np.einsum("nm,nmd->nd", model.weights_, model.means_ @ [0.5, 1.0]))
    heaviest = np.argmax(model.weights_, axis=1)
    np.testing.assert_allclose(dom, (model.means_ @ [0.5, 1.0])[np.arange(model.n_states), heaviest])
    res = synthesize(model, [0.5], enc, mode="weighted")
    path = tmp_path / "synth.bvh"
    write_bvh(res.motion, path)
    np.testing.assert_allclose(read_bvh(path).world_positions(), res.motion.world_positions(), atol=1e-6)


def run_lengths(path, state):
    """Lengths of the maximal runs of ``state`` in ``path``."""
    inside = np.r_[0, (np.asarray(path) == state).astype(int), 0]
    edges = np.flatnonzero(np.diff(inside))
    return edges[1::2] - edges[::2]


def test_training_durations_option(walker_fit):
    model, enc, walks = walker_fit
    X = enc.transform(walks)
    res = synthesize(model, [0.0], enc, durations="training", training=(X, [0.0, 1.0]))
    paths = [model.predict(x, [s]) for x, s in zip(X, [0.0, 1.0])]
    for state, held in zip(res.state_path, res.durations):
        runs = np.concatenate([run_lengths(p, state) for p in paths])
        assert held == pytest.approx(runs.mean())


def test_bad_style_values(walker_fit):
    model, enc, _ = walker_fit
    with pytest.raises(ValueError, match="style must have 1 value"):
        synthesize(model, [0.5, 0.5], enc)
    with pytest.raises(ValueError, match="finite"):
        synthesize(model, [np.nan], enc)
    with pytest.warns(ExtrapolationWarning, match="outside the training range"):
        synthesize(model, [1.5], enc)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExtrapolationWarning)
        synthesize(model, [1.0], enc)  # the edge of the range is not an extrapolation


def test_stochastic_synthesis(walker_fit):
    model, enc, _ = walker_fit
    res = sample_motion(model, [0.5], enc, n_frames=3000, random_state=0)
    again = sample_motion(model, [0.5], enc, n_frames=3000, random_state=0)
    assert res.poses.shape == (3000, enc.n_features_out_) and res.motion.n_frames == 3000
    np.testing.assert_array_equal(res.poses, again.poses)
    # the frames drawn in each state average to the state's mixture mean at theta (law of large
    # numbers: within 5 standard errors of the mixture's spread in every dimension)
    means = np.einsum("nm,nmd->nd", model.weights_, model.means_ @ [0.5, 1.0])
    for j in np.unique(res.state_path):
        frames = res.poses[res.state_path == j]
        se = frames.std(axis=0) / np.sqrt(len(frames)) + 1e-12
        assert np.all(np.abs(frames.mean(axis=0) - means[j]) < 5 * se + 1e-9), j


def test_pca_key_poses_lie_in_the_principal_subspace():
    walks = [generate_walk({"arm_raise": a}, n_frames=120, fps=FPS, seed=s) for a, s in [(0.0, 0), (1.0, 1)]]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    model = StyleHMM(n_states=3, n_mix=1, structure="pca", structure_options={"n_components": 5},
                     n_iter=5, random_state=0).fit(enc.transform(walks), [0.0, 1.0])
    keys = key_poses(model, [0.5])
    learner = model.learner_
    np.testing.assert_allclose(learner.project(keys), keys, atol=1e-8)
    # ... and differ from the unprojected means (the detail PCA throws away).
    raw = (model.means_ @ [0.5, 1.0])[np.arange(3), np.argmax(model.weights_, axis=1)]
    assert np.abs(raw - keys).max() > 1e-3
    res = synthesize(model, [0.5], enc)
    assert np.isfinite(res.motion.world_positions()).all()


# -- style estimation -------------------------------------------------------------
@pytest.mark.parametrize("knob", [0.0, 0.3, 0.7, 1.0])
def test_estimate_style_recovers_the_walker_knob(walker_fit, knob):
    model, enc, _ = walker_fit
    X = enc.transform(generate_walk({"arm_raise": knob}, n_frames=120, fps=FPS, seed=11, noise=0.3))
    theta, ll = model.estimate_style(X)
    assert theta[0] == pytest.approx(knob, abs=0.05)
    # The returned log-likelihood is the model's score at that theta, and no grid value beats it.
    assert ll == pytest.approx(model.score(X, theta), rel=1e-10)
    assert ll >= max(model.score(X, [t]) for t in np.linspace(-0.25, 1.25, 13)) - 1e-6 * abs(ll)


def test_estimate_style_is_bounded_and_warns_at_the_bound():
    """Trained on arm_raise 0 and 0.25 labelled theta 0 and 1, a walk with arm_raise 1 (theta 4
    on that scale) is answered on the box edge theta = 2 (one span beyond the range) with a
    warning, not with a runaway value; a wider box lets it go further."""
    from sdtg.model.style_estimation import StyleEstimationWarning, style_box

    walks = [generate_walk({"arm_raise": a}, n_frames=n, fps=FPS, seed=s, noise=0.3)
             for a, n, s in [(0.0, 150, 0), (0.25, 140, 1)]]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    model = StyleHMM(4, 1, "diag", n_iter=10, random_state=0).fit(enc.transform(walks), [0.0, 1.0])
    assert [a.tolist() for a in style_box(model, 1.0)] == [[-1.0], [2.0]]
    X = enc.transform(generate_walk({"arm_raise": 1.0}, n_frames=120, fps=FPS, seed=5, noise=0.3))
    with pytest.warns(StyleEstimationWarning, match="search bound"):
        theta, ll = model.estimate_style(X)
    assert theta[0] == pytest.approx(2.0, abs=1e-9)
    assert ll == pytest.approx(model.score(X, theta), rel=1e-10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StyleEstimationWarning)
        theta_wide, _ = model.estimate_style(X, bound=6.0)
    assert 2.5 < theta_wide[0] < 7.0
    for bad in ({"n_iter": -1}, {"bound": -1.0}, {"bound": np.nan}, {"tol": np.inf}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            model.estimate_style(X, **bad)


def test_estimate_style_warns_when_the_likelihood_is_flat_in_theta(walker_fit):
    """With every style slope W = 0 the likelihood does not depend on theta: a warning says so."""
    from sdtg.model.style_estimation import StyleEstimationWarning

    model, enc, walks = walker_fit
    flat = StyleHMM.from_params(model.startprob_, model.transmat_, model.weights_,
                                np.concatenate([0 * model.means_[..., :1], model.means_[..., 1:]], axis=-1),
                                model.covariances_, structure="dtg")
    flat.style_min_, flat.style_max_ = model.style_min_, model.style_max_
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", StyleEstimationWarning)
        flat.estimate_style(enc.transform(walks[0]))
    assert any("flat" in str(w.message) for w in caught)


def test_global_root_synthesis_advances_at_the_training_speed():
    """Paper-literal global root: the synthesised hips integrate the velocity means, so the walk
    advances at the walker's known speed instead of shuttling around the mean position."""
    from sdtg.motion import walker
    from sdtg.motion.styles import walking_speed

    walks = [generate_walk({"arm_raise": a}, n_frames=n, fps=FPS, seed=s, noise=0.3)
             for a, n, s in [(0.0, 180, 0), (1.0, 160, 1)]]
    enc = PoseEncoder(joints="paper19", root="global").fit(walks)
    model = StyleHMM(n_states=4, n_mix=2, structure="diag", n_iter=10, random_state=0).fit(
        enc.transform(walks), [0.0, 1.0])
    truth = walker.WalkStyle().speed        # m/s, the same for both training walks
    for theta in (0.0, 0.5, 1.0):
        motion = synthesize(model, [theta], enc, n_cycles=3).motion
        assert walking_speed(motion) == pytest.approx(truth, rel=0.15)
        hips = motion.world_positions()[:, 0, 2]
        assert np.all(np.diff(hips) > 0)    # forward every frame: no shuttling


# -- learning style across takes ----------------------------------------------------
def _variance_split_data():
    """Two takes with the same mean and very different spread: an untied mixture gives each
    take its own component (the style slope of both is then unidentified)."""
    rng = np.random.default_rng(0)
    return [rng.normal(size=(300, 4)), 10 * rng.normal(size=(300, 4)) + [1.0, 0, 0, 0]]


@pytest.mark.parametrize("init", ["kmeans", "phase"])
def test_untied_components_specialise_on_takes_and_tying_prevents_it(init, tmp_path):
    takes = _variance_split_data()
    untied = StyleHMM(1, 2, "diag", random_state=0, init=init).fit(takes, [0.0, 1.0])
    assert untied.unidentified_components_ == 2
    np.testing.assert_allclose(np.sort(untied.component_style_shares_[0, :, 0]), [0.0, 1.0], atol=0.03)
    tied = StyleHMM(1, 2, "diag", random_state=0, init=init, covariance_tying="state").fit(takes, [0.0, 1.0])
    assert tied.unidentified_components_ == 0
    assert tied.covariances_[0][0] is tied.covariances_[0][1]
    np.testing.assert_allclose(tied.component_style_shares_[0, :, 0], 0.5, atol=0.05)
    # the slope is identified again: the mean difference of the takes (1 on dim 0)
    slope = np.einsum("m,md->d", tied.weights_[0], tied.means_[0, :, :, 0])
    np.testing.assert_allclose(slope, [1.0, 0, 0, 0], atol=1.0)   # sampling noise of the wide take
    assert slope[0] > 0.3
    tied.save(tmp_path / "tied")
    back = load_model(tmp_path / "tied")
    assert back.covariance_tying == "state" and back.init == init
    assert back.score(takes[1], [1.0]) == pytest.approx(tied.score(takes[1], [1.0]), rel=1e-12)


def test_phase_initialisation_aligns_states_across_takes():
    """Two walker walks of different arm style and length: after the phase initialisation every
    state holds frames of both takes in about their share of the data (each take spans whole gait
    cycles), where states by k-means on frames could take one walk each."""
    walks = [generate_walk({"arm_raise": a}, n_frames=n, fps=FPS, seed=s, noise=0.3)
             for a, n, s in [(0.0, 180, 0), (1.0, 120, 1)]]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    model = StyleHMM(4, 2, "diag", n_iter=0, init="phase", random_state=0).fit(enc.transform(walks), [0.0, 1.0])
    state_share = model.component_style_shares_.mean(axis=1)[:, 0]      # share of take 0 per state
    np.testing.assert_allclose(state_share, 180 / 300, atol=0.15)
    assert model.unidentified_components_ == 0


def test_mlpg_method_follows_the_state_sequence_and_uses_the_velocities(walker_fit):
    """synthesize(method="mlpg"): one frame per held frame of the path, the velocity dims are the
    finite differences of the static dims (the constraint the ML solve imposes), and the walk
    keeps the training speed (walker ground truth)."""
    from sdtg.synthesis import state_sequence
    from sdtg.motion import walker
    from sdtg.motion.styles import walking_speed

    model, enc, _ = walker_fit
    res = synthesize(model, [0.5], enc, n_cycles=3, method="mlpg")
    assert len(res.poses) == len(state_sequence(res.state_path, res.durations))
    s, v = enc.velocity_pairs()
    height = s[0], v[0]                          # root height <-> vertical velocity: exact pair
    np.testing.assert_allclose(np.diff(res.poses[:, height[0]]) / res.frame_time,
                               res.poses[:-1, height[1]], rtol=1e-6, atol=1e-6)
    assert walking_speed(res.motion) == pytest.approx(walker.WalkStyle().speed, rel=0.15)
    with pytest.raises(ValueError, match="method must be one of"):
        synthesize(model, [0.5], enc, method="spline")
    with pytest.raises(ValueError, match="'dominant' or 'em'"):
        synthesize(model, [0.5], enc, method="mlpg", mode="weighted")


def test_bounded_and_validated_synthesis_requests(walker_fit):
    """Sizes are checked before anything is allocated, and every bad argument is named."""
    model, enc, _ = walker_fit
    for kwargs, match in (({"durations": np.array([1e9, 2, 3, 4])}, "max_frames=100000"),
                          ({"n_cycles": 10**7}, "max_frames=100000"),
                          ({"durations": np.array([np.nan, 2, 3, 4])}, "positive finite"),
                          ({"durations": np.array([-1.0, 2, 3, 4])}, "positive finite"),
                          ({"n_cycles": 2.5}, "n_cycles"),
                          ({"frame_time": -0.03}, "frame_time"),
                          ({"max_frames": 0}, "max_frames")):
        with pytest.raises(ValueError, match=match):
            synthesize(model, [0.5], enc, **kwargs)
    res = synthesize(model, [0.5], enc, n_cycles=1, max_frames=10_000)
    with pytest.raises(ValueError, match="max_frames"):
        synthesize(model, [0.5], enc, n_cycles=1, max_frames=len(res.poses) // 2)
    other = PoseEncoder(joints="paper19", root="global").fit(res.motion)      # 120 features, model has 119
    with pytest.raises(ValueError, match="encoder produces 120 features but the model has 119"):
        synthesize(model, [0.5], other)
    with pytest.raises(ValueError, match="beyond 1e"):
        model.score(enc.transform(res.motion) * 1e160, [0.5])
    with pytest.raises(ValueError, match="style .* beyond 1e"):
        model.score(enc.transform(res.motion), [1e200])


def test_mean_cycle_follows_the_ring_where_the_most_probable_cycle_shuffles():
    """A 4-state gait ring (a_i,i+1 = 0.2, a_ii = 0.75) where state 1 may step back to 0 (0.05):
    the most probable cycle from 0 is the shuffle 0 -> 1 -> 0 (0.2 * 0.05 = 0.01 > 0.2^4), the
    best mean per transition is the ring (log 0.2 > log(0.01) / 2)."""
    from sdtg.synthesis import best_path

    A = np.zeros((4, 4))
    for i in range(4):
        A[i, i], A[i, (i + 1) % 4] = 0.75, 0.2
    A[0, 0] = 0.8
    A[1, 0], A[1, 1] = 0.05, 0.75
    A[2, 2] += 0.05
    A[3, 3] += 0.05
    A[0, 0] -= 0.05
    A[0, 2] = 0.05                  # a chord: 0 -> 2 -> 3 -> 0 has mean (log .05 + 2 log .2) / 3 < log .2
    np.testing.assert_allclose(A.sum(axis=1), 1.0)
    assert best_path(A, 0) == [0, 1]
    assert best_path(A, 0, cycle="mean") == [0, 1, 2, 3]
    assert best_path(A, 2, cycle="mean") == [2, 3, 0, 1]
    # without the step back the most probable cycle takes the chord (.05 * .2 * .2 > .2^4), the
    # best mean still the ring
    B = A.copy()
    B[1, 1], B[1, 0] = 0.8, 0.0
    assert best_path(B, 0) == [0, 2, 3]
    assert best_path(B, 0, cycle="mean") == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="cycle must be one of"):
        best_path(A, 0, cycle="longest")


def test_mean_cycle_matches_brute_force_over_simple_cycles():
    """Random chains: the chosen cycle is simple, its mean log-probability per transition equals
    the best over every simple cycle of the chain, enumerated, and it begins at the start state
    whenever that lies on it."""
    import itertools

    from sdtg.synthesis import best_path

    rng = np.random.default_rng(3)
    for trial in range(20):
        N = 5
        A = rng.dirichlet(np.ones(N) * 0.5, size=N)
        start = int(rng.integers(N))
        A[rng.random((N, N)) < 0.3] = 0.0          # sparse chains too
        A[np.arange(N), np.arange(N)] += 0.1
        A /= A.sum(axis=1, keepdims=True)
        got = best_path(A, start, cycle="mean")
        assert len(set(got)) == len(got) >= 2
        assert got[0] == start or start not in got

        def mean(c):
            with np.errstate(divide="ignore"):
                return np.mean([np.log(A[a, b]) for a, b in zip(c, c[1:] + c[:1])])

        best = max(mean(list(c)) for r in range(2, N + 1) for c in itertools.permutations(range(N), r))
        assert mean(got) == pytest.approx(best, rel=1e-12)
