"""Choosing the covariance prior's strength on held-back frames of the training sequences.

The prior of :mod:`sdtg.structure.prior` has one knob, kappa (pseudo-frames).  It is chosen
like any regularisation strength, by likelihood on data the fit did not see -- and that data
must come from the training sequences only, never from the takes a study holds out to judge
the model: :func:`validation_split` holds back the last ``validation_fraction`` of every
training sequence (its last cycles, for a walk), each candidate kappa is fitted on the rest,
and the kappa of highest validation log-likelihood per frame wins.  The caller then refits on
all training frames with the chosen kappa (:func:`fit_with_chosen_shrinkage` does both).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sdtg.exceptions import FitFailure
from sdtg.model.sequences import training_sequences

#: Candidate kappa (pseudo-frames) when none are given: 0 (maximum likelihood, with the
#: variance floor) and a geometric ladder up to a few hundred frames, past the ~60 effective
#: frames a component of a two-take fit sees.
DEFAULT_SHRINKAGE_GRID = (0.0, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0)
#: Fraction of every training sequence's frames held back for validation by default.
DEFAULT_VALIDATION_FRACTION = 0.25
#: Fewest frames either side of a validation cut (a sequence needs two to have a transition).
MIN_PART_FRAMES = 2


@dataclass
class ShrinkageChoice:
    """The outcome of :func:`choose_shrinkage`.

    Attributes
    ----------
    shrinkage : float
        The chosen kappa: the first grid value of highest validation log-likelihood per frame.
    grid : tuple of float
        The candidates, in the order tried.
    validation_loglik_per_frame : ndarray (len(grid),)
        Log-likelihood per held-back frame of each candidate's fit (NaN where the fit failed).
    failures : list of str
        ``"<kappa>: <reason>"`` for every candidate whose fit failed.
    n_fit_frames, n_validation_frames : int
        Frames the candidates were fitted on and scored on.
    """

    shrinkage: float
    grid: tuple
    validation_loglik_per_frame: np.ndarray
    failures: list = field(default_factory=list)
    n_fit_frames: int = 0
    n_validation_frames: int = 0

    def as_metrics(self) -> dict[str, float]:
        """``shrinkage_chosen`` and ``shrinkage_validation_loglik/<kappa>`` for a metrics logger."""
        out = {"shrinkage_chosen": float(self.shrinkage)}
        for kappa, value in zip(self.grid, self.validation_loglik_per_frame):
            out[f"shrinkage_validation_loglik/{kappa:g}"] = float(value)
        return out


def validation_split(sequences, fraction: float = DEFAULT_VALIDATION_FRACTION):
    """Each sequence cut in two: its first frames to fit, its last ``fraction`` to validate.

    Parameters
    ----------
    sequences : list of ndarray (T_k, D)
    fraction : float in (0, 1)
        Share of each sequence's frames held back, rounded to whole frames, at least
        :data:`MIN_PART_FRAMES` on each side.

    Returns
    -------
    fit_parts, validation_parts : list of ndarray

    Raises
    ------
    ValueError
        For a fraction outside (0, 1) or a sequence too short to leave
        :data:`MIN_PART_FRAMES` frames on each side.
    """
    if not (isinstance(fraction, (int, float)) and 0.0 < float(fraction) < 1.0):
        raise ValueError(f"validation_fraction must be a number in (0, 1); got {fraction!r}")
    fit_parts, held = [], []
    for k, X in enumerate(sequences):
        T = len(X)
        n_held = int(round(fraction * T))
        if T < 2 * MIN_PART_FRAMES or not MIN_PART_FRAMES <= n_held <= T - MIN_PART_FRAMES:
            raise ValueError(f"sequence {k} has {T} frames: too short to hold back {fraction:g} of them and "
                             f"keep {MIN_PART_FRAMES} frames on each side")
        fit_parts.append(X[:T - n_held])
        held.append(X[T - n_held:])
    return fit_parts, held


def _with_shrinkage(model, kappa: float):
    """A fresh, unfitted copy of ``model``'s hyper-parameters with ``structure_options['shrinkage'] = kappa``."""
    params = model.get_params()
    params["structure_options"] = {**(params.get("structure_options") or {}), "shrinkage": float(kappa)}
    params["callback"] = None
    return type(model)(**params)


def choose_shrinkage(model, sequences, styles, grid=DEFAULT_SHRINKAGE_GRID,
                     validation_fraction: float = DEFAULT_VALIDATION_FRACTION, lengths=None) -> ShrinkageChoice:
    """The prior strength kappa that best predicts held-back frames of the training sequences.

    Parameters
    ----------
    model : StyleHMM
        Its hyper-parameters are used (``structure_options['shrinkage']`` is replaced by each
        candidate); it is not fitted or changed.
    sequences, styles, lengths
        The training data, as for :meth:`StyleHMM.fit`.
    grid : sequence of float
        Candidate kappa >= 0 (0: maximum likelihood).
    validation_fraction : float in (0, 1)
        Share of each sequence held back (its last frames; :func:`validation_split`).

    Returns
    -------
    ShrinkageChoice

    Raises
    ------
    ValueError
        For an empty grid, a negative or non-finite candidate, or sequences too short to split.
    FitFailure
        The first candidate's failure, if every candidate's fit failed.
    """
    grid = tuple(float(k) for k in grid)
    if not grid or any(not math.isfinite(k) or k < 0 for k in grid):
        raise ValueError(f"grid must be a non-empty sequence of finite kappa >= 0; got {grid!r}")
    seqs, styles = training_sequences(sequences, styles, lengths)
    fit_parts, held = validation_split(seqs, validation_fraction)
    n_held = sum(len(x) for x in held)
    scores = np.full(len(grid), np.nan)
    failures, first_failure = [], None
    for i, kappa in enumerate(grid):
        candidate = _with_shrinkage(model, kappa)
        try:
            candidate.fit(fit_parts, styles)
            scores[i] = candidate.score(held, styles) / n_held
        except FitFailure as exc:
            failures.append(f"{kappa:g}: {exc.reason}: {exc}")
            first_failure = first_failure or exc
    finite = np.isfinite(scores)
    if not finite.any():
        raise first_failure
    best = int(np.flatnonzero(scores == scores[finite].max())[0])
    return ShrinkageChoice(grid[best], grid, scores, failures, sum(len(x) for x in fit_parts), n_held)


def fit_with_chosen_shrinkage(model, sequences, styles, grid=DEFAULT_SHRINKAGE_GRID,
                              validation_fraction: float = DEFAULT_VALIDATION_FRACTION, lengths=None):
    """:func:`choose_shrinkage`, then ``model`` refitted on all frames with the chosen kappa.

    ``model.structure_options['shrinkage']`` is set to the choice before the fit (so a saved
    model records the kappa it was fitted with).

    Returns
    -------
    model : StyleHMM
        Fitted in place.
    choice : ShrinkageChoice
    """
    choice = choose_shrinkage(model, sequences, styles, grid, validation_fraction, lengths)
    model.set_params(structure_options={**(model.structure_options or {}), "shrinkage": choice.shrinkage})
    model.fit(sequences, styles, lengths)
    return model, choice
