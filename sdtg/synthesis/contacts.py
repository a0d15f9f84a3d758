"""Which feet each HMM state puts down: per-state foot contact probabilities.

The HMM states know when a foot is down: :class:`StateContacts` holds, for every state, the
fraction of its training frames in which each foot was in contact (the training takes' Viterbi
paths against their detected contacts, :func:`sdtg.motion.contact.state_contact_probabilities`),
and optionally the same per part of each state's hold (:func:`hold_bins`).  Its
:meth:`~StateContacts.frame_weights` are the weights of the planted-feet penalty
(:class:`sdtg.synthesis.planted_feet.PlantedFeet`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Parts of a state's hold with their own contact probabilities: with one per state, the 4-state
#: cycles' double-support states left the landing foot free (2 of 15 runs beyond 1.5x the captures'
#: slide); with thirds all 45 runs of 5 real pairs x N = 4, 8, 16 are within it (docs/mlpg.md).
PHASE_BINS = 3
#: Fewest training frames a part of a hold needs for its own contact line (``phase_lines``); sparser
#: parts take their state's line, as the other side models' parts do.
MIN_LINE_FRAMES = 3


@dataclass
class StateContacts:
    """Per-state foot contact probabilities of a fitted StyleHMM.

    Attributes
    ----------
    probabilities : ndarray (N, F)
        P[j, f]: fraction of state j's training frames with foot f in contact (NaN: never visited).
    feet : tuple of str
        Foot joint names of the encoder's skeleton, in the columns' order.
    soft : bool
        How :meth:`frame_weights` weighs a frame pair: False (default) 1 where both frames'
        states put the foot down, True the smaller of their probabilities.
    phase_probabilities : ndarray (N, B, F) or None
        The same per part of a state's hold: bin b holds the frames whose position in their
        run of the state, (i + 0.5) / run length, lies in [b / B, (b + 1) / B).  A coarse state
        that spans a touch-down (double support) is then down only in its part where the foot
        is.  NaN (a bin never visited) falls back to ``probabilities``.
    phase_lines : ndarray (N, B, F, P + 1) or None
        The same as lines in the style: the probability of part b of state j at style theta is
        ``phase_lines[j, b] @ [theta, 1]`` clipped to [0, 1] (the least-squares line through
        the part's frames' contacts against their takes' styles, as the model's means are;
        :func:`~sdtg.synthesis.phase_statistics.phase_regression`).  Two styles that land at
        different parts of one state's hold (a foot down in the first third of a state at one
        style, still falling at the other) then plant it where the style does, not where their
        pool does.  Used where :meth:`frame_probabilities` is given a style; None: the pool.
    min_part_frames : float
        The least frames per part of a hold (:func:`hold_bins`), in learning and lookup alike;
        0: always B parts.
    """

    probabilities: np.ndarray
    feet: tuple
    soft: bool = False
    phase_probabilities: np.ndarray | None = None
    phase_lines: np.ndarray | None = None
    min_part_frames: float = 0.0

    def __post_init__(self):
        P = np.asarray(self.probabilities, dtype=float)
        self.feet = tuple(str(f) for f in self.feet)
        if P.ndim != 2 or P.shape[1] != len(self.feet):
            raise ValueError(f"probabilities must be (n_states, {len(self.feet)}) for feet {list(self.feet)}; "
                             f"got shape {P.shape}")
        finite = P[np.isfinite(P)]
        if finite.size and (finite.min() < 0 or finite.max() > 1):
            raise ValueError(f"probabilities must lie in [0, 1]; got range [{finite.min()}, {finite.max()}]")
        self.probabilities = P
        if self.phase_probabilities is not None:
            Q = np.asarray(self.phase_probabilities, dtype=float)
            if Q.ndim != 3 or Q.shape[0] != P.shape[0] or Q.shape[2] != P.shape[1] or Q.shape[1] < 1:
                raise ValueError(f"phase_probabilities must be (n_states, n_bins, {P.shape[1]}) with "
                                 f"n_states = {P.shape[0]}; got shape {Q.shape}")
            self.phase_probabilities = Q
        if self.phase_lines is not None:
            L = np.asarray(self.phase_lines, dtype=float)
            if L.ndim != 4 or L.shape[0] != P.shape[0] or L.shape[2] != P.shape[1] or L.shape[1] < 1 \
                    or not np.isfinite(L).all():
                raise ValueError(f"phase_lines must be finite, (n_states, n_bins, {P.shape[1]}, P + 1) with "
                                 f"n_states = {P.shape[0]}; got shape {L.shape}")
            self.phase_lines = L

    @classmethod
    def learn(cls, model, encoder, motions, styles, *, use_toes: bool = True, phase_bins: int = PHASE_BINS,
              by_style: bool = True, min_part_frames: float = 0.0, **detector) -> "StateContacts":
        """Estimate them from training motions (their Viterbi paths and detected contacts).

        Parameters
        ----------
        model : StyleHMM
            Fitted on ``encoder.transform(motions)`` with ``styles``.
        encoder : PoseEncoder
            Fitted; contacts are detected on each motion as the encoder decodes it (its joints,
            unit and frame rate), so they line up with the model's frames.
        motions : sequence of Motion
        styles : array-like (n_motions, P) or (n_motions,)
        use_toes : bool
            Treat toe joints as feet where the encoder keeps them.
        phase_bins : int
            B > 1 also learns ``phase_probabilities`` over B parts of each hold (default
            :data:`PHASE_BINS`); 1: one probability per state.
        by_style : bool
            Also learn ``phase_lines`` (the parts' probabilities as lines in the style; with B = 1
            one line per state).  False: the pool over the styles only (as before).
        min_part_frames : float
            The least frames per part of a hold (:func:`hold_bins`); 0: B parts on every hold.
        **detector
            Passed to :func:`sdtg.motion.contact.foot_contacts` (``height_threshold``, ...).
        """
        from sdtg.motion.contact import foot_contacts, foot_joint_names, state_contact_probabilities

        motions = list(motions)
        S = np.asarray(styles, dtype=float).reshape(len(motions), -1)
        X = encoder.transform(motions)
        feet = foot_joint_names(list(encoder.skeleton_.names), use_toes)
        paths, masks = [], []
        for m, x, s in zip(motions, X, S):
            decoded = encoder.inverse_transform(x, **encoder.initial_state(m))
            c = foot_contacts(decoded, feet=feet, **detector)
            paths.append(model.predict(x, s))
            masks.append(np.column_stack([c[f] for f in feet]))
        if int(phase_bins) != phase_bins or phase_bins < 1:
            raise ValueError(f"phase_bins must be an integer >= 1; got {phase_bins!r}")
        phase, lines = None, None
        if by_style:
            from sdtg.synthesis.phase_statistics import phase_regression

            B = int(phase_bins)
            z = np.concatenate([np.broadcast_to(np.append(s, 1.0), (len(q), S.shape[1] + 1)) for q, s in zip(paths, S)])
            q_all = np.concatenate(paths).astype(int)
            lines, _, _ = phase_regression(np.concatenate(masks).astype(float), z, q_all,
                                           np.concatenate([hold_bins(q, B, min_part_frames) for q in paths]), model.n_states, B,
                                           MIN_LINE_FRAMES)
        if phase_bins > 1:
            N, B = model.n_states, int(phase_bins)
            counts, hits = np.zeros((N, B)), np.zeros((N, B, len(feet)))
            for q, c in zip(paths, masks):
                b = hold_bins(q, B, min_part_frames)
                np.add.at(counts, (q, b), 1.0)
                np.add.at(hits, (q, b), c.astype(float))
            with np.errstate(invalid="ignore", divide="ignore"):
                phase = np.where(counts[..., None] > 0, hits / counts[..., None], np.nan)
        return cls(state_contact_probabilities(paths, masks, model.n_states), tuple(feet),
                   phase_probabilities=phase, phase_lines=lines, min_part_frames=float(min_part_frames))

    def frame_probabilities(self, states, style=None) -> np.ndarray:
        """(T, F): each frame's probability that each foot is down (its state's, or its part of the
        hold's where that part was visited; never-visited states 0).

        With ``style`` (P,) or one per frame (T, P) and ``phase_lines``: its part of the hold's line
        at that style, clipped to [0, 1], on frames of visited states (never-visited states 0)."""
        q = np.asarray(states, dtype=int)
        if q.min() < 0 or q.max() >= len(self.probabilities):
            raise ValueError(f"states must lie in 0..{len(self.probabilities) - 1}; got {q.min()}..{q.max()}")
        if style is not None and self.phase_lines is not None:
            return self._style_probabilities(q, style)
        P = self.probabilities[q]
        if self.phase_probabilities is not None:
            by_phase = self.phase_probabilities[q, hold_bins(q, self.phase_probabilities.shape[1], self.min_part_frames)]
            P = np.where(np.isfinite(by_phase), by_phase, P)
        return np.nan_to_num(P, nan=0.0)

    def _style_probabilities(self, q, style) -> np.ndarray:
        """(T, F): :meth:`frame_probabilities` from ``phase_lines`` at ``style`` (P,) or (T, P)."""
        L = self.phase_lines
        P1 = L.shape[-1]
        th = np.asarray(style, dtype=float)
        omega = (np.column_stack([th, np.ones(q.size)]) if th.ndim == 2
                 else np.broadcast_to(np.append(np.atleast_1d(th).ravel(), 1.0), (q.size, th.size + 1)))
        if omega.shape != (q.size, P1):
            raise ValueError(f"style must be {P1 - 1} value(s), or one row of them per frame ({q.size}); "
                             f"got shape {th.shape}")
        lines = L[q, hold_bins(q, L.shape[1], self.min_part_frames)]                              # (T, F, P + 1)
        P = np.clip(np.einsum("tfp,tp->tf", lines, omega), 0.0, 1.0)
        visited = np.isfinite(self.probabilities[q])
        return np.where(visited, P, 0.0)

    def frame_contacts(self, states, threshold: float = 0.5, style=None) -> np.ndarray:
        """(T, F) bool: the frames whose states put each foot down (probability >= ``threshold``;
        at ``style`` as :meth:`frame_probabilities`)."""
        return self.frame_probabilities(states, style) >= threshold

    def frame_weights(self, states, threshold: float = 0.5, style=None) -> np.ndarray:
        """(T - 1, F) weight of each frame pair.

        1 where both frames' states put the foot down (probability >= ``threshold``), else 0;
        with ``soft``, the smaller of the two frames' probabilities (measured worse: it also
        holds back swinging feet, docs/mlpg.md).  ``style``: as :meth:`frame_probabilities`.
        """
        if self.soft:
            P = self.frame_probabilities(states, style)
            return np.minimum(P[:-1], P[1:])
        down = self.frame_contacts(states, threshold, style)
        return (down[:-1] & down[1:]).astype(float)

    def to_dict(self) -> dict:
        """JSON-ready form: feet and the probabilities as nested lists, NaN as None."""

        def listed(a):
            return None if a is None else np.where(np.isfinite(a), a, None).tolist()

        return {"feet": list(self.feet), "probabilities": listed(self.probabilities),
                "phase_probabilities": listed(self.phase_probabilities), "phase_lines": listed(self.phase_lines),
                "min_part_frames": self.min_part_frames}


def hold_bins(states, n_bins: int, min_part_frames: float = 0.0) -> np.ndarray:
    """Part of its hold each frame is in: run (consecutive frames of one state) position
    (i + 0.5) / run length, binned into ``n_bins`` equal parts, (T,) of int.

    With ``min_part_frames`` s > 0, a run of h frames has only ``n = clip(floor(h / s), 1, n_bins)``
    parts, so no part is shorter than s frames where the run allows: a state held 1-2 frames
    (N = 16 at 30 fps) would otherwise get a different "third" on every frame, and the side
    models a frame-to-frame wiggle.  Part g of n is reported as the bin at its middle,
    ``floor((g + 0.5) n_bins / n)`` (n = 1: the middle bin; n = n_bins: bin g as without s).
    """
    q = np.asarray(states)
    T = q.size
    starts = np.r_[0, np.flatnonzero(np.diff(q)) + 1]
    lengths = np.diff(np.r_[starts, T])
    run = np.repeat(np.arange(starts.size), lengths)
    u = (np.arange(T) - starts[run] + 0.5) / lengths[run]
    if not min_part_frames or min_part_frames <= 0:
        return np.minimum((u * n_bins).astype(int), n_bins - 1)
    parts = np.clip(np.floor(lengths / float(min_part_frames)), 1, n_bins).astype(int)[run]
    part = np.minimum((u * parts).astype(int), parts - 1)
    return np.minimum(((part + 0.5) * n_bins / parts).astype(int), n_bins - 1)


def passing_frames(states) -> np.ndarray:
    """(T,) bool: the frames of runs that are whole passes through their state.

    A run (consecutive frames of one state) is a pass when a run of another state comes before it
    and one after it, and those two are different states: the sequence goes through the state.  Not
    a pass: the first and last run (cut by the sequence's ends, so their frames' positions in the
    hold are not their phase) and a return (j, k, j: a Viterbi path that falls back into the state it
    came from for a few frames, e.g. a 2-3-2-3 shuffle at a state boundary), whose frames lie at
    another phase of the gait than the pass's.  :func:`hold_bins` of such frames mixes phases.  A
    sequence of two states only (a two-state cycle) goes j, k, j on every pass: there every run but
    the first and last is one.
    """
    q = np.asarray(states)
    T = q.size
    starts = np.r_[0, np.flatnonzero(np.diff(q)) + 1] if T else np.zeros(0, dtype=int)
    lengths = np.diff(np.r_[starts, T])
    labels = q[starts]
    ok = np.zeros(starts.size, dtype=bool)
    if starts.size >= 3:
        ok[1:-1] = (labels[:-2] != labels[2:]) | (np.unique(labels).size <= 2)
    return np.repeat(ok, lengths)
