"""Foot skate: feet that slide while they are on the floor (DESIGN section 5).

Two figures, both computed on the feet's world positions:

* the mean horizontal sliding speed of a foot while it is in contact (cm/s);
* the skating ratio of Guided Motion Diffusion (GMD, Karunratanakul et al., ICCV 2023),
  following ``calculate_skating_ratio`` in ``data_loaders/humanml/utils/metrics.py`` of
  github.com/korrawe/guided-motion-diffusion, the definition MDM-family papers report.

GMD hard-codes HumanML3D's 20 fps (a 5-frame moving average, speeds scaled by 20) and a
floor at height 0.  Here the speeds are scaled by the data's own frame rate, the moving
average spans the same 0.25 s at any frame rate, and the floor is estimated from the data
(or given), so the same physical motion gets the same figures at 30 or 120 fps.

Contacts: :func:`foot_skate` on its own uses GMD's height-only contact (reproducible against
GMD); :func:`motion_foot_skate` uses the calibrated detector of :mod:`sdtg.motion.contact`
(height above each foot's own floor *and* speed, docs/contacts.md), under which the shared
real walks score near their true slide (GMD's 5 cm height-only contact called 0.43-0.60 of
their frames skating), and leaves out frame pairs where the root jumps (:func:`root_jumps`).

The array-level helpers :func:`metres_per_unit` and :func:`as_positions` are shared by the
other metric modules.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d

from sdtg.motion.contact import foot_contacts, foot_joint_names  # noqa: F401  (re-exported)
from sdtg.motion.motion import metres_per_unit  # noqa: F401  (re-exported by sdtg.metrics)

UP_AXIS = 1
HORIZONTAL_AXES = (0, 2)

# GMD's constants (HumanML3D at 20 fps), kept as our defaults.
GMD_CONTACT_HEIGHT_M = 0.05
GMD_SPEED_THRESHOLD_M_S = 0.5
GMD_WINDOW_FRAMES = 5
GMD_FPS = 20.0

# Root-jump exclusion: no walking or running human moves its pelvis faster than this.
MAX_ROOT_SPEED_M_S = 5.0
ROOT_JUMP_FACTOR = 10.0          # ... nor 10x its median speed (floored at ROOT_JUMP_MIN_M_S)
ROOT_JUMP_MIN_M_S = 0.1


def as_positions(positions, name: str = "positions", min_frames: int = 1) -> np.ndarray:
    """Check and return joint positions as a float array of shape (T, J, 3).

    Raises
    ------
    ValueError
        If the shape is not (T, J, 3) with ``T >= min_frames``, or values are not finite.
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"{name} must have shape (T, J, 3); got {p.shape}")
    if p.shape[0] < min_frames:
        raise ValueError(f"{name} needs at least {min_frames} frames; got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        bad = np.argwhere(~np.isfinite(p))[0]
        raise ValueError(f"{name} has a non-finite value at frame {bad[0]}, joint {bad[1]}")
    return p


def as_fps(fps) -> float:
    """Check a frame rate (frames per second, positive and finite)."""
    f = float(fps)
    if not (np.isfinite(f) and f > 0):
        raise ValueError(f"fps must be a positive number of frames per second; got {fps!r}")
    return f


def window_frames(window: int, fps: float, reference_fps: float = GMD_FPS) -> int:
    """Frames of a moving-average window that spans ``window / reference_fps`` seconds.

    Parameters
    ----------
    window : int
        Window length in frames at ``reference_fps`` (GMD: 5 frames at 20 fps = 0.25 s).
    fps : float
        Frame rate of the data (frames/s).
    reference_fps : float
        Frame rate at which ``window`` was defined (frames/s).

    Returns
    -------
    int
        The nearest odd number of frames (at least 1) at ``fps``; odd so that the
        centred filter is symmetric.  Equals ``window`` when ``fps == reference_fps`` and
        ``window`` is odd.
    """
    if int(window) != window or window < 1:
        raise ValueError(f"window must be a positive whole number of frames; got {window!r}")
    w = window * as_fps(fps) / as_fps(reference_fps)
    return max(1, int(2 * np.floor((w - 1) / 2 + 0.5) + 1))


def estimate_floor(foot_heights, percentile: float = 5.0, per_foot: bool = True) -> np.ndarray:
    """Floor level of each foot joint, estimated from its own heights.

    A foot joint (ankle, toe) sits at a fixed height above the floor when planted, so its
    "floor" is its lowest steady height: a low percentile of its heights over the clip
    rather than the minimum, which one noisy frame could set.

    Parameters
    ----------
    foot_heights : array_like, shape (T,) or (T, F)
        Heights (up axis) of F foot joints, in any length unit.
    percentile : float
        Percentile (0-100) taken as the floor.  5 suits locomotion, where a foot is
        planted for well over 5% of the frames.
    per_foot : bool
        True: one level per foot joint (right when ankles and toes are mixed, since an
        ankle never comes within 5 cm of the floor the toes touch).  False: one shared
        level, the percentile over all the feet's samples.

    Returns
    -------
    ndarray, shape (F,)
        Floor level per foot, in the unit of ``foot_heights``.

    Notes
    -----
    The per-foot estimate assumes every foot touches the floor somewhere in the clip (true
    of walking); for a clip where a foot never does, pass the floor explicitly.
    """
    h = np.asarray(foot_heights, dtype=float)
    if h.ndim == 1:
        h = h[:, None]
    if h.ndim != 2 or h.shape[0] == 0:
        raise ValueError(f"foot_heights must have shape (T,) or (T, F) with T >= 1; got {np.shape(foot_heights)}")
    if not 0 <= percentile <= 100:
        raise ValueError(f"percentile must be in [0, 100]; got {percentile}")
    if per_foot:
        return np.percentile(h, percentile, axis=0)
    return np.full(h.shape[1], np.percentile(h, percentile))


def foot_contact(foot_heights, floor, contact_height: float) -> np.ndarray:
    """Contact per frame pair: the foot is below ``contact_height`` in both frames.

    Parameters
    ----------
    foot_heights : ndarray, shape (T, F)
        Foot heights, in metres.
    floor : ndarray, shape (F,)
        Floor level per foot, in metres.
    contact_height : float
        Height above the floor (metres) under which a foot touches it (strict ``<``, as GMD).

    Returns
    -------
    ndarray of bool, shape (T - 1, F)
        Entry ``t`` is True when the foot is low in frames ``t`` and ``t + 1``.
    """
    low = (np.asarray(foot_heights) - np.asarray(floor)) < contact_height
    return low[:-1] & low[1:]


def foot_skate(positions, fps, unit, foot_indices, floor=None, contact_height=GMD_CONTACT_HEIGHT_M,
               speed_threshold=GMD_SPEED_THRESHOLD_M_S, window=GMD_WINDOW_FRAMES,
               reference_fps=GMD_FPS, floor_percentile=5.0, contact=None, exclude=None, average="all") -> dict:
    """Mean sliding speed in contact and GMD's skating ratio.

    Definitions (frame pair ``t`` = frames ``t, t+1``; Y up; horizontal = X and Z):

    * speed ``v_t`` = horizontal displacement of the foot over the pair times ``fps`` (m/s);
    * contact: the foot is less than ``contact_height`` above its floor in both frames;
    * a foot skates at ``t`` when it is in contact, ``v_t > speed_threshold`` and the
      centred moving average of ``v`` (``scipy.ndimage.uniform_filter1d``, zero padded at
      the ends as in GMD, ``window_frames(window, fps, reference_fps)`` frames) exceeds
      ``speed_threshold`` too;
    * a frame pair skates when any foot does; the skating ratio is the fraction of the
      T - 1 frame pairs that skate.

    This is GMD's ``calculate_skating_ratio`` (Karunratanakul et al. 2023,
    github.com/korrawe/guided-motion-diffusion, ``data_loaders/humanml/utils/metrics.py``),
    whose constants are 0.05 m, 0.5 m/s and 5 frames at HumanML3D's fixed 20 fps with the
    floor at height 0.  Here speeds use the data's ``fps``, the window keeps its 0.25 s
    duration, and the floor is per foot (see :func:`estimate_floor`).  Because of the
    zero padding, a foot that slides at a constant speed from the first frame is only
    counted once the padded average passes the threshold, as in GMD.

    Three extensions (all off by default, so the default is GMD's figure):

    * ``contact``: a per-frame contact mask from any detector (e.g.
      :func:`sdtg.motion.contact.detect_contacts`); a pair is in contact when both of its
      frames are (GMD's "two consecutive frames");
    * ``exclude``: frame pairs left out of every figure (e.g. :func:`root_jumps`).  The
      moving average then averages the kept pairs only: ``S(v * keep) / S(keep) * S(1)``
      with ``S`` the zero-padded uniform filter, which is GMD's ``S(v)`` when nothing is
      excluded;
    * ``average="contact"``: the moving average is over the foot's contact pairs in the window
      only (:func:`sdtg.motion.contact.contact_mean_speed`), so a real foot rolling off its
      heel at the end of a contact is not averaged with the swing that follows and read as
      a skate; a foot that slides through its contact still is.

    Parameters
    ----------
    positions : array_like, shape (T, J, 3)
        World joint positions in ``unit``; T >= 2.
    fps : float
        Frame rate (frames/s).
    unit : str
        Length unit of ``positions`` (and of ``floor``).
    foot_indices : sequence of int
        Joints treated as feet (e.g. left and right ankle, optionally the toes).
    floor : None, float or array_like of shape (F,)
        Floor height, in ``unit``: one value for all feet or one per foot.  None
        estimates it per foot with :func:`estimate_floor` at ``floor_percentile``.
    contact_height : float
        Contact threshold above the floor, metres (GMD: 0.05).
    speed_threshold : float
        Sliding speed threshold, m/s (GMD: 0.5).
    window : int
        Moving-average length in frames at ``reference_fps`` (GMD: 5).
    reference_fps : float
        Frame rate at which ``window`` is defined (GMD: 20).  Pass ``fps`` to use
        ``window`` frames literally.
    floor_percentile : float
        Percentile used when the floor is estimated.
    contact : None or array_like of bool, shape (T, F)
        Per-frame contact of each foot; None: GMD's height test (``floor``,
        ``contact_height``).
    exclude : None or array_like of bool, shape (T - 1,)
        Frame pairs to leave out.
    average : {"all", "contact"}
        What the moving average of the speed runs over: every kept pair (GMD) or the foot's
        contact pairs.

    Returns
    -------
    dict
        ``slide_speed_cm_s`` (float): mean horizontal speed over all feet's contact frame
        pairs, cm/s (NaN when no foot is ever in contact);
        ``median_contact_speed_cm_s`` (float): their median, cm/s (NaN likewise);
        ``n_excluded_frames`` (int): frame pairs left out;
        ``skate_ratio`` (float): GMD skating ratio in [0, 1];
        ``contact_ratio`` (float): fraction of (frame pair, foot) entries in contact;
        ``slide_speed_cm_s_per_foot``, ``skate_ratio_per_foot``, ``contact_ratio_per_foot``
        (ndarray (F,)): the same per foot;
        ``contact`` (bool ndarray (T-1, F)), ``skating`` (bool ndarray (T-1,)),
        ``speed_m_s`` (ndarray (T-1, F)), ``floor`` (ndarray (F,), in ``unit``),
        ``window_frames`` (int), ``excluded`` (bool ndarray (T-1,)).  Ratios are over the
        kept pairs; ``contact`` and ``skating`` are False on excluded pairs.
    """
    p = as_positions(positions, min_frames=2)
    fps = as_fps(fps)
    s = metres_per_unit(unit)
    idx = np.atleast_1d(np.asarray(foot_indices, dtype=int))
    if idx.ndim != 1 or idx.size == 0 or idx.min() < -p.shape[1] or idx.max() >= p.shape[1]:
        raise ValueError(f"foot_indices must be a non-empty list of joint indices into {p.shape[1]} joints; got {foot_indices!r}")
    for name, value in (("contact_height", contact_height), ("speed_threshold", speed_threshold)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a non-negative number (metres, m/s); got {value!r}")

    feet = p[:, idx] * s                                    # (T, F, 3) metres
    heights = feet[..., UP_AXIS]
    if floor is None:
        floor_m = estimate_floor(heights, floor_percentile)
    else:
        f = np.asarray(floor, dtype=float)
        if f.size not in (1, idx.size) or not np.all(np.isfinite(f)):
            raise ValueError(f"floor must be one finite height or one per foot ({idx.size}); got {floor!r}")
        floor_m = np.broadcast_to(f.ravel() * s, (idx.size,)).copy()
    if contact is None:
        contact = foot_contact(heights, floor_m, contact_height)  # (T-1, F)
    else:
        c = np.asarray(contact, dtype=bool)
        if c.shape != heights.shape:
            raise ValueError(f"contact must have shape (T, F) = {heights.shape}; got {c.shape}")
        contact = c[:-1] & c[1:]
    if exclude is None:
        keep = np.ones(p.shape[0] - 1, dtype=bool)
    else:
        keep = ~np.asarray(exclude, dtype=bool)
        if keep.shape != (p.shape[0] - 1,):
            raise ValueError(f"exclude must have shape (T - 1,) = ({p.shape[0] - 1},); got {keep.shape}")
    contact = contact & keep[:, None]

    if average not in ("all", "contact"):
        raise ValueError(f"average must be 'all' (GMD) or 'contact'; got {average!r}")
    step = np.diff(feet[..., list(HORIZONTAL_AXES)], axis=0)
    speed = np.linalg.norm(step, axis=-1) * fps              # (T-1, F) m/s
    w = window_frames(window, fps, reference_fps)
    if average == "contact":
        from sdtg.motion.contact import contact_mean_speed

        speed_avg = np.nan_to_num(contact_mean_speed(speed, contact, w))
    elif keep.all():
        speed_avg = uniform_filter1d(speed, size=w, axis=0, mode="constant", origin=0)
    else:
        k = keep.astype(float)[:, None]
        smooth = lambda x: uniform_filter1d(x, size=w, axis=0, mode="constant", origin=0)  # noqa: E731
        with np.errstate(invalid="ignore", divide="ignore"):
            speed_avg = np.nan_to_num(smooth(speed * k) / smooth(k) * smooth(np.ones_like(k)))
    skating_foot = contact & (speed > speed_threshold) & (speed_avg > speed_threshold)
    skating = skating_foot.any(axis=1)

    n_keep = max(int(keep.sum()), 1)
    n_contact = contact.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_foot = np.where(n_contact > 0, (speed * contact).sum(axis=0) / n_contact, np.nan) * 100.0
    in_contact = speed[contact]
    return {
        "slide_speed_cm_s": float(in_contact.mean() * 100.0) if in_contact.size else float("nan"),
        "median_contact_speed_cm_s": float(np.median(in_contact) * 100.0) if in_contact.size else float("nan"),
        "skate_ratio": float(skating.sum() / n_keep),
        "contact_ratio": float(contact.sum() / (n_keep * idx.size)),
        "n_excluded_frames": int((~keep).sum()),
        "slide_speed_cm_s_per_foot": per_foot,
        "skate_ratio_per_foot": skating_foot.sum(axis=0) / n_keep,
        "contact_ratio_per_foot": n_contact / n_keep,
        "contact": contact,
        "skating": skating,
        "speed_m_s": speed,
        "floor": floor_m / s,
        "window_frames": w,
        "excluded": ~keep,
    }


def root_jumps(root_positions, fps, unit, max_speed=MAX_ROOT_SPEED_M_S, jump_factor=ROOT_JUMP_FACTOR,
               min_jump_speed=ROOT_JUMP_MIN_M_S) -> np.ndarray:
    """Frame pairs where the root jumps rather than moves.

    A pair ``t`` (frames ``t, t+1``) is a jump when the root's horizontal speed ``v_t``
    exceeds ``max_speed`` (no walking or running pelvis goes faster) or
    ``jump_factor * max(median(v), min_jump_speed)`` (a step far beyond the motion's own):
    a synthesised root that snaps back to the start of its cycle, or a concatenation seam.
    The feet jump with it, and counting that as foot slide would blame the feet.

    Parameters
    ----------
    root_positions : array_like, shape (T, 3)
        World root (pelvis) positions in ``unit``, Y up; T >= 2.
    fps : float
        Frame rate (frames/s).
    unit : str
    max_speed : float
        m/s.
    jump_factor : float
    min_jump_speed : float
        m/s; floors the median so a motion standing still does not call every shuffle a jump.

    Returns
    -------
    ndarray of bool, shape (T - 1,)
    """
    r = np.asarray(root_positions, dtype=float)
    if r.ndim != 2 or r.shape[1] != 3 or r.shape[0] < 2:
        raise ValueError(f"root_positions must have shape (T, 3) with T >= 2; got {r.shape}")
    v = np.linalg.norm(np.diff(r[:, list(HORIZONTAL_AXES)], axis=0), axis=1) * as_fps(fps) * metres_per_unit(unit)
    return (v > max_speed) | (v > jump_factor * max(float(np.median(v)), min_jump_speed))


def motion_foot_skate(motion, use_toes: bool = True, contacts=None, contact_height=None,
                      contact_speed=None, exclude_root_jumps: bool = True, thresholds=None, **kwargs) -> dict:
    """Foot skate of a :class:`~sdtg.motion.motion.Motion`: calibrated contacts, root jumps left out.

    Contacts come from :func:`sdtg.motion.contact.foot_contacts` (height above each foot's
    own floor and speed, calibrated on real walks: docs/contacts.md) unless given; frame
    pairs where the root (the ``hips`` role, else joint 0) jumps (:func:`root_jumps`) are
    left out.  Skating is then GMD's test (:func:`foot_skate`) on those contacts.

    Parameters
    ----------
    motion : Motion
        Any motion whose foot joints :func:`sdtg.motion.contact.foot_joint_names` finds.
    use_toes : bool
        Also treat the toe joints as feet where the skeleton has them (Bandai, CMU), so a
        sliding toe counts as well as a sliding heel/ankle.
    contacts : dict, optional
        Foot joint name -> bool (T,), e.g. from :func:`~sdtg.motion.contact.foot_contacts`
        computed on another motion; its keys are then the feet.
    contact_height : float, optional
        Metres above the foot's own floor (default: the detector's calibrated value).
    contact_speed : float, optional
        m/s, the detector's speed bound (default: its calibrated value).
    exclude_root_jumps : bool
        Leave out frame pairs where the root jumps.
    thresholds : sdtg.motion.contact.ContactThresholds, optional
        Contact height, detector speed bound and skate speed together, e.g. calibrated on the
        captures (:func:`~sdtg.motion.contact.calibrate_contact_thresholds`); the moving
        average then runs over contact pairs (``average="contact"``), as the calibration
        assumes.  ``contact_height``/``contact_speed``/``speed_threshold`` are then not given.
    **kwargs
        Passed to :func:`foot_skate` (``speed_threshold``, ``window``, ...).

    Returns
    -------
    dict
        :func:`foot_skate`'s result plus ``feet``: the joint names, in the per-foot order.
    """
    from sdtg.motion import contact as ct
    from sdtg.motion.presets import role_map

    if thresholds is not None:
        clash = [k for k, v in (("contact_height", contact_height), ("contact_speed", contact_speed),
                                ("speed_threshold", kwargs.get("speed_threshold"))) if v is not None]
        if clash:
            raise ValueError(f"give thresholds or {clash}, not both")
        contact_height, contact_speed = thresholds.height_m, thresholds.speed_m_s
        kwargs = {"speed_threshold": thresholds.skate_speed_m_s, "average": "contact", **kwargs}
    if contacts is None:
        names = foot_joint_names(motion.joint_names, use_toes)
        detector = {"height_threshold": ct.HEIGHT_THRESHOLD_M if contact_height is None else contact_height,
                    "speed_threshold": ct.SPEED_THRESHOLD_M_S if contact_speed is None else contact_speed}
        contacts = foot_contacts(motion, feet=names, **detector)
    names = list(contacts)
    idx = [motion.skeleton.index(n) for n in names]
    mask = np.column_stack([np.asarray(contacts[n], dtype=bool) for n in names])
    P = motion.world_positions()
    exclude = None
    if exclude_root_jumps:
        try:
            root = motion.skeleton.index(role_map(motion.joint_names)["hips"])
        except KeyError:
            root = 0
        exclude = root_jumps(P[:, root], motion.fps, motion.unit)
    out = foot_skate(P, motion.fps, motion.unit, idx, contact=mask, exclude=exclude, **kwargs)
    out["feet"] = names
    return out
