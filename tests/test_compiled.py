"""The compiled kernels' one-signature contract (sdtg._jit, sdtg.compiled).

Each kernel compiles for exactly one type signature; the wrappers hand it float64/int64
C-contiguous arrays whatever they were given (int32 indices, strided views, read-only or
Fortran-ordered arrays), and the results equal their numpy references.
"""
import sys

import numpy as np
import pytest


def _kernel_dispatchers():
    from numba.core.registry import CPUDispatcher

    from sdtg.compiled import KERNEL_MODULES, load_kernels

    load_kernels()
    out = {}
    for name in KERNEL_MODULES:
        for attr, obj in vars(sys.modules[name]).items():
            if isinstance(obj, CPUDispatcher):
                out[f"{name}.{attr}"] = obj
    return out


def test_every_kernel_has_exactly_one_compiled_signature():
    kernels = _kernel_dispatchers()
    assert len(kernels) == 18        # 6 forward-backward, 1 forward kinematics, 10 structure, 1 MLPG band
    assert {k: len(d.signatures) for k, d in kernels.items()} == {k: 1 for k in kernels}
    # calls with other types are refused, not compiled again
    assert {k: d._can_compile for k, d in kernels.items()} == {k: False for k in kernels}


def test_load_kernels_imports_every_kernel_module_and_their_seconds_are_taken_once():
    from sdtg import compiled

    compiled.load_kernels()
    seconds = compiled.kernel_import_seconds()
    assert set(seconds) == set(compiled.KERNEL_MODULES) and min(seconds.values()) > 0
    assert compiled.kernel_seconds() == pytest.approx(sum(seconds.values()), rel=1e-12)
    compiled.take_kernel_seconds()
    assert compiled.take_kernel_seconds() == 0.0          # nothing imported since: nothing to report


def test_load_kernels_refuses_a_module_that_is_not_a_kernel_module():
    from sdtg.compiled import load_kernels

    with pytest.raises(ValueError, match=r"'sdtg.model.hmm' is not a kernel module; expected one of "
                                         r"sdtg.motion._fk_kernel"):
        load_kernels(["sdtg.model.hmm"])


def _diag_reference(X, run_id, mu, prec):
    R = X[:, None, :] - np.transpose(mu, (1, 0, 2))[run_id]      # (T, C, D)
    return np.einsum("tcd,cd->tc", R * R, prec)


def test_diag_kernels_accept_int32_strided_and_read_only_inputs_and_equal_numpy():
    from sdtg.structure.kernels import diag_quadratics, diag_scatters

    rng = np.random.default_rng(3)
    T, C, D, runs = 50, 4, 7, 3
    X = rng.normal(size=(D, 2 * T)).T[::2]                      # strided, Fortran-like view
    run_id = rng.integers(runs, size=T).astype(np.int32)
    mu = rng.normal(size=(C, runs, D))
    prec = np.asfortranarray(rng.random((C, D)) + 0.1)
    mu.flags.writeable = False
    w = rng.random((T, C))
    w[rng.random((T, C)) < 0.3] = 0.0
    ref = _diag_reference(X, run_id, mu, prec)
    np.testing.assert_allclose(diag_quadratics(X, run_id, mu, prec), ref, rtol=1e-13)
    R = X[:, None, :] - np.transpose(mu, (1, 0, 2))[run_id]
    np.testing.assert_allclose(diag_scatters(X, run_id, mu, w), np.einsum("tc,tcd->cd", w, R * R), rtol=1e-12)


def test_tree_bfs_sorts_many_neighbours_as_scipy_does():
    """A star and a caterpillar: vertices with dozens of neighbours inserted in random order
    (the kernel sorts them by insertion instead of numba's quicksort)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    from sdtg.structure.kernels import tree_bfs

    rng = np.random.default_rng(7)
    V = 90
    perm = rng.permutation(V)
    hub = [perm[0]] * 45 + [perm[rng.integers(1, 45)] for _ in range(45, V - 1)]
    edges = np.array(list(zip(hub, perm[1:])), dtype=np.int32)[rng.permutation(V - 1)]
    for root in (int(perm[0]), int(perm[-1])):
        graph = csr_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]],
                                                      np.r_[edges[:, 1], edges[:, 0]])), shape=(V, V))
        graph.sort_indices()
        ref_order, ref_parent = breadth_first_order(graph, root, directed=True, return_predecessors=True)
        order, parent = tree_bfs(edges, V, root)
        np.testing.assert_array_equal(order, ref_order)
        np.testing.assert_array_equal(np.where(parent < 0, -9999, parent), ref_parent)


def test_forward_backward_accepts_read_only_fortran_inputs():
    from sdtg.model.forward_backward import backward, forward
    from sdtg.model.reference import forward_loglik_mpmath

    rng = np.random.default_rng(5)
    T, N = 30, 4
    log_b = np.asfortranarray(rng.normal(size=(T, N)) * 3)
    A = rng.random((N, N))
    log_A = np.log(A / A.sum(1, keepdims=True))
    log_pi = np.log(np.full(N, 1.0 / N))
    for a in (log_b, log_A, log_pi):
        a.flags.writeable = False
    alpha, ll = forward(log_pi, log_A, log_b)
    assert ll == pytest.approx(float(forward_loglik_mpmath(np.exp(log_pi), np.exp(log_A), log_b)), rel=1e-12)
    beta = backward(log_A, log_b)
    # P(X) from the backward pass at t = 0: logsumexp(log pi + log b_0 + log beta_0)
    from scipy.special import logsumexp

    assert logsumexp(log_pi + log_b[0] + beta[0]) == pytest.approx(ll, rel=1e-12)
    assert alpha.shape == (T, N)


def test_forward_kinematics_accepts_int32_parents_and_equals_the_chain_rule():
    from sdtg.motion.motion import forward_kinematics

    # a 3-joint chain: root at the origin translated by t, child 1 offset (1, 0, 0) rotated 90 deg about z
    parents = np.array([-1, 0, 1], dtype=np.int32)
    s = np.sqrt(0.5)
    rot = np.tile(np.array([[0, 0, s, s], [0, 0, s, s], [0, 0, 0, 1.0]]), (2, 1, 1))   # (x, y, z, w)
    trans = np.tile(np.array([[0, 0, 0], [1.0, 0, 0], [1.0, 0, 0]]), (2, 1, 1))
    trans[:, 0] = [[2.0, 0, 0], [0, 3.0, 0]]
    pos, _ = forward_kinematics(parents, rot, trans)
    # joint 1 = root + Rz90 (1,0,0) = root + (0,1,0); joint 2 = joint 1 + Rz180 (1,0,0) = joint 1 + (-1,0,0)
    expected = np.array([[[2, 0, 0], [2, 1, 0], [1, 1, 0]], [[0, 3, 0], [0, 4, 0], [-1, 4, 0]]], dtype=float)
    np.testing.assert_allclose(pos, expected, atol=1e-12)


def test_a_keypose_run_loads_the_fit_kernels_only_and_an_mlpg_run_the_banded_one_too():
    import subprocess
    import sys

    from sdtg import compiled

    assert set(compiled.FIT_KERNEL_MODULES) | {m for ms in compiled.SYNTHESIS_KERNEL_MODULES.values() for m in ms} \
        == set(compiled.KERNEL_MODULES), "every kernel module is a fit's or a synthesis method's"
    assert compiled.kernels_for("keypose") == compiled.kernels_for(None) == compiled.FIT_KERNEL_MODULES
    assert "sdtg.synthesis.mlpg._band_kernel" in compiled.kernels_for("mlpg")
    # in a fresh process (this one may hold every module already): the banded kernel is not compiled
    # or loaded for a keypose run -- a quarter of a fresh install's compile
    code = ("import sys; from sdtg.compiled import kernels_for, load_kernels, kernel_import_seconds; "
            "load_kernels(kernels_for('keypose')); print(sorted(kernel_import_seconds())); "
            "print('sdtg.synthesis.mlpg._band_kernel' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == str(sorted(compiled.FIT_KERNEL_MODULES)) and out[1] == "False"
