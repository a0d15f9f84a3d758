"""Step 2 of the paper's synthesis: key poses and the Hermite curve through them.

At the requested style theta, each state's mean ``Z_j Omega`` is a key pose (section II.D).
Its static dimensions (position, rotations) are control points and its dynamic dimensions
(velocities) are the derivatives there: a cubic Hermite curve through them, sampled evenly
in time at the training frame rate.  A position that drifts over a walk (the paper-literal
global root on the floor, ``encoder.drifting_pairs()``) is integrated from its velocity
curve instead, so the synthesised walk advances.

A coarse model's state means average a whole part of the gait cycle: with four states the swing
foot's key pose sits half-way up and the Hermite curve barely lifts the feet (on the shared Bandai
walks the ankle rose to 0.2-0.5x the captures' clearance).  :class:`PhaseKeyPoses` keeps the
paper's curve but gives each state one key pose per part of its hold (the mean training pose of
that part, linear in the style as the model's means), so the curve passes through the lift, the
swing and the landing of each step.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator

from sdtg.synthesis.contacts import PHASE_BINS, hold_bins
from sdtg.synthesis.encoder_dims import drifting_pairs
from sdtg.synthesis.phase_statistics import lines_at, phase_regression
from sdtg.synthesis.result import SynthesisResult
from sdtg.synthesis.tangents import TANGENTS, limited_tangents
from sdtg.synthesis.visit_context import context_groups, context_lines, run_contexts

#: How a state's mixture gives its key pose: the heaviest component, or the weighted mean.
KEY_POSE_MODES = ("dominant", "weighted")


def key_poses(model, style: np.ndarray, mode: str = "dominant") -> np.ndarray:
    """Each state's mean pose at ``style``: (N, D).

    ``mode="dominant"`` takes the heaviest component's mean Z_jm Omega; ``"weighted"``
    the weight-averaged mean sum_m w_jm Z_jm Omega.  For the PCA structure the means are
    reconstructed through the principal subspace, as a PCA-first pipeline would.

    Parameters
    ----------
    model : StyleHMM
        Fitted (``means_`` (N, M, D, P+1), ``weights_``).
    style : ndarray (P,)
    mode : {"dominant", "weighted"}

    Returns
    -------
    ndarray (N, D)
    """
    if mode not in KEY_POSE_MODES:
        raise ValueError(f"mode must be 'dominant' or 'weighted'; got {mode!r}")
    omega = np.append(np.asarray(style, dtype=float), 1.0)
    comp = model.means_ @ omega  # (N, M, D)
    if mode == "dominant":
        keys = comp[np.arange(len(comp)), np.argmax(model.weights_, axis=1)]
    else:
        keys = np.einsum("nm,nmd->nd", model.weights_, comp)
    project = getattr(getattr(model, "learner_", None), "project", None)
    if project is not None:
        keys = project(keys)
    return keys


#: Fewest training frames a part of a hold needs for its own key pose; sparser parts take the state's.
MIN_KEY_FRAMES = 3


@dataclass
class PhaseKeyPoses:
    """One key pose per state and part of its hold, for :func:`~sdtg.synthesis.synthesize`'s keypose method.

    Attributes
    ----------
    coefficients : ndarray (N, B, D, P + 1)
        Key pose of state j, part b at style theta: ``coefficients[j, b] @ [theta, 1]``, the least
        squares line through the training frames of that part (its mean where one style only).
    counts : ndarray (N, B)
        Training frames behind each key pose before any fall-back (a part with fewer than
        :data:`MIN_KEY_FRAMES` takes its state's line over all parts).
    context_keys, context_coefficients, context_counts : ndarray, optional
        With ``learn(context=True)``: the key poses per visit context too (the states before and after
        the run, :mod:`~sdtg.synthesis.visit_context`), as
        :class:`~sdtg.synthesis.phase_means.PhaseMeans` has them; None: per state only.
    min_frames : int
        Fewest training frames a context's part needs to be used.
    min_key_frames : float
        Key spacing (:meth:`keys_along`): a hold of h frames gets ``clip(floor(h / min_key_frames), 1, B)``
        key poses, its parts merged (their keys averaged) into that many equal groups, so no two keys
        of a hold sit closer than ``min_key_frames``; 0: always B.
    """

    coefficients: np.ndarray
    counts: np.ndarray
    context_keys: np.ndarray | None = None
    context_coefficients: np.ndarray | None = None
    context_counts: np.ndarray | None = None
    min_frames: int = MIN_KEY_FRAMES
    min_key_frames: float = 0.0

    def __post_init__(self):
        self.coefficients = np.asarray(self.coefficients, dtype=float)
        self.counts = np.asarray(self.counts, dtype=float)
        if self.coefficients.ndim != 4 or self.counts.shape != self.coefficients.shape[:2]:
            raise ValueError(f"coefficients must be (N, B, D, P+1) and counts (N, B); got "
                             f"{self.coefficients.shape}, {self.counts.shape}")
        if not (np.isfinite(self.min_key_frames) and self.min_key_frames >= 0):
            raise ValueError(f"min_key_frames must be a number of frames >= 0; got {self.min_key_frames!r}")

    @property
    def n_bins(self) -> int:
        """B, the key poses per state."""
        return self.coefficients.shape[1]

    @classmethod
    def learn(cls, model, sequences, styles, *, phase_bins: int = PHASE_BINS,
              min_frames: int = MIN_KEY_FRAMES, context: bool = False,
              min_key_frames: float = 0.0) -> "PhaseKeyPoses":
        """The mean training pose of each state's parts, along the Viterbi paths.

        Parameters
        ----------
        model : StyleHMM
            Fitted on ``sequences`` with ``styles``.
        sequences : list of ndarray (T_k, D)
        styles : array-like (K, P) or (K,)
        phase_bins : int
            Parts per hold (:func:`~sdtg.synthesis.contacts.hold_bins`); 1 gives one key pose per
            state, the least-squares line of its frames (close to, but not, the model's means).
        min_frames : int
        context : bool
            Also per visit context: a state the training takes visit in two parts of their cycle
            gets each visit's key poses rather than their blend (:meth:`poses_along`).
        min_key_frames : float
            The attribute (key spacing; 0: B keys per hold).
        """
        if isinstance(phase_bins, bool) or int(phase_bins) != phase_bins or phase_bins < 1:
            raise ValueError(f"phase_bins must be an integer >= 1; got {phase_bins!r}")
        sequences = list(sequences)
        S = np.asarray(styles, dtype=float).reshape(len(sequences), -1)
        q = [np.asarray(model.predict(x, s), dtype=int) for x, s in zip(sequences, S)]
        B = int(phase_bins)
        a = np.concatenate(sequences)
        z = np.concatenate([np.broadcast_to(np.append(s, 1.0), (len(x), S.shape[1] + 1))
                            for x, s in zip(sequences, S)])
        states = np.concatenate(q)
        bins = np.concatenate([hold_bins(p, B) for p in q])
        coef, _, counts = phase_regression(a, z, states, bins, model.n_states, B, min_frames)
        if not context:
            return cls(coef, counts, min_frames=min_frames, min_key_frames=float(min_key_frames))
        keys, ccoef, ccounts = context_lines(a, z, np.concatenate([run_contexts(p) for p in q]), bins, B)
        return cls(coef, counts, keys, ccoef, ccounts, min_frames, float(min_key_frames))

    def poses(self, style) -> np.ndarray:
        """(N, B, D): the key poses at ``style`` (P,)."""
        return lines_at(self.coefficients, style, "style")

    def keys_along(self, path, holds, style, cyclic: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The key poses of a state path with their holds, spaced by ``min_key_frames``.

        Parameters
        ----------
        path : array-like of int (K,)
        holds : array-like (K,)
            Frames each entry is held.
        style : array-like (P,)
        cyclic : bool
            As :meth:`poses_along`.

        Returns
        -------
        keys : ndarray (n, D)
            Each entry's keys in order: its B parts' (:meth:`poses_along`), or their averages over
            equal groups of consecutive parts where its hold is short.
        held : ndarray (n,)
            Frames each key is held (its entry's hold over its number of keys).
        entry : ndarray of int (n,)
            The path entry of each key.
        """
        path = np.asarray(path, dtype=int).ravel()
        holds = np.asarray(holds, dtype=float).ravel()
        B = self.n_bins
        parts = self.poses_along(path, style, cyclic)                              # (K, B, D)
        n = np.full(path.size, B)
        if self.min_key_frames > 0:
            n = np.clip(np.floor(holds / self.min_key_frames), 1, B).astype(int)
        merged = np.zeros_like(parts)
        for count in np.unique(n):                   # at most B distinct counts, each a few groups
            rows = n == count
            for g, members in enumerate(np.array_split(np.arange(B), count)):
                merged[rows, g] = parts[rows][:, members].mean(axis=1)
        valid = np.arange(B)[None, :] < n[:, None]
        entry = np.broadcast_to(np.arange(path.size)[:, None], valid.shape)[valid]
        return merged[valid], (holds / n)[entry], entry

    def poses_along(self, path, style, cyclic: bool = False) -> np.ndarray:
        """(K, B, D): the key poses of each entry of a state path ``path`` (K,) at ``style``: its visit
        context's where learned and seen often enough, else its state's.

        ``cyclic``: the path is a repeated cycle (closed on its first state again when its last entry
        is its first), so its first entry follows its last visit and its last precedes the first.
        """
        path = np.asarray(path, dtype=int).ravel()
        out = self.poses(style)[path]
        if self.context_keys is None or len(self.context_keys) == 0 or path.size == 0:
            return out
        B = self.n_bins
        query = path
        if cyclic and path.size > 1:
            closed = path[-1] == path[0] and path.size > 2
            query = np.r_[path[-2] if closed else path[-1], path, path[1] if closed else path[0]]
        q, b = np.repeat(query, B), np.tile(np.arange(B), query.size)
        group = context_groups(self.context_keys, self.context_counts, self.min_frames, self.coefficients.shape[0],
                               q, b).reshape(query.size, B)
        if query is not path:
            group = group[1:-1]
        use = group >= 0
        if use.any():
            bins = np.broadcast_to(np.arange(B), group.shape)
            out[use] = lines_at(self.context_coefficients[group[use], bins[use]], style, "style")
        return out


def hermite_frames(keys: np.ndarray, key_times: np.ndarray, frame_times: np.ndarray,
                   static_idx: np.ndarray, velocity_idx: np.ndarray, periodic: bool = False,
                   tangents: str = "velocity") -> np.ndarray:
    """Frames through the key poses: cubic Hermite on static dims, derivatives from velocities.

    Static dimension ``static_idx[i]`` passes through its key values with slope equal to the
    key value of ``velocity_idx[i]`` (per second); that velocity dimension is then the
    spline's derivative, so the output is self-consistent.  Every other dimension is
    interpolated through its key values: monotonically (PCHIP), or by a periodic cubic
    spline when ``periodic`` (the last key repeats the first), so a looped motion is smooth.

    Parameters
    ----------
    keys : ndarray (K, D)
    key_times : ndarray (K,)
        Seconds, increasing.
    frame_times : ndarray (T,)
        Seconds at which to sample the curve.
    static_idx, velocity_idx : ndarray of int, equal length
    periodic : bool
    tangents : {"velocity", "limited", "spline"}
        The static dims' slopes at the keys (:mod:`~sdtg.synthesis.tangents`): the keys' velocity
        dims (the paper), those limited so no interval overshoots its keys, or a C2 cubic spline
        through the static keys alone (periodic when ``periodic``).

    Returns
    -------
    ndarray (T, D)
    """
    if tangents not in TANGENTS:
        raise ValueError(f"tangents must be one of {TANGENTS}; got {tangents!r}")
    out = np.empty((len(frame_times), keys.shape[1]))
    if len(key_times) == 1:
        out[:] = keys[0]
        return out
    static, slopes = keys[:, static_idx], keys[:, velocity_idx]
    if tangents == "spline" and len(key_times) > 2:
        spline = CubicSpline(key_times, static, axis=0,
                             bc_type="periodic" if periodic and np.allclose(static[0], static[-1]) else "not-a-knot")
    else:
        if tangents == "limited":
            slopes = limited_tangents(key_times, static, slopes)
        spline = CubicHermiteSpline(key_times, static, slopes, axis=0)
    out[:, static_idx] = spline(frame_times)
    out[:, velocity_idx] = spline.derivative()(frame_times)
    rest = np.setdiff1d(np.arange(keys.shape[1]), np.concatenate([static_idx, velocity_idx]))
    if len(rest):
        if periodic and len(key_times) > 2:
            interp = CubicSpline(key_times, keys[:, rest], axis=0, bc_type="periodic")
        else:
            interp = PchipInterpolator(key_times, keys[:, rest], axis=0)
        out[:, rest] = interp(frame_times)
    return out


def synthesize_keypose(model, theta, encoder, path: list[int], one_pass: list[int], dur: np.ndarray,
                       dt: float, mode: str, is_cycle: bool, cyclic: bool, phase_keys=None,
                       tangents: str = "velocity") -> SynthesisResult:
    """``synthesize(method="keypose")``: the key poses of ``path`` held ``dur`` frames, joined by
    :func:`hermite_frames`.

    Parameters
    ----------
    model : StyleHMM
    theta : ndarray (P,)
        Checked style.
    encoder : PoseEncoder
    path : list of int
        States visited, in order (a cycle closed on its first state again when ``cyclic``).
    one_pass : list of int
        One pass of the cycle (or the whole path without a cycle).
    dur : ndarray (N,)
        Frames per state.
    dt : float
        Output frame time (s).
    mode : {"dominant", "weighted"}
        :func:`key_poses`.
    is_cycle, cyclic : bool
        The path is a repeated cycle; it is closed on its first key pose so the motion loops.
    phase_keys : PhaseKeyPoses, optional
        B key poses per state, each at the middle of its part of the hold (``mode`` is then
        unused); None: the state means (the paper).
    tangents : {"velocity", "limited", "spline"}
        :func:`hermite_frames`.

    Returns
    -------
    SynthesisResult
    """
    if phase_keys is None:
        keys = key_poses(model, theta, mode)[path]
        held = dur[path]
    else:
        # every path entry becomes B parts of its hold (fewer where phase_keys.min_key_frames merges a short
        # hold's), each with its own key pose; a closing entry (the first state again) contributes only its first
        if phase_keys.coefficients.shape[0] != model.n_states:
            raise ValueError(f"phase_keys has {phase_keys.coefficients.shape[0]} states; the model has "
                             f"{model.n_states}")
        keys, held, entry = phase_keys.keys_along(path, dur[path], theta, cyclic=is_cycle)
        n_keys = int(np.searchsorted(entry, len(path) - 1)) + 1 if is_cycle and cyclic else len(keys)
        keys, held = keys[:n_keys], held[:n_keys]
        path = list(np.asarray(path)[entry[:n_keys]])     # the result's state path: one entry per key
    poses, centres = keys_to_frames(keys, held, encoder, float(dur[one_pass].sum()), dt, is_cycle, cyclic, tangents)
    motion = encoder.inverse_transform(poses)
    return SynthesisResult(poses, motion, np.asarray(path), centres, held, dt, theta, keys)


def keys_to_frames(keys: np.ndarray, held: np.ndarray, encoder, cycle_frames: float, dt: float,
                   is_cycle: bool, cyclic: bool, tangents: str = "velocity") -> tuple[np.ndarray, np.ndarray]:
    """Frames through key poses held ``held`` frames each (:func:`synthesize_keypose`'s curve).

    ``keys`` (K, D) need not come from one theta (a style path gives each visit the key pose at
    its own theta, :mod:`sdtg.synthesis.style_path`), nor be one per state visit (phase key
    poses give each visit several).

    Parameters
    ----------
    keys : ndarray (K, D)
    held : ndarray (K,)
        Frames each key pose is held.
    encoder : PoseEncoder
    cycle_frames : float
        Frames of one pass of the cycle (a cycle is stretched to a whole number of frames).
    dt : float
        Output frame time (s).
    is_cycle, cyclic : bool
        As :func:`synthesize_keypose`.
    tangents : {"velocity", "limited", "spline"}
        :func:`hermite_frames`.

    Returns
    -------
    poses : ndarray (T, D)
    centres : ndarray (K,)
        Time (s) of each key pose.
    """
    # Key pose j sits at the middle of its hold; holds follow each other.
    centres = np.concatenate([[0.0], np.cumsum(0.5 * (held[:-1] + held[1:]))]) * dt
    if is_cycle:
        # Stretch time slightly so one cycle lasts a whole number of frames: every cycle
        # is then sampled at the same phases, and a looped motion has no seam.
        centres *= max(1, round(cycle_frames)) / cycle_frames
    n_frames = int(np.floor(centres[-1] / dt + 1e-9)) + 1
    frame_times = np.arange(n_frames) * dt
    static_idx, velocity_idx = (np.asarray(a) for a in encoder.velocity_pairs())
    drift_static, drift_velocity = drifting_pairs(encoder)
    keep = ~np.isin(static_idx, drift_static)
    poses = hermite_frames(keys, centres, frame_times, static_idx[keep], velocity_idx[keep],
                           periodic=is_cycle and cyclic, tangents=tangents)
    if len(drift_static):
        # A drifting position (global root on the floor) follows its velocity, not its means.
        poses[:, drift_static] = keys[0, drift_static] + np.concatenate(
            [np.zeros((1, len(drift_static))), np.cumsum(poses[:-1, drift_velocity] * dt, axis=0)])
    if is_cycle and cyclic and len(poses) > 1:
        poses = poses[:-1]  # the last frame repeats the first: a seamless loop
    if not np.isfinite(poses).all():
        raise ValueError("synthesis produced non-finite poses (check the model parameters)")
    return poses, centres
