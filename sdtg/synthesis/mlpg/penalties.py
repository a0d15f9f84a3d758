"""The hook for extra costs on the ML trajectory (e.g. planted feet).

A penalty is a callable ``penalty(Y, free) -> (H, g)``: its quadratic model
0.5 x' H x - g' x about the current pose vectors ``Y`` (T, D), in the unknowns
x = ``Y[:, free]`` flattened row-major (H sparse (T n_free, T n_free), coupling frames t and
t+1 at most, so the system stays banded).  It is added to the normal equations and
re-linearised after every solve (Gauss-Newton), to the fixed point of
:class:`~sdtg.synthesis.mlpg.fixed_point.TrajectorySolver`.
:class:`sdtg.synthesis.planted_feet.PlantedFeet` is one.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.sparse as sp


class Penalty(Protocol):
    """An extra cost on the trajectory, as its Gauss-Newton model about ``Y``."""

    def __call__(self, Y: np.ndarray, free: np.ndarray) -> tuple[sp.spmatrix, np.ndarray]:
        """(H, g) of the cost 0.5 x' H x - g' x + const about ``Y`` (T, D), x = Y[:, free]."""


def add_penalty(A, b, penalty: Penalty, Y: np.ndarray, free: np.ndarray):
    """The normal equations (A, b) with ``penalty``'s quadratic model about ``Y`` added.

    Parameters
    ----------
    A : sparse (T nF, T nF)
    b : ndarray (T nF,)
    penalty : Penalty
    Y : ndarray (T, D)
        Pose vectors to linearise at (the previous solution).
    free : ndarray of int (nF,)
        The unknown dims of each frame.

    Returns
    -------
    A + H (CSC), b + g
    """
    H, g = penalty(Y, free)
    return (A + H).tocsc(), b + g
