"""Limb interpenetration with limbs as capsules (DESIGN section 5).

A capsule is a segment between two joints (or a part of it) swept by a sphere of radius
r, the radius a fixed proportion of the skeleton's own bone length.  Two capsules
overlap by ``max(0, r_u + r_v - d)``, with ``d`` the closest distance between their
segments, computed in closed form (Ericson, *Real-Time Collision Detection*, 2005,
section 5.1.9) for every frame and pair at once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdtg.metrics.skate import as_positions, metres_per_unit

_EPS = 1e-12


def segment_distance(p1, q1, p2, q2, return_params: bool = False):
    """Closest distance between segments ``p1 q1`` and ``p2 q2``, vectorised.

    Minimises ``|p1 + s (q1 - p1) - p2 - t (q2 - p2)|`` over ``s, t`` in [0, 1] in closed
    form: the unconstrained minimiser of the infinite lines, clamped to the segments, with
    the other parameter recomputed and re-clamped (Ericson 2005, 5.1.9).  Parallel
    segments (the 2x2 system is singular) take ``s = 0`` and the best ``t``, then ``s`` is
    recomputed, which still gives the exact distance; a segment of zero length is a point.

    Parameters
    ----------
    p1, q1, p2, q2 : array_like, shape (..., 3)
        End points, broadcast against each other; any length unit.
    return_params : bool
        Also return the parameters ``s`` and ``t`` of the closest points.

    Returns
    -------
    distance : ndarray, shape (...)
        In the unit of the inputs.
    s, t : ndarray, shape (...)
        Only when ``return_params``.
    """
    p1, q1, p2, q2 = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (p1, q1, p2, q2)))
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    b = np.einsum("...i,...i->...", d1, d2)
    c = np.einsum("...i,...i->...", d1, r)
    f = np.einsum("...i,...i->...", d2, r)

    scale = np.maximum(np.maximum(a, e), 1.0)
    point1 = a <= _EPS * scale
    point2 = e <= _EPS * scale
    a_safe = np.where(point1, 1.0, a)
    e_safe = np.where(point2, 1.0, e)

    denom = a * e - b * b                                   # >= 0 (Cauchy-Schwarz)
    parallel = denom <= _EPS * a_safe * e_safe
    s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denom), 0.0, 1.0))
    t = (b * s + f) / e_safe
    # t outside [0, 1]: clamp it and recompute s for the clamped t.
    s = np.where(t < 0.0, np.clip(-c / a_safe, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a_safe, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)

    # Degenerate segments (points).
    s = np.where(point1, 0.0, s)
    t = np.where(point1 & ~point2, np.clip(f / e_safe, 0.0, 1.0), t)
    t = np.where(point2, 0.0, t)
    s = np.where(point2 & ~point1, np.clip(-c / a_safe, 0.0, 1.0), s)

    diff = (p1 + s[..., None] * d1) - (p2 + t[..., None] * d2)
    dist = np.sqrt(np.einsum("...i,...i->...", diff, diff))
    return (dist, s, t) if return_params else dist


@dataclass
class CapsuleModel:
    """A body as capsules and the capsule pairs checked for overlap.

    Attributes
    ----------
    names : list of str
        Capsule names (``"l_forearm"``, ...).
    segments : ndarray of int, shape (S, 2)
        Joint indices of each capsule's two ends.
    radii : ndarray, shape (S,)
        Capsule radii in metres.
    pairs : ndarray of int, shape (P, 2)
        Indices into ``segments`` of the capsule pairs to test.
    spans : ndarray, shape (S, 2), optional
        Part of each bone the capsule covers, as fractions from the first joint to the
        second (``(0.5, 1)`` is the distal half); default the whole bone.
    """

    names: list
    segments: np.ndarray
    radii: np.ndarray
    pairs: np.ndarray
    spans: np.ndarray | None = None

    def __post_init__(self):
        if self.spans is None:
            self.spans = np.tile([0.0, 1.0], (len(self.segments), 1))

    def pair_names(self) -> list[str]:
        return [f"{self.names[u]}-{self.names[v]}" for u, v in self.pairs]


#: Capsule radius as a fraction of its own bone's length (the torso: of the hips-chest-neck
#: path).  These are *core* capsules, a bone and a thin sleeve rather than the flesh (a
#: 39 cm thigh gets 2.0 cm, a 41 cm spine 6.2 cm), so a positive depth means one limb's core
#: passes through another's, not that two surfaces brush.  Proportions, not centimetres,
#: so a child, a giant or a skeleton in another unit gets the same body.  What the clean
#: captures leave (closest approach of the centre lines over the 30 shared Bandai walks,
#: cm, against the sum of the radii): a thigh and the other shin 5.5 against 2.0 + 2.1 (the
#: crossover walks, "feminine" and "musical"); the thighs 5.5 against 2 x 2.0; a forearm 5.2
#: from a thigh against 1.1 + 2.0; a forearm 8.6 from the lower torso (hands held on the
#: belly) against 1.1 + 6.2; the distal half of an upper arm 10.2 from the torso against
#: 1.2 + 6.2.  All 30 read 0; the thinnest margins left (gap minus radii) are 1.3 cm, an
#: elbow held against the belly ("not-confident"), and 1.5 cm, a thigh and the other shin
#: in the crossover walks (tools/calibration/real_takes_checks.py prints them per take).
DEFAULT_RADIUS_RATIOS = {
    "upperarm": 0.05,
    "forearm": 0.05,
    "thigh": 0.05,
    "shin": 0.05,
    "torso": 0.15,
}

_ARM_SEGMENTS = {"upperarm": ("upperarm", "forearm"), "forearm": ("forearm", "hand")}
_LEG_SEGMENTS = {"thigh": ("upleg", "leg"), "shin": ("leg", "foot")}
_DISTAL_HALF = (0.5, 1.0)


def bone_lengths(positions, segments) -> np.ndarray:
    """Median over frames of the distance between each segment's two joints.

    Parameters
    ----------
    positions : array_like, shape (T, J, 3)
    segments : array_like of int, shape (S, 2)

    Returns
    -------
    ndarray, shape (S,)
        In the unit of ``positions``; the median ignores the odd frame of a bone that
        stretches (a position channel), and is the rest length of a rigid skeleton.
    """
    p = as_positions(positions)
    segs = np.asarray(segments, dtype=int)
    return np.median(np.linalg.norm(p[:, segs[:, 1]] - p[:, segs[:, 0]], axis=-1), axis=0)


def default_capsules(joint_names, positions, unit: str, radius_ratios: dict | None = None) -> CapsuleModel:
    """The arm/leg/torso capsules of a skeleton, joints found by role, radii from its bones.

    Capsules (role names from :mod:`sdtg.motion.presets`); each radius is
    ``ratio * length`` with the ratio of :data:`DEFAULT_RADIUS_RATIOS` and the length the
    median over ``positions``' frames (:func:`bone_lengths`):

    ================= ================================== ==================================
    capsule           from -> to (part of the bone)      radius
    ================= ================================== ==================================
    upper arm         upperarm -> forearm (elbow)        0.05 x its length
    upper arm distal  the elbow half of it               same as the upper arm
    forearm           forearm (elbow) -> hand (wrist)    0.05 x its length
    thigh             upleg (hip) -> leg (knee)          0.05 x its length
    thigh distal      the knee half of it                same as the thigh
    shin              leg (knee) -> foot (ankle)         0.05 x its length
    torso             hips -> chest, chest -> neck       0.15 x hips-chest + chest-neck
    ================= ================================== ==================================

    The torso is two capsules that follow the spine's bend (a straight hips-neck chord
    cuts in front of a slouched spine); without a chest joint it is one hips-neck capsule.

    Pairs tested (both sides):

    * **arm-leg**: each arm capsule (upper arm, forearm) against each leg capsule (thigh,
      shin) of both legs;
    * **arm-torso**: each forearm, and each upper arm's distal half, against each torso
      capsule.  The proximal half of the upper arm is attached to the torso at the
      shoulder (10 cm from its centre line in every frame), so only the elbow half is
      tested: an arm swung through the body puts its elbow there;
    * **leg-leg**: the two thighs, and each thigh against the other shin.  Shin against
      shin is *not* tested: in crossover walks (the shared "feminine", "proud",
      "musical" takes) the swing ankle passes within 2 cm of the stance shin's line, so
      any core radius would fire on clean captures;
    * **leg-torso**: each thigh's distal half and each shin against each torso capsule
      (a leg kicked up through the body or pointing overhead).

    Parameters
    ----------
    joint_names : sequence of str
        Joint names of a skeleton :func:`sdtg.motion.presets.role_map` recognises.
    positions : array_like, shape (T, J, 3)
        World joint positions of the motion (or any motion of the same skeleton): the
        bone lengths are measured here.
    unit : str
        Length unit of ``positions``.
    radius_ratios : dict, optional
        Overrides of :data:`DEFAULT_RADIUS_RATIOS` (keys ``upperarm, forearm, thigh,
        shin, torso``).

    Returns
    -------
    CapsuleModel
        Radii in metres.

    Raises
    ------
    KeyError
        A role is missing from the skeleton, or ``radius_ratios`` has an unknown key.
    ValueError
        ``positions`` does not match ``joint_names``, or a ratio is negative or not finite.
    """
    from sdtg.motion.presets import role_map  # lazy: keep the metrics importable on their own

    ratios = dict(DEFAULT_RADIUS_RATIOS)
    if radius_ratios:
        unknown = set(radius_ratios) - set(ratios)
        if unknown:
            raise KeyError(f"radius_ratios has unknown capsule kinds {sorted(unknown)}; expected {sorted(ratios)}")
        ratios.update(radius_ratios)
    bad = {k: v for k, v in ratios.items() if not (np.isfinite(v) and v >= 0)}
    if bad:
        raise ValueError(f"radius_ratios must be non-negative numbers; got {bad}")
    names_list = list(joint_names)
    p = as_positions(positions)
    if p.shape[1] != len(names_list):
        raise ValueError(f"positions have {p.shape[1]} joints but joint_names lists {len(names_list)}")
    roles = role_map(names_list)

    def joint(role):
        if role not in roles:
            raise KeyError(f"skeleton has no joint for role {role!r}; roles present: {sorted(roles)}")
        return names_list.index(roles[role])

    names, segs, kind, spans = [], [], [], []

    def add(name, a, b, k, span=(0.0, 1.0)):
        names.append(name)
        segs.append((joint(a), joint(b)))
        kind.append(k)
        spans.append(span)

    for side in ("l", "r"):
        for k, (a, b) in _ARM_SEGMENTS.items():
            add(f"{side}_{k}", f"{side}_{a}", f"{side}_{b}", k)
        add(f"{side}_upperarm_distal", f"{side}_upperarm", f"{side}_forearm", "upperarm", _DISTAL_HALF)
    for side in ("l", "r"):
        for k, (a, b) in _LEG_SEGMENTS.items():
            add(f"{side}_{k}", f"{side}_{a}", f"{side}_{b}", k)
        add(f"{side}_thigh_distal", f"{side}_upleg", f"{side}_leg", "thigh", _DISTAL_HALF)
    if "chest" in roles:
        add("lower_torso", "hips", "chest", "torso")
        add("upper_torso", "chest", "neck", "torso")
    else:
        add("torso", "hips", "neck", "torso")

    segs = np.array(segs, dtype=int)
    lengths = bone_lengths(p, segs) * metres_per_unit(unit)
    torso = [i for i, k in enumerate(kind) if k == "torso"]
    # Every capsule of a kind gets that kind's radius (the distal half as thick as the bone).
    radii = np.empty(len(segs))
    for i, (n, k) in enumerate(zip(names, kind)):
        full = names.index(n.removesuffix("_distal"))
        radii[i] = ratios[k] * (lengths[torso].sum() if k == "torso" else lengths[full])

    ix = {n: i for i, n in enumerate(names)}
    pairs = []
    for s in ("l", "r"):
        for arm in (f"{s}_upperarm", f"{s}_forearm"):
            pairs += [(ix[arm], ix[f"{o}_{leg}"]) for o in ("l", "r") for leg in ("thigh", "shin")]
        pairs += [(ix[a], t) for a in (f"{s}_forearm", f"{s}_upperarm_distal") for t in torso]
    pairs += [(ix["l_thigh"], ix["r_thigh"]), (ix["l_thigh"], ix["r_shin"]), (ix["r_thigh"], ix["l_shin"])]
    for s in ("l", "r"):
        pairs += [(ix[g], t) for g in (f"{s}_thigh_distal", f"{s}_shin") for t in torso]
    return CapsuleModel(names, segs, radii, np.array(pairs, dtype=int), np.array(spans, dtype=float))


def penetration(positions, segments, radii, pairs, unit, spans=None) -> dict:
    """Capsule overlap depth per frame and pair: ``max(0, r_u + r_v - distance)``.

    Parameters
    ----------
    positions : array_like, shape (T, J, 3)
        World joint positions in ``unit``.
    segments : array_like of int, shape (S, 2)
        Joint indices of each capsule's ends.
    radii : array_like, shape (S,)
        Capsule radii in metres.
    pairs : array_like of int, shape (P, 2)
        Capsule index pairs to test (by default arm-leg, arm-torso, leg-leg and
        leg-torso, see :func:`default_capsules`).
    unit : str
        Length unit of ``positions``.
    spans : array_like, shape (S, 2), optional
        Part of each segment the capsule covers, fractions in [0, 1] from its first joint;
        default the whole segment.

    Returns
    -------
    dict
        ``max_depth_cm`` (float): deepest overlap over all frames and pairs, cm;
        ``mean_depth_cm`` (float): mean over frames of each frame's deepest overlap (0 in
        frames without any), cm;
        ``penetration_ratio`` (float): fraction of frames in which any tested pair
        overlaps (depth > 0) -- with the default pairs, a limb's core passing through
        another limb's or the torso's;
        ``max_depth_cm_per_pair`` (ndarray (P,)); ``depth_cm`` (ndarray (T, P));
        ``distance_cm`` (ndarray (T, P)): closest segment distances.
    """
    p = as_positions(positions)
    s = metres_per_unit(unit)
    segs = np.asarray(segments, dtype=int)
    rad = np.asarray(radii, dtype=float)
    prs = np.asarray(pairs, dtype=int)
    J = p.shape[1]
    if segs.ndim != 2 or segs.shape[1] != 2 or segs.size == 0 or segs.min() < 0 or segs.max() >= J:
        raise ValueError(f"segments must be an (S, 2) array of joint indices in [0, {J}); got {segs.tolist()}")
    if rad.shape != (len(segs),) or not np.all(np.isfinite(rad)) or np.any(rad < 0):
        raise ValueError(f"radii must be {len(segs)} non-negative numbers (metres); got {rad.tolist()}")
    if prs.ndim != 2 or prs.shape[1] != 2 or prs.size == 0 or prs.min() < 0 or prs.max() >= len(segs):
        raise ValueError(f"pairs must be a (P, 2) array of segment indices in [0, {len(segs)}); got {prs.tolist()}")
    spn = np.tile([0.0, 1.0], (len(segs), 1)) if spans is None else np.asarray(spans, dtype=float)
    if spn.shape != (len(segs), 2) or not np.all((spn >= 0) & (spn <= 1)) or np.any(spn[:, 0] > spn[:, 1]):
        raise ValueError(f"spans must be {len(segs)} pairs 0 <= start <= stop <= 1; got {spn.tolist()}")

    x = p * s
    a, b = x[:, segs[:, 0]], x[:, segs[:, 1]]               # (T, S, 3) bone ends
    start = a + spn[:, 0, None] * (b - a)
    stop = a + spn[:, 1, None] * (b - a)
    u, v = prs[:, 0], prs[:, 1]
    dist = segment_distance(start[:, u], stop[:, u], start[:, v], stop[:, v])  # (T, P)
    depth = np.maximum(0.0, rad[prs[:, 0]] + rad[prs[:, 1]] - dist)
    per_frame = depth.max(axis=1)
    return {
        "max_depth_cm": float(per_frame.max() * 100.0),
        "mean_depth_cm": float(per_frame.mean() * 100.0),
        "penetration_ratio": float(np.mean(per_frame > 0)),
        "max_depth_cm_per_pair": depth.max(axis=0) * 100.0,
        "depth_cm": depth * 100.0,
        "distance_cm": dist * 100.0,
    }


def motion_penetration(motion, capsules: CapsuleModel | None = None) -> dict:
    """:func:`penetration` of a :class:`~sdtg.motion.motion.Motion` with the default body.

    Parameters
    ----------
    motion : Motion
    capsules : CapsuleModel, optional
        Defaults to :func:`default_capsules` of the motion's joints, radii from the
        motion's own bone lengths.

    Returns
    -------
    dict
        :func:`penetration`'s result plus ``pairs``: the names of the tested pairs.
    """
    x = motion.world_positions()
    caps = capsules if capsules is not None else default_capsules(motion.joint_names, x, motion.unit)
    out = penetration(x, caps.segments, caps.radii, caps.pairs, motion.unit, caps.spans)
    out["pairs"] = caps.pair_names()
    return out
