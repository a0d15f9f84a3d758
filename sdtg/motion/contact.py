"""Foot contacts: when a foot joint is planted on the floor (DESIGN section 5, docs/contacts.md).

A foot joint is in contact in a frame when it is

* **low**: less than ``height_threshold`` above *its own* floor, the ``floor_percentile``-th
  percentile of its height over the take (an ankle rests ~12 cm up, a toe ~4 cm; one global
  floor would never see the ankle down), and
* **slow**: its 3-D speed (central differences) is below ``speed_threshold``.

Runs of such frames shorter than ``min_duration`` are dropped (a swing foot that skims the
floor).  At each end of a remaining run that does not touch the clip's edge, the touch-down
and lift-off frames (a foot rolling onto or off its heel or toe while already or still low)
are peeled off: frames faster than ``max(edge_speed_floor, edge_speed_factor * median speed
of the run)``, a stricter speed bound at the ends only (a hysteresis).  Relative to the run's
own median, so a foot that glides through the whole run at, say, 1 m/s keeps its ends and
is still scored as sliding; ``trim`` seconds more can be cut off each interior end.

Height alone cannot separate stance from swing on real walks: a swing toe passes 1-3 cm
above its floor at 2-4 m/s.  The speed bound is deliberately loose (1.5 m/s): it rejects
the swing but keeps a foot that *slides* in contact at up to about that speed, so the skate
metric still sees synthesised feet that glide.  The defaults were calibrated on the 30
shared Bandai walks and the procedural walker by ``tools/calibration/calibrate_contacts.py``; the
table is in docs/contacts.md.
"""
from __future__ import annotations

import re

import numpy as np

from sdtg.motion.motion import metres_per_unit

UP_AXIS = 1

#: Calibrated defaults (docs/contacts.md).
HEIGHT_THRESHOLD_M = 0.03
SPEED_THRESHOLD_M_S = 1.5
MIN_DURATION_S = 0.1
EDGE_SPEED_FACTOR = 3.0
EDGE_SPEED_FLOOR_M_S = 0.2
TRIM_S = 0.0
FLOOR_PERCENTILE = 5.0

_FOOT_ROLES = ("l_foot", "r_foot")
_TOE_ROLES = ("l_toe", "r_toe")


def _seconds_to_frames(seconds: float, fps: float, name: str) -> int:
    if not (np.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"{name} must be a non-negative number of seconds; got {seconds!r}")
    return int(np.floor(seconds * fps + 0.5))


def contact_runs(mask) -> tuple[np.ndarray, np.ndarray]:
    """Maximal runs of True in a 1-D boolean array.

    Returns
    -------
    starts, stops : ndarray of int
        Run ``k`` covers frames ``starts[k] .. stops[k] - 1``.
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 1:
        raise ValueError(f"mask must be 1-D; got shape {m.shape}")
    edges = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _clean_runs(raw: np.ndarray, speed: np.ndarray, min_frames: int, edge_factor: float, edge_floor: float,
                trim_frames: int) -> np.ndarray:
    """Drop runs shorter than ``min_frames``; peel fast frames and ``trim_frames`` off interior run ends."""
    T = raw.shape[0]
    out = np.zeros_like(raw)
    for f in range(raw.shape[1]):
        for a, b in zip(*contact_runs(raw[:, f])):
            if b - a < min_frames:
                continue
            limit = np.inf if np.isinf(edge_factor) else max(edge_floor, edge_factor * float(np.median(speed[a:b, f])))
            while 0 < a < b and speed[a, f] > limit:       # a clip edge is not a touch-down
                a += 1
            while a < b < T and speed[b - 1, f] > limit:
                b -= 1
            a2 = a if a == 0 else a + trim_frames
            b2 = b if b == T else b - trim_frames
            if b2 > a2:
                out[a2:b2, f] = True
    return out


def detect_contacts(foot_positions, fps, unit, *, height_threshold=HEIGHT_THRESHOLD_M,
                    speed_threshold=SPEED_THRESHOLD_M_S, min_duration=MIN_DURATION_S,
                    edge_speed_factor=EDGE_SPEED_FACTOR, edge_speed_floor=EDGE_SPEED_FLOOR_M_S, trim=TRIM_S,
                    floor_percentile=FLOOR_PERCENTILE, floor=None) -> np.ndarray:
    """Contact mask of F foot joints from their world positions.

    Parameters
    ----------
    foot_positions : array_like, shape (T, F, 3)
        World positions of the foot joints in ``unit``, Y up; T >= 2.
    fps : float
        Frame rate (frames/s).
    unit : str
        Length unit of ``foot_positions`` (a key of ``UNIT_TO_METRES``).
    height_threshold : float
        Metres above the foot's own floor under which it may be in contact.
    speed_threshold : float
        3-D speed (m/s) under which it may be in contact.
    min_duration : float
        Seconds: shorter runs of low-and-slow frames are not contacts.
    edge_speed_factor, edge_speed_floor : float
        At interior run ends, frames faster than ``max(edge_speed_floor, edge_speed_factor *
        median speed of the run)`` (m/s) are not contacts.  ``edge_speed_factor=inf``
        turns the peeling off.
    trim : float
        Seconds removed from both ends of each run (except at the clip's edges).
    floor_percentile : float
        Percentile (0-100) of each foot's height taken as its floor.
    floor : None or array_like, shape (F,) or ()
        Floor height per foot in ``unit``; None estimates it (see above).

    Returns
    -------
    ndarray of bool, shape (T, F)
    """
    p = np.asarray(foot_positions, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[0] < 2:
        raise ValueError(f"foot_positions must have shape (T, F, 3) with T >= 2; got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("foot_positions has non-finite values")
    fps = float(fps)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number of frames per second; got {fps!r}")
    for name, value in (("height_threshold", height_threshold), ("speed_threshold", speed_threshold),
                        ("edge_speed_floor", edge_speed_floor)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a non-negative number (m, m/s); got {value!r}")
    if not edge_speed_factor > 0:
        raise ValueError(f"edge_speed_factor must be positive (inf: no peeling); got {edge_speed_factor!r}")
    if not 0 <= floor_percentile <= 100:
        raise ValueError(f"floor_percentile must be in [0, 100]; got {floor_percentile!r}")
    p = p * metres_per_unit(unit)
    h = p[..., UP_AXIS]
    if floor is None:
        floor_m = np.percentile(h, floor_percentile, axis=0)
    else:
        f = np.asarray(floor, dtype=float).ravel()
        if f.size not in (1, p.shape[1]) or not np.all(np.isfinite(f)):
            raise ValueError(f"floor must be one finite height or one per foot ({p.shape[1]}); got {floor!r}")
        floor_m = np.broadcast_to(f * metres_per_unit(unit), (p.shape[1],))
    speed = np.linalg.norm(np.gradient(p, axis=0), axis=-1) * fps
    raw = ((h - floor_m) < height_threshold) & (speed < speed_threshold)
    return _clean_runs(raw, speed, max(1, _seconds_to_frames(min_duration, fps, "min_duration")),
                       float(edge_speed_factor), float(edge_speed_floor), _seconds_to_frames(trim, fps, "trim"))


# -- thresholds calibrated on the captures -------------------------------------------------

#: The contact height is this fraction of the captures' lift (the 95th percentile of a foot joint's
#: height above its floor, median over foot joints).  The docs/contacts.md grid found 2 and 3 cm
#: equally right on the shared takes (median take skate 0.000), 0.17-0.25 of their ankles' 12 cm
#: lift; a quarter keeps the 3 cm chosen there on Bandai and scales with another skeleton's steps.
CONTACT_HEIGHT_FRACTION = 0.25
#: Percentile of the captures' contact-foot speeds above which a planted foot skates (the smaller
#: of the frame pair's speed and its 0.25 s mean, both of which GMD's test requires to exceed it):
#: the captures themselves then skate in at most 1 % of their contact frame pairs.
SKATE_SPEED_PERCENTILE = 99.0
#: Floors of the calibration: captures whose planted feet are exactly still (the walker: 1e-13 m/s)
#: would otherwise call any motion of a planted foot a skate.  5 cm/s is below the smallest
#: figure of the 29 shared takes (8.4 cm/s, childish_002).
MIN_SKATE_SPEED_M_S = 0.05
#: ... and a capture that never lifts its feet would give no contact height (m).
MIN_CONTACT_HEIGHT_M = 0.005
#: Duration of the skate test's moving average (GMD: 5 frames at 20 fps).
SKATE_WINDOW_S = 0.25


class ContactThresholds:
    """The contact detector's height and speed bound, and the speed over which a contact skates.

    Parameters
    ----------
    height_m : float
        Height above a foot's own floor under which it may be in contact (m).
    speed_m_s : float
        3-D speed under which it may be in contact (m/s).
    skate_speed_m_s : float
        Horizontal speed over which a foot in contact skates (m/s), for
        :func:`sdtg.metrics.skate.foot_skate`'s ``speed_threshold``.
    source : str
        ``"calibrated"`` (:func:`calibrate_contact_thresholds`) or ``"given"``.
    n_frames : int, optional
        Frames the calibration saw.
    """

    def __init__(self, height_m: float, speed_m_s: float, skate_speed_m_s: float, source: str = "given",
                 n_frames: int = 0):
        for name, v in (("height_m", height_m), ("speed_m_s", speed_m_s), ("skate_speed_m_s", skate_speed_m_s)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number (m, m/s); got {v!r}")
        self.height_m, self.speed_m_s, self.skate_speed_m_s = float(height_m), float(speed_m_s), float(skate_speed_m_s)
        self.source, self.n_frames = source, int(n_frames)

    def detector_kwargs(self) -> dict:
        """``height_threshold`` and ``speed_threshold`` for :func:`detect_contacts`/:func:`foot_contacts`."""
        return {"height_threshold": self.height_m, "speed_threshold": self.speed_m_s}

    def replace(self, height_m=None, speed_m_s=None, skate_speed_m_s=None) -> "ContactThresholds":
        """A copy with the given values fixed by hand (``source`` then says which)."""
        given = [n for n, v in (("height", height_m), ("speed", speed_m_s), ("skate speed", skate_speed_m_s))
                 if v is not None]
        if not given:
            return self
        source = "given" if len(given) == 3 else f"{self.source}, {' and '.join(given)} given"
        return ContactThresholds(self.height_m if height_m is None else height_m,
                                 self.speed_m_s if speed_m_s is None else speed_m_s,
                                 self.skate_speed_m_s if skate_speed_m_s is None else skate_speed_m_s,
                                 source, self.n_frames)

    def to_dict(self) -> dict:
        return {"height_m": self.height_m, "speed_m_s": self.speed_m_s, "skate_speed_m_s": self.skate_speed_m_s,
                "source": self.source, "n_frames": self.n_frames}

    def __repr__(self) -> str:
        return (f"ContactThresholds(height {100 * self.height_m:.2f} cm, speed {self.speed_m_s:.2f} m/s, "
                f"skate {100 * self.skate_speed_m_s:.1f} cm/s, {self.source})")


def skate_window_frames(fps: float) -> int:
    """Odd number of frames nearest :data:`SKATE_WINDOW_S` at ``fps`` (as :func:`sdtg.metrics.skate.window_frames`)."""
    return max(1, int(2 * np.floor((SKATE_WINDOW_S * float(fps) - 1) / 2 + 0.5) + 1))


def contact_mean_speed(speed, contact, window: int) -> np.ndarray:
    """Each frame pair's speed averaged over the contact pairs of its foot in a centred window.

    ``S(v * c) / S(c)`` with ``S`` the zero-padded moving sum over ``window`` pairs: the mean
    speed of the foot over the part of the window it is planted, so a pair at the end of a
    contact is not averaged with the swing around it (GMD's mean over every pair is; a real
    foot rolling off its heel then reads as a skate).  NaN where the window holds no contact.

    Parameters
    ----------
    speed : ndarray, shape (T - 1, F)
        Horizontal speed per frame pair (m/s).
    contact : ndarray of bool, shape (T - 1, F)
        Pairs in contact.
    window : int
        Odd number of pairs.

    Returns
    -------
    ndarray, shape (T - 1, F)
    """
    from scipy.ndimage import uniform_filter1d

    c = np.asarray(contact, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (uniform_filter1d(np.asarray(speed, dtype=float) * c, size=window, axis=0, mode="constant")
                / uniform_filter1d(c, size=window, axis=0, mode="constant"))


def calibrate_contact_thresholds(motions, *, feet=None, use_toes: bool = True,
                                 speed_m_s: float = SPEED_THRESHOLD_M_S) -> ContactThresholds:
    """Contact height and skate speed from the captures' own feet (docs/contacts.md).

    * **Contact height**: :data:`CONTACT_HEIGHT_FRACTION` of the captures' lift, the 95th
      percentile of each foot joint's height above its own floor (its
      :data:`FLOOR_PERCENTILE` th percentile), median over the foot joints of all takes; at
      least :data:`MIN_CONTACT_HEIGHT_M`.
    * **Skate speed**: with contacts detected at that height and ``speed_m_s``
      (:func:`detect_contacts`), the :data:`SKATE_SPEED_PERCENTILE` th percentile over the
      contact frame pairs of the smaller of the pair's horizontal speed and its mean over the
      contact pairs of a :data:`SKATE_WINDOW_S` window (:func:`contact_mean_speed`): the two
      speeds the skate test (:func:`sdtg.metrics.skate.foot_skate`, ``average="contact"``)
      requires to exceed it, so the captures skate in at most 1 % of their contact pairs.  At
      least :data:`MIN_SKATE_SPEED_M_S`.

    The detector's speed bound stays ``speed_m_s`` (1.5 m/s: loose on purpose, so a foot that
    slides in contact is still a contact and is seen sliding).  Everything is in metres and
    seconds: the same takes in another unit give the same thresholds, resampled ones nearly
    the same (within 15 % on the shared takes from 30 to 120 fps: resampling changes speeds).

    Parameters
    ----------
    motions : Motion or sequence of Motion
        The captures (e.g. a run's training takes, as the model saw them).
    feet : list of str, optional
        Foot joints; default :func:`foot_joint_names` of each motion.
    use_toes : bool
        Include toe joints where the skeleton has them.
    speed_m_s : float
        The contact detector's speed bound (m/s).

    Returns
    -------
    ContactThresholds
        ``source="calibrated"``.

    Raises
    ------
    ValueError
        No motion of at least 3 frames.
    """
    from sdtg.motion.motion import Motion

    motions = [motions] if isinstance(motions, Motion) else list(motions)
    motions = [m for m in motions if m.n_frames >= 3]
    if not motions:
        raise ValueError("calibrate_contact_thresholds needs at least one motion of 3 frames or more")
    lifts, feet_m = [], []
    for m in motions:
        names = list(feet) if feet is not None else foot_joint_names(m.joint_names, use_toes)
        p = m.world_positions()[:, [m.skeleton.index(n) for n in names]] * metres_per_unit(m.unit)
        h = p[..., UP_AXIS]
        lifts.append(np.percentile(h, 95, axis=0) - np.percentile(h, FLOOR_PERCENTILE, axis=0))
        feet_m.append((m.fps, p))
    height = max(CONTACT_HEIGHT_FRACTION * float(np.median(np.concatenate(lifts))), MIN_CONTACT_HEIGHT_M)
    sliding = []
    for fps, p in feet_m:
        contact = detect_contacts(p, fps, "m", height_threshold=height, speed_threshold=speed_m_s)
        pair = contact[:-1] & contact[1:]
        v = np.linalg.norm(np.diff(p[..., [0, 2]], axis=0), axis=-1) * fps          # (T-1, F) m/s
        sliding.append(np.minimum(v, contact_mean_speed(v, pair, skate_window_frames(fps)))[pair])
    sliding = np.concatenate(sliding)
    skate = float(np.percentile(sliding, SKATE_SPEED_PERCENTILE)) if sliding.size else 0.0
    return ContactThresholds(height, speed_m_s, max(skate, MIN_SKATE_SPEED_M_S), "calibrated",
                             n_frames=int(sum(m.n_frames for m in motions)))


# -- which joints are feet ---------------------------------------------------------------

def _side(name: str) -> str | None:
    """'l', 'r' or None from a joint name's left/right marker (LeftFoot, Foot_L, l_ankle)."""
    tokens = [t.lower() for t in re.findall(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])|\d+", name)]
    for side, words in (("l", ("l", "left", "lt")), ("r", ("r", "right", "rt"))):
        if any(t in words for t in tokens):
            return side
    return None


def _guess_feet(joint_names, use_toes: bool) -> list[str]:
    """Foot/ankle (and toe) joints by name, for skeletons without a preset."""
    out = []
    kinds = [("foot", r"foot|ankle")] + ([("toe", r"toe")] if use_toes else [])
    for kind, pattern in kinds:
        for side in ("l", "r"):
            hits = [n for n in joint_names if re.search(pattern, n, re.I) and _side(n) == side
                    and not (kind == "foot" and re.search("toe", n, re.I))]
            if hits:
                out.append(hits[0])
            elif kind == "foot":
                raise KeyError(f"no {'left' if side == 'l' else 'right'} foot/ankle joint among "
                               f"{list(joint_names)}; pass the foot joints explicitly")
    return out


def foot_joint_names(joint_names, use_toes: bool = True) -> list[str]:
    """The joints that play the roles l_foot, r_foot (and l_toe, r_toe where present).

    Known skeletons (Bandai, CMU, the walker) use :func:`sdtg.motion.presets.role_map`;
    others fall back to names containing ``Foot``/``Ankle`` (``Toe``) with a left/right
    marker (``Left``/``Right``, ``_L``/``_R``, ``L_``/``R_``).
    """
    from sdtg.motion.presets import role_map

    try:
        roles = role_map(joint_names)
    except KeyError:
        return _guess_feet(joint_names, use_toes)
    missing = [r for r in _FOOT_ROLES if r not in roles]
    if missing:
        raise KeyError(f"skeleton has no joint for roles {missing}; roles present: {sorted(roles)}")
    wanted = _FOOT_ROLES + (_TOE_ROLES if use_toes else ())
    return [roles[r] for r in wanted if r in roles]


def foot_contacts(motion, *, feet=None, use_toes: bool = True, height_threshold=HEIGHT_THRESHOLD_M,
                  speed_threshold=SPEED_THRESHOLD_M_S, min_duration=MIN_DURATION_S,
                  edge_speed_factor=EDGE_SPEED_FACTOR, edge_speed_floor=EDGE_SPEED_FLOOR_M_S, trim=TRIM_S,
                  floor_percentile=FLOOR_PERCENTILE) -> dict[str, np.ndarray]:
    """Contact mask of each foot joint of a Motion (see :func:`detect_contacts`).

    Parameters
    ----------
    motion : Motion
        Y up, at least 2 frames.
    feet : list of str, optional
        Foot joints; default :func:`foot_joint_names` (ankles, plus toes if ``use_toes``).
    use_toes : bool
        Include the toe joints where the skeleton has them.
    height_threshold, speed_threshold, min_duration, edge_speed_factor, edge_speed_floor, trim, floor_percentile
        As in :func:`detect_contacts` (metres, m/s, seconds, m/s, seconds, percent).

    Returns
    -------
    dict
        Foot joint name -> bool ndarray (T,), in :func:`foot_joint_names` order.
    """
    names = list(feet) if feet is not None else foot_joint_names(motion.joint_names, use_toes)
    idx = [motion.skeleton.index(n) for n in names]
    mask = detect_contacts(motion.world_positions()[:, idx], motion.fps, motion.unit,
                           height_threshold=height_threshold, speed_threshold=speed_threshold,
                           min_duration=min_duration, edge_speed_factor=edge_speed_factor,
                           edge_speed_floor=edge_speed_floor, trim=trim, floor_percentile=floor_percentile)
    return {n: mask[:, k] for k, n in enumerate(names)}


# -- contacts per HMM state ----------------------------------------------------------------

def state_contact_probabilities(state_paths, contacts, n_states: int) -> np.ndarray:
    """Probability that each foot is in contact while the HMM is in each state.

    ``P[s, f] = #{frames with state s and foot f in contact} / #{frames with state s}``
    pooled over the training motions (the empirical estimate from their Viterbi paths).

    Parameters
    ----------
    state_paths : sequence of array_like of int, each shape (T_i,)
        Viterbi state path of each training motion, values in ``0 .. n_states - 1``.
    contacts : sequence of array_like of bool, each shape (T_i,) or (T_i, F)
        Contact mask of each motion at the same frames (e.g. :func:`foot_contacts`' values
        stacked as columns), same F for every motion.
    n_states : int

    Returns
    -------
    ndarray, shape (n_states, F)
        NaN for a state no frame visits.
    """
    if isinstance(state_paths, np.ndarray) and state_paths.ndim == 1:
        state_paths, contacts = [state_paths], [contacts]
    state_paths, contacts = list(state_paths), list(contacts)
    if len(state_paths) != len(contacts) or not state_paths:
        raise ValueError(f"need one contact mask per state path; got {len(state_paths)} paths, {len(contacts)} masks")
    if int(n_states) != n_states or n_states < 1:
        raise ValueError(f"n_states must be a positive integer; got {n_states!r}")
    n_states = int(n_states)
    counts = np.zeros(n_states)
    hits = None
    for i, (path, c) in enumerate(zip(state_paths, contacts)):
        s = np.asarray(path)
        c = np.asarray(c, dtype=bool)
        c = c[:, None] if c.ndim == 1 else c
        if s.ndim != 1 or c.ndim != 2 or c.shape[0] != s.shape[0]:
            raise ValueError(f"motion {i}: state path shape {s.shape} and contact mask shape {np.shape(contacts[i])} "
                             "must be (T,) and (T,) or (T, F) with the same T")
        if s.size and (not np.issubdtype(s.dtype, np.integer) or s.min() < 0 or s.max() >= n_states):
            raise ValueError(f"motion {i}: states must be integers in [0, {n_states - 1}]; got range "
                             f"[{s.min()}, {s.max()}] of dtype {s.dtype}")
        if hits is None:
            hits = np.zeros((n_states, c.shape[1]))
        elif c.shape[1] != hits.shape[1]:
            raise ValueError(f"motion {i} has {c.shape[1]} feet; motion 0 has {hits.shape[1]}")
        counts += np.bincount(s, minlength=n_states)
        np.add.at(hits, s, c.astype(float))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts[:, None] > 0, hits / counts[:, None], np.nan)


def contacts_from_states(frame_states, probabilities, feet, threshold: float = 0.5) -> dict[str, np.ndarray]:
    """Contact masks of a synthesised motion from its per-frame HMM states.

    Foot ``f`` is in contact at frame ``t`` when ``probabilities[frame_states[t], f] >=
    threshold`` (:func:`state_contact_probabilities`; a never-visited state, NaN, is no
    contact).  The masks feed :func:`sdtg.motion.footlock.foot_lock`.

    Parameters
    ----------
    frame_states : array_like of int, shape (T,)
        The state each output frame belongs to.
    probabilities : array_like, shape (n_states, F)
    feet : sequence of str, length F
        Foot joint names, in the columns' order.
    threshold : float
        In [0, 1].

    Returns
    -------
    dict
        Foot joint name -> bool ndarray (T,).
    """
    s = np.asarray(frame_states)
    p = np.asarray(probabilities, dtype=float)
    feet = list(feet)
    if p.ndim != 2 or p.shape[1] != len(feet):
        raise ValueError(f"probabilities must have shape (n_states, {len(feet)}) for feet {feet}; got {p.shape}")
    if s.ndim != 1 or (s.size and (not np.issubdtype(s.dtype, np.integer) or s.min() < 0 or s.max() >= p.shape[0])):
        raise ValueError(f"frame_states must be a 1-D array of integers in [0, {p.shape[0] - 1}]")
    if not 0 <= threshold <= 1:
        raise ValueError(f"threshold must be in [0, 1]; got {threshold!r}")
    with np.errstate(invalid="ignore"):
        mask = p[s] >= threshold                                 # NaN compares False
    return {name: mask[:, k] for k, name in enumerate(feet)}
