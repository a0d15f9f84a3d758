"""The artifact ``heldout_attribution.json``: where a run's held-out log-likelihood is won or lost.

Written by :func:`experiments.pipeline.run` with ``metrics.heldout_attribution=true``; every number
is a call into :mod:`sdtg.metrics.density_attribution`.  For each group of held-out takes (all of
them, and each take on its own) it holds the model's log-likelihood per frame, its emission part
split over the feature dimensions, and the held-out emission of covariance variants evaluated at
the model's own responsibilities and means (diag, tree, DTG by each search, without the floor,
with an oracle graph or oracle blocks, with the inverse-Wishart prior), so a study can attribute a
DTG's deficit to its structure, its search, its estimation or its floor
(``reports/studies/dtg_generalisation.py`` reads it).
"""
from __future__ import annotations

import numpy as np

#: kappa of the prior variants recorded.
VARIANT_SHRINKAGES = (10.0, 100.0)


def _finite(values):
    return [None if not np.isfinite(v) else round(float(v), 6) for v in np.ravel(values)]


def attribution_record(model, X_train, train_thetas, X_held, held_thetas, held_names, encoder,
                       groups: dict | None = None) -> dict:
    """The json-ready record described in the module docstring.

    Parameters
    ----------
    model : StyleHMM
        Fitted.
    X_train, train_thetas : list of ndarray, ndarray (K, P)
        The training sequences and styles (the variants are refitted to their scatters).
    X_held, held_thetas, held_names : list of ndarray, ndarray (H, P), list of str
        The held-out takes.
    encoder : PoseEncoder or ReducedPoseEncoder
        Names the dimensions (``feature_names_``).
    groups : dict of str to list of int, optional
        Named groups of held-out take indices (default: ``all``, and each take by name).

    Returns
    -------
    dict
    """
    from sdtg.metrics.density_attribution import (attribute_log_likelihood, component_moments,
                                                  covariance_variants)

    train = component_moments(model, X_train, train_thetas)
    floor = float((model.structure_options or {}).get("variance_floor", 1e-6))
    if groups is None:
        groups = {"all": list(range(len(X_held)))}
        groups.update({name: [i] for i, name in enumerate(held_names)})
    out = {"feature_names": list(encoder.feature_names_), "structure": model.structure,
           "shrinkage": float((model.structure_options or {}).get("shrinkage", 0.0)),
           "train_effective_frames": _finite(train.totals), "groups": {}}
    train_frames = np.concatenate(X_train)
    for name, idx in groups.items():
        if not idx:
            continue
        held = component_moments(model, [X_held[i] for i in idx], np.asarray(held_thetas)[idx])
        own = attribute_log_likelihood(model, held)
        variants = covariance_variants(model, train, held, train_frames, variance_floor=floor,
                                       shrinkages=VARIANT_SHRINKAGES)
        out["groups"][name] = {
            "takes": [held_names[i] for i in idx], "n_frames": held.n_frames,
            "log_likelihood_per_frame": own.log_likelihood, "emission_per_frame": own.emission,
            "rotated": own.rotated, "per_dimension": _finite(own.per_dimension),
            "variants": {k: {"emission_per_frame": v.emission, "per_dimension": _finite(v.per_dimension),
                             "failed": v.failed, "rotated": v.rotated} for k, v in variants.items()},
        }
    return out
