"""Synthesis at any style value: the paper's two steps, or the ML trajectory (section II.D).

:func:`synthesize` finds the state path (:mod:`~sdtg.synthesis.state_path`), holds each
state for its duration (:mod:`~sdtg.synthesis.durations`), and makes the frames by the key
poses and their Hermite curve (:mod:`~sdtg.synthesis.keypose`, the paper) or by the
maximum-likelihood trajectory (:mod:`~sdtg.synthesis.mlpg`), optionally with the states'
planted feet (:mod:`~sdtg.synthesis.planted_feet`).  :func:`sample_motion` draws from the
model instead.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from sdtg.synthesis.durations import expected_durations, sample_durations, state_sequence, viterbi_durations
from sdtg.synthesis.encoder_dims import drifting_pairs, encoder_exp_maps
from sdtg.synthesis.keypose import key_poses, synthesize_keypose
from sdtg.synthesis.keypose_planting import BLEND_FRAMES as PLANTED_BLEND_FRAMES, plant_keypose_feet
from sdtg.synthesis.floor import FloorContact
from sdtg.synthesis.heading_hold import heading_dims, hold_heading
from sdtg.synthesis.mlpg import MIXTURE_MODES, PenaltySum, mlpg_trajectory
from sdtg.synthesis.planted_feet import SIGMA_M_S, PlantedFeet
from sdtg.synthesis.result import SynthesisResult, check_style
from sdtg.synthesis.state_path import best_path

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
               cycle: str = "probable", accelerations=None, floor=None, phase_keys=None,
               phase_means=None, heading=None, keypose_tangents: str = "velocity",
               planted_blend: str = "swing", planted_blend_frames: int = PLANTED_BLEND_FRAMES,
               planted_anchor: str = "landing") -> SynthesisResult:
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
        derivatives (:func:`~sdtg.synthesis.mlpg.mlpg_trajectory`; DESIGN section 4).
    frame_time : float, optional
        Output frame time; default the encoder's (the training frame rate).
    cyclic : bool
        For a cycle, close the curve on the first key pose again, so the motion loops.
    max_frames : int
        Refuse (ValueError, before any allocation) a synthesis longer than this many frames
        (:data:`MAX_FRAMES` by default).
    contacts : StateContacts, optional
        The states' foot contact probabilities
        (:meth:`~sdtg.synthesis.contacts.StateContacts.learn` on the training motions).  mlpg: feet the
        states put down are kept still by a soft constraint of the ML trajectory
        (:class:`~sdtg.synthesis.planted_feet.PlantedFeet`).  keypose: after the Hermite curve (and the
        heading hold) the ankles the states put down are pinned where they land by two-bone IK, blended
        in and out (:func:`~sdtg.synthesis.keypose_planting.plant_keypose_feet`); elsewhere the curve is
        the paper's.  None: the model alone.
    contact_sigma : float, optional
        Standard deviation (m/s) of a planted foot's speed in that constraint; default
        :data:`~sdtg.synthesis.planted_feet.SIGMA_M_S`.
    accelerations : StateAccelerations, optional
        mlpg only: the states' accelerations
        (:meth:`~sdtg.synthesis.accelerations.StateAccelerations.learn`), a delta-delta window
        added to the ML trajectory's objective (Tokuda et al.), so swings bend as the captures'
        do rather than at state boundaries; None: static and first-difference windows only.
    floor : FloorLevels, optional
        keypose (with ``contacts``): the height the pinned ankles are held at (the captures' contact
        height); without it they keep the curve's heights.
        mlpg: the captures' floor and contact heights
        (:meth:`~sdtg.synthesis.floor.FloorLevels.learn`): no foot goes below its floor, and
        where ``contacts`` put a foot down it stands at the captures' contact height
        (:class:`~sdtg.synthesis.floor.FloorContact`); None: no floor.
    phase_keys : PhaseKeyPoses, optional
        keypose only: one key pose per state and part of its hold
        (:meth:`~sdtg.synthesis.keypose.PhaseKeyPoses.learn`), so the paper's curve passes through
        each step's lift and landing instead of the states' averaged poses (``mode`` is then
        unused; the result's ``key_times``, ``durations`` and ``key_poses`` are per key, B per
        path entry); None: the state means (the paper).
    phase_means : PhaseMeans, optional
        mlpg only: the states' mean residuals per part of their hold
        (:meth:`~sdtg.synthesis.phase_means.PhaseMeans.learn`), added to each frame's means so a
        state that spans a swing observes its rise and fall; None: each state's means on every
        frame of its hold.
    heading : TurningTarget, optional
        The training takes' turning per metre (:meth:`~sdtg.synthesis.heading_hold.TurningTarget.learn`):
        the heading root's yaw rate is corrected so the walk turns by it over its path
        (:func:`~sdtg.synthesis.heading_hold.hold_heading`; the uncorrected turning is in the
        result's ``heading``); None: the yaw rates as synthesised.
    keypose_tangents : {"velocity", "limited", "spline"}
        keypose only: the Hermite curve's slopes at the key poses (:mod:`~sdtg.synthesis.tangents`):
        the keys' velocity dims (the paper), those limited so no interval overshoots its keys, or a
        C2 spline through the keys' static dims.
    planted_blend : {"swing", "fade"}
        keypose with ``contacts``: a pin's correction carried across each swing to the next landing, or
        faded out over ``planted_blend_frames`` (:func:`~sdtg.synthesis.keypose_planting.planted_targets`).
    planted_blend_frames : int
        keypose with ``contacts`` and ``planted_blend="fade"``: frames over which a pin fades in before its
        contact run and out after it; both blends: the half-width of the smoothing of the root's lowering.
    planted_anchor : {"landing", "mean"}
        keypose with ``contacts``: a contact run pinned where the foot lands (its first frame) or at its
        mean position.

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
    one_pass = best_path(model.transmat_, start, end, cycle=cycle)
    is_cycle = end is None
    sampled = isinstance(durations, str) and durations == "sampled"
    dur = _per_state_durations(model, durations, training, N)
    _check_length(one_pass, dur, n_cycles if is_cycle else 1, max_frames)
    visits = one_pass * n_cycles if is_cycle else one_pass

    dt = float(frame_time or encoder.frame_time_)
    if accelerations is not None and method != "mlpg":
        raise ValueError("accelerations (a delta-delta window) shape the ML trajectory: use method='mlpg'")
    if floor is not None and method != "mlpg" and contacts is None:
        raise ValueError("floor (the captures' floor and contact heights) constrains the ML trajectory, and the "
                         "keypose method's planted feet (contacts=) only: use method='mlpg' or pass contacts")
    if phase_means is not None and method != "mlpg":
        raise ValueError("phase_means (the states' means per part of a hold) shape the ML trajectory: use "
                         "method='mlpg' (keypose's analogue is phase_keys)")
    if phase_keys is not None and method != "keypose":
        raise ValueError("phase_keys (key poses per part of a hold) are the keypose method's: use method='keypose'")
    if heading is not None and heading_dims(encoder) is None:
        raise ValueError("heading (a turning target) needs the heading-relative root's yaw rate and planar velocity "
                         "in the encoder's vector (PoseEncoder(root='heading'))")
    if method == "mlpg":
        result = _synthesize_mlpg(model, theta, encoder, visits, dur, dt, mode, sampled, random_state, contacts,
                                  contact_sigma, accelerations, floor, phase_means)
    else:
        # A looped cycle closes on its first key pose again.
        path = visits + [visits[0]] if is_cycle and cyclic else visits
        result = synthesize_keypose(model, theta, encoder, path, one_pass, dur, dt, mode, is_cycle, cyclic,
                                    phase_keys, keypose_tangents)
    if heading is not None:
        poses, info = hold_heading(result.poses, encoder, heading, theta, result.frame_time)
        result = dataclasses.replace(result, poses=poses, motion=encoder.inverse_transform(poses), heading=info)
    if method == "keypose" and contacts is not None:
        # after the heading hold: the pins are where the feet land on the walk's final path
        if abs(dt - float(encoder.frame_time_)) > 1e-9 * dt:
            raise ValueError("contacts need the encoder's frame time (frame_time=None)")
        result = plant_keypose_feet(result, encoder, contacts, floor, blend=planted_blend,
                                    blend_frames=planted_blend_frames, anchor=planted_anchor)
    return result


def _per_state_durations(model, durations, training, N) -> np.ndarray:
    """Frames per state (N,) as ``synthesize(durations=...)`` asks ("sampled": the expected ones,
    the holds are drawn later per visit)."""
    if isinstance(durations, str):
        if durations in ("expected", "sampled"):
            return expected_durations(model.transmat_)
        if durations == "training":
            if training is None:
                raise ValueError("durations='training' needs training=(sequences, styles)")
            return viterbi_durations(model, *training)
        raise ValueError(f"durations must be 'expected', 'training', 'sampled' or an array; "
                         f"got {durations!r}")
    dur = np.asarray(durations, dtype=float)
    if dur.shape != (N,) or not np.all(np.isfinite(dur)) or np.any(dur <= 0):
        raise ValueError(f"durations must be {N} positive finite frame counts; got {dur}")
    return dur


def _check_length(one_pass, dur, repeats, max_frames):
    """Refuse, before any allocation, a synthesis of more than ``max_frames`` frames."""
    path_len = len(one_pass) * repeats
    expected_frames = float(np.sum(dur[np.asarray(one_pass)])) * repeats
    if expected_frames > max_frames or path_len > max_frames:
        raise ValueError(f"the synthesis would have about {expected_frames:.3g} frames ({path_len} states on "
                         f"the path), more than max_frames={max_frames}: lower n_cycles or durations, or "
                         "raise max_frames")


def _synthesize_mlpg(model, theta, encoder, path, dur, dt, mode, sampled, random_state, contacts=None,
                     contact_sigma=None, accelerations=None, floor=None, phase_means=None) -> SynthesisResult:
    """``synthesize(method="mlpg")``: the state path expanded to frames, then the ML trajectory."""
    if mode not in MIXTURE_MODES:
        raise ValueError(f"mode must be 'dominant' or 'em' for method='mlpg'; got {mode!r}")
    if sampled:
        held = sample_durations(model.transmat_, path, np.random.default_rng(random_state))
    else:
        held = dur[np.asarray(path)]
    return mlpg_along_path(model, theta, encoder, path, held, dt, mode=mode, contacts=contacts,
                           contact_sigma=contact_sigma, accelerations=accelerations, floor=floor,
                           phase_means=phase_means)


def mlpg_along_path(model, style, encoder, path, held, frame_time, *, mode: str = "dominant", contacts=None,
                    contact_sigma=None, accelerations=None, floor=None, phase_means=None) -> SynthesisResult:
    """The ML trajectory along a state path with given holds, at one style or at a style per frame.

    The second half of ``synthesize(method="mlpg")`` (which picks the path and holds); with a
    style per frame (:func:`sdtg.synthesis.style_path.synthesize_style_path`) every frame's means
    -- the states' components, the accelerations' and the phase means' -- are at that frame's style, as they are
    (:func:`~sdtg.synthesis.mlpg.mlpg_trajectory`).

    Parameters
    ----------
    model : StyleHMM
        Fitted.
    style : array-like (P,) or (T, P)
        One style, or one per frame of ``state_sequence(path, held)`` (T frames).
    encoder : PoseEncoder
        The fitted encoder of the training features.
    path : sequence of int (K,)
        The states visited, in order.
    held : array (K,)
        Frames each path entry is held for.
    frame_time : float
        Seconds per frame.
    mode, contacts, contact_sigma, accelerations, floor, phase_means
        As :func:`synthesize` (``method="mlpg"``).

    Returns
    -------
    SynthesisResult
        ``style`` is the style, or the per-frame styles' mean; ``key_poses`` each path entry's state
        mean at the style of its hold's middle frame.
    """
    if mode not in MIXTURE_MODES:
        raise ValueError(f"mode must be 'dominant' or 'em' for method='mlpg'; got {mode!r}")
    dt = float(frame_time)
    theta = np.asarray(style, dtype=float)
    states = state_sequence(path, held)
    if theta.ndim == 2 and theta.shape[0] != states.size:
        raise ValueError(f"a per-frame style must have one row per frame of the path's {states.size} frames; got "
                         f"{theta.shape[0]}")
    static_idx, velocity_idx = (np.asarray(a) for a in encoder.velocity_pairs())
    drift_static, _ = drifting_pairs(encoder)
    penalty = None
    if contacts is not None:
        if len(contacts.probabilities) != model.n_states:
            raise ValueError(f"contacts has {len(contacts.probabilities)} states; the model has {model.n_states}")
        if abs(dt - float(encoder.frame_time_)) > 1e-9 * dt:
            raise ValueError("contacts need the encoder's frame time (frame_time=None)")
        penalty = PlantedFeet(encoder, contacts.frame_weights(states, style=theta), contacts.feet,
                              SIGMA_M_S if contact_sigma is None else contact_sigma)
    if floor is not None:
        penalty = PenaltySum(penalty, FloorContact(encoder, floor, _planted_frames(contacts, states, floor.feet, theta)))
    prior = None
    if accelerations is not None:
        if accelerations.coefficients.shape[0] != model.n_states:
            raise ValueError(f"accelerations has {accelerations.coefficients.shape[0]} states; the model has "
                             f"{model.n_states}")
        if abs(dt - accelerations.frame_time) > 1e-9 * dt:
            raise ValueError(f"accelerations were learned at {accelerations.frame_time} s per frame; the synthesis "
                             f"runs at {dt} (frame_time=None gives the encoder's)")
        prior = accelerations.prior(states, theta)
    offsets = None
    if phase_means is not None:
        if phase_means.coefficients.shape[0] != model.n_states:
            raise ValueError(f"phase_means has {phase_means.coefficients.shape[0]} states; the model has "
                             f"{model.n_states}")
        base = None
        if phase_means.interpolate:     # the frames' own (dominant component) means, at their styles
            dominant = model.means_[np.arange(model.n_states), np.argmax(model.weights_, axis=1)][states]
            omega = (np.column_stack([theta, np.ones(states.size)]) if theta.ndim == 2
                     else np.broadcast_to(np.append(theta, 1.0), (states.size, theta.size + 1)))
            base = np.einsum("tdp,tp->td", dominant, omega)
        offsets = phase_means.frame_offsets(states, theta, base)
    poses = mlpg_trajectory(model, theta, states, static_idx, velocity_idx, dt, mixture=mode,
                            free_static=tuple(int(i) for i in drift_static),
                            exp_maps=encoder_exp_maps(encoder), penalty=penalty, prior=prior,
                            mean_offsets=offsets)
    if not np.isfinite(poses).all():
        raise ValueError("synthesis produced non-finite poses (check the model parameters)")
    starts = np.concatenate([[0], np.cumsum(np.asarray(held, dtype=float))[:-1]])
    key_times = (starts + 0.5 * np.asarray(held, dtype=float)) * dt
    if theta.ndim == 2:
        middle = np.minimum((starts + 0.5 * np.asarray(held, dtype=float)).astype(int), states.size - 1)
        keys = np.stack([key_poses(model, theta[t], "dominant")[j] for t, j in zip(middle, path)])
        return SynthesisResult(poses, encoder.inverse_transform(poses), np.asarray(path), key_times,
                               np.asarray(held, dtype=float), dt, theta.mean(axis=0), keys)
    return SynthesisResult(poses, encoder.inverse_transform(poses), np.asarray(path), key_times,
                           np.asarray(held, dtype=float), dt, theta, key_poses(model, theta, "dominant")[path])


def _planted_frames(contacts, states, feet, style=None):
    """(T, F) of the frames whose states put each of ``feet`` down at ``style`` (0 for feet ``contacts``
    does not know), or None without contacts."""
    if contacts is None:
        return None
    down = contacts.frame_contacts(states, style=style)
    known = {f: k for k, f in enumerate(contacts.feet)}
    out = np.zeros((len(states), len(feet)))
    for k, f in enumerate(feet):
        if f in known:
            out[:, k] = down[:, known[f]]
    return out


def sample_motion(model, style, encoder, n_frames: int, random_state=None) -> SynthesisResult:
    """Stochastic synthesis: draw ``n_frames`` poses from the model at ``style`` and decode.

    For comparison with :func:`synthesize`: frames are independent draws given the
    states, so the motion jitters; that is the point of the comparison.

    Parameters
    ----------
    model : StyleHMM
        Fitted.
    style : array-like (P,)
    encoder : PoseEncoder
        Fitted; decodes the draws.
    n_frames : int
    random_state : int, Generator or None

    Returns
    -------
    SynthesisResult
    """
    theta = check_style(model, style)
    X, states = model.sample(n_frames, theta, random_state=random_state)
    motion = encoder.inverse_transform(X)
    dt = float(encoder.frame_time_)
    return SynthesisResult(X, motion, np.asarray(states), np.arange(n_frames) * dt,
                           np.ones(n_frames), dt, theta)
