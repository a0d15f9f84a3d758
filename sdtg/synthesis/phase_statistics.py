"""Statistics per state and part of its hold, learned along the training takes' Viterbi paths.

The side models of synthesis (:class:`~sdtg.synthesis.contacts.StateContacts`,
:class:`~sdtg.synthesis.accelerations.StateAccelerations`,
:class:`~sdtg.synthesis.keypose.PhaseKeyPoses`) all read a per-frame quantity of the training
takes off their Viterbi paths, grouped by state and by the part of the state's hold the frame is
in (:func:`~sdtg.synthesis.contacts.hold_bins`).  :func:`phase_regression` fits each group's
mean as a line in the style (as the model's means are), with its residual variance, and lets a
sparse group fall back on its state's, a sparse state on all states'.
"""
from __future__ import annotations

import numpy as np


def group_regression(a: np.ndarray, z: np.ndarray, groups: np.ndarray, n_groups: int):
    """Per group: least-squares coefficients of ``a`` on ``z``, residual variances, sample counts.

    Groups whose regressors do not span ``z`` (e.g. every sample at one style) fall back to the
    last (constant) column alone, so a style slope is fitted only where styles were seen.

    Parameters
    ----------
    a : ndarray (n, d)
        Samples.
    z : ndarray (n, P + 1)
        Regressors, the last column 1.
    groups : ndarray of int (n,)
    n_groups : int

    Returns
    -------
    coef : ndarray (n_groups, d, P + 1)
    var : ndarray (n_groups, d)
        Mean squared residual (NaN for an empty group).
    counts : ndarray (n_groups,)
    """
    P1, d = z.shape[1], a.shape[1]
    counts = np.bincount(groups, minlength=n_groups).astype(float)
    zz = np.zeros((n_groups, P1, P1))
    np.add.at(zz, groups, z[:, :, None] * z[:, None, :])
    za = np.zeros((n_groups, P1, d))
    np.add.at(za, groups, z[:, :, None] * a[:, None, :])
    aa = np.zeros((n_groups, d))
    np.add.at(aa, groups, a * a)
    coef = np.zeros((n_groups, d, P1))
    full = np.linalg.matrix_rank(zz, hermitian=True) == P1 if P1 > 1 else counts > 0
    if full.any():
        coef[full] = np.swapaxes(np.linalg.solve(zz[full], za[full]), 1, 2)
    const = ~full & (counts > 0)          # the constant column only: the group's mean
    coef[const, :, -1] = za[const, -1, :] / counts[const, None]
    # residual sum of squares: sum a^2 - 2 c' sum z a + c' (sum z z') c, per dim
    rss = aa - 2 * np.einsum("gdp,gpd->gd", coef, za) + np.einsum("gdp,gpq,gdq->gd", coef, zz, coef)
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.where(counts[:, None] > 0, np.maximum(rss, 0.0) / counts[:, None], np.nan)
    return coef, var, counts


def phase_regression(a: np.ndarray, z: np.ndarray, states: np.ndarray, bins: np.ndarray, n_states: int,
                     n_bins: int, min_samples: int, binned: np.ndarray | None = None):
    """:func:`group_regression` per (state, part of hold), with fall-backs for sparse groups.

    A (state, part) group with fewer than ``min_samples`` samples takes its state's regression
    over all parts; a state with fewer, the regression over every sample.  With ``binned``, only
    the samples it marks enter the (state, part) groups (e.g. :func:`~sdtg.synthesis.contacts.passing_frames`:
    frames whose part of the hold is their phase); every sample enters its state's and the pooled one.

    Parameters
    ----------
    a, z : ndarray (n, d), (n, P + 1)
    states, bins : ndarray of int (n,)
        Each sample's state and part of its hold.
    n_states, n_bins, min_samples : int
    binned : ndarray of bool (n,), optional
        The samples of the per-part groups; None: all.

    Returns
    -------
    coef : ndarray (n_states, n_bins, d, P + 1)
    var : ndarray (n_states, n_bins, d)
    counts : ndarray (n_states, n_bins)
        Samples of each group before any fall-back.
    """
    if binned is None:
        coef, var, counts = group_regression(a, z, states * n_bins + bins, n_states * n_bins)
    else:
        binned = np.asarray(binned, dtype=bool)
        if binned.shape != states.shape:
            raise ValueError(f"binned must mark each of the {states.size} samples; got shape {binned.shape}")
        coef, var, counts = group_regression(a[binned], z[binned], (states * n_bins + bins)[binned],
                                             n_states * n_bins)
    state_coef, state_var, state_counts = group_regression(a, z, states, n_states)
    all_coef, all_var, _ = group_regression(a, z, np.zeros_like(states), 1)
    sparse_state = state_counts < min_samples
    state_coef[sparse_state], state_var[sparse_state] = all_coef[0], all_var[0]
    sparse = counts < min_samples
    owner = np.arange(n_states * n_bins) // n_bins
    coef[sparse], var[sparse] = state_coef[owner[sparse]], state_var[owner[sparse]]
    d, P1 = a.shape[1], z.shape[1]
    return (coef.reshape(n_states, n_bins, d, P1), var.reshape(n_states, n_bins, d),
            counts.reshape(n_states, n_bins))


def lines_at(coefficients: np.ndarray, style, name: str = "theta") -> np.ndarray:
    """The lines :func:`phase_regression` fitted, ``coefficients`` (..., P + 1), evaluated at ``style`` (P,).

    Raises
    ------
    ValueError
        ``style`` has not P values (the message names it ``name``).
    """
    theta = np.atleast_1d(np.asarray(style, dtype=float)).ravel()
    P1 = coefficients.shape[-1]
    if theta.shape != (P1 - 1,):
        raise ValueError(f"{name} must have {P1 - 1} value(s); got {theta.size}")
    return coefficients @ np.append(theta, 1.0)
