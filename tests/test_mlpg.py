"""Maximum-likelihood parameter generation, checked against a dense direct solve of the same
objective, closed forms, and the optimality conditions of the likelihood it maximises."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.model import StyleHMM
from sdtg.motion.features import _forward_difference
from sdtg.structure import StructuredGaussian, make_covariance
from sdtg.synthesis import (difference_velocities, encoder_exp_maps, marginal_precision, mlpg_trajectory,
                            sample_durations, state_sequence, structured_precision, trajectory_log_likelihood)

STRUCTURES = ("full", "diag", "tree", "dtg", "pca")
D = 8
STATIC = np.array([0, 1, 2])      # dims 3, 4, 5 are their velocities; 6, 7 are unpaired
VELOCITY = np.array([3, 4, 5])
FREE = np.array([0, 1, 2, 6, 7])
DT = 0.03
T = 20


def random_gaussian(structure, rng, dim=D):
    """A fitted structured Gaussian of ``structure`` on a random correlated scatter."""
    A = rng.normal(size=(dim, dim))
    X = rng.multivariate_normal(np.zeros(dim), A @ A.T / dim + 0.2 * np.eye(dim), size=200)
    learner = make_covariance(structure, **({"n_components": 4} if structure == "pca" else {}))
    learner.prepare(X)
    return learner.fit(X.T @ X / len(X))


def random_model(structure, seed=0, N=3, M=2, covs=None):
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(N, M, D, 2))
    weights = rng.dirichlet(np.ones(M) * 3, size=N)
    if covs is None:
        covs = [[random_gaussian(structure, rng) for _ in range(M)] for _ in range(N)]
    A = np.full((N, N), 1.0 / N)
    return StyleHMM.from_params(np.full(N, 1.0 / N), A, weights, means, covs, structure=structure)


def states_of(N=3, seed=1):
    rng = np.random.default_rng(seed)
    return np.repeat(rng.permutation(np.arange(N).repeat(3))[:7], 3)[:T]


def dense_W():
    """y = W x by the encoder's own forward difference, column by column (x: T x |FREE|)."""
    n = T * len(FREE)
    W = np.zeros((T * D, n))
    for k in range(n):
        x = np.zeros(n)
        x[k] = 1.0
        x = x.reshape(T, len(FREE))
        Y = np.zeros((T, D))
        Y[:, FREE] = x
        Y[:, VELOCITY] = _forward_difference(Y[:, STATIC], DT)
        W[:, k] = Y.ravel()
    return W


def dense_solve(model, theta, q, comps, marginal=(), anchor=None):
    """argmax of sum_t log N(y_t; mu, Sigma) with dense precisions, by the normal equations; ``theta`` (P,),
    or (T, P) for a style per frame (frame t's mean Z [theta_t; 1])."""
    W = dense_W()
    theta = np.asarray(theta, dtype=float)
    if theta.ndim == 2:
        m = np.concatenate([model.means_[q[t], comps[t]] @ np.append(theta[t], 1.0) for t in range(T)])
        return _dense_normal_solve(model, W, m, q, comps, marginal, anchor)
    mu = model.means_ @ np.append(theta, 1.0)
    m = np.concatenate([mu[q[t], comps[t]] for t in range(T)])
    return _dense_normal_solve(model, W, m, q, comps, marginal, anchor)


def _dense_normal_solve(model, W, m, q, comps, marginal=(), anchor=None):
    """The normal equations (W' P W) x = W' P m for the stacked means ``m`` (T D,), dense."""
    P = np.zeros((T * D, T * D))
    for t in range(T):
        K = model.covariances_[q[t]][comps[t]].precision_
        if len(marginal):   # precision of the marginal over the other dims, by dense inversion
            keep = np.setdiff1d(np.arange(D), marginal)
            Km = np.zeros((D, D))
            Km[np.ix_(keep, keep)] = np.linalg.inv(np.linalg.inv(K)[np.ix_(keep, keep)])
            K = Km
        P[t * D:(t + 1) * D, t * D:(t + 1) * D] = K
    A, b = W.T @ P @ W, W.T @ P @ m
    if anchor is None:
        x = np.linalg.solve(A, b)
    else:   # frame 0's marginalised dims fixed: eliminate them
        fixed = np.array([list(FREE).index(d) for d in marginal])
        keep = np.setdiff1d(np.arange(len(b)), fixed)
        x = np.zeros(len(b))
        x[fixed] = anchor
        x[keep] = np.linalg.solve(A[np.ix_(keep, keep)], b[keep] - A[np.ix_(keep, fixed)] @ anchor)
    return (W @ x).reshape(T, D)


def mlpg(model, theta, q, **kw):
    return mlpg_trajectory(model, theta, q, STATIC, VELOCITY, DT, **kw)


@pytest.mark.parametrize("structure", STRUCTURES)
def test_sparse_precision_equals_dense_precision(structure):
    g = random_gaussian(structure, np.random.default_rng(3), dim=12)
    K = structured_precision(g).toarray()
    np.testing.assert_allclose(K, g.precision_, rtol=1e-10, atol=1e-10 * np.abs(g.precision_).max())
    if structure in ("diag", "tree", "dtg"):   # the graph's sparsity, not a dense inverse
        assert structured_precision(g).nnz < 12 * 12


@pytest.mark.parametrize("structure", STRUCTURES)
@pytest.mark.parametrize("solver", ["banded", "sparse"])
def test_matches_dense_direct_solve(structure, solver):
    model = random_model(structure)
    q = states_of()
    theta = np.array([0.3])
    dominant = np.argmax(model.weights_, axis=1)[q]
    ref = dense_solve(model, theta, q, dominant)
    Y = mlpg(model, theta, q, solver=solver)
    np.testing.assert_allclose(Y, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())
    # an explicit component sequence
    comps = np.random.default_rng(5).integers(0, 2, size=T)
    np.testing.assert_allclose(mlpg(model, theta, q, components=comps, solver=solver),
                               dense_solve(model, theta, q, comps), rtol=1e-8, atol=1e-8 * np.abs(ref).max())


@pytest.mark.parametrize("structure", ["diag", "dtg"])
@pytest.mark.parametrize("solver", ["banded", "sparse"])
def test_a_style_per_frame_matches_the_dense_solve_with_per_frame_means(structure, solver):
    """theta changing along the frames (a ramp of two dimensions): each frame's mean is Z [theta_t; 1],
    taken as it is; the solve is the dense normal equations' with those means stacked, with the
    dominant components, given ones, and a free_static anchor."""
    model = random_model(structure, seed=4)
    model.means_ = np.concatenate([model.means_, np.random.default_rng(8).normal(size=model.means_[..., :1].shape)],
                                  axis=-1)                                     # P = 2
    q = states_of()
    theta = np.column_stack([np.linspace(-0.5, 1.5, T), np.linspace(1.0, 0.0, T)])    # (T, 2)
    dominant = np.argmax(model.weights_, axis=1)[q]
    ref = dense_solve(model, theta, q, dominant)
    np.testing.assert_allclose(mlpg(model, theta, q, solver=solver), ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())
    comps = np.random.default_rng(5).integers(0, 2, size=T)
    np.testing.assert_allclose(mlpg(model, theta, q, components=comps, solver=solver),
                               dense_solve(model, theta, q, comps), rtol=1e-8, atol=1e-8 * np.abs(ref).max())
    anchor = np.array([1.5, -0.5])
    np.testing.assert_allclose(mlpg(model, theta, q, free_static=[0, 2], anchor=anchor, solver=solver),
                               dense_solve(model, theta, q, dominant, marginal=np.array([0, 2]), anchor=anchor),
                               rtol=1e-8, atol=1e-8 * np.abs(ref).max())
    # the per-frame means differ from any one style's: a constant theta at the ramp's middle is another walk
    assert np.abs(mlpg(model, theta.mean(axis=0), q, solver=solver) - ref).max() > 1e-3 * np.abs(ref).max()
    with pytest.raises(ValueError, match=r"one style per frame"):
        mlpg(model, theta[:-1], q)


def test_a_constant_style_per_frame_is_the_one_style_solve_through_em_and_exp_maps():
    """The per-frame branches (EM's densities, the relinearised assembly of exp-map joints) at a style
    that does not change give the one-style solve."""
    model = random_model("dtg", seed=9)
    q = states_of()
    each = np.full((T, 1), 0.3)
    for kw in ({"mixture": "em"}, {"exp_maps": [[0, 1, 2]]}, {"exp_maps": [[0, 1, 2]], "solver": "sparse"}):
        one = mlpg(model, [0.3], q, **kw)
        np.testing.assert_allclose(mlpg(model, each, q, **kw), one, rtol=1e-9, atol=1e-9 * np.abs(one).max())


@pytest.mark.parametrize("structure", ["full", "dtg"])
def test_free_static_matches_dense_marginal_solve(structure):
    model = random_model(structure, seed=2)
    q = states_of()
    theta = np.array([0.7])
    dominant = np.argmax(model.weights_, axis=1)[q]
    anchor = np.array([1.5, -0.5])
    ref = dense_solve(model, theta, q, dominant, marginal=np.array([0, 2]), anchor=anchor)
    for solver in ("banded", "sparse"):
        Y = mlpg(model, theta, q, free_static=[0, 2], anchor=anchor, solver=solver)
        np.testing.assert_allclose(Y, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())
    np.testing.assert_allclose(Y[0, [0, 2]], anchor, rtol=1e-12)


def test_marginal_precision_is_inverse_of_marginal_covariance():
    g = random_gaussian("dtg", np.random.default_rng(7), dim=10)
    K, logdet_dd = marginal_precision(structured_precision(g), [2, 5])
    keep = np.setdiff1d(np.arange(10), [2, 5])
    S = np.linalg.inv(g.precision_)
    np.testing.assert_allclose(K.toarray()[np.ix_(keep, keep)], np.linalg.inv(S[np.ix_(keep, keep)]), rtol=1e-9,
                               atol=1e-9 * np.abs(g.precision_).max())
    assert np.all(K.toarray()[[2, 5]] == 0) and np.all(K.toarray()[:, [2, 5]] == 0)
    # log det Sigma_oo = log det Sigma + log det K_dd
    assert np.isclose(g.logdet_ + logdet_dd, np.linalg.slogdet(S[np.ix_(keep, keep)])[1], rtol=1e-10)


def test_free_static_integrates_its_velocity_closed_form():
    """Diagonal covariance, dim 0 free: its differences are the velocity means (the last two
    frames share one difference: their precision-weighted mean)."""
    rng = np.random.default_rng(4)
    var = rng.uniform(0.5, 2.0, size=(3, 1, D))
    model = StyleHMM.from_params(
        np.full(3, 1 / 3), np.full((3, 3), 1 / 3), np.ones((3, 1)), rng.normal(size=(3, 1, D, 2)), var,
        structure="diag")
    q = states_of()
    theta = np.array([0.2])
    Y = mlpg(model, theta, q, free_static=[0], anchor=[2.0])
    mu_v = (model.means_ @ [0.2, 1.0])[q, 0, 3]
    k_v = 1.0 / var[q, 0, 3]
    d = np.diff(Y[:, 0])
    np.testing.assert_allclose(d[:-1], DT * mu_v[:-2], rtol=1e-10)
    last = (k_v[-2] * mu_v[-2] + k_v[-1] * mu_v[-1]) / (k_v[-2] + k_v[-1])
    assert np.isclose(d[-1], DT * last, rtol=1e-10)
    assert Y[0, 0] == pytest.approx(2.0)


def test_isotropic_without_velocity_weight_holds_the_means():
    """Variance 1 on every non-velocity dim, ~infinite on the velocities: the means per frame."""
    N = 3
    var = np.ones((N, 1, D))
    var[:, :, VELOCITY] = 1e12
    rng = np.random.default_rng(8)
    model = StyleHMM.from_params(np.full(N, 1 / N), np.full((N, N), 1 / N), np.ones((N, 1)),
                                 rng.normal(size=(N, 1, D, 2)), var, structure="diag")
    q = states_of()
    Y = mlpg(model, [0.4], q)
    mu = (model.means_ @ [0.4, 1.0])[q, 0]
    np.testing.assert_allclose(Y[:, FREE], mu[:, FREE], atol=1e-8)
    np.testing.assert_allclose(Y[:, VELOCITY], _forward_difference(mu[:, STATIC], DT), atol=1e-6)


def _directional_derivatives(model, theta, q, Y, n_dirs=6, h=1e-4):
    """Central differences of the model's log-likelihood along random directions of the free
    variables (velocity dims following as the encoder's differences): all ~0 iff the gradient is."""
    rng = np.random.default_rng(99)
    x0 = Y[:, FREE].copy()

    def f(x):
        Z = np.zeros((T, D))
        Z[:, FREE] = x
        Z[:, VELOCITY] = _forward_difference(x[:, :3], DT)
        return trajectory_log_likelihood(model, theta, q, Z)

    out = []
    for _ in range(n_dirs):
        e = rng.normal(size=x0.shape)
        e *= h / np.linalg.norm(e)
        out.append((f(x0 + e) - f(x0 - e)) / (2 * h))
    return np.array(out)


@pytest.mark.parametrize("structure", ["dtg", "pca"])
def test_gradient_of_likelihood_is_zero_at_the_solution(structure):
    rng = np.random.default_rng(11)
    model = random_model(structure, M=1, seed=11)
    q = states_of()
    Y = mlpg(model, [0.5], q)
    g = _directional_derivatives(model, [0.5], q, Y)
    g_off = _directional_derivatives(model, [0.5], q, Y + 0.05 * rng.normal(size=Y.shape))
    assert np.abs(g).max() < 1e-6 * np.abs(g_off).max()


def test_em_reaches_a_stationary_point_of_the_mixture_likelihood():
    model = random_model("dtg", seed=12)
    # Overlapping components (means 0.5 apart, equal weights): the posteriors are soft.
    model.means_[:, 1] = model.means_[:, 0] + 0.5 * np.random.default_rng(13).normal(size=model.means_[:, 0].shape)
    model.weights_[:] = 0.5
    q = states_of()
    Y_dom, info_dom = mlpg(model, [0.5], q, return_info=True)
    Y, info = mlpg(model, [0.5], q, mixture="em", n_em_iter=300, tol=1e-13, return_info=True)
    hist = np.array(info["history"])
    assert np.all(np.diff(hist) >= -1e-9)                       # EM never lowers it
    assert info["log_likelihood"] >= info_dom["log_likelihood"]
    assert info["log_likelihood"] == pytest.approx(trajectory_log_likelihood(model, [0.5], q, Y), rel=1e-12)
    g = _directional_derivatives(model, [0.5], q, Y)
    g_dom = _directional_derivatives(model, [0.5], q, Y_dom)
    assert np.abs(g_dom).max() > 0.1          # the dominant solution is not stationary here
    assert np.abs(g).max() < 1e-4 * np.abs(g_dom).max()
    assert info["log_likelihood"] > info_dom["log_likelihood"] + 1.0


def test_velocity_dims_are_the_differences_of_the_solution():
    model = random_model("tree", seed=6)
    Y = mlpg(model, [0.1], states_of())
    np.testing.assert_array_equal(Y[:, VELOCITY], _forward_difference(Y[:, STATIC], DT))


def test_bad_inputs_are_named():
    model = random_model("diag")
    q = states_of()
    with pytest.raises(ValueError, match="no velocity partner"):
        mlpg(model, [0.0], q, free_static=[6])
    with pytest.raises(ValueError, match="states must lie in 0..2"):
        mlpg(model, [0.0], np.full(T, 3))
    with pytest.raises(ValueError, match="at least 2 frames"):
        mlpg(model, [0.0], np.array([0]))
    with pytest.raises(ValueError, match="mixture must be one of"):
        mlpg(model, [0.0], q, mixture="weighted")
    with pytest.raises(ValueError, match="theta must have 1 value"):
        mlpg(model, [0.0, 1.0], q)


def test_state_sequence_rounds_cumulative_durations():
    np.testing.assert_array_equal(state_sequence([0, 1, 2], [2.4, 2.4, 2.4]), [0, 0, 1, 1, 1, 2, 2])
    # every state on the path keeps at least one frame
    np.testing.assert_array_equal(state_sequence([3, 1, 2], [0.2, 0.2, 5.0]), [3, 1, 2, 2, 2])
    with pytest.raises(ValueError, match="one entry per path entry"):
        state_sequence([0, 1], [1.0])


def test_sample_durations_are_geometric_with_the_self_transition():
    A = np.array([[0.9, 0.1], [0.5, 0.5]])
    d = sample_durations(A, [0, 1] * 20000, rng=0)
    assert d[::2].mean() == pytest.approx(1 / (1 - 0.9), abs=0.3)     # SE ~0.07
    assert d[1::2].mean() == pytest.approx(2.0, abs=0.05)              # SE ~0.01
    assert d.min() >= 1 and np.all(d == np.round(d))


def test_difference_velocities_is_the_encoders_forward_difference():
    X = np.random.default_rng(2).normal(size=(T, D))
    Z = difference_velocities(X, STATIC, VELOCITY, DT)
    np.testing.assert_array_equal(Z[:, FREE], X[:, FREE])
    np.testing.assert_allclose(Z[:, VELOCITY], _forward_difference(X[:, STATIC], DT), rtol=1e-14)
    # MLPG's output already satisfies the relation: a fixed point
    Y = mlpg(random_model("dtg", seed=3), [0.2], states_of())
    np.testing.assert_allclose(difference_velocities(Y, STATIC, VELOCITY, DT), Y, rtol=1e-13, atol=1e-12)


@pytest.mark.shared_data
@pytest.mark.slow
def test_real_takes_mlpg_beats_the_capture_on_its_own_objective(bandai):
    """Two Bandai walks, heading root (unpaired hvel.x/z, yawrate), DTG N=4 M=2: along the
    capture's Viterbi states and most responsible components, no trajectory with velocities
    = differences scores higher than MLPG's -- in particular not the capture itself with its
    velocities replaced by differences.  Both solvers agree at D = 119."""
    from sdtg.motion.features import PoseEncoder

    takes = [bandai["dataset-1_walk_normal_001.bvh"], bandai["dataset-1_walk_active_001.bvh"]]
    enc = PoseEncoder(joints="paper19", root="heading", fps=1000 / 30).fit(takes)
    s, v = enc.velocity_pairs()
    dt = enc.frame_time_
    X = difference_velocities(enc.transform(takes), s, v, dt)
    model = StyleHMM(n_states=4, n_mix=2, structure="dtg", n_iter=10, random_state=0).fit(X, [0.0, 1.0])
    x = X[0]
    q = model.predict(x, [0.0])
    mu = model.component_means([0.0])
    comps = np.array([np.argmax([model.covariances_[j][m].logpdf((x[t] - mu[j, m])[None])[0]
                                 + np.log(model.weights_[j, m]) for m in range(2)])
                      for t, j in enumerate(q)])

    def objective(Y):
        return sum(model.covariances_[j][c].logpdf((Y[t] - mu[j, c])[None])[0]
                   for t, (j, c) in enumerate(zip(q, comps)))

    Y = mlpg_trajectory(model, [0.0], q, s, v, dt, components=comps)
    Y_sparse = mlpg_trajectory(model, [0.0], q, s, v, dt, components=comps, solver="sparse")
    np.testing.assert_allclose(Y_sparse, Y, rtol=1e-7, atol=1e-7 * np.abs(Y).max())
    best = objective(Y)
    assert best >= objective(x)
    rng = np.random.default_rng(0)
    for _ in range(3):     # nearby feasible trajectories score lower
        Z = Y.copy()
        free = np.setdiff1d(np.arange(x.shape[1]), v)
        Z[:, free] += 1e-3 * rng.normal(size=(len(Z), len(free)))
        assert objective(difference_velocities(Z, s, v, dt)) < best


def test_exp_map_velocities_reproduce_a_rotation_path():
    """One state per frame, means = an exact rotation path and its body-frame angular
    velocity rotvec(R_t^-1 R_{t+1}) / dt (large rotations: |w - dr/dt| up to 5 rad/s), tight
    variances: with ``exp_maps`` MLPG recovers the path; as plain differences it cannot."""
    from scipy.spatial.transform import Rotation

    t = np.arange(T)
    r = np.stack([1.5 * np.sin(0.2 * t), np.cos(0.15 * t), 0.8 * np.sin(0.25 * t + 1)], axis=1)
    R = Rotation.from_rotvec(r)
    w = (R[:-1].inv() * R[1:]).as_rotvec() / DT
    w = np.vstack([w, w[-1:]])
    Yt = np.zeros((T, D))
    Yt[:, :3], Yt[:, 3:6] = r, w
    Yt[:, 6:] = np.random.default_rng(0).normal(size=(T, 2))
    means = np.zeros((T, 1, D, 2))
    means[:, 0, :, 1] = Yt
    model = StyleHMM.from_params(np.full(T, 1 / T), np.full((T, T), 1 / T), np.ones((T, 1)), means,
                                 np.full((T, 1, D), 1e-4), structure="diag")
    Y_plain = mlpg(model, [0.0], t)
    Y = mlpg(model, [0.0], t, exp_maps=[[0, 1, 2]])
    assert np.abs(Y_plain[:, :3] - r).max() > 0.5
    assert np.abs(Y[:, :3] - r).max() < 5e-3
    np.testing.assert_allclose(Y[:, 6:], Yt[:, 6:], atol=1e-12)
    # the output's angular velocities are the encoder's formula applied to the solution
    Rs = Rotation.from_rotvec(Y[:, :3])
    np.testing.assert_allclose(Y[:-1, 3:6], (Rs[:-1].inv() * Rs[1:]).as_rotvec() / DT, atol=1e-10)


def test_exp_maps_with_identity_jacobians_is_the_plain_solve():
    """Rotations near zero (J_r ~ I): the exp-map path agrees with the plain-difference solve
    to the order of the rotation size, and both solvers agree exactly."""
    model = random_model("dtg", seed=9)
    model.means_[:, :, :3] *= 1e-4
    model.means_[:, :, 3:6] *= 1e-4
    q = states_of()
    Y_plain = mlpg(model, [0.3], q)
    Y = mlpg(model, [0.3], q, exp_maps=[[0, 1, 2]])
    Y_sparse = mlpg(model, [0.3], q, exp_maps=[[0, 1, 2]], solver="sparse")
    np.testing.assert_allclose(Y_sparse, Y, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(Y, Y_plain, atol=1e-6 * np.abs(Y_plain).max())


def test_encoder_exp_maps_are_each_joints_rot_xyz_paired_with_angvel():
    from sdtg.motion.features import PoseEncoder
    from sdtg.motion.walker import generate_walk

    enc = PoseEncoder(joints="paper19", root="heading").fit([generate_walk({}, n_frames=10, fps=1000 / 30)])
    names = enc.get_feature_names_out()
    em = encoder_exp_maps(enc)
    assert em.shape == (enc.n_joints_, 3)
    static, velocity = enc.velocity_pairs()
    partner = dict(zip(static.tolist(), velocity.tolist()))
    for row in em:
        joint = names[row[0]].split(".rot.")[0]
        assert [names[i] for i in row] == [f"{joint}.rot.{a}" for a in "xyz"]
        assert [names[partner[i]] for i in row] == [f"{joint}.angvel.{a}" for a in "xyz"]


def test_quadratic_penalty_matches_dense_solve_of_augmented_normal_equations():
    """An exact quadratic penalty lam * sum_t (x_t[k] - z_t)^2 on one unknown: the solution is
    the dense solve of (W'PW + H) x = W'P mu + g with H = 2 lam on that dim, g = 2 lam z (the
    Gauss-Newton model of a quadratic is itself, so the fixed point is exact)."""
    model = random_model("dtg", seed=4)
    q = states_of()
    theta = [0.4]
    comps = np.argmax(model.weights_, axis=1)[q]
    k_dim, lam = 1, 50.0                               # unknown position 1 is dim 1 (a static dim)
    k = list(FREE).index(k_dim)
    z = np.sin(np.arange(T) / 3.0)
    nF = len(FREE)
    idx = np.arange(T) * nF + k
    calls = []

    def penalty(Y, free):
        calls.append(Y.shape)
        assert list(free) == list(FREE)
        H = np.zeros((T * nF, T * nF))
        H[idx, idx] = 2 * lam
        g = np.zeros(T * nF)
        g[idx] = 2 * lam * z
        import scipy.sparse as sp
        return sp.csc_matrix(H), g

    Y = mlpg(model, theta, q, penalty=penalty)
    # dense reference
    W = dense_W()
    mu = model.means_ @ np.append(theta, 1.0)
    P = np.zeros((T * D, T * D))
    for t in range(T):
        P[t * D:(t + 1) * D, t * D:(t + 1) * D] = model.covariances_[q[t]][comps[t]].precision_
    m = np.concatenate([mu[q[t], comps[t]] for t in range(T)])
    H = np.zeros((T * nF, T * nF))
    H[idx, idx] = 2 * lam
    g = np.zeros(T * nF)
    g[idx] = 2 * lam * z
    x = np.linalg.solve(W.T @ P @ W + H, W.T @ P @ m + g)
    np.testing.assert_allclose(Y, (W @ x).reshape(T, D), rtol=1e-8, atol=1e-8)
    assert calls and all(c == (T, D) for c in calls)
    # and the penalty moved the solution towards z
    free_plain = mlpg(model, theta, q)
    assert np.abs(Y[:, k_dim] - z).max() < np.abs(free_plain[:, k_dim] - z).max()
