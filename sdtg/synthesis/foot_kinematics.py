"""Where the feet are in a trajectory of pose vectors, and how they move with its unknowns.

The foot terms of the ML trajectory (:class:`~sdtg.synthesis.planted_feet.PlantedFeet`,
:class:`~sdtg.synthesis.floor.FloorContact`) linearise exact forward kinematics: each frame is
decoded by the encoder, and the Jacobian of the feet's positions with respect to the dims that
move them is taken by forward differences, all frames and perturbations in one batched decode.
"""
from __future__ import annotations

import numpy as np

#: Finite-difference step (radians, or the encoder's length unit) of the FK Jacobian.
STEP = 1e-6


def foot_indices(encoder, feet) -> np.ndarray:
    """Joint indices of ``feet`` (names) in the encoder's skeleton.

    Raises
    ------
    ValueError
        A name is not a joint of that skeleton.
    """
    names = list(encoder.skeleton_.names)
    missing = [f for f in feet if f not in names]
    if missing:
        raise ValueError(f"feet {missing} are not joints of the encoder's skeleton {names}")
    return np.array([names.index(f) for f in feet], dtype=int)


def ancestor_rotation_dims(encoder, foot_idx) -> set[int]:
    """The ``rot`` dims of every proper ancestor of the given joints: what turns them about the root."""
    sk = encoder.skeleton_
    names = list(sk.names)
    dims: set[int] = set()
    for j in foot_idx:
        a = int(sk.parents[j])
        while a >= 0:
            dims.update(int(i) for i in encoder._dims("rot", names[a]))
            a = int(sk.parents[a])
    return dims


def kinematic_chain(encoder, foot_idx) -> tuple[np.ndarray, np.ndarray]:
    """The joints ``foot_idx`` and all their ancestors, in skeleton order, and each one's parent
    as an index into that list (-1 for the root): the only joints that place the feet."""
    parents = np.asarray(encoder.skeleton_.parents, dtype=int)
    keep: set[int] = set()
    for j in np.asarray(foot_idx, dtype=int):
        a = int(j)
        while a >= 0 and a not in keep:
            keep.add(a)
            a = int(parents[a])
    chain = np.array(sorted(keep), dtype=int)        # parents come before children in a skeleton
    where = {int(j): i for i, j in enumerate(chain)}
    return chain, np.array([where.get(int(parents[j]), -1) for j in chain], dtype=int)


def foot_positions(encoder, Y, foot_idx, dims, jacobian: bool = True):
    """Positions (T, F, 3) of the joints ``foot_idx`` and their Jacobian (T, F, 3, K) w.r.t. ``dims``.

    With the heading root the frames are decoded at the root (``hvel`` and ``yawrate`` set to
    0): the positions are relative to the root's planar position in its heading frame, with the
    root's height and the world's vertical (the planar motion is the callers' to add back).

    The decode is :meth:`PoseEncoder.inverse_transform`'s, step for step, on the feet's kinematic
    chain alone (:func:`kinematic_chain`), and each perturbed copy of the frames recomputes only the
    quaternion of the joint whose dim it moves: the same floating-point operations on the same
    numbers for every joint that places a foot, several times cheaper than decoding every joint
    of every copy.

    Parameters
    ----------
    encoder : PoseEncoder
        Fitted.
    Y : ndarray (T, D)
        Pose vectors.
    foot_idx : ndarray of int (F,)
    dims : ndarray of int (K,)
        Feature dims to differentiate by.
    jacobian : bool
        False: positions only (the second value is None).
    """
    from scipy.spatial.transform import Rotation

    from sdtg.motion.heading import integrate_heading_root
    from sdtg.motion.motion import forward_kinematics
    from sdtg.motion.rotations import quat_multiply

    Y = np.asarray(Y, dtype=float)
    T, D = Y.shape
    X = Y.copy()
    heading = encoder.root == "heading"
    if heading:
        X[:, encoder._dims("hvel")[[0, 2]]] = 0.0      # hvel.y never moves the decoded root
        X[:, encoder._dims("yawrate")] = 0.0
    dims = np.asarray(dims, dtype=int)
    K = dims.size if jacobian else 0
    stack = np.repeat(X[None], K + 1, axis=0)
    if jacobian:
        stack[np.arange(1, K + 1), :, dims] += STEP
    chain, chain_parents = kinematic_chain(encoder, foot_idx)
    rot_dims = encoder._dims("rot").reshape(-1, 3)[chain]          # (S, 3)
    S = chain.size
    # Local quaternions of the chain: every copy shares the unperturbed frames' but for the joint
    # its dim rotates (a dim that rotates no chain joint moves the root's translation only), so
    # each step of the decode runs on those distinct ones.
    base = Rotation.from_rotvec(X[:, rot_dims].reshape(-1, 3)).as_quat().reshape(T, S, 4)
    joint_of_dim = {int(d): s for s, row in enumerate(rot_dims) for d in row}
    moved = [(k, joint_of_dim[int(d)]) for k, d in enumerate(dims[:K]) if int(d) in joint_of_dim]
    ks, js = (np.array(v, dtype=int) for v in zip(*moved)) if moved else (np.zeros(0, int), np.zeros(0, int))
    rv = stack[(ks + 1)[:, None, None], np.arange(T)[None, :, None], rot_dims[js][:, None, :]]   # (n, T, 3)
    turned = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(ks.size, T, 4)
    if encoder.chart == "mean":
        reference = encoder.reference_rotations_[chain]
        base = quat_multiply(reference, base)
        turned = quat_multiply(reference[js][:, None, :], turned)
    flat = stack.reshape(-1, D)
    trans = np.broadcast_to(encoder.bone_offsets_[chain], ((K + 1) * T, S, 3)).copy()
    heading_per_copy = False
    if heading:
        H, planar = integrate_heading_root(flat[:, encoder._dims("hvel")], flat[:, encoder._dims("yawrate")[0]],
                                           np.zeros(3), 0.0, encoder.frame_time_)
        trans[:, 0, 0] = planar[:, 0]
        trans[:, 0, 1] = flat[:, encoder._dims("height")[0]]
        trans[:, 0, 2] = planar[:, 2]
        # The yaw rate is 0 in every copy unless a dim perturbs it: then every frame's heading is the
        # same, and only the distinct root quaternions need turning.
        heading_per_copy = int(encoder._dims("yawrate")[0]) in set(dims[:K].tolist())
        if not heading_per_copy:
            base[:, 0] = (H[:T] * Rotation.from_quat(base[:, 0])).as_quat()
            root = js == 0
            if root.any():
                at = ((ks[root] + 1)[:, None] * T + np.arange(T)[None, :]).ravel()
                turned[root] = (H[at] * Rotation.from_quat(turned[root].reshape(-1, 4))).as_quat().reshape(-1, T, 4)
    else:
        trans[:, 0] = flat[:, encoder._dims("pos")]
    q = np.broadcast_to(base, (K + 1, T, S, 4)).copy()
    q[ks + 1, :, js] = turned
    q = q.reshape((K + 1) * T, S, 4)
    if heading_per_copy:
        q[:, 0] = (H * Rotation.from_quat(q[:, 0])).as_quat()
    where = np.searchsorted(chain, np.asarray(foot_idx, dtype=int))
    p = forward_kinematics(chain_parents, q, trans)[0][:, where].reshape(K + 1, T, len(foot_idx), 3)
    J = np.moveaxis((p[1:] - p[0]) / STEP, 0, -1) if jacobian else None
    return p[0], J
