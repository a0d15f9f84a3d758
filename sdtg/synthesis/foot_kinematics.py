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


def foot_positions(encoder, Y, foot_idx, dims, jacobian: bool = True):
    """Positions (T, F, 3) of the joints ``foot_idx`` and their Jacobian (T, F, 3, K) w.r.t. ``dims``.

    With the heading root the frames are decoded at the root (``hvel`` and ``yawrate`` set to
    0): the positions are relative to the root's planar position in its heading frame, with the
    root's height and the world's vertical (the planar motion is the callers' to add back).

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
    Y = np.asarray(Y, dtype=float)
    T, D = Y.shape
    X = Y.copy()
    if encoder.root == "heading":
        X[:, encoder._dims("hvel")[[0, 2]]] = 0.0      # hvel.y never moves the decoded root
        X[:, encoder._dims("yawrate")] = 0.0
    dims = np.asarray(dims, dtype=int)
    K = dims.size if jacobian else 0
    stack = np.repeat(X[None], K + 1, axis=0)
    if jacobian:
        stack[np.arange(1, K + 1), :, dims] += STEP
    m = encoder.inverse_transform(stack.reshape(-1, D))
    p = m.world_positions()[:, foot_idx].reshape(K + 1, T, len(foot_idx), 3)
    J = np.moveaxis((p[1:] - p[0]) / STEP, 0, -1) if jacobian else None
    return p[0], J
