"""Gait seen over a long look: the path, the ankles' smoothness, the floor, swings and steps.

Issue 21: a synthesis watched for ten cycles curves, stomps, sinks, glides or crosses its feet,
and none of the older metrics saw it.  Each function here measures one of these on world
positions, in physical units (metres, seconds, degrees; every array function takes ``fps`` and
``unit``), Y up, horizontal = X and Z:

* :func:`path_turning`: heading change of the root's floor path per metre walked, straightness
  (net displacement / path length), net speed;
* :func:`ankle_smoothness`: peak and 95th-percentile vertical ankle acceleration and jerk;
* :func:`floor_penetration`: share of frames with an ankle more than 1 cm below a given floor
  (the captures'), and the deepest;
* :func:`swing_clearances`: each swing's peak height above the foot's own floor;
* :func:`stride_rates` and :func:`cadence`: strides per second of each foot from its contact
  onsets, steps per second;
* :func:`lateral_crossing_share`: frames whose ankles are crossed left-right.

:func:`motion_gait` gathers them for one :class:`~sdtg.motion.motion.Motion` (joints by role,
contacts by :func:`sdtg.motion.contact.foot_contacts`); :mod:`sdtg.metrics.gait_reference`
compares a synthesis with its captures (ratios refused near 0, :mod:`sdtg.metrics.ratios`).
"""
from __future__ import annotations

import math

import numpy as np

from sdtg.motion.contact import contact_runs
from sdtg.motion.motion import metres_per_unit

__all__ = ["DEFAULT_PERIOD_S", "FLOOR_PERCENTILE", "MIN_PATH_SPEED_M_S", "PENETRATION_THRESHOLD_M",
           "ankle_smoothness", "cadence", "contact_onsets", "floor_penetration", "lateral_crossing_share",
           "motion_gait", "path_turning", "stride_rates", "swing_clearances", "vertical_derivatives"]

UP_AXIS = 1
HORIZONTAL_AXES = (0, 2)
#: Smoothing window of the root path (one gait cycle) when no stride period is known (s): a
#: human walking cycle takes 0.8-1.9 s (the shared takes); the sway it leaves is 1-2 degrees.
DEFAULT_PERIOD_S = 1.0
#: Where the cycle-averaged root moves slower than this (m/s) its direction is not a heading.
MIN_PATH_SPEED_M_S = 0.05
#: An ankle this far (m) below the floor penetrates it (issue 21: "more than 1 cm").
PENETRATION_THRESHOLD_M = 0.01
#: Percentile of a foot joint's heights taken as its floor (as :mod:`sdtg.motion.contact`).
FLOOR_PERCENTILE = 5.0


def _fps(fps) -> float:
    f = float(fps)
    if not (np.isfinite(f) and f > 0):
        raise ValueError(f"fps must be a positive number of frames per second; got {fps!r}")
    return f


def _array(x, name: str, ndim: int, min_frames: int, last: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == ndim - 1 and last is None:
        a = a[:, None]
    if a.ndim != ndim or a.shape[0] < min_frames or (last is not None and a.shape[-1] != last):
        shape = "(T, F)" if last is None else f"(T, {last})" if ndim == 2 else f"(T, F, {last})"
        raise ValueError(f"{name} must have shape {shape} with T >= {min_frames}; got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite values (first at index {tuple(np.argwhere(~np.isfinite(a))[0])})")
    return a


# -- the root's path -------------------------------------------------------------------------

def path_turning(root_positions, fps, unit, period_s: float | None = None) -> dict:
    """How much the root's floor path turns per metre, and how straight it is.

    The root sways toward each stance foot once per gait cycle, so its instantaneous direction
    swings by several degrees every step.  The heading is therefore taken on the path averaged
    over one cycle (a moving mean over ``period_s``, which removes a periodic sway exactly), and
    the turning is the net change of that heading from the first frame to the last (unwrapped,
    so a walk turning in circles reads more than 360 degrees).  Straightness is the raw path's
    net displacement over its length (the shared mocap manifest's definition).

    Parameters
    ----------
    root_positions : array_like, shape (T, 3)
        World positions of the root (pelvis) in ``unit``, Y up; T >= 2.
    fps : float
        Frames per second.
    unit : str or float
        Length unit of ``root_positions``.
    period_s : float, optional
        The gait cycle (s) the path is averaged over; default :data:`DEFAULT_PERIOD_S`.

    Returns
    -------
    dict
        ``heading_change_deg`` (signed, + counter-clockwise seen from above, i.e. from +Z
        toward +X), ``heading_change_deg_per_m`` and ``heading_change_deg_per_10m``
        (``|heading_change_deg|`` over the averaged path's length), ``path_length_m``
        (raw), ``net_displacement_m``, ``straightness`` (net / path length, NaN for a root
        that does not move), ``net_speed_m_s`` (net displacement / duration).  The turning
        figures are NaN when the averaged path never moves faster than
        :data:`MIN_PATH_SPEED_M_S` (a root standing still has no heading).
    """
    p = _array(root_positions, "root_positions", 2, 2, last=3)
    fps = _fps(fps)
    xz = p[:, list(HORIZONTAL_AXES)] * metres_per_unit(unit)
    T = len(xz)
    period = DEFAULT_PERIOD_S if period_s is None else float(period_s)
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"period_s must be a positive number of seconds; got {period_s!r}")
    w = int(np.clip(round(period * fps), 1, max(T - 1, 1)))
    c = np.cumsum(np.vstack([np.zeros((1, 2)), xz]), axis=0)
    smooth = (c[w:] - c[:-w]) / w                                           # (T - w + 1, 2)
    step = np.diff(smooth, axis=0)
    moving = np.linalg.norm(step, axis=1) * fps > MIN_PATH_SPEED_M_S
    raw_length = float(np.linalg.norm(np.diff(xz, axis=0), axis=1).sum())
    net = float(np.linalg.norm(xz[-1] - xz[0]))
    out = {"path_length_m": raw_length, "net_displacement_m": net,
           "straightness": net / raw_length if raw_length > 0 else math.nan,
           "net_speed_m_s": net / ((T - 1) / fps),
           "heading_change_deg": math.nan, "heading_change_deg_per_m": math.nan,
           "heading_change_deg_per_10m": math.nan}
    if moving.sum() >= 2:
        # heading measured from +Z toward +X (atan2(x, z)): the walker walks along +Z
        theta = np.unwrap(np.arctan2(step[moving, 0], step[moving, 1]))
        turn = float(np.degrees(theta[-1] - theta[0]))
        # the turn is between the first and last moving steps: the distance from the middle of one
        # to the middle of the other
        lengths = np.linalg.norm(step, axis=1)
        first, last = np.flatnonzero(moving)[[0, -1]]
        length = float(lengths[first:last + 1].sum() - 0.5 * (lengths[first] + lengths[last]))
        out.update(heading_change_deg=turn, heading_change_deg_per_m=abs(turn) / length,
                   heading_change_deg_per_10m=10.0 * abs(turn) / length)
    return out


# -- the ankles' vertical motion ---------------------------------------------------------------

def vertical_derivatives(heights, fps, unit) -> tuple[np.ndarray, np.ndarray]:
    """Vertical acceleration and jerk of foot joints by finite differences.

    Parameters
    ----------
    heights : array_like, shape (T,) or (T, F)
        Heights (up axis) of F joints in ``unit``; T >= 4.
    fps : float
    unit : str or float

    Returns
    -------
    acceleration : ndarray, shape (T - 2, F)
        Second differences times ``fps**2``, m/s^2.
    jerk : ndarray, shape (T - 3, F)
        Third differences times ``fps**3``, m/s^3.

    Notes
    -----
    Raw differences, no smoothing: a 1-frame drop of ``d`` metres reads ``d * fps**2``.  The
    same motion sampled faster reads higher peaks (noise grows as ``fps**2``), so compare
    figures at one frame rate (the pipeline compares a synthesis with the captures as the
    model saw them, at the encoder's rate).
    """
    h = _array(heights, "heights", 2, 4) * metres_per_unit(unit)
    fps = _fps(fps)
    return np.diff(h, 2, axis=0) * fps ** 2, np.diff(h, 3, axis=0) * fps ** 3


def ankle_smoothness(heights, fps, unit) -> dict:
    """Peak and 95th-percentile vertical acceleration and jerk of the ankles.

    Parameters
    ----------
    heights : array_like, shape (T,) or (T, F)
        Ankle heights in ``unit``; T >= 4.
    fps : float
    unit : str or float

    Returns
    -------
    dict
        ``accel_peak_m_s2`` (largest ``|a|`` over frames and feet), ``accel_p95_m_s2``
        (95th percentile of ``|a|`` pooled over feet), ``jerk_peak_m_s3``, ``jerk_p95_m_s3``
        (:func:`vertical_derivatives`).
    """
    a, j = vertical_derivatives(heights, fps, unit)
    a, j = np.abs(a), np.abs(j)
    return {"accel_peak_m_s2": float(a.max()), "accel_p95_m_s2": float(np.percentile(a, 95)),
            "jerk_peak_m_s3": float(j.max()), "jerk_p95_m_s3": float(np.percentile(j, 95))}


# -- the floor ---------------------------------------------------------------------------------

def floor_penetration(heights, floor, unit, threshold: float = PENETRATION_THRESHOLD_M) -> dict:
    """How often and how deep foot joints go below a floor.

    Parameters
    ----------
    heights : array_like, shape (T,) or (T, F)
        Heights of F foot joints in ``unit``.
    floor : float or array_like, shape (F,)
        Each foot joint's floor in ``unit`` (the captures', e.g.
        :func:`sdtg.metrics.gait_reference.fit_gait_reference`).
    unit : str or float
    threshold : float
        Metres below the floor a joint must go to penetrate it (default 1 cm).

    Returns
    -------
    dict
        ``share``: fraction of frames in which any foot joint is more than ``threshold``
        below its floor; ``share_per_foot`` (ndarray (F,)); ``depth_cm``: the deepest a foot
        joint goes below its floor, cm (0 when never below).
    """
    s = metres_per_unit(unit)
    h = _array(heights, "heights", 2, 1) * s
    f = np.asarray(floor, dtype=float).ravel() * s
    if f.size not in (1, h.shape[1]) or not np.all(np.isfinite(f)):
        raise ValueError(f"floor must be one finite height or one per foot ({h.shape[1]}); got {floor!r}")
    if not (np.isfinite(threshold) and threshold >= 0):
        raise ValueError(f"threshold must be a non-negative number of metres; got {threshold!r}")
    below = f - h                                                           # (T, F) metres
    under = below > threshold
    return {"share": float(under.any(axis=1).mean()), "share_per_foot": under.mean(axis=0),
            "depth_cm": float(max(below.max(), 0.0) * 100.0)}


# -- swings and steps --------------------------------------------------------------------------

def swing_clearances(heights, contact, unit, floor=None) -> list[np.ndarray]:
    """Each swing's peak height above the foot's floor, per foot.

    A swing is a maximal run of frames out of contact between two contacts of the same foot
    (runs cut by the clip's ends are partial swings and left out).  A foot with no complete
    swing -- it never lands, or never lifts -- gets one figure: its peak over the frames out of
    contact, or over the whole clip if it is always in contact (a foot that hovers or glides
    reads the little it rises).

    Parameters
    ----------
    heights : array_like, shape (T, F)
        Foot joint heights in ``unit``.
    contact : array_like of bool, shape (T, F)
        Contact per frame (:func:`sdtg.motion.contact.detect_contacts`).
    unit : str or float
    floor : None or array_like, shape (F,)
        Each foot's floor in ``unit``; None: the :data:`FLOOR_PERCENTILE` th percentile of
        its own heights.

    Returns
    -------
    list of ndarray
        Per foot, the clearance of each swing in metres, in time order.
    """
    s = metres_per_unit(unit)
    h = _array(heights, "heights", 2, 1) * s
    c = np.asarray(contact, dtype=bool)
    if c.ndim == 1:
        c = c[:, None]
    if c.shape != h.shape:
        raise ValueError(f"contact must have the shape of heights {h.shape}; got {c.shape}")
    f = np.percentile(h, FLOOR_PERCENTILE, axis=0) if floor is None else \
        np.broadcast_to(np.asarray(floor, dtype=float).ravel() * s, (h.shape[1],))
    out = []
    for k in range(h.shape[1]):
        starts, stops = contact_runs(~c[:, k])
        interior = (starts > 0) & (stops < len(h))
        if interior.any():
            peaks = [h[a:b, k].max() for a, b in zip(starts[interior], stops[interior])]
        else:
            free = ~c[:, k]
            peaks = [h[free, k].max() if free.any() else h[:, k].max()]
        out.append(np.asarray(peaks) - f[k])
    return out


def contact_onsets(contact) -> list[np.ndarray]:
    """Frames at which each foot lands: the first frame of each contact run not at frame 0.

    Parameters
    ----------
    contact : array_like of bool, shape (T, F)

    Returns
    -------
    list of ndarray of int
    """
    c = np.asarray(contact, dtype=bool)
    if c.ndim == 1:
        c = c[:, None]
    out = []
    for k in range(c.shape[1]):
        starts, _ = contact_runs(c[:, k])
        out.append(starts[starts > 0])
    return out


def stride_rates(contact, fps) -> np.ndarray:
    """Strides per second of each foot: landings per second, from its contact onsets.

    With two landings or more, ``1 / median interval`` between consecutive landings (robust to
    a start or stop); with one or none, ``landings / duration``, which for a clip longer than
    a few cycles is far below any walk (a foot that never lands: 0).

    Parameters
    ----------
    contact : array_like of bool, shape (T, F)
    fps : float

    Returns
    -------
    ndarray, shape (F,)
        Hz.
    """
    fps = _fps(fps)
    c = np.asarray(contact, dtype=bool)
    if c.ndim == 1:
        c = c[:, None]
    duration = max(c.shape[0] - 1, 1) / fps
    rates = []
    for on in contact_onsets(c):
        rates.append(fps / float(np.median(np.diff(on))) if len(on) >= 2 else len(on) / duration)
    return np.asarray(rates, dtype=float)


def cadence(contact, fps) -> float:
    """Steps per second: the feet's stride rates summed (:func:`stride_rates`)."""
    return float(stride_rates(contact, fps).sum())


# -- crossing ----------------------------------------------------------------------------------

def lateral_crossing_share(left_ankle, right_ankle, left_hip, right_hip) -> float:
    """Fraction of frames whose left ankle is right of the right ankle.

    Left and right are the body's: the horizontal axis from the right hip joint to the left
    one, per frame, so a walk in any direction (or turning) is judged in its own frame.

    Parameters
    ----------
    left_ankle, right_ankle, left_hip, right_hip : array_like, shape (T, 3)
        World positions (any one unit).

    Returns
    -------
    float
    """
    la, ra, lh, rh = (_array(x, n, 2, 1, last=3) for x, n in (
        (left_ankle, "left_ankle"), (right_ankle, "right_ankle"), (left_hip, "left_hip"), (right_hip, "right_hip")))
    if not (len(la) == len(ra) == len(lh) == len(rh)):
        raise ValueError(f"the four joints need the same frames; got {len(la)}, {len(ra)}, {len(lh)}, {len(rh)}")
    axes = list(HORIZONTAL_AXES)
    across = (lh - rh)[:, axes]
    sep = np.einsum("ti,ti->t", (la - ra)[:, axes], across)
    return float(np.mean(sep < 0))


# -- one motion --------------------------------------------------------------------------------

def motion_gait(motion, thresholds=None, floor=None) -> dict:
    """Every figure of this module for one Motion, its ankles and hips found by role.

    Parameters
    ----------
    motion : Motion
        With the roles ``hips``, ``l_upleg``, ``r_upleg``, ``l_foot``, ``r_foot``
        (:func:`sdtg.motion.presets.role_map`) and at least 4 frames.
    thresholds : sdtg.motion.contact.ContactThresholds, optional
        The contact detector's height and speed bound (default: the detector's defaults).
    floor : array_like, shape (2,), optional
        The floor of the left and right ankle in the motion's unit (the captures'); when
        given, ``floor_penetration_share`` and ``floor_penetration_depth_cm`` are measured
        against it.

    Returns
    -------
    dict
        Scalars: ``heading_change_deg``, ``heading_change_deg_per_m``,
        ``heading_change_deg_per_10m``, ``straightness``, ``path_length_m``,
        ``net_speed_m_s``, ``ankle_accel_peak_m_s2``, ``ankle_accel_p95_m_s2``,
        ``ankle_jerk_peak_m_s3``, ``ankle_jerk_p95_m_s3``, ``cadence_steps_per_s``,
        ``lateral_crossing_share``, ``stride_period_s`` (NaN without two landings of a
        foot), and with ``floor`` the two penetration figures; per foot (left, right):
        ``stride_rate_hz`` (ndarray (2,)), ``swing_clearance_m`` (list of 2 arrays) and
        ``swing_clearance_median_m`` (ndarray (2,)); ``contact`` (bool (T, 2)).
    """
    from sdtg.motion.contact import detect_contacts
    from sdtg.motion.presets import role_map

    if motion.n_frames < 4:
        raise ValueError(f"motion needs at least 4 frames for accelerations and jerks; got {motion.n_frames}")
    roles = role_map(motion.joint_names)
    need = ("hips", "l_upleg", "r_upleg", "l_foot", "r_foot")
    missing = [r for r in need if r not in roles]
    if missing:
        raise KeyError(f"skeleton has no joint for roles {missing}; roles present: {sorted(roles)}")
    names = list(motion.joint_names)
    P = motion.world_positions()
    joint = {r: P[:, names.index(roles[r])] for r in need}
    ankles = np.stack([joint["l_foot"], joint["r_foot"]], axis=1)           # (T, 2, 3)
    detector = {} if thresholds is None else thresholds.detector_kwargs()
    contact = detect_contacts(ankles, motion.fps, motion.unit, **detector)
    rates = stride_rates(contact, motion.fps)
    landed = [len(on) >= 2 for on in contact_onsets(contact)]
    period = float(1.0 / rates[landed].mean()) if any(landed) else math.nan
    heights = ankles[..., UP_AXIS]
    out = {}
    turning = path_turning(joint["hips"], motion.fps, motion.unit,
                           period_s=period if np.isfinite(period) else None)
    out.update({k: turning[k] for k in ("heading_change_deg", "heading_change_deg_per_m",
                                        "heading_change_deg_per_10m", "straightness", "path_length_m",
                                        "net_speed_m_s")})
    out.update({f"ankle_{k}": v for k, v in ankle_smoothness(heights, motion.fps, motion.unit).items()})
    clear = swing_clearances(heights, contact, motion.unit)
    out.update(cadence_steps_per_s=float(rates.sum()), stride_period_s=period, stride_rate_hz=rates,
               lateral_crossing_share=lateral_crossing_share(joint["l_foot"], joint["r_foot"],
                                                             joint["l_upleg"], joint["r_upleg"]),
               swing_clearance_m=clear, swing_clearance_median_m=np.array([np.median(c) for c in clear]),
               contact=contact)
    if floor is not None:
        pen = floor_penetration(heights, floor, motion.unit)
        out.update(floor_penetration_share=pen["share"], floor_penetration_depth_cm=pen["depth_cm"])
    return out
