"""The hooks for extra terms of the ML trajectory: penalties (e.g. planted feet) and priors.

A penalty is a callable ``penalty(Y, free) -> (H, g)``: its quadratic model
0.5 x' H x - g' x about the current pose vectors ``Y`` (T, D), in the unknowns
x = ``Y[:, free]`` flattened row-major (H sparse (T n_free, T n_free), coupling frames t and
t+1 at most, so the system stays banded).  It is added to the normal equations and
re-linearised after every solve (Gauss-Newton), to the fixed point of
:class:`~sdtg.synthesis.mlpg.fixed_point.TrajectorySolver`.
:class:`sdtg.synthesis.planted_feet.PlantedFeet` is one.  A penalty may declare ``reach``, the
frames apart its terms couple (default 1: frames t and t+1).  A penalty may also offer
``frame_blocks(Y, free) -> (terms, g)``, the same H as a list of
:class:`~sdtg.synthesis.mlpg.band.FrameBlocks` (its dense per-frame blocks), which the banded
solve adds straight into the band (no ``scipy.sparse`` product or conversion).

A prior is an exact quadratic term, the same at every solve: ``prior.normal_equations(T, free)
-> (H, g)`` is added to the normal equations from the first solve on; its ``reach`` is the frames
apart it couples (e.g. 2 for a second difference), and its H's farthest nonzero from the diagonal
sets how wide a band the solvers factor.
:meth:`sdtg.synthesis.accelerations.StateAccelerations.prior` makes one (Tokuda et al.'s
delta-delta window as a side model).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.sparse as sp

from sdtg.synthesis.mlpg.band import FrameBlocks
from sdtg.synthesis.mlpg.solvers import sparse_to_banded


class Penalty(Protocol):
    """An extra cost on the trajectory, as its Gauss-Newton model about ``Y``."""

    def __call__(self, Y: np.ndarray, free: np.ndarray) -> tuple[sp.spmatrix, np.ndarray]:
        """(H, g) of the cost 0.5 x' H x - g' x + const about ``Y`` (T, D), x = Y[:, free]."""


class Prior(Protocol):
    """An exact quadratic term of the trajectory's objective, ``-0.5 x' H x + g' x + const``."""

    #: Frames apart the term couples (2 for a second difference).
    reach: int

    def normal_equations(self, T: int, free: np.ndarray) -> tuple[sp.spmatrix, np.ndarray]:
        """(H (T nF, T nF) sparse, g (T nF,)) in the unknowns x = Y[:, free] flattened row-major."""

    def log_density(self, Y: np.ndarray) -> float:
        """The term's value at pose vectors ``Y`` (T, D), up to a constant: the objective EM climbs."""


class PenaltySum:
    """Several penalties as one: their quadratic models summed (None entries are skipped).

    Parameters
    ----------
    *penalties : Penalty or None
    """

    def __init__(self, *penalties):
        self.penalties = [p for p in penalties if p is not None]
        if not self.penalties:
            raise ValueError("PenaltySum needs at least one penalty")

    @property
    def reach(self) -> int:
        """Frames apart the farthest-reaching penalty couples."""
        return max(int(getattr(p, "reach", 1)) for p in self.penalties)

    def __call__(self, Y, free):
        H, g = self.penalties[0](Y, free)
        for p in self.penalties[1:]:
            Hp, gp = p(Y, free)
            H, g = H + Hp, g + gp
        return H.tocsc(), g

    def frame_blocks(self, Y, free):
        """(terms, g): every penalty's terms (its FrameBlocks, or its sparse H when it offers no
        ``frame_blocks``) and the summed g."""
        terms, g = penalty_terms(self.penalties[0], Y, free)
        for p in self.penalties[1:]:
            tp, gp = penalty_terms(p, Y, free)
            terms, g = terms + tp, g + gp
        return terms, g


def frame_reach(*terms) -> int:
    """Frames apart the normal equations couple: 1 (the difference windows), or more for terms
    that reach further (their ``reach`` attribute; None terms are skipped)."""
    return max([1] + [int(getattr(t, "reach", 1)) for t in terms if t is not None])


def penalty_terms(penalty: Penalty, Y: np.ndarray, free: np.ndarray) -> tuple[list, np.ndarray]:
    """(terms, g) of ``penalty`` about ``Y``: its ``frame_blocks`` where it has them, else [its sparse H]."""
    if hasattr(penalty, "frame_blocks"):
        return penalty.frame_blocks(Y, free)
    H, g = penalty(Y, free)
    return [H], g


def add_penalty_to_band(ab: np.ndarray, b: np.ndarray, penalty: Penalty, Y: np.ndarray, free: np.ndarray):
    """Add ``penalty``'s quadratic model about ``Y`` to the banded normal equations (ab, b).

    Parameters
    ----------
    ab : ndarray (u + 1, T nF)
        W' P W in lower banded storage; H is added in place.
    b : ndarray (T nF,)
    penalty : Penalty
    Y : ndarray (T, D)
        Pose vectors to linearise at (the previous solution).
    free : ndarray of int (nF,)
        The unknown dims of each frame.

    Returns
    -------
    b + g

    Raises
    ------
    ValueError
        A term reaches farther from the diagonal than the band.
    """
    terms, g = penalty_terms(penalty, Y, free)
    for term in terms:
        if isinstance(term, FrameBlocks):
            term.add_to_band(ab)
        else:
            ab += sparse_to_banded(term, ab.shape[0] - 1)
    return b + g
