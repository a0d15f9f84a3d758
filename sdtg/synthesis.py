"""Synthesis at any style value: the paper's two steps (section II.D, DESIGN section 4).

1. A state path that maximises the product of transition probabilities -- a shortest path
   on ``-log a_ij`` -- from a start state to an end state, or the best cycle from the start
   state back to itself (a gait cycle), repeated ``n_cycles`` times.  Each state is held
   for its expected duration ``1 / (1 - a_jj)`` frames, or for the mean duration seen in
   training (Viterbi segments), as an option.
2. At the requested style theta, each state's mean ``Z_j Omega`` is a key pose.  Its static
   dimensions (position, rotations) are control points and its dynamic dimensions
   (velocities) are the derivatives there: a cubic Hermite curve through them, sampled
   evenly in time at the training frame rate.  A position that drifts over a walk (the
   paper-literal global root on the floor, ``encoder.drifting_pairs()``) is integrated from
   its velocity curve instead, so the synthesised walk advances.

Besides this deterministic synthesis, :func:`sample_motion` draws from the model.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator
from scipy.sparse.csgraph import shortest_path

from sdtg.motion.motion import Motion


class ExtrapolationWarning(UserWarning):
    """A style value outside the range seen in training: the result is an extrapolation."""


@dataclass
class SynthesisResult:
    """Output of :func:`synthesize`.

    Attributes
    ----------
    poses : ndarray (T, D)
        Synthesised pose vectors in the encoder's feature layout.
    motion : Motion
        ``poses`` decoded through the encoder (``.world_positions()`` works).
    state_path : ndarray of int
        The states visited, in order, one entry per key pose.
    key_times : ndarray
        Time (s) of each key pose.
    durations : ndarray
        Frames each state on the path is held for.
    frame_time : float
        Seconds per output frame.
    style : ndarray (P,)
    """

    poses: np.ndarray
    motion: Motion
    state_path: np.ndarray
    key_times: np.ndarray
    durations: np.ndarray
    frame_time: float
    style: np.ndarray
    key_poses: np.ndarray = field(repr=False, default=None)


# -- step 1: the state path ---------------------------------------------------
#: How a cycle is chosen: the paper's most probable one, or the best mean log-probability per transition.
CYCLES = ("probable", "mean")


def best_path(transmat: np.ndarray, start: int, end: int | None = None, cycle: str = "probable") -> list[int]:
    """States of the most probable path from ``start`` to ``end`` (self-loops excluded).

    With ``end=None`` the path is a cycle from ``start`` back to itself; the returned list
    then starts at ``start`` and ends just before returning to it.  ``cycle`` says which:

    * ``"probable"`` (the paper, DESIGN section 4): the largest product of transition
      probabilities.  Every transition multiplies by a number < 1, so this favours short
      cycles: where a state can step back to its predecessor, a two-state back-and-forth
      (a shuffle) beats the whole gait cycle.  On the shared Bandai walks it skipped states
      in 17 of 45 fits (docs/mlpg.md).
    * ``"mean"``: the cycle of the largest *mean* log transition probability per transition
      (the maximum cycle mean, Karp 1978, exact in O(N^3)): the cycle the chain follows most
      readily per step, whatever its length.  It begins at ``start`` when ``start`` lies on
      it, else at its state nearest to ``start`` (least -log probability path).

    Raises
    ------
    ValueError
        When ``end`` (or, for a cycle, ``start`` itself) cannot be reached, or ``cycle`` is
        not one of :data:`CYCLES`.
    """
    A = np.asarray(transmat, dtype=float)
    N = len(A)
    if cycle not in CYCLES:
        raise ValueError(f"cycle must be one of {CYCLES}; got {cycle!r}")
    for name, s in (("start", start), ("end", end)):
        if s is not None and not (0 <= s < N):
            raise ValueError(f"{name} state must be in 0..{N - 1}; got {s}")
    with np.errstate(divide="ignore"):
        cost = -np.log(A)
    np.fill_diagonal(cost, np.inf)
    # csgraph takes 0 as "no edge": shift costs by a constant per edge is wrong for
    # shortest paths, so give exact-probability-1 edges a tiny positive cost instead.
    graph = np.where(np.isfinite(cost), np.maximum(cost, 1e-300), 0.0)
    dist, pred = shortest_path(graph, method="D", directed=True, return_predecessors=True)

    def walk(a, b):
        path = [b]
        while path[-1] != a:
            p = pred[a, path[-1]]
            if p < 0:
                return None
            path.append(int(p))
        return path[::-1]

    if end is not None:
        if start == end:
            return [start]
        if not np.isfinite(dist[start, end]):
            raise ValueError(f"end state {end} is unreachable from start state {start} "
                             "(no path of non-zero transition probabilities)")
        return walk(start, end)
    # Best cycle: start -> k (shortest path) then k -> start (one transition).
    back = cost[:, start]
    total = dist[start] + back
    total[start] = np.inf
    if not np.isfinite(total).any():
        if np.isfinite(-np.log(A[start, start])) and A[start, start] > 0:
            return [start]
        raise ValueError(f"no cycle returns to start state {start}")
    k = int(np.argmin(total))
    probable = walk(start, k)
    if cycle == "mean":
        return _mean_cycle(cost, dist[start], start, probable)
    return probable


def _cycle_cost(cost: np.ndarray, states: list[int]) -> float:
    return float(sum(cost[a, b] for a, b in zip(states, states[1:] + states[:1])))


def _mean_cycle(cost: np.ndarray, dist_from_start: np.ndarray, start: int, fallback: list[int]) -> list[int]:
    """The maximum mean cycle (least mean cost -log a_ij per transition; Karp 1978), begun at ``start``
    if it lies on it, else at its state nearest to ``start``; ``fallback`` when the chain has no cycle."""
    N = len(cost)
    D = np.full((N + 1, N), np.inf)        # D[k, v]: least cost of a k-step walk ending at v, from anywhere
    D[0] = 0.0
    P = np.zeros((N + 1, N), dtype=int)
    for k in range(1, N + 1):
        cand = D[k - 1][:, None] + cost
        P[k] = np.argmin(cand, axis=0)
        D[k] = cand[P[k], np.arange(N)]
    with np.errstate(invalid="ignore"):
        ratios = (D[N][None, :] - D[:N]) / (N - np.arange(N))[:, None]
    ratios = np.where(np.isfinite(D[:N]), ratios, -np.inf)
    worst = np.where(np.isfinite(D[N]), ratios.max(axis=0), np.inf)
    if not np.isfinite(worst).any():
        return fallback
    walk = [int(np.argmin(worst))]
    for k in range(N, 0, -1):              # the N-step walk to v: it must contain a cycle
        walk.append(int(P[k][walk[-1]]))
    walk = walk[::-1]
    best, best_mean, seen = None, np.inf, {}
    for i, v in enumerate(walk):           # every cycle on the walk; Karp's theorem: one has the mean
        if v in seen:
            c = walk[seen[v]:i]
            m = _cycle_cost(cost, c) / len(c)
            if m < best_mean:
                best, best_mean = c, m
        seen[v] = i
    first = start if start in best else min(best, key=lambda v: dist_from_start[v])
    k = best.index(first)
    return best[k:] + best[:k]


def expected_durations(transmat: np.ndarray, frame_cap: float = 1e4) -> np.ndarray:
    """Expected frames spent in each state per visit, 1 / (1 - a_jj) (geometric duration)."""
    a = np.clip(np.diag(np.asarray(transmat, dtype=float)), 0.0, 1.0)
    with np.errstate(divide="ignore"):
        d = 1.0 / (1.0 - a)
    return np.minimum(d, frame_cap)


def viterbi_durations(model, sequences, styles) -> np.ndarray:
    """Mean length (frames) of each state's runs in the Viterbi paths of the training data.

    States never visited get their expected duration from the self-transition.
    """
    styles = np.asarray(styles, dtype=float).reshape(len(sequences), -1)
    runs: list[list[int]] = [[] for _ in range(model.n_states)]
    for X, th in zip(sequences, styles):
        path = np.asarray(model.predict(X, th))
        change = np.flatnonzero(np.diff(path)) + 1
        bounds = np.concatenate([[0], change, [len(path)]])
        for a, b in zip(bounds[:-1], bounds[1:]):
            runs[path[a]].append(b - a)
    fallback = expected_durations(model.transmat_)
    return np.array([np.mean(r) if r else fallback[j] for j, r in enumerate(runs)])


# -- step 2: key poses and the spline ----------------------------------------
def key_poses(model, style: np.ndarray, mode: str = "dominant") -> np.ndarray:
    """Each state's mean pose at ``style``: (N, D).

    ``mode="dominant"`` takes the heaviest component's mean Z_jm Omega; ``"weighted"``
    the weight-averaged mean sum_m w_jm Z_jm Omega.  For the PCA structure the means are
    reconstructed through the principal subspace, as a PCA-first pipeline would.
    """
    if mode not in ("dominant", "weighted"):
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


def check_style(model, style) -> np.ndarray:
    """Validate ``style`` against the model: right dimension, finite; warn if extrapolating."""
    P = model.n_style_
    theta = np.atleast_1d(np.asarray(style, dtype=float)).ravel()
    if theta.shape != (P,):
        raise ValueError(f"style must have {P} value(s) (the model's style dimension); got {theta.shape[0]}")
    if not np.isfinite(theta).all():
        raise ValueError(f"style must be finite; got {theta.tolist()}")
    lo, hi = getattr(model, "style_min_", None), getattr(model, "style_max_", None)
    if lo is not None and hi is not None:
        tol = 1e-9 * np.maximum(1.0, np.abs(hi - lo))
        if np.any(theta < lo - tol) or np.any(theta > hi + tol):
            warnings.warn(
                f"style {theta.tolist()} lies outside the training range "
                f"[{np.asarray(lo).tolist()}, {np.asarray(hi).tolist()}]: extrapolating",
                ExtrapolationWarning, stacklevel=3)
    return theta


def hermite_frames(keys: np.ndarray, key_times: np.ndarray, frame_times: np.ndarray,
                   static_idx: np.ndarray, velocity_idx: np.ndarray, periodic: bool = False) -> np.ndarray:
    """Frames through the key poses: cubic Hermite on static dims, derivatives from velocities.

    Static dimension ``static_idx[i]`` passes through its key values with slope equal to the
    key value of ``velocity_idx[i]`` (per second); that velocity dimension is then the
    spline's derivative, so the output is self-consistent.  Every other dimension is
    interpolated through its key values: monotonically (PCHIP), or by a periodic cubic
    spline when ``periodic`` (the last key repeats the first), so a looped motion is smooth.
    """
    out = np.empty((len(frame_times), keys.shape[1]))
    if len(key_times) == 1:
        out[:] = keys[0]
        return out
    spline = CubicHermiteSpline(key_times, keys[:, static_idx], keys[:, velocity_idx], axis=0)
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


#: Default cap on the frames of one synthesis (``max_frames``): 100,000 frames is nearly an hour
#: at 30 fps and about 100 MB of 120-D poses; larger requests are refused before any allocation.
MAX_FRAMES = 100_000

#: Synthesis methods: the paper's key poses + Hermite curve, or maximum-likelihood trajectories.
METHODS = ("keypose", "mlpg")


def synthesize(model, style, encoder, *, start: int | None = None, end: int | None = None,
               n_cycles: int = 2, durations: str | np.ndarray = "expected", training=None,
               mode: str = "dominant", frame_time: float | None = None,
               cyclic: bool = True, method: str = "keypose", random_state=None,
               max_frames: int = MAX_FRAMES, contacts=None, contact_sigma: float | None = None,
               cycle: str = "probable") -> SynthesisResult:
    """Synthesise motion of style ``style`` from a fitted StyleHMM (paper section II.D).

    Parameters
    ----------
    model : StyleHMM
        Fitted model (``transmat_``, ``startprob_``, ``means_``, ``weights_``).
    style : array-like (P,)
        The style vector theta.  Outside the training range an
        :class:`ExtrapolationWarning` is issued.
    encoder : PoseEncoder
        The fitted encoder of the training features: gives the static/velocity pairing
        and decodes the poses into a :class:`~sdtg.motion.motion.Motion`.
    start, end : int, optional
        Start state (default: the most probable first state) and end state.  Without
        ``end`` the path is the best cycle from ``start`` back to itself, repeated
        ``n_cycles`` times.
    n_cycles : int
        Repetitions of the cycle (ignored when ``end`` is given).
    cycle : {"probable", "mean"}
        Which cycle (without ``end``): the paper's most probable one, or the one of the best
        mean log-probability per transition, which does not favour short back-and-forth
        cycles (:func:`best_path`; it may then begin at another state than ``start``).
    durations : {"expected", "training", "sampled"} or ndarray (N,)
        Frames per state: ``1 / (1 - a_jj)``, the mean Viterbi run length on
        ``training=(sequences, styles)``, drawn per visit from the geometric duration of
        each state (``random_state``), or given explicitly.
    mode : {"dominant", "weighted"} (keypose) or {"dominant", "em"} (mlpg)
        keypose: how a state's mixture gives its key pose (see :func:`key_poses`).
        mlpg: the heaviest component per state, or EM over the component sequence.
    method : {"keypose", "mlpg"}
        ``"keypose"`` (default, the paper): a Hermite curve through the state means.
        ``"mlpg"``: the maximum-likelihood trajectory of the static dims given the state
        sequence, using each component's structured precision and the velocity dims as
        derivatives (:func:`sdtg.mlpg.mlpg_trajectory`; DESIGN section 4).
    frame_time : float, optional
        Output frame time; default the encoder's (the training frame rate).
    cyclic : bool
        For a cycle, close the curve on the first key pose again, so the motion loops.
    max_frames : int
        Refuse (ValueError, before any allocation) a synthesis longer than this many frames
        (:data:`MAX_FRAMES` by default).
    contacts : StateContacts, optional
        mlpg only: the states' foot contact probabilities
        (:meth:`sdtg.planted_feet.StateContacts.learn` on the training motions).  Feet the
        states put down are kept still by a soft constraint of the ML trajectory
        (:class:`sdtg.planted_feet.PlantedFeet`); None: the model alone.
    contact_sigma : float, optional
        Standard deviation (m/s) of a planted foot's speed in that constraint; default
        :data:`sdtg.planted_feet.SIGMA_M_S`.

    Returns
    -------
    SynthesisResult
    """
    theta = check_style(model, style)
    N = model.n_states
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}; got {method!r}")
    if start is None:
        start = int(np.argmax(model.startprob_))
    if isinstance(n_cycles, bool) or not isinstance(n_cycles, (int, np.integer)) or n_cycles < 1:
        raise ValueError(f"n_cycles must be an integer >= 1; got {n_cycles!r}")
    n_feat = getattr(encoder, "n_features_out_", None)
    if n_feat is not None and n_feat != model.n_features_in_:
        raise ValueError(f"encoder produces {n_feat} features but the model has {model.n_features_in_}: "
                         "pass the encoder the model's training features came from")
    if frame_time is not None and not (np.isfinite(frame_time) and frame_time > 0):
        raise ValueError(f"frame_time must be a positive number of seconds; got {frame_time!r}")
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 1:
        raise ValueError(f"max_frames must be an integer >= 1; got {max_frames!r}")
    one = best_path(model.transmat_, start, end, cycle=cycle)
    is_cycle = end is None

    sampled = isinstance(durations, str) and durations == "sampled"
    if isinstance(durations, str):
        if durations in ("expected", "sampled"):
            dur = expected_durations(model.transmat_)
        elif durations == "training":
            if training is None:
                raise ValueError("durations='training' needs training=(sequences, styles)")
            dur = viterbi_durations(model, *training)
        else:
            raise ValueError(f"durations must be 'expected', 'training', 'sampled' or an array; "
                             f"got {durations!r}")
    else:
        dur = np.asarray(durations, dtype=float)
        if dur.shape != (N,) or not np.all(np.isfinite(dur)) or np.any(dur <= 0):
            raise ValueError(f"durations must be {N} positive finite frame counts; got {dur}")
    path_len = len(one) * (n_cycles if is_cycle else 1)
    expected_frames = float(np.sum(dur[np.asarray(one)])) * (n_cycles if is_cycle else 1)
    if expected_frames > max_frames or path_len > max_frames:
        raise ValueError(f"the synthesis would have about {expected_frames:.3g} frames ({path_len} states on "
                         f"the path), more than max_frames={max_frames}: lower n_cycles or durations, or "
                         "raise max_frames")
    path = one * n_cycles if is_cycle else one
    if is_cycle and cyclic:
        path = path + [path[0]]

    dt = float(frame_time or encoder.frame_time_)
    if contacts is not None and method != "mlpg":
        raise ValueError("contacts (planted feet) constrain the ML trajectory: use method='mlpg'")
    if method == "mlpg":
        return _synthesize_mlpg(model, theta, encoder, one * n_cycles if is_cycle else one, dur, dt,
                                mode, sampled, random_state, contacts, contact_sigma)
    keys_all = key_poses(model, theta, mode)
    keys = keys_all[path]
    held = dur[path]
    # Key pose j sits at the middle of its hold; holds follow each other.
    centres = np.concatenate([[0.0], np.cumsum(0.5 * (held[:-1] + held[1:]))]) * dt
    if is_cycle:
        # Stretch time slightly so one cycle lasts a whole number of frames: every cycle
        # is then sampled at the same phases, and a looped motion has no seam.
        cycle_frames = float(dur[one].sum())
        centres *= max(1, round(cycle_frames)) / cycle_frames
    n_frames = int(np.floor(centres[-1] / dt + 1e-9)) + 1
    frame_times = np.arange(n_frames) * dt
    static_idx, velocity_idx = (np.asarray(a) for a in encoder.velocity_pairs())
    drift_static, drift_velocity = _drifting_pairs(encoder)
    keep = ~np.isin(static_idx, drift_static)
    poses = hermite_frames(keys, centres, frame_times, static_idx[keep], velocity_idx[keep],
                           periodic=is_cycle and cyclic)
    if len(drift_static):
        # A drifting position (global root on the floor) follows its velocity, not its means.
        poses[:, drift_static] = keys[0, drift_static] + np.concatenate(
            [np.zeros((1, len(drift_static))), np.cumsum(poses[:-1, drift_velocity] * dt, axis=0)])
    if is_cycle and cyclic and len(poses) > 1:
        poses = poses[:-1]  # the last frame repeats the first: a seamless loop
    if not np.isfinite(poses).all():
        raise ValueError("synthesis produced non-finite poses (check the model parameters)")
    motion = encoder.inverse_transform(poses)
    return SynthesisResult(poses, motion, np.asarray(path), centres, held, dt, theta, keys)


def _synthesize_mlpg(model, theta, encoder, path, dur, dt, mode, sampled, random_state, contacts=None,
                     contact_sigma=None) -> SynthesisResult:
    """``synthesize(method="mlpg")``: the state path expanded to frames, then the ML trajectory."""
    from sdtg.mlpg import encoder_exp_maps, mlpg_trajectory, sample_durations, state_sequence

    if mode not in ("dominant", "em"):
        raise ValueError(f"mode must be 'dominant' or 'em' for method='mlpg'; got {mode!r}")
    if sampled:
        held = sample_durations(model.transmat_, path, np.random.default_rng(random_state))
    else:
        held = dur[np.asarray(path)]
    states = state_sequence(path, held)
    static_idx, velocity_idx = (np.asarray(a) for a in encoder.velocity_pairs())
    drift_static, _ = _drifting_pairs(encoder)
    penalty = None
    if contacts is not None:
        from sdtg.planted_feet import SIGMA_M_S, PlantedFeet

        if len(contacts.probabilities) != model.n_states:
            raise ValueError(f"contacts has {len(contacts.probabilities)} states; the model has {model.n_states}")
        if abs(dt - float(encoder.frame_time_)) > 1e-9 * dt:
            raise ValueError("contacts need the encoder's frame time (frame_time=None)")
        penalty = PlantedFeet(encoder, contacts.frame_weights(states), contacts.feet,
                              SIGMA_M_S if contact_sigma is None else contact_sigma)
    poses = mlpg_trajectory(model, theta, states, static_idx, velocity_idx, dt, mixture=mode,
                            free_static=tuple(int(i) for i in drift_static),
                            exp_maps=encoder_exp_maps(encoder), penalty=penalty)
    if not np.isfinite(poses).all():
        raise ValueError("synthesis produced non-finite poses (check the model parameters)")
    starts = np.concatenate([[0], np.cumsum(np.asarray(held, dtype=float))[:-1]])
    key_times = (starts + 0.5 * np.asarray(held, dtype=float)) * dt
    return SynthesisResult(poses, encoder.inverse_transform(poses), np.asarray(path), key_times,
                           np.asarray(held, dtype=float), dt, theta, key_poses(model, theta, "dominant")[path])


def _drifting_pairs(encoder) -> tuple[np.ndarray, np.ndarray]:
    """``encoder.drifting_pairs()``, or none for encoders that have no such notion."""
    pairs = getattr(encoder, "drifting_pairs", None)
    if pairs is None:
        return np.array([], dtype=int), np.array([], dtype=int)
    return tuple(np.asarray(a, dtype=int) for a in pairs())


def sample_motion(model, style, encoder, n_frames: int, random_state=None) -> SynthesisResult:
    """Stochastic synthesis: draw ``n_frames`` poses from the model at ``style`` and decode.

    For comparison with :func:`synthesize`: frames are independent draws given the
    states, so the motion jitters; that is the point of the comparison.
    """
    theta = check_style(model, style)
    X, states = model.sample(n_frames, theta, random_state=random_state)
    motion = encoder.inverse_transform(X)
    dt = float(encoder.frame_time_)
    return SynthesisResult(X, motion, np.asarray(states), np.arange(n_frames) * dt,
                           np.ones(n_frames), dt, theta)
