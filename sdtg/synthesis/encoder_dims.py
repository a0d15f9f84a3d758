"""What synthesis asks of a pose encoder: which dimensions drift, which are exp maps.

Synthesis works on pose vectors; these read the two facts about their layout it needs beyond
``encoder.velocity_pairs()`` from a fitted :class:`~sdtg.motion.features.PoseEncoder`.
"""
from __future__ import annotations

import numpy as np


def drifting_pairs(encoder) -> tuple[np.ndarray, np.ndarray]:
    """``encoder.drifting_pairs()``, or none for encoders that have no such notion.

    Parameters
    ----------
    encoder : PoseEncoder or any encoder

    Returns
    -------
    static_idx, velocity_idx : ndarray of int
        Positions that drift over a walk (a global root on the floor) and their velocities.
    """
    pairs = getattr(encoder, "drifting_pairs", None)
    if pairs is None:
        return np.array([], dtype=int), np.array([], dtype=int)
    return tuple(np.asarray(a, dtype=int) for a in pairs())


def encoder_exp_maps(encoder) -> np.ndarray:
    """The (n_joints, 3) feature dims of each joint's exp map (``<j>.rot.x/y/z``) of a fitted
    :class:`~sdtg.motion.features.PoseEncoder`: the ``exp_maps`` of
    :func:`~sdtg.synthesis.mlpg.mlpg_trajectory`.

    Raises
    ------
    ValueError
        The encoder is not fitted, or a joint's exp map lacks an axis.
    """
    spec = getattr(encoder, "feature_spec_", None)
    if spec is None:
        raise ValueError("encoder is not fitted: it has no feature_spec_")
    by_joint: dict[str, dict[str, int]] = {}
    for i, d in enumerate(spec):
        if d.quantity == "rot":
            by_joint.setdefault(d.joint, {})[d.axis] = i
    try:
        return np.array([[axes[a] for a in "xyz"] for axes in by_joint.values()], dtype=int).reshape(-1, 3)
    except KeyError as e:
        raise ValueError(f"a joint's exp map lacks axis {e.args[0]!r} in the encoder's feature spec") from None
