"""Limb interpenetration with limbs as capsules (DESIGN section 5).

A capsule is a segment between two joints swept by a sphere of radius r.  Two capsules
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
    """

    names: list
    segments: np.ndarray
    radii: np.ndarray
    pairs: np.ndarray

    def pair_names(self) -> list[str]:
        return [f"{self.names[u]}-{self.names[v]}" for u, v in self.pairs]


# Radii in centimetres, deliberately *thinner* than flesh (core capsules): a positive depth
# means a limb's core passes through another's, not that two surfaces brush.  Chosen so that
# the 30 captured Bandai walks have no arm-leg overlap (closest forearm-thigh centre lines
# 8.6 cm apart, > 3 + 5) and no forearm-torso overlap except where the hands are held
# against the belly (the "not-confident" style, 8.6 cm from the lower torso line).
DEFAULT_RADII_CM = {
    "upperarm": 4.0,
    "forearm": 3.0,
    "thigh": 5.0,
    "shin": 4.0,
    "torso": 8.0,
}

_ARM_SEGMENTS = {"upperarm": ("upperarm", "forearm"), "forearm": ("forearm", "hand")}
_LEG_SEGMENTS = {"thigh": ("upleg", "leg"), "shin": ("leg", "foot")}


def default_capsules(joint_names, radii_cm: dict | None = None) -> CapsuleModel:
    """The default arm/leg/torso capsule model of a skeleton, joints found by role.

    Capsules (role names from :mod:`sdtg.motion.presets`, radii in :data:`DEFAULT_RADII_CM`):

    ========== ============================ ==========
    capsule    from -> to                   radius cm
    ========== ============================ ==========
    upper arm  upperarm -> forearm (elbow)  4
    forearm    forearm (elbow) -> hand      3
    thigh      upleg (hip) -> leg (knee)    5
    shin       leg (knee) -> foot (ankle)   4
    torso      hips -> chest, chest -> neck 8
    ========== ============================ ==========

    The torso is two capsules that follow the spine's bend: a straight hips-neck chord cuts
    in front of a slouched spine (7 cm from the forearms of a hands-on-belly walk, against
    8.6 cm for hips-chest); without a chest joint it is one hips-neck capsule.

    Pairs: each arm capsule against each leg capsule of both sides, and each forearm
    against the torso capsules.  The upper arms are *not* tested against the torso: they
    are attached to it at the shoulder, ~10 cm from its centre line in every frame, so any
    radius large enough to be a torso would report contact there.  A forearm crossing the
    body is what a bad synthesis produces, and it is caught.  The hands (no child joint in
    the 19-joint skeleton) are not modelled beyond the forearm's end at the wrist.

    Parameters
    ----------
    joint_names : sequence of str
        Joint names of a skeleton :func:`sdtg.motion.presets.role_map` recognises.
    radii_cm : dict, optional
        Overrides of :data:`DEFAULT_RADII_CM` (keys ``upperarm, forearm, thigh, shin, torso``).

    Returns
    -------
    CapsuleModel
        Radii converted to metres.
    """
    from sdtg.motion.presets import role_map  # lazy: keep the metrics importable on their own

    radii = dict(DEFAULT_RADII_CM)
    if radii_cm:
        unknown = set(radii_cm) - set(radii)
        if unknown:
            raise KeyError(f"radii_cm has unknown capsule kinds {sorted(unknown)}; expected {sorted(radii)}")
        radii.update(radii_cm)
    names_list = list(joint_names)
    roles = role_map(names_list)

    def joint(role):
        if role not in roles:
            raise KeyError(f"skeleton has no joint for role {role!r}; roles present: {sorted(roles)}")
        return names_list.index(roles[role])

    names, segs, rad, kind = [], [], [], []

    def add(name, a, b, k):
        names.append(name)
        segs.append((joint(a), joint(b)))
        rad.append(radii[k] / 100.0)
        kind.append(k)

    for side in ("l", "r"):
        for k, (a, b) in _ARM_SEGMENTS.items():
            add(f"{side}_{k}", f"{side}_{a}", f"{side}_{b}", k)
    for side in ("l", "r"):
        for k, (a, b) in _LEG_SEGMENTS.items():
            add(f"{side}_{k}", f"{side}_{a}", f"{side}_{b}", k)
    if "chest" in roles:
        add("lower_torso", "hips", "chest", "torso")
        add("upper_torso", "chest", "neck", "torso")
    else:
        add("torso", "hips", "neck", "torso")

    arms = [i for i, k in enumerate(kind) if k in _ARM_SEGMENTS]
    legs = [i for i, k in enumerate(kind) if k in _LEG_SEGMENTS]
    forearms = [i for i, k in enumerate(kind) if k == "forearm"]
    torso = [i for i, k in enumerate(kind) if k == "torso"]
    pairs = [(u, v) for u in arms for v in legs] + [(u, v) for u in forearms for v in torso]
    return CapsuleModel(names, np.array(segs, dtype=int), np.array(rad), np.array(pairs, dtype=int))


def penetration(positions, segments, radii, pairs, unit) -> dict:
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
        Capsule index pairs to test (by default arm vs leg and forearm vs torso, see
        :func:`default_capsules`).
    unit : str
        Length unit of ``positions``.

    Returns
    -------
    dict
        ``max_depth_cm`` (float): deepest overlap over all frames and pairs, cm;
        ``mean_depth_cm`` (float): mean over frames of each frame's deepest overlap (0 in
        frames without any), cm;
        ``penetration_ratio`` (float): fraction of frames in which any tested pair
        overlaps (depth > 0) -- with the default pairs, an arm passing through a leg or
        the torso;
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

    x = p * s
    u, v = segs[prs[:, 0]], segs[prs[:, 1]]                 # (P, 2) joint indices
    dist = segment_distance(x[:, u[:, 0]], x[:, u[:, 1]], x[:, v[:, 0]], x[:, v[:, 1]])  # (T, P)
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
        Defaults to :func:`default_capsules` of the motion's joints.

    Returns
    -------
    dict
        :func:`penetration`'s result plus ``pairs``: the names of the tested pairs.
    """
    caps = capsules if capsules is not None else default_capsules(motion.joint_names)
    out = penetration(motion.world_positions(), caps.segments, caps.radii, caps.pairs, motion.unit)
    out["pairs"] = caps.pair_names()
    return out
