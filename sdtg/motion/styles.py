"""Style values measured from a motion itself (DESIGN section 3; paper section II).

The paper labels each training take with a style vector whose dimensions have a physical
meaning ("the height of right arm") and notes that these values can be computed from the
motions themselves.  Every measure here is a function ``motion -> float`` in metres, seconds
or steps per minute, whatever the motion's unit; joints are found by role through
:func:`sdtg.motion.presets.role_map` (Bandai, CMU and walker skeletons).  The "root" of every
measure is the ``hips`` role joint (for Bandai that is ``Hips``, not the floor-level
``joint_Root``).  Heights are world Y (up), horizontal means the XZ plane.

Public names: :func:`walking_speed`, :func:`hand_height`, :func:`stride_length`,
:func:`arm_swing`, :func:`cadence`, :func:`measure_styles`, :func:`footfalls` and the
registry :data:`STYLE_MEASURES` (name -> function) that configs refer to.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdtg.motion import presets
from sdtg.motion.motion import Motion, metres_per_unit

__all__ = [
    "Footfalls",
    "STYLE_MEASURES",
    "arm_swing",
    "cadence",
    "footfalls",
    "hand_height",
    "measure_styles",
    "stride_length",
    "walking_speed",
]

#: A foot is in contact while its joint is within this height (m) of its own low reference...
CONTACT_HEIGHT = 0.05
#: ...and moves horizontally slower than this (m/s).
CONTACT_SPEED = 0.2
#: Quantile of a foot joint's height taken as its "on the floor" reference.
FLOOR_QUANTILE = 0.10
#: Contact runs shorter than this (s) are ignored; gaps shorter than MERGE_GAP (s) between runs
#: whose footprints lie within MERGE_DISTANCE (m) are closed (one footfall, briefly interrupted).
MIN_CONTACT = 0.1
MERGE_GAP = 0.15
MERGE_DISTANCE = 0.10
#: Percentiles whose half-range is the swing amplitude (robust "half peak-to-peak").
SWING_PERCENTILES = (5.0, 95.0)
#: Band (Hz) searched for the stride frequency in the spectral fallback.
STRIDE_BAND = (0.25, 2.5)
#: Net horizontal hip travel (m) below which the heading comes from the hip line instead.
MIN_TRAVEL = 0.1

_SIDES = {"right": "r", "left": "l"}


# -- shared geometry ------------------------------------------------------------------------

class _Body:
    """World positions in metres of the joints the measures use, computed once."""

    def __init__(self, motion: Motion):
        if not isinstance(motion, Motion):
            raise TypeError(f"motion must be an sdtg Motion; got {type(motion).__name__}")
        if motion.n_frames < 2:
            raise ValueError(f"motion must have at least 2 frames to measure a style; got {motion.n_frames}")
        self.roles = presets.role_map(motion.joint_names)
        self.frame_time = float(motion.frame_time)
        self.n_frames = motion.n_frames
        self.positions = motion.world_positions() * metres_per_unit(motion.unit)
        self._index = {n: i for i, n in enumerate(motion.joint_names)}

    def joint(self, role: str) -> np.ndarray:
        if role not in self.roles:
            raise KeyError(f"this skeleton has no joint for role {role!r}; roles present: {sorted(self.roles)}")
        return self.positions[:, self._index[self.roles[role]]]

    def heading(self) -> np.ndarray:
        """Unit horizontal walking direction (3,): net hip travel, else the mean facing.

        The facing is ``cross(left_hip - right_hip, up)`` (the forward direction of a body
        whose left is to its left), averaged over frames.
        """
        hips = self.joint("hips")
        travel = hips[-1] - hips[0]
        travel[1] = 0.0
        if np.linalg.norm(travel) >= MIN_TRAVEL:
            return travel / np.linalg.norm(travel)
        across = self.joint("l_upleg") - self.joint("r_upleg")
        facing = np.cross(across, [0.0, 1.0, 0.0]).mean(axis=0)
        facing[1] = 0.0
        norm = np.linalg.norm(facing)
        if norm < 1e-9:
            raise ValueError("cannot find a heading: the hips neither travel nor face a horizontal direction")
        return facing / norm


def _side(side: str) -> str:
    if side not in _SIDES:
        raise ValueError(f"side must be 'right' or 'left'; got {side!r}")
    return _SIDES[side]


# -- walking speed, hand height, arm swing ----------------------------------------------------

def _speed(body: _Body) -> float:
    hips = body.joint("hips")
    d = hips[-1, [0, 2]] - hips[0, [0, 2]]
    return float(np.hypot(*d) / ((body.n_frames - 1) * body.frame_time))


def walking_speed(motion: Motion) -> float:
    """Average walking speed, m/s.

    Definition: ``|p_xz[T-1] - p_xz[0]| / ((T - 1) * frame_time)``, the net horizontal
    displacement of the ``hips`` role joint between the first and last frame over the
    elapsed time (the definition of ``root_speed_units_per_s`` in the shared mocap manifest).
    A curved path therefore reads slower than the speed along it.
    """
    return _speed(_Body(motion))


def _hand_height(body: _Body, side: str) -> float:
    s = _side(side)
    return float(np.mean(body.joint(f"{s}_hand")[:, 1] - body.joint("hips")[:, 1]))


def hand_height(motion: Motion, side: str = "right") -> float:
    """Mean height of a hand above the hips, m (the paper's "height of right arm").

    Definition: ``mean_t (y_hand[t] - y_hips[t])`` with ``y`` the world up coordinate of the
    ``r_hand``/``l_hand`` role joint (the wrist on Bandai and the walker) and of the ``hips``
    role joint.  Negative while the hand hangs below the hips.
    """
    return _hand_height(_Body(motion), side)


def _arm_swing(body: _Body, side: str) -> float:
    s = _side(side)
    fore_aft = (body.joint(f"{s}_hand") - body.joint("hips")) @ body.heading()
    lo, hi = np.percentile(fore_aft, SWING_PERCENTILES)
    return float(0.5 * (hi - lo))


def arm_swing(motion: Motion, side: str = "right") -> float:
    """Amplitude of a hand's fore-aft swing relative to the hips, m.

    Definition: with ``h`` the unit horizontal heading (the direction of net hip travel;
    when the hips travel under ``MIN_TRAVEL`` m, the mean facing from the hip joints) and
    ``s[t] = (p_hand[t] - p_hips[t]) . h``, the swing is half the range between the 5th and
    95th percentiles of ``s`` over frames.  For ``s = c + A sin(2 pi f t)`` sampled evenly
    over whole periods this is ``A cos(pi / 20) ~= 0.988 A``.
    """
    return _arm_swing(_Body(motion), side)


# -- footfalls: stride length and cadence -------------------------------------------------------

@dataclass(frozen=True)
class Footfalls:
    """Contact runs of one foot.

    Attributes
    ----------
    start, stop : ndarray of int
        First and one-past-last frame of each contact run.
    position : ndarray, shape (n, 2)
        Footprint of each run: median horizontal (x, z) position of the foot joint, m.
    """

    start: np.ndarray
    stop: np.ndarray
    position: np.ndarray

    def interior(self, n_frames: int) -> np.ndarray:
        """Mask of runs that neither start at the first frame nor end at the last."""
        return (self.start > 0) & (self.stop < n_frames)


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.diff(padded)
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _footfalls(body: _Body, side: str) -> Footfalls:
    foot = body.joint(f"{_side(side)}_foot")
    height = foot[:, 1] - np.quantile(foot[:, 1], FLOOR_QUANTILE)
    step = np.linalg.norm(np.diff(foot[:, [0, 2]], axis=0), axis=1) / body.frame_time
    # a frame's speed is the larger of its two neighbouring finite differences, so a run
    # never includes a frame where the foot has just started (or not yet stopped) moving
    speed = np.maximum(np.concatenate([step[:1], step]), np.concatenate([step, step[-1:]]))
    start, stop = _runs((height < CONTACT_HEIGHT) & (speed < CONTACT_SPEED))

    fps = 1.0 / body.frame_time
    merged_start, merged_stop = [], []
    for a, b in zip(start, stop):
        if merged_start:
            gap = a - merged_stop[-1]
            prev = np.median(foot[merged_start[-1]:merged_stop[-1], [0, 2]], axis=0)
            here = np.median(foot[a:b, [0, 2]], axis=0)
            if gap <= round(MERGE_GAP * fps) and np.linalg.norm(here - prev) < MERGE_DISTANCE:
                merged_stop[-1] = b
                continue
        merged_start.append(a)
        merged_stop.append(b)
    start, stop = np.array(merged_start, dtype=int), np.array(merged_stop, dtype=int)
    keep = (stop - start) >= max(2, round(MIN_CONTACT * fps))
    start, stop = start[keep], stop[keep]
    position = np.array([np.median(foot[a:b, [0, 2]], axis=0) for a, b in zip(start, stop)]).reshape(-1, 2)
    return Footfalls(start, stop, position)


def footfalls(motion: Motion, side: str = "right") -> Footfalls:
    """Contact runs (footfalls) of the ``r_foot``/``l_foot`` role joint (the ankle).

    A frame is in contact when the foot joint is less than ``CONTACT_HEIGHT`` (5 cm) above
    its own reference height -- the ``FLOOR_QUANTILE`` (10 %) quantile of its heights over
    the take, so the ankle's height above the floor cancels -- and its horizontal speed
    (the larger of the finite differences either side of the frame) is under
    ``CONTACT_SPEED`` (0.2 m/s).  Consecutive contact frames form a run; runs separated by
    at most ``MERGE_GAP`` s with footprints within ``MERGE_DISTANCE`` m are merged, and runs
    shorter than ``MIN_CONTACT`` s dropped.  A footfall is the onset of a run; its footprint
    is the median horizontal position of the foot over the run.
    """
    return _footfalls(_Body(motion), side)


def _stride_frequency(body: _Body) -> float:
    """Strides per second: the spectral peak of the feet's fore-aft separation.

    The separation ``(p_lfoot - p_rfoot) . heading`` completes one period per stride; its
    mean-removed, Hann-windowed, zero-padded spectrum is searched in ``STRIDE_BAND``.
    """
    sep = (body.joint("l_foot") - body.joint("r_foot")) @ body.heading()
    sep = (sep - sep.mean()) * np.hanning(len(sep))
    n_fft = max(8192, 1 << int(np.ceil(np.log2(16 * len(sep)))))
    power = np.abs(np.fft.rfft(sep, n_fft)) ** 2
    freq = np.fft.rfftfreq(n_fft, body.frame_time)
    band = (freq >= STRIDE_BAND[0]) & (freq <= STRIDE_BAND[1])
    if not band.any() or power[band].max() <= 0:
        raise ValueError("cannot estimate a stride frequency: the feet do not alternate")
    return float(freq[band][np.argmax(power[band])])


def _steps(body: _Body, complete: bool):
    """Consecutive footfalls of alternating feet: (onset intervals s, footprint advances m).

    ``complete`` keeps only runs not cut by the clip's ends (whole footprints); otherwise
    every run with a visible onset (start > 0).  The advance is the footprint difference
    projected on the heading, so the feet's lateral spacing does not count.
    """
    events = []
    for side in ("left", "right"):
        ff = _footfalls(body, side)
        keep = ff.interior(body.n_frames) if complete else ff.start > 0
        events += [(int(a), side, pos) for a, pos in zip(ff.start[keep], ff.position[keep])]
    events.sort(key=lambda e: e[0])
    heading = body.heading()[[0, 2]]
    pairs = [(e, f) for e, f in zip(events, events[1:]) if e[1] != f[1]]
    intervals = np.array([(f[0] - e[0]) * body.frame_time for e, f in pairs])
    advances = np.array([abs(float((f[2] - e[2]) @ heading)) for e, f in pairs])
    return intervals, advances


def _stride(body: _Body) -> float:
    distances = []
    for side in ("left", "right"):
        ff = _footfalls(body, side)
        pos = ff.position[ff.interior(body.n_frames)]
        if len(pos) >= 2:
            distances.append(np.linalg.norm(np.diff(pos, axis=0), axis=1))
    if distances:
        return float(np.mean(np.concatenate(distances)))
    _, advances = _steps(body, complete=True)
    if len(advances):
        return float(2.0 * np.mean(advances))
    return _speed(body) / _stride_frequency(body)


def stride_length(motion: Motion) -> float:
    """Mean stride length (one gait cycle = two steps), m.

    Definition: for each foot, the horizontal distances between the footprints of
    consecutive footfalls (see :func:`footfalls`; runs cut by the first or last frame are
    left out, since their footprint is incomplete), pooled over both feet and averaged.
    Fallbacks, for clips shorter than about two strides: when neither foot has two complete
    footfalls, twice the mean step length (the advance, along the heading, between
    consecutive complete footprints of alternating feet); with no such pair either,
    ``walking_speed / f`` with ``f`` the stride frequency from the spectrum of the feet's
    fore-aft separation, which is coarse on a clip of under two strides.
    """
    return _stride(_Body(motion))


def _cadence(body: _Body) -> float:
    intervals = []
    for side in ("left", "right"):
        ff = _footfalls(body, side)
        onsets = ff.start[ff.start > 0]
        if len(onsets) >= 2:
            intervals.append(np.diff(onsets) * body.frame_time)
    if intervals:
        return float(120.0 / np.mean(np.concatenate(intervals)))
    steps, _ = _steps(body, complete=False)
    if len(steps):
        return float(60.0 / np.mean(steps))
    return 120.0 * _stride_frequency(body)


def cadence(motion: Motion) -> float:
    """Steps per minute.

    Definition: ``120 / P`` with ``P`` the mean time (s) between consecutive footfall
    onsets of the same foot (one stride, two steps), pooled over both feet; onsets at the
    first frame are not footfalls and are left out.  Fallbacks: when neither foot has two
    onsets, ``60 / s`` with ``s`` the mean time between consecutive onsets of alternating
    feet (one step); with no such pair, ``120 f`` with ``f`` the spectral stride frequency
    (see :func:`stride_length`).
    """
    return _cadence(_Body(motion))


# -- all together -------------------------------------------------------------------------------

_MEASURES_ON_BODY = {
    "speed": _speed,
    "hand_height_right": lambda b: _hand_height(b, "right"),
    "hand_height_left": lambda b: _hand_height(b, "left"),
    "stride_length": _stride,
    "arm_swing_right": lambda b: _arm_swing(b, "right"),
    "arm_swing_left": lambda b: _arm_swing(b, "left"),
    "cadence": _cadence,
}


def _public(name, fn):
    def measure(motion: Motion) -> float:
        return fn(_Body(motion))

    measure.__name__ = name
    measure.__doc__ = f"Style measure {name!r} of a motion (see :func:`measure_styles`)."
    return measure


#: Unit of each style measure's value.
MEASURE_UNITS = {"speed": "m/s", "hand_height_right": "m", "hand_height_left": "m", "stride_length": "m",
                 "arm_swing_right": "m", "arm_swing_left": "m", "cadence": "steps/min"}


def measure_unit(name: str) -> str:
    """The unit of style measure ``name``'s values (``m``, ``m/s``, ``steps/min``).

    Raises
    ------
    KeyError
        ``name`` is not a style measure.
    """
    if name not in MEASURE_UNITS:
        raise KeyError(f"style measure {name!r} is unknown; known: {sorted(MEASURE_UNITS)}")
    return MEASURE_UNITS[name]


#: Style measure name -> function ``motion -> float``, for configs that name a measure.
STYLE_MEASURES = {name: _public(name, fn) for name, fn in _MEASURES_ON_BODY.items()}


def measure_styles(motion: Motion) -> dict[str, float]:
    """Every style measure of a motion, forward kinematics computed once.

    Returns
    -------
    dict
        ``speed`` (m/s, :func:`walking_speed`), ``hand_height_right`` and
        ``hand_height_left`` (m, :func:`hand_height`), ``stride_length`` (m,
        :func:`stride_length`), ``arm_swing_right`` and ``arm_swing_left`` (m,
        :func:`arm_swing`), ``cadence`` (steps/min, :func:`cadence`).
    """
    body = _Body(motion)
    return {name: fn(body) for name, fn in _MEASURES_ON_BODY.items()}
