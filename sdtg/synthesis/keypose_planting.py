"""Planted feet for the paper's keypose synthesis: the states' contacts pinned by two-bone IK (issue 21).

The keypose method's Hermite curve passes through the key poses and knows nothing of the floor: between
two keys a foot the states put down keeps moving with the curve (on the shared Bandai walks the
contact foot slid 7.7-16.7x the captures' speed).  The ML trajectory holds such feet still with a term
of its objective (:mod:`~sdtg.synthesis.planted_feet`); a curve has no objective, so here the pin is a
synthesis step after the curve:

1. each frame's state and part of its hold is read off the keypose result's keys
   (:func:`keypose_frame_states`), and the states' contact model
   (:class:`~sdtg.synthesis.contacts.StateContacts`, its lines in theta) says where each ankle is down;
2. each run of contact frames is pinned where the foot lands (its ankle's horizontal position at the
   run's first frame; or the run's mean position), at the captures' contact height
   (:class:`~sdtg.synthesis.floor.FloorLevels`) where given, else at the curve's own heights;
3. the pin's correction fades in before the run and out after it (smoothstep over ``blend_frames``),
   and each leg reaches its target by closed-form two-bone IK
   (:func:`sdtg.motion.footlock.reach_ankle_targets`: hip, knee, ankle rotations only, bone lengths
   kept, the root lowered only where a target is out of reach).

Frames outside the runs and their fades are the paper's curve, untouched.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from sdtg.motion.motion import metres_per_unit

#: Frames over which a pin fades in before its contact run and out after it (4 frames: 0.13 s at 30 fps).
BLEND_FRAMES = 4
#: How a pin's correction is carried into the frames around its contact run (:func:`planted_targets`).
BLENDS = ("swing", "fade")
#: A lift of the states' contacts shorter than this is no swing and is filled (s; the captures' swings last
#: 0.3-0.5 s), and a contact shorter than :data:`MIN_CONTACT_S` no stance (:func:`clean_contact_runs`).
MIN_SWING_S = 0.2
MIN_CONTACT_S = 0.1
#: Where a contact run is pinned: the ankle's position where the foot lands (the run's first frame), or its mean.
ANCHORS = ("landing", "mean")
_FOOTLOCK_ANCHOR = {"landing": "start", "mean": "mean"}


def keypose_frame_states(result) -> np.ndarray:
    """(T,) the state of each frame of a keypose synthesis, read off its keys.

    Key k (``result.state_path[k]``) sits at ``result.key_times[k]`` in the middle of its hold of
    ``result.durations[k]`` frames; a looped cycle's holds are all stretched by one factor (so a cycle
    lasts a whole number of frames, :func:`~sdtg.synthesis.keypose.keys_to_frames`), recovered here from
    the first two keys.  Frame t belongs to the key whose stretched hold contains ``t * frame_time``.
    Consecutive keys of one state (phase key poses) form one run, so
    :func:`~sdtg.synthesis.contacts.hold_bins` of the result gives each frame its part of the hold.

    Parameters
    ----------
    result : SynthesisResult
        Of ``synthesize(method="keypose")``.

    Returns
    -------
    ndarray of int (T,)
    """
    path = np.asarray(result.state_path, dtype=int).ravel()
    centres = np.asarray(result.key_times, dtype=float).ravel()
    held = np.asarray(result.durations, dtype=float).ravel()
    if not (path.size == centres.size == held.size) or path.size == 0:
        raise ValueError(f"a keypose result has one state, key time and hold per key; got {path.size}, "
                         f"{centres.size}, {held.size}")
    dt = float(result.frame_time)
    T = len(result.poses)
    stretch = 1.0
    if path.size > 1:
        stretch = (centres[1] - centres[0]) / (0.5 * (held[0] + held[1]) * dt)
    ends = centres + 0.5 * held * stretch * dt
    key = np.minimum(np.searchsorted(ends, np.arange(T) * dt + 1e-9 * dt, side="right"), path.size - 1)
    return path[key]


def clean_contact_runs(mask, min_swing_frames: int = 0, min_contact_frames: int = 0) -> np.ndarray:
    """(T,) bool: ``mask`` with lifts shorter than ``min_swing_frames`` filled, then contacts shorter than
    ``min_contact_frames`` dropped.

    A state's contact line can switch a foot off for a frame or two inside a stance (a bump of the curve
    in a landing state's later third) or on for a frame or two in a swing; pinned as they are, each such
    switch is a pin released and taken again a few frames later, a V in the ankle's height.  A lift
    that is not a swing (the captures' swings last 0.3-0.5 s) is filled; a touch that is not a stance
    is left to the curve.  Lifts before the first contact and after the last are kept.
    """
    from sdtg.motion.contact import contact_runs

    m = np.asarray(mask, dtype=bool).copy()
    starts, stops = contact_runs(m)
    for b, a in zip(stops[:-1], starts[1:]):
        if a - b < min_swing_frames:
            m[b:a] = True
    starts, stops = contact_runs(m)
    for a, b in zip(starts, stops):
        if b - a < min_contact_frames:
            m[a:b] = False
    return m


def planted_targets(ankle, mask, *, blend: str = "swing", blend_frames: int = BLEND_FRAMES, anchor: str = "landing",
                    height: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Target positions of one ankle and the frames they apply to.

    Each contact run of ``mask`` is pinned at the ankle's horizontal position where the foot lands (the
    run's first frame; or the run's mean) and at ``height`` (else the ankle's own heights).  The pin's
    correction c_t = target_t - ankle_t is then carried into the frames around the runs:

    * ``blend="swing"``: across each swing (the frames between two runs) c goes from its value at the
      lift-off frame to its value at the next landing along a smoothstep in time, so the catch-up of a
      foot that slid is spread over the whole swing; before the first run it rises from 0 at the
      motion's start, after the last it falls to 0 at its end (``blend_frames`` is unused);
    * ``blend="fade"``: as :func:`sdtg.motion.footlock.foot_lock`, each run's boundary correction fades to
      0 over ``blend_frames`` frames after the run and before it, and frames further away are untouched.

    Parameters
    ----------
    ankle : ndarray (T, 3)
        The ankle's world positions (Y up).
    mask : ndarray of bool (T,)
        Frames the ankle is down.
    blend : {"swing", "fade"}
    blend_frames : int
    anchor : {"landing", "mean"}
    height : float, optional
        Pinned height (the captures' contact height); None keeps the ankle's own heights.

    Returns
    -------
    target : ndarray (T, 3)
    active : ndarray of bool (T,)
        Frames whose target differs from the input's position (the runs and their blends).
    """
    from sdtg.motion.contact import contact_runs
    from sdtg.motion.footlock import pin_corrections

    if anchor not in ANCHORS:
        raise ValueError(f"anchor must be one of {ANCHORS}; got {anchor!r}")
    if blend not in BLENDS:
        raise ValueError(f"blend must be one of {BLENDS}; got {blend!r}")
    if isinstance(blend_frames, bool) or int(blend_frames) != blend_frames or blend_frames < 0:
        raise ValueError(f"blend_frames must be an integer >= 0; got {blend_frames!r}")
    ankle = np.asarray(ankle, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    corr, weight = pin_corrections(ankle, mask, int(blend_frames), False, _FOOTLOCK_ANCHOR[anchor], height)
    if blend == "swing":
        starts, stops = contact_runs(mask)
        T = len(ankle)
        if starts.size:
            # the swings between runs, then the part-swings before the first and after the last run, which
            # ramp from / to no correction at a virtual frame just outside the motion (a landing at the
            # motion's start is then eased in over its whole partial swing, not over a few frames)
            lifts = np.r_[-1, stops - 1]                     # frame of each lift-off (-1: the motion's start)
            lands = np.r_[starts, T]                         # and of the landing after it (T: past the end)
            zero = np.zeros(3)
            for b, a in zip(lifts, lands):
                if a - b < 2:
                    continue
                t = np.arange(b + 1, a)
                u = (t - b) / (a - b)
                s = (u * u * (3.0 - 2.0 * u))[:, None]
                corr[t] = (1.0 - s) * (corr[b] if b >= 0 else zero) + s * (corr[a] if a < T else zero)
                weight[t] = 1.0
    return ankle + corr, weight > 0


def plant_keypose_feet(result, encoder, contacts, floor=None, *, blend: str = "swing",
                       blend_frames: int = BLEND_FRAMES, anchor: str = "landing", threshold: float = 0.5,
                       min_swing_s: float = MIN_SWING_S, min_contact_s: float = MIN_CONTACT_S):
    """A keypose synthesis with the ankles its states put down pinned (module docstring).

    Parameters
    ----------
    result : SynthesisResult
        Of ``synthesize(method="keypose")`` (after the heading hold, if any).
    encoder : PoseEncoder
        Fitted; the result's poses are re-encoded from the pinned motion.
    contacts : StateContacts
        The states' contact probabilities; at ``result.style`` (its lines in theta where learned).
    floor : FloorLevels, optional
        The captures' contact height of each ankle, where it is pinned; None: the curve's own heights.
    blend : {"swing", "fade"}
    blend_frames : int
    anchor : {"landing", "mean"}
        :func:`planted_targets`.
    threshold : float
        A foot is down where its probability is at least this.
    min_swing_s, min_contact_s : float
        :func:`clean_contact_runs`, in seconds (0: the states' contacts as they are).

    Returns
    -------
    SynthesisResult
        ``motion`` pinned, ``poses`` its encoding; the other fields as ``result``'s.
    """
    from sdtg.motion.contact import foot_joint_names
    from sdtg.motion.footlock import reach_ankle_targets

    motion = result.motion
    states = keypose_frame_states(result)
    if states.max() >= len(contacts.probabilities):
        raise ValueError(f"contacts has {len(contacts.probabilities)} states; the synthesis visits state "
                         f"{states.max()}")
    down = contacts.frame_contacts(states, threshold, style=result.style)
    ankles = [a for a in foot_joint_names(motion.joint_names, use_toes=False) if a in contacts.feet]
    if not ankles:
        raise ValueError(f"contacts know no ankle of this skeleton: feet {list(contacts.feet)}")
    heights = {}
    if floor is not None:
        if metres_per_unit(floor.unit) != metres_per_unit(motion.unit):
            raise ValueError(f"floor levels are in {floor.unit!r}, the synthesis in {motion.unit!r}")
        heights = {a: float(floor.contact[floor.feet.index(a)]) for a in ankles if a in floor.feet}
    p = motion.world_positions()
    names = list(motion.joint_names)
    for name, v in (("min_swing_s", min_swing_s), ("min_contact_s", min_contact_s)):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a duration >= 0 in seconds; got {v!r}")
    dt = float(result.frame_time)
    swing, touch = int(np.ceil(min_swing_s / dt - 1e-9)), int(np.ceil(min_contact_s / dt - 1e-9))
    targets = {a: planted_targets(p[:, names.index(a)], clean_contact_runs(down[:, contacts.feet.index(a)], swing, touch),
                                  blend=blend, blend_frames=blend_frames, anchor=anchor, height=heights.get(a))
               for a in ankles}
    pinned = reach_ankle_targets(motion, targets, blend_frames=int(blend_frames))
    return dataclasses.replace(result, motion=pinned, poses=encoder.transform(pinned))
