"""The states' means per part of their hold: a static-window mean that rises and falls (issue 21).

With four states per gait cycle one state spans a whole swing of a foot.  The ML trajectory
observes that state's one mean pose, half-way up the swing, on every frame of its hold, and
only the (first-difference) velocity means say that the foot goes up and comes down again: the
trajectory flattens the swing (on the shared Bandai walks, DTG N = 4, the ankle rose to a median
0.50x the captures' clearance; diag 0.28x).  :class:`~sdtg.synthesis.keypose.PhaseKeyPoses`
fixed the same for the keypose method by a key pose per part of each hold.

:class:`PhaseMeans` is its analogue for the ML trajectory, beside the delta-delta side model of
:class:`~sdtg.synthesis.accelerations.StateAccelerations`: per state j and part b of its hold
(:func:`~sdtg.synthesis.contacts.hold_bins`) the mean residual of the training frames from the
state's dominant component mean, linear in the style as the model's means are,

    r_(j, b)(theta) = mean over frames t of (j, b) of  y_t - Z_(j, m*) [theta; 1],

learned along the training takes' Viterbi paths (:func:`~sdtg.synthesis.phase_statistics.phase_regression`).
Frame t of a synthesis then observes every component of its state at the mean shifted by its
part's residual, with the component's own covariance:

    sum_t log N(y_t; Z_(q_t, m) Omega + r_(q_t, b_t)(theta), Sigma_(q_t, m)),

so with the dominant component each frame's mean is the mean training pose of its part of the
hold, and the swing a state spans gets its rise, its peak and its fall.  Those means are steps, one
per part; with ``interpolate`` each frame's mean is instead the straight line between the parts'
means placed at their parts' middle frames (across state boundaries too), so the means the
trajectory follows have no steps where one part gives way to the next.  The objective stays
exactly quadratic (the means move, the precisions do not): :func:`~sdtg.synthesis.mlpg.mlpg_trajectory`
takes the residuals as ``mean_offsets``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdtg.synthesis.contacts import PHASE_BINS, hold_bins, passing_frames
from sdtg.synthesis.phase_statistics import lines_at, phase_regression
from sdtg.synthesis.visit_context import context_groups, context_lines, run_contexts

#: Fewest training frames a part of a hold needs for its own mean; sparser parts take the state's.
MIN_FRAMES = 3


@dataclass
class PhaseMeans:
    """Mean residuals from the states' dominant component means, per state and part of hold.

    Attributes
    ----------
    coefficients : ndarray (N, B, D, P + 1)
        The residual of state j, part b at style theta is ``coefficients[j, b] @ [theta, 1]``
        (feature units): the least-squares line through the residuals of that part's training
        frames (their mean where only one style was seen).
    counts : ndarray (N, B)
        Training frames behind each line before any fall-back (a part with fewer than
        ``min_frames`` takes its state's line over all its parts; 0: never visited).
    interpolate : bool
        :meth:`frame_offsets` makes the frames' means (their state's mean plus its part's residual) a
        straight line between the parts' middle frames instead of one step per part.
    context_keys : ndarray of int (G, 3), optional
        With ``learn(context=True)``: the visit contexts (state before the run, state, state after;
        :data:`~sdtg.synthesis.visit_context.UNKNOWN` = any) seen in training, sorted.  A frame of a
        synthesis takes the line of the most specific context of its run seen in at least
        ``min_frames`` training frames of its part (:func:`~sdtg.synthesis.visit_context.context_lookup_keys`),
        else its state's.  None: the states' lines only.
    context_coefficients : ndarray (G, B, D, P + 1), optional
        The lines per context and part (where that part had any training frame).
    context_counts : ndarray (G, B), optional
        Training frames behind each context's part.
    min_frames : int
        Fewest training frames a context's part needs to be used.
    min_part_frames : float
        The least frames per part of a hold (:func:`~sdtg.synthesis.contacts.hold_bins`), in
        learning and lookup alike: a hold too short for B parts of that many frames has fewer
        (a state held 1-2 frames one mean, not a different "third" on every frame); 0: always B.
    """

    coefficients: np.ndarray
    counts: np.ndarray
    interpolate: bool = False
    context_keys: np.ndarray | None = None
    context_coefficients: np.ndarray | None = None
    context_counts: np.ndarray | None = None
    min_frames: int = MIN_FRAMES
    min_part_frames: float = 0.0

    def __post_init__(self):
        self.coefficients = np.asarray(self.coefficients, dtype=float)
        self.counts = np.asarray(self.counts, dtype=float)
        self.interpolate = bool(self.interpolate)
        if self.coefficients.ndim != 4 or self.counts.shape != self.coefficients.shape[:2]:
            raise ValueError(f"PhaseMeans: coefficients must be (N, B, D, P+1) and counts (N, B); got "
                             f"{self.coefficients.shape}, {self.counts.shape}")
        if not np.isfinite(self.coefficients).all():
            raise ValueError("PhaseMeans: coefficients must be finite")
        if self.context_keys is not None:
            self.context_keys = np.asarray(self.context_keys, dtype=int).reshape(-1, 3)
            self.context_coefficients = np.asarray(self.context_coefficients, dtype=float)
            self.context_counts = np.asarray(self.context_counts, dtype=float)
            G = len(self.context_keys)
            if (self.context_coefficients.shape != (G, *self.coefficients.shape[1:])
                    or self.context_counts.shape != (G, self.coefficients.shape[1])):
                raise ValueError(f"PhaseMeans: context_coefficients must be (G, B, D, P+1) = "
                                 f"({G}, {', '.join(map(str, self.coefficients.shape[1:]))}) and context_counts "
                                 f"(G, B); got {self.context_coefficients.shape}, {self.context_counts.shape}")
            if not np.isfinite(self.context_coefficients).all():
                raise ValueError("PhaseMeans: context_coefficients must be finite")

    @property
    def n_bins(self) -> int:
        """B, the parts of each state's hold with their own mean."""
        return self.coefficients.shape[1]

    @classmethod
    def learn(cls, model, sequences, styles, *, phase_bins: int = PHASE_BINS,
              min_frames: int = MIN_FRAMES, interpolate: bool = False, passes_only: bool = True,
              context: bool = False, min_part_frames: float = 0.0) -> "PhaseMeans":
        """The mean residual of each state's parts of hold, along the training takes' Viterbi paths.

        Parameters
        ----------
        model : StyleHMM
            Fitted on ``sequences`` with ``styles``.
        sequences : list of ndarray (T_k, D)
            The training pose vectors (``encoder.transform`` of the takes).
        styles : array-like (K, P) or (K,)
        phase_bins : int
            Parts per hold (:func:`~sdtg.synthesis.contacts.hold_bins`); 1: one residual per state
            (its line over all its frames, against its dominant component's).
        min_frames : int
            A part with fewer training frames takes its state's residual (a state with fewer, the
            pooled one of all states).
        interpolate : bool
            The attribute.
        passes_only : bool
            Learn each part's residual from the frames of whole passes through the state only
            (:func:`~sdtg.synthesis.contacts.passing_frames`): a take's first and last run and a
            path's returns into the state it came from lie at another phase of the gait than their
            part of the hold says, and their average blurred a swing's peak into its fall (a
            falling foot drops in 2-3 frames where the next state's first part mixes passes and
            returns).  False: every frame of every run (as before).
        context : bool
            Also learn the lines per visit context (the states before and after the run,
            :mod:`~sdtg.synthesis.visit_context`), so a state the training takes visit in two parts
            of their cycle gives each visit its own means rather than their blend.
        min_part_frames : float
            The attribute.

        Returns
        -------
        PhaseMeans
        """
        sequences = list(sequences)
        S = np.asarray(styles, dtype=float).reshape(len(sequences), -1)
        paths = [np.asarray(model.predict(x, s), dtype=int) for x, s in zip(sequences, S)]
        return cls.from_paths(model, paths, sequences, S, phase_bins=phase_bins, min_frames=min_frames,
                              interpolate=interpolate, passes_only=passes_only, context=context,
                              min_part_frames=min_part_frames)

    @classmethod
    def from_paths(cls, model, paths, sequences, styles, *, phase_bins: int = PHASE_BINS,
                   min_frames: int = MIN_FRAMES, interpolate: bool = False, passes_only: bool = True,
                   context: bool = False, min_part_frames: float = 0.0) -> "PhaseMeans":
        """:meth:`learn` along given state paths (one per sequence)."""
        if isinstance(phase_bins, bool) or int(phase_bins) != phase_bins or phase_bins < 1:
            raise ValueError(f"phase_bins must be an integer >= 1; got {phase_bins!r}")
        B = int(phase_bins)
        S = np.asarray(styles, dtype=float).reshape(len(sequences), -1)
        dominant = model.means_[np.arange(model.n_states), np.argmax(model.weights_, axis=1)]   # (N, D, P+1)
        if S.shape[1] + 1 != dominant.shape[-1]:
            raise ValueError(f"styles have {S.shape[1]} value(s) each; the model's means take {dominant.shape[-1] - 1}")
        residuals, z, states, bins, passes, contexts = [], [], [], [], [], []
        for q, x, s in zip(paths, sequences, S):
            q, x = np.asarray(q, dtype=int), np.asarray(x, dtype=float)
            if len(q) != len(x):
                raise ValueError(f"a path has {len(q)} frames, its sequence {len(x)}")
            omega = np.append(s, 1.0)
            residuals.append(x - dominant[q] @ omega)
            z.append(np.broadcast_to(omega, (len(x), omega.size)))
            states.append(q)
            bins.append(hold_bins(q, B, min_part_frames))
            passes.append(passing_frames(q) if passes_only else np.ones(q.size, dtype=bool))
            contexts.append(run_contexts(q))       # per take: a take's first run has no predecessor
        r, zz, b = np.concatenate(residuals), np.concatenate(z), np.concatenate(bins)
        coef, _, counts = phase_regression(r, zz, np.concatenate(states), b, model.n_states, B, min_frames,
                                           binned=np.concatenate(passes))
        if not context:
            return cls(coef, counts, interpolate, min_frames=min_frames, min_part_frames=float(min_part_frames))
        keys, ccoef, ccounts = context_lines(r, zz, np.concatenate(contexts), b, B)
        return cls(coef, counts, interpolate, keys, ccoef, ccounts, min_frames, float(min_part_frames))

    def residuals(self, theta) -> np.ndarray:
        """(N, B, D): the residuals at style ``theta`` (P,)."""
        return lines_at(self.coefficients, theta)

    def frame_offsets(self, states, theta, base=None) -> np.ndarray:
        """(T, D): each frame's residual, its state's at its part of the hold, at style ``theta`` (P,)
        or at each frame's own style ``theta`` (T, P).

        With ``interpolate``, ``base`` (T, D), the frames' own means (their state's dominant component
        mean), is needed: the offsets are then those that put each frame's mean on the straight line
        between the parts' means (``base + residual`` averaged over each part's frames, placed at the
        part's middle frame), held flat before the first part's middle and after the last's.
        """
        steps = self._steps(states, theta)
        if not self.interpolate:
            return steps
        if base is None:
            raise ValueError("PhaseMeans(interpolate=True).frame_offsets needs base, the frames' own means (T, D)")
        base = np.asarray(base, dtype=float)
        if base.shape != steps.shape:
            raise ValueError(f"base must be (T, D) = {steps.shape}; got {base.shape}")
        q = np.asarray(states, dtype=int).ravel()
        part = q * self.n_bins + hold_bins(q, self.n_bins, self.min_part_frames)
        starts = np.r_[0, np.flatnonzero(np.diff(part)) + 1]
        ends = np.r_[starts[1:], q.size]
        centres = 0.5 * (starts + ends - 1)
        means = np.add.reduceat(base + steps, starts, axis=0) / (ends - starts)[:, None]
        return _piecewise_linear(centres, means, np.arange(q.size)) - base

    def _steps(self, states, theta) -> np.ndarray:
        """(T, D): each frame's own part's residual (the means as steps)."""
        q = np.asarray(states, dtype=int).ravel()
        N = self.coefficients.shape[0]
        if q.size == 0 or q.min() < 0 or q.max() >= N:
            raise ValueError(f"states must be frames of states 0..{N - 1}; got {q.size} frames")
        b = hold_bins(q, self.n_bins, self.min_part_frames)
        th = np.asarray(theta, dtype=float)
        P1 = self.coefficients.shape[-1]
        if th.ndim == 2 and th.shape != (q.size, P1 - 1):
            raise ValueError(f"a per-frame theta must be (T, P) = ({q.size}, {P1 - 1}); got {th.shape}")
        group = self._context_groups(q, b)
        if th.ndim == 2:
            lines = self.coefficients[q, b]
            if group is not None:
                use = group >= 0
                lines = np.where(use[:, None, None], self.context_coefficients[np.maximum(group, 0), b], lines)
            return np.einsum("tdp,tp->td", lines, np.column_stack([th, np.ones(q.size)]))
        out = self.residuals(theta)[q, b]
        if group is not None and (group >= 0).any():
            use = group >= 0
            out[use] = lines_at(self.context_coefficients[group[use], b[use]], theta)
        return out

    def _context_groups(self, q: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """(T,) index into ``context_keys`` of each frame's context line (-1: its state's); None without."""
        if self.context_keys is None or len(self.context_keys) == 0:
            return None
        return context_groups(self.context_keys, self.context_counts, self.min_frames,
                              self.coefficients.shape[0], q, b)

    def to_dict(self) -> dict:
        """JSON-ready form (nested lists)."""
        out = {"counts": self.counts.tolist(), "coefficients": self.coefficients.tolist(),
               "interpolate": self.interpolate, "min_frames": self.min_frames,
               "min_part_frames": self.min_part_frames}
        if self.context_keys is not None:
            out.update(context_keys=self.context_keys.tolist(), context_counts=self.context_counts.tolist(),
                       context_coefficients=self.context_coefficients.tolist())
        return out


def _piecewise_linear(knots: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(len(at), D): the straight lines through ``values`` (K, D) at increasing ``knots`` (K,), flat
    outside them (np.interp, every column at once)."""
    if knots.size == 1:
        return np.repeat(values, at.size, axis=0)
    k = np.clip(np.searchsorted(knots, at, side="right") - 1, 0, knots.size - 2)
    w = np.clip((at - knots[k]) / (knots[k + 1] - knots[k]), 0.0, 1.0)[:, None]
    return (1.0 - w) * values[k] + w * values[k + 1]
