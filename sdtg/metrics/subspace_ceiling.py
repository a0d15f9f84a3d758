"""How the training takes walk after projection to a model's principal subspace (issue 21, PCA-10).

The PCA structure (:class:`~sdtg.structure.pca.PCACovariance`) keeps a full covariance on the top
k principal directions of the training frames and one isotropic variance on the rest: what a
state learns of its frames' shape outside the subspace is one number.  The paper's point that PCA
first costs detail is measured here on the takes themselves: each training take reconstructed
through the subspace (``c + U_k U_k^T (x - c)``), decoded, and measured against the unprojected
takes with :func:`~sdtg.metrics.gait_reference.grid_gait`.  What the projection loses (on the
shared Bandai walks, k = 10 keeps 99.6 % of the variance but the swings lift 0.40-0.56x the
captures' and the takes stop stepping) is what the k-dim block of every state cannot describe, a
measured ceiling for the foot detail a PCA-k synthesis learns from its covariances.
"""
from __future__ import annotations

import numpy as np

from sdtg.metrics.aggregate import finite_mean
from sdtg.metrics.gait_reference import grid_gait

__all__ = ["SUBSPACE_KEYS", "subspace_gait"]

#: The gait figures reported of the projected takes (``subspace_<name>``; means over the takes).
SUBSPACE_KEYS = ("swing_clearance_ratio", "steps", "floor_penetration_share", "ankle_accel_peak_ratio",
                 "ankle_accel_p95_ratio")


def subspace_gait(learner, encoder, sequences, captures, thresholds=None) -> dict:
    """Gait figures of the training takes reconstructed through ``learner``'s subspace.

    Parameters
    ----------
    learner : object with ``project(X)``
        A prepared subspace learner (:meth:`sdtg.structure.pca.PCACovariance.project`).
    encoder : PoseEncoder
        The fitted encoder of ``sequences`` (decodes the projected pose vectors).
    sequences : sequence of ndarray (T_k, D)
        The training pose vectors.
    captures : sequence of Motion
        The training takes as the model saw them (``encoder.inverse_transform(sequences)``): the
        reference the projected takes are measured against.
    thresholds : ContactThresholds, optional
        As :func:`~sdtg.metrics.gait_reference.grid_gait`.

    Returns
    -------
    dict
        ``subspace_<name>`` for every name of :data:`SUBSPACE_KEYS`: the mean over the takes.

    Raises
    ------
    ValueError
        ``sequences`` and ``captures`` differ in number.
    """
    sequences, captures = list(sequences), list(captures)
    if len(sequences) != len(captures):
        raise ValueError(f"subspace_gait: {len(sequences)} sequences but {len(captures)} captures")
    projected = [encoder.inverse_transform(learner.project(np.asarray(x, dtype=float))) for x in sequences]
    gait, _ = grid_gait(projected, captures, None, thresholds)
    return {f"subspace_{k}": finite_mean([g[k] for g in gait]) for k in SUBSPACE_KEYS}
