"""Parameters handed to a StyleHMM rather than fitted: :meth:`StyleHMM.from_params` and warm starts.

Both take pi, A, w, Z and Sigma from the caller, so both check them the same way before any
work: shapes agree with each other (and, for a warm start, with the training data),
probabilities are finite, non-negative and sum to 1, means are finite, every covariance is a
:class:`~sdtg.structure.StructuredGaussian` of the right dimension.
"""
from __future__ import annotations

import numpy as np

from sdtg.structure import StructuredGaussian

#: Probabilities must sum to 1 within this (absolute) tolerance.
PROBABILITY_TOLERANCE = 1e-8


def check_probabilities(name: str, value, shape: tuple, origin: str) -> np.ndarray:
    """``value`` as a float array of ``shape``, finite, non-negative, rows summing to 1.

    ``origin`` says where ``shape`` comes from, for the error message.
    """
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape} ({origin}); got {a.shape}")
    if not np.isfinite(a).all() or (a < 0).any() or \
            not np.allclose(a.sum(axis=-1), 1.0, atol=PROBABILITY_TOLERANCE):
        raise ValueError(f"{name} must be finite, non-negative, and sum to 1 along its last axis")
    return a


def check_means(value, shape: tuple, origin: str) -> np.ndarray:
    """Z = [W, mu] as a finite float array of ``shape`` (N, M, D, P+1)."""
    Z = np.asarray(value, dtype=float)
    if Z.shape != shape:
        raise ValueError(f"means must have shape {shape} (N, M, D, P+1 {origin}); got {Z.shape}")
    if not np.isfinite(Z).all():
        raise ValueError("means contains NaN or inf")
    return Z


def check_structured_covariances(covariances, N: int, M: int, D: int) -> list:
    """N lists of M :class:`StructuredGaussian` of dimension D, as a new nested list."""
    if not (isinstance(covariances, (list, tuple)) and len(covariances) == N
            and all(isinstance(row, (list, tuple)) and len(row) == M for row in covariances)):
        raise ValueError(f"covariances must be {N} lists of {M} StructuredGaussian")
    for row in covariances:
        for g in row:
            if not isinstance(g, StructuredGaussian) or g.dim != D:
                raise ValueError(f"every covariance must be a StructuredGaussian of dimension {D}")
    return [list(row) for row in covariances]


def covariances_from(covariances, structure: str, N: int, M: int, D: int) -> list:
    """Nested list of StructuredGaussian from dense/diagonal arrays or a nested list."""
    if isinstance(covariances, (list, tuple)) and covariances and \
            isinstance(covariances[0], (list, tuple)) and covariances[0] and \
            isinstance(covariances[0][0], StructuredGaussian):
        return check_structured_covariances(covariances, N, M, D)
    C = np.asarray(covariances, dtype=float)
    if structure == "diag" and C.shape == (N, M, D):
        C = C[..., None] * np.eye(D)
    if C.shape != (N, M, D, D):
        raise ValueError(f"covariances must have shape {(N, M, D, D)}"
                         + (f" or {(N, M, D)}" if structure == "diag" else "") + f"; got {C.shape}")
    if structure == "full":
        return [[StructuredGaussian.from_dense(C[j, m]) for m in range(M)] for j in range(N)]
    if structure == "diag":
        off = C * (1 - np.eye(D))
        if np.any(off != 0):
            raise ValueError("structure='diag' needs diagonal covariances; found off-diagonal entries")
        return [[StructuredGaussian("diag", D, [np.array([d]) for d in range(D)], [],
                                    [C[j, m, d, d].reshape(1, 1) for d in range(D)], [])
                 for m in range(M)] for j in range(N)]
    raise ValueError(f"dense covariances are accepted for structure 'full' or 'diag'; for "
                     f"{structure!r} pass N lists of M StructuredGaussian")


def check_warm_start(model, given: str, D: int, P: int) -> dict:
    """The parameters a fit keeps from ``model`` (letters ``given``), checked against the data.

    Parameters
    ----------
    model : StyleHMM
        Its ``startprob_``, ``transmat_``, ``weights_``, ``means_``, ``covariances_`` for the
        letters ``s``, ``t``, ``w``, ``m``, ``c`` in ``given``.
    given : str
        Letters of the parameters not initialised by the fit.
    D, P : int
        Feature and style dimensions of the training data.

    Returns
    -------
    dict
        Attribute name -> the checked value (float arrays; a new nested list of covariances).

    Raises
    ------
    ValueError
        Naming the attribute, what was found and what was expected.
    """
    N, M = int(model.n_states), int(model.n_mix)
    origin = f"n_states={N}, n_mix={M} and the training data's D={D}, P={P}: a warm start " \
             f"keeps it since init_params={model.init_params!r}"
    out = {}
    for letter, attr in model.PARAMETER_LETTERS.items():
        if letter not in given:
            continue
        value = getattr(model, attr)
        try:
            if letter == "s":
                out[attr] = check_probabilities("startprob_", value, (N,), origin)
            elif letter == "t":
                out[attr] = check_probabilities("transmat_", value, (N, N), origin)
            elif letter == "w":
                out[attr] = check_probabilities("weights_", value, (N, M), origin)
            elif letter == "m":
                out[attr] = check_means(value, (N, M, D, P + 1), origin)
            else:
                out[attr] = check_structured_covariances(value, N, M, D)
        except ValueError as e:
            raise ValueError(f"warm start (init_params={model.init_params!r} leaves {attr} as given): "
                             f"{e}") from None
    return out
