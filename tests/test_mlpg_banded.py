"""The banded assembly of the relinearised ML trajectory (sdtg.synthesis.mlpg.band, normal_equations),
against dense references built from the definitions, and the walker's full planted-feet trajectory
against a sparse reference of the same fixed point."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from sdtg.synthesis.mlpg.band import FrameBlocks, banded_to_sparse
from sdtg.synthesis.mlpg.normal_equations import ComponentBlocks, FramePrecisions, assemble_relinearised
from sdtg.synthesis.mlpg.windows import DifferenceWindows
from sdtg.motion.rotations import right_jacobian


def dense_of_band(ab):
    """The symmetric matrix of lower banded storage ab, entry by entry."""
    u, n = ab.shape[0] - 1, ab.shape[1]
    A = np.zeros((n, n))
    for i in range(u + 1):
        for c in range(n - i):
            A[c + i, c] = A[c, c + i] = ab[i, c]
    return A


def random_spd(rng, d):
    A = rng.normal(size=(d, d))
    return A @ A.T / d + 0.3 * np.eye(d)


STATIC = np.array([0, 1, 2, 3, 4, 5, 6, 7])        # 0 and 7: plain pairs; 1-3 and 4-6: exp maps
VELOCITY = np.array([8, 9, 10, 11, 12, 13, 14, 15])
EXP_MAPS = np.array([[1, 2, 3], [4, 5, 6]])
D, DT = 17, 0.03                                    # dim 16 is unpaired


@pytest.fixture(params=[(0, "full"), (1, "dtg"), (2, "pca")])
def problem(request):
    """A random small MLPG problem: 2 states x 2 components of a structure, soft responsibilities
    (one frame with a single component), random exp maps' Jacobians, T = 9."""
    from sdtg.structure import make_covariance

    seed, structure = request.param
    rng = np.random.default_rng(seed)
    T = 9
    gaussians = {}
    for j in range(2):
        for m in range(2):
            X = rng.multivariate_normal(np.zeros(D), random_spd(rng, D), size=80)
            learner = make_covariance(structure, **({"n_components": 5} if structure == "pca" else {}))
            learner.prepare(X)
            gaussians[(j, m)] = (learner.fit(X.T @ X / len(X)), rng.normal(size=D))
    q = rng.integers(0, 2, size=T)
    resp = rng.dirichlet(np.ones(2), size=T)
    resp[rng.integers(0, T)] = [1.0, 0.0]
    jac = right_jacobian(rng.normal(size=(T - 1, 2, 3)))
    return gaussians, q, resp, jac


def dense_reference(windows, q, resp, blocks, jac):
    """W' P W and W' P mu with W built frame by frame from the velocity relation itself:
    y_t[free] = f_t, y_t[v] = (x_(t'+1) - x_t')[s] / dt on plain pairs and J_r(t') of that on
    exp-map triples, t' = min(t, T-2), f_t = x_t' (x_(T-1) for the last frame)."""
    T, D, nF, dt = q.size, windows.D, windows.nF, windows.dt
    W = np.zeros((T * D, T * nF))
    pair_of_triple = {int(i): (j, k) for j, row in enumerate(windows.triples) for k, i in enumerate(row)}
    for t in range(T):
        tp = min(t, T - 2)
        f = t if t < T - 1 else T - 1
        for i, d in enumerate(windows.free):
            W[t * D + d, f * nF + i] = 1.0
        for i, v in enumerate(windows.velocity_idx):
            if i in pair_of_triple:
                j, k = pair_of_triple[i]
                for l, i2 in enumerate(windows.triples[j]):
                    c = windows.s_pos[i2]
                    W[t * D + v, (tp + 1) * nF + c] += jac[tp, j, k, l] / dt
                    W[t * D + v, tp * nF + c] -= jac[tp, j, k, l] / dt
            else:
                W[t * D + v, (tp + 1) * nF + windows.s_pos[i]] += 1.0 / dt
                W[t * D + v, tp * nF + windows.s_pos[i]] -= 1.0 / dt
    P = np.zeros((T * D, T * D))
    kmu = np.zeros(T * D)
    for t in range(T):
        for m in range(resp.shape[1]):
            comp = blocks[(q[t], m)]
            K = comp.K.toarray()
            P[t * D:(t + 1) * D, t * D:(t + 1) * D] += resp[t, m] * K
            kmu[t * D:(t + 1) * D] += resp[t, m] * K @ comp.mu
    return W.T @ P @ W, W.T @ kmu


@pytest.mark.parametrize("n_frames", [9, 2])
@pytest.mark.parametrize("with_jacobians", [True, False])
def test_banded_assembly_equals_the_dense_normal_equations(problem, with_jacobians, n_frames):
    """assemble_relinearised's band is W' P W, and its right-hand side W' P mu, of W built frame by
    frame (exp-map triples through J_r, plain pairs as differences, the last frame repeating);
    also for two frames, where the last frame's pair is the first."""
    gaussians, q, resp, jac = problem
    q, resp, jac = q[:n_frames], resp[:n_frames], jac[:n_frames - 1]
    windows = DifferenceWindows(D, STATIC, VELOCITY, DT, free_static=(0,),
                                exp_maps=EXP_MAPS if with_jacobians else None)
    blocks = {c: ComponentBlocks(g, mu, windows) for c, (g, mu) in gaussians.items()}
    jac = jac if with_jacobians else None
    u = 3 * windows.nF - 1                                  # wider than needed: the extra rows stay 0
    ab, b = assemble_relinearised(windows, FramePrecisions(windows, q, resp, blocks), jac, u)
    A_ref, b_ref = dense_reference(windows, q, resp, blocks, jac)
    assert ab.shape == (u + 1, q.size * windows.nF)
    scale = np.abs(A_ref).max()
    np.testing.assert_allclose(dense_of_band(ab), A_ref, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(b, b_ref, rtol=0, atol=1e-12 * np.abs(b_ref).max())
    assert np.all(ab[2 * windows.nF:] == 0)
    with pytest.raises(ValueError, match="at least 2 nF - 1"):
        assemble_relinearised(windows, FramePrecisions(windows, q, resp, blocks), jac, windows.nF)


def test_frame_blocks_in_the_band_and_as_sparse_are_the_summed_blocks():
    """FrameBlocks: overlapping windows summed, in the band and as scipy.sparse, against a dense
    sum block by block; a block reaching past the band is refused."""
    rng = np.random.default_rng(0)
    nF, T = 4, 6
    positions = np.array([0, 2, 3, nF + 1, nF + 3])
    starts = np.array([0, 1, 2, 4, 1])                      # overlapping windows, one repeated
    blocks = np.stack([random_spd(rng, positions.size) for _ in starts])
    fb = FrameBlocks(starts, positions, blocks, nF)
    dense = np.zeros((T * nF, T * nF))
    for s, B in zip(starts, blocks):
        idx = s * nF + positions
        dense[np.ix_(idx, idx)] += B
    ab = np.zeros((2 * nF, T * nF))
    fb.add_to_band(ab)
    np.testing.assert_allclose(dense_of_band(ab), dense, atol=1e-14)
    np.testing.assert_allclose(fb.to_sparse(T * nF).toarray(), dense, atol=1e-14)
    np.testing.assert_allclose(banded_to_sparse(ab).toarray(), dense, atol=1e-14)
    with pytest.raises(ValueError, match="beyond the half-bandwidth"):
        fb.add_to_band(np.zeros((nF, T * nF)))
    with pytest.raises(ValueError, match="distinct"):
        FrameBlocks(starts, [0, 0], np.zeros((starts.size, 2, 2)), nF)


# -- the walker's planted-feet trajectory against a sparse reference of the same fixed point ------

def sparse_windows(windows, jac, T):
    """W (T D, T nF) of the velocity relation, as scipy.sparse, triplet by triplet."""
    D, nF, dt = windows.D, windows.nF, windows.dt
    pair_of_triple = {int(i): (j, k) for j, row in enumerate(windows.triples) for k, i in enumerate(row)}
    rows, cols, vals = [], [], []
    for t in range(T):
        tp = min(t, T - 2)
        f = t if t < T - 1 else T - 1
        rows += list(t * D + windows.free)
        cols += list(f * nF + np.arange(nF))
        vals += [1.0] * nF
        for i, v in enumerate(windows.velocity_idx):
            if i in pair_of_triple:
                j, k = pair_of_triple[i]
                coefs = [(windows.s_pos[i2], jac[tp, j, k, l]) for l, i2 in enumerate(windows.triples[j])]
            else:
                coefs = [(windows.s_pos[i], 1.0)]
            for c, a in coefs:
                rows += [t * D + v, t * D + v]
                cols += [(tp + 1) * nF + c, tp * nF + c]
                vals += [a / dt, -a / dt]
    return sp.csr_matrix((vals, (rows, cols)), shape=(T * D, T * nF))


def reference_planted_trajectory(model, theta, q, static_idx, velocity_idx, dt, free_static, exp_maps, penalty,
                                 prior, n_iter=20):
    """The ML trajectory with dominant components, exp-map Jacobians, a penalty and a prior, by the
    fixed point of mlpg_trajectory (the same starting Jacobians, first solve without the penalty,
    the same stopping rule), each solve W' P W + H from scipy.sparse products and SuperLU."""
    windows = DifferenceWindows(model.means_.shape[2], static_idx, velocity_idx, dt, free_static, exp_maps)
    T, nF = q.size, windows.nF
    mu = model.means_ @ np.append(theta, 1.0)
    comp = np.argmax(model.weights_, axis=1)[q]
    blocks = {(j, m): ComponentBlocks(model.covariances_[j][m], mu[j, m], windows) for j, m in set(zip(q, comp))}
    P = sp.block_diag([blocks[(j, m)].K for j, m in zip(q, comp)], format="csr")
    kmu = np.concatenate([blocks[(j, m)].K @ mu[j, m] for j, m in zip(q, comp)])
    fixed = windows.fs_pos
    anchor = mu[q[0], comp[0]][windows.free_static]
    keep = np.setdiff1d(np.arange(T * nF), fixed)
    jac = windows.jacobians(mu[q, comp][:, windows.free])
    H_prior, g_prior = prior.normal_equations(T, windows.free)
    x_prev = None
    for _ in range(max(2, n_iter)):
        W = sparse_windows(windows, jac, T)
        A, b = (W.T @ P @ W + H_prior).tocsc(), W.T @ kmu + g_prior
        if x_prev is not None:
            H, g = penalty(windows.expand(x_prev), windows.free)
            A, b = (A + H).tocsc(), b + g
        x = np.zeros(T * nF)
        x[fixed] = anchor
        x[keep] = spla.spsolve(A[keep][:, keep], b[keep] - A[keep][:, fixed] @ anchor)
        x = x.reshape(T, nF)
        jac = windows.jacobians(x)
        if x_prev is not None and np.abs(x - x_prev).max() <= 1e-7 * (1.0 + np.abs(x).max()):
            break
        x_prev = x
    return windows.expand(x)


@pytest.mark.slow
def test_walker_planted_feet_trajectory_matches_the_sparse_reference(monkeypatch):
    """synthesize(method="mlpg") with planted feet, the floor and the accelerations prior on a
    walker model: mlpg_trajectory's banded fixed point gives the sparse reference's trajectory to
    1e-8 of the pose scale, with both solvers."""
    import sdtg.synthesis.generate as generate
    from sdtg.model import StyleHMM
    from sdtg.motion.features import PoseEncoder
    from sdtg.motion.walker import generate_walk
    from sdtg.synthesis import FloorLevels, StateAccelerations, StateContacts, synthesize

    walks = [generate_walk({"arm_raise": a}, n_frames=n, fps=1000 / 30, seed=s, noise=0.3)
             for a, n, s in [(0.0, 120, 0), (1.0, 110, 1)]]
    enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
    X = enc.transform(walks)
    model = StyleHMM(n_states=4, n_mix=2, structure="dtg", n_iter=5, random_state=0).fit(X, [0.0, 1.0])
    side = {"contacts": StateContacts.learn(model, enc, walks, [0.0, 1.0]),
            "accelerations": StateAccelerations.learn(model, enc, X, [0.0, 1.0]),
            "floor": FloorLevels.learn(enc, walks)}
    calls = []
    original = generate.mlpg_trajectory
    solver = {}

    def recorded(*args, **kwargs):
        calls.append((args, kwargs, original(*args, **kwargs, solver=solver["name"], return_info=True)))
        return calls[-1][2][0]

    monkeypatch.setattr(generate, "mlpg_trajectory", recorded)
    for name in ("banded", "sparse"):
        solver["name"] = name
        synthesize(model, [0.5], enc, n_cycles=2, method="mlpg", cycle="mean", **side)
    (args, kwargs, (Y_banded, info)), (_, _, (Y_sparse, _)) = calls
    assert info["n_exp_solves"] >= 3                    # the penalties' fixed point did relinearise
    ref = reference_planted_trajectory(*args, kwargs["free_static"], kwargs["exp_maps"], kwargs["penalty"],
                                       kwargs["prior"])
    for Y in (Y_banded, Y_sparse):
        np.testing.assert_allclose(Y, ref, rtol=0, atol=1e-8 * np.abs(ref).max())
