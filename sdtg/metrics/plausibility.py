"""Is a motion a plausible human walk?  Checks against the range seen in training.

A synthesis can be scored on hand height and speed while its left leg points overhead;
these checks say so first (issue 10, item 4).  :func:`fit_plausibility` records, from the
training motions, per joint the geodesic angle between each frame's rotation and the
joint's mean rotation, and bone-length-independent pose statistics; :func:`plausibility`
says how often a motion leaves them.

The joints checked are the paper's 19 (:data:`sdtg.motion.presets.PAPER19_ROLES`, those
the skeleton has).  Rotations are taken relative to the nearest ancestor among them
(``R_parent^T R_joint`` from world rotations), so a motion
whose skeleton was reduced to the paper's 19 joints is compared with takes on the full
capture skeleton joint for joint.  The root (``hips``) has its heading about the vertical
removed (swing-twist: ``R = R_yaw R_tilt``, only ``R_tilt`` is compared), since a walk
may go in any direction.  Heights are along +Y, the project's convention (DESIGN
section 3).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["PlausibilityReference", "fit_plausibility", "plausibility", "gait_checks", "PLAUSIBLE_MAX_FRACTION",
           "DEFAULT_ANGLE_MARGIN_DEG", "DEFAULT_HEIGHT_MARGIN", "MAX_ANKLE_ACCEL_PEAK_RATIO",
           "MAX_ANKLE_ACCEL_P95_RATIO", "MAX_FLOOR_PENETRATION_SHARE", "MAX_HEADING_CHANGE_DEG_PER_10M"]

#: A motion is plausible when no check fires in more than this fraction of its frames
#: (beyond what the training motions themselves do): a few frames of a borderline joint
#: are tolerated, a limb that is wrong for a tenth of a second (3 frames at 30 fps of a
#: 60-frame clip) is not.
PLAUSIBLE_MAX_FRACTION = 0.05
#: Added to each joint's largest training angle from its mean rotation.  Measured, leave
#: one out over the 30 shared Bandai walks: a held-out style goes up to 40 degrees beyond
#: the other 29 takes' largest angle (musical_001's raised right upper arm, 34 in 5% of its
#: frames; proud_002's forearm 35 in all of them; every other take less than 7), so 15 or
#: 30 degrees would call 2 real takes implausible.  A flipped joint is off by up to 180,
#: a leg pointing sideways by about 90: the margin sits between the two.
DEFAULT_ANGLE_MARGIN_DEG = 45.0
#: Added to both ends of the training range of root height / leg length.
DEFAULT_HEIGHT_MARGIN = 0.05

# -- gait over a long look (issue 21; figures of sdtg.metrics.gait_reference.compare_gait) --------------
# Measured "within style" on the 29 shared Bandai takes (normal_002, 31 frames, left out), as the
# model sees them (paper19 joints, 33.3 fps): for every pair of takes of two styles with two takes
# each (the training pair of a run), the other take of each style against the pair's reference --
# 728 comparisons of a real walk of a trained style with its captures
# (tests/test_gait_plausibility.py::test_bounds_sit_above_every_real_take_of_a_trained_style).

#: Stomping: peak vertical ankle acceleration over the captures' largest.  Real takes of a trained
#: style reach 1.78x (feminine_002 against feminine_001 + old_001; median 0.86); the bound is that
#: rounded up to the next half.  Today's mlpg synthesis reaches 2.3-6.3x.
MAX_ANKLE_ACCEL_PEAK_RATIO = 2.0
#: Stomping: 95th-percentile vertical ankle acceleration over the captures' largest.  Real takes
#: reach 2.33x (not-confident_002 against not-confident_001 + proud_002: the first take of that
#: style stops and starts; median 0.84); rounded up to the next half.
MAX_ANKLE_ACCEL_P95_RATIO = 2.5
#: Sinking: share of frames with an ankle more than 1 cm below the captures' floor.  Real takes:
#: 0 in all 728 comparisons (their ankles rest within 1 mm of one floor); the bound is the 5 % of
#: frames every check here tolerates beyond the captures (PLAUSIBLE_MAX_FRACTION).
MAX_FLOOR_PENETRATION_SHARE = PLAUSIBLE_MAX_FRACTION
#: Curving: heading change of the root's cycle-averaged floor path per 10 m walked.  Real takes
#: turn at most 7.6 degrees per 10 m (old_001; median 1.7); the bound is twice that, rounded to
#: 5 degrees (issue 21 judges a synthesis good at 10 or less).
MAX_HEADING_CHANGE_DEG_PER_10M = 15.0

_UP = np.array([0.0, 1.0, 0.0])
_LEGS = {"l": ("l_upleg", "l_leg", "l_foot"), "r": ("r_upleg", "r_leg", "r_foot")}


@dataclass
class PlausibilityReference:
    """What the training motions did, per joint (by role) and per pose statistic.

    Attributes
    ----------
    roles : list of str
        Roles of the joints checked, in :mod:`sdtg.motion.presets` order.
    mean_rotations : ndarray, shape (R, 4)
        Per role, the mean (chordal L2, :meth:`scipy.spatial.transform.Rotation.mean`) of
        its relative rotations over all training frames, quaternions ``(x, y, z, w)``.
    max_angle_deg : ndarray, shape (R,)
        Per role, the largest geodesic angle of a training frame from that mean.
    angle_margin_deg : float
        Allowed beyond ``max_angle_deg``.
    root_height_ratio : tuple of float
        ``(min, max)`` over training frames of the hips' height above the lower ankle
        divided by the leg length (thigh + shin).
    height_margin : float
        Allowed beyond both ends of ``root_height_ratio``.
    feet_above_knees_ratio : float
        Largest, over training motions, fraction of frames with an ankle above its knee.
    foot_above_hip_ratio : float
        Largest, over training motions, fraction of frames with an ankle above the hips.
    n_frames : int
        Training frames seen.
    """

    roles: list
    mean_rotations: np.ndarray
    max_angle_deg: np.ndarray
    angle_margin_deg: float
    root_height_ratio: tuple
    height_margin: float
    feet_above_knees_ratio: float
    foot_above_hip_ratio: float
    n_frames: int
    max_fraction: float = field(default=PLAUSIBLE_MAX_FRACTION)

    @property
    def angle_limit_deg(self) -> np.ndarray:
        """Per role, the angle from the mean rotation beyond which a frame is out of range."""
        return self.max_angle_deg + self.angle_margin_deg

    def to_dict(self) -> dict:
        """Plain JSON-serialisable form (lists and floats), for a run's artifacts."""
        return {"roles": list(self.roles), "mean_rotations": np.asarray(self.mean_rotations).tolist(),
                "max_angle_deg": np.asarray(self.max_angle_deg).tolist(),
                "angle_margin_deg": self.angle_margin_deg, "root_height_ratio": list(self.root_height_ratio),
                "height_margin": self.height_margin, "feet_above_knees_ratio": self.feet_above_knees_ratio,
                "foot_above_hip_ratio": self.foot_above_hip_ratio, "n_frames": self.n_frames,
                "max_fraction": self.max_fraction}

    @classmethod
    def from_dict(cls, d: dict) -> "PlausibilityReference":
        """Inverse of :meth:`to_dict`; a clear error for a missing or malformed key."""
        keys = ("roles", "mean_rotations", "max_angle_deg", "angle_margin_deg", "root_height_ratio",
                "height_margin", "feet_above_knees_ratio", "foot_above_hip_ratio", "n_frames", "max_fraction")
        missing = [k for k in keys if k not in d]
        if missing:
            raise KeyError(f"plausibility reference lacks {missing}; expected the keys of to_dict(): {list(keys)}")
        roles = list(d["roles"])
        means = np.asarray(d["mean_rotations"], dtype=float)
        angles = np.asarray(d["max_angle_deg"], dtype=float)
        if means.shape != (len(roles), 4) or angles.shape != (len(roles),):
            raise ValueError(f"plausibility reference: mean_rotations {means.shape} and max_angle_deg "
                             f"{angles.shape} must be ({len(roles)}, 4) and ({len(roles)},) for {len(roles)} roles")
        return cls(roles, means, angles, float(d["angle_margin_deg"]), tuple(map(float, d["root_height_ratio"])),
                   float(d["height_margin"]), float(d["feet_above_knees_ratio"]), float(d["foot_above_hip_ratio"]),
                   int(d["n_frames"]), float(d["max_fraction"]))


def _role_joints(motion):
    """Roles of ``motion`` (presets order) and, per role, its joint and its role parent."""
    from sdtg.motion.presets import PAPER19_ROLES, role_map

    names = list(motion.joint_names)
    full = role_map(names)
    # the paper's 19 joints: what every capture skeleton and every synthesis has (no toes)
    rmap = {r: full[r] for r in PAPER19_ROLES if r in full}
    joint_role = {names.index(n): r for r, n in rmap.items()}
    parents = motion.skeleton.parents
    roles, joints, role_parents = [], [], []
    for r, n in rmap.items():
        j = names.index(n)
        a = parents[j]
        while a >= 0 and a not in joint_role:
            a = parents[a]
        roles.append(r)
        joints.append(j)
        role_parents.append(int(a))
    return roles, joints, role_parents


def _relative_rotations(motion, R) -> tuple[list, np.ndarray]:
    """Per role, rotations relative to the role parent (root: heading removed), quaternions
    (T, R, 4), from the world rotations ``R`` (T, J, 3, 3) of ``motion``."""
    roles, joints, role_parents = _role_joints(motion)
    T = motion.n_frames
    rel = np.empty((T, len(roles), 3, 3))
    for k, (j, a) in enumerate(zip(joints, role_parents)):
        rel[:, k] = R[:, j] if a < 0 else np.transpose(R[:, a], (0, 2, 1)) @ R[:, j]
    q = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_quat().reshape(T, len(roles), 4)
    for k, a in enumerate(role_parents):
        if a < 0:
            q[:, k] = _tilt(q[:, k])
    return roles, q


def _tilt(q: np.ndarray) -> np.ndarray:
    """``R_tilt`` of ``R = R_yaw R_tilt`` with ``R_yaw`` about +Y and R_tilt's axis horizontal.

    Swing-twist of the inverse: ``R^-1 = S T`` with ``T`` about Y (the twist, the
    projection of the quaternion's vector part on Y) and ``S`` about a horizontal axis;
    then ``R = T^-1 S^-1`` and ``R_tilt = S^-1``, which does not depend on the heading.
    """
    inv = Rotation.from_quat(q).inv().as_quat()
    twist = np.zeros_like(inv)
    twist[:, 1] = inv[:, 1]
    twist[:, 3] = inv[:, 3]
    norm = np.linalg.norm(twist, axis=1, keepdims=True)
    # A half-turn about a horizontal axis has no defined twist: take none.
    twist = np.where(norm > 1e-9, twist / np.where(norm > 1e-9, norm, 1.0), [0.0, 0.0, 0.0, 1.0])
    swing = Rotation.from_quat(inv) * Rotation.from_quat(twist).inv()
    return swing.inv().as_quat()


def _leg_geometry(motion, X):
    """Per-frame leg checks of a motion from its world positions ``X`` (T, J, 3), Y up."""
    from sdtg.motion.presets import role_map

    names = list(motion.joint_names)
    rmap = role_map(names)
    need = ["hips"] + [r for leg in _LEGS.values() for r in leg]
    missing = [r for r in need if r not in rmap]
    if missing:
        raise KeyError(f"skeleton has no joint for roles {missing}; roles present: {sorted(rmap)}")
    y = {r: X[:, names.index(rmap[r]), 1] for r in need}
    length = np.mean([np.median(np.linalg.norm(X[:, names.index(rmap[a])] - X[:, names.index(rmap[b])], axis=-1))
                      for leg in _LEGS.values() for a, b in (leg[:2], leg[1:])]) * 2.0
    ankle_low = np.minimum(y["l_foot"], y["r_foot"])
    return {
        "root_height_ratio": (y["hips"] - ankle_low) / length,
        "feet_above_knees": (y["l_foot"] > y["l_leg"]) | (y["r_foot"] > y["r_leg"]),
        "foot_above_hip": np.maximum(y["l_foot"], y["r_foot"]) > y["hips"],
    }


def _check_motion(motion, name):
    from sdtg.motion.motion import Motion

    if not isinstance(motion, Motion):
        raise TypeError(f"{name} must be an sdtg Motion; got {type(motion).__name__}")
    if motion.n_frames < 1:
        raise ValueError(f"{name} has no frames")


def fit_plausibility(training_motions, angle_margin_deg: float = DEFAULT_ANGLE_MARGIN_DEG,
                     height_margin: float = DEFAULT_HEIGHT_MARGIN,
                     max_fraction: float = PLAUSIBLE_MAX_FRACTION) -> PlausibilityReference:
    """Record the range of rotations and pose statistics of the training motions.

    Parameters
    ----------
    training_motions : Motion or sequence of Motion
        One skeleton family (every motion must have the same roles).
    angle_margin_deg : float, default :data:`DEFAULT_ANGLE_MARGIN_DEG`
    height_margin : float, default :data:`DEFAULT_HEIGHT_MARGIN`
        In leg lengths.
    max_fraction : float, default :data:`PLAUSIBLE_MAX_FRACTION`
        See :func:`plausibility`.

    Returns
    -------
    PlausibilityReference

    Raises
    ------
    ValueError
        No motions, motions whose roles differ, a negative margin or a fraction outside [0, 1].
    """
    from sdtg.motion.motion import Motion

    motions = [training_motions] if isinstance(training_motions, Motion) else list(training_motions)
    if not motions:
        raise ValueError("training_motions is empty; expected at least one Motion")
    for i, m in enumerate(motions):
        _check_motion(m, f"training_motions[{i}]")
    if not (np.isfinite(angle_margin_deg) and angle_margin_deg >= 0):
        raise ValueError(f"angle_margin_deg must be a non-negative number; got {angle_margin_deg!r}")
    if not (np.isfinite(height_margin) and height_margin >= 0):
        raise ValueError(f"height_margin must be a non-negative number; got {height_margin!r}")
    if not (0 <= max_fraction <= 1):
        raise ValueError(f"max_fraction must be in [0, 1]; got {max_fraction!r}")

    roles, quats, geo = None, [], []
    for i, m in enumerate(motions):
        R, X = m.global_transforms()
        r, q = _relative_rotations(m, R)
        if roles is None:
            roles = r
        elif r != roles:
            raise ValueError(f"training_motions[{i}] has roles {r}; training_motions[0] has {roles}")
        quats.append(q)
        geo.append(_leg_geometry(m, X))
    q = np.concatenate(quats)                                            # (T, R, 4)
    means = np.stack([Rotation.from_quat(q[:, k]).mean().as_quat() for k in range(len(roles))])
    angles = _angles_deg(q, means)
    ratio = np.concatenate([g["root_height_ratio"] for g in geo])
    return PlausibilityReference(
        roles=list(roles),
        mean_rotations=means,
        max_angle_deg=angles.max(axis=0),
        angle_margin_deg=float(angle_margin_deg),
        root_height_ratio=(float(ratio.min()), float(ratio.max())),
        height_margin=float(height_margin),
        feet_above_knees_ratio=float(max(np.mean(g["feet_above_knees"]) for g in geo)),
        foot_above_hip_ratio=float(max(np.mean(g["foot_above_hip"]) for g in geo)),
        n_frames=int(len(q)),
        max_fraction=float(max_fraction),
    )


def _angles_deg(q: np.ndarray, means: np.ndarray) -> np.ndarray:
    """Geodesic angle (degrees) of each (T, R) quaternion from its role's mean, (T, R)."""
    # angle = 2 acos |<q, mean>| for unit quaternions (sign-invariant)
    dots = np.abs(np.einsum("trk,rk->tr", q, means))
    return np.degrees(2.0 * np.arccos(np.clip(dots, 0.0, 1.0)))


def plausibility(motion, reference: PlausibilityReference) -> dict:
    """How often ``motion`` leaves what the training motions did.

    Parameters
    ----------
    motion : Motion
        With the roles of the reference's skeleton (e.g. a synthesis on the paper's 19
        joints against takes on the 22-joint capture skeleton).
    reference : PlausibilityReference
        From :func:`fit_plausibility`.

    Returns
    -------
    dict
        ``rotation_out_of_range_ratio`` (float): fraction of frames in which any joint's
        rotation is further from its training mean than the training maximum plus the
        margin; ``rotation_out_of_range_per_joint`` (dict role -> fraction);
        ``max_angle_excess_deg`` (float): largest angle beyond a joint's limit (0 if none);
        ``feet_above_knees_ratio``: fraction of frames with an ankle above its own knee;
        ``foot_above_hip_ratio``: fraction with an ankle above the hips joint;
        ``root_height_ratio_range``: fraction of frames whose hips height above the lower
        ankle, over the leg length (thigh + shin), leaves the training range widened by
        the margin; ``root_height_ratio_min``/``_max``: that ratio's extremes in ``motion``;
        ``plausible`` (bool): every fraction above is at most ``reference.max_fraction``
        (:data:`PLAUSIBLE_MAX_FRACTION`, 0.05) more than the largest the training motions
        themselves show (0 for the rotation and height checks, by construction);
        ``failed_checks`` (list of str): the checks that made it implausible.

    Raises
    ------
    ValueError
        The motion's roles differ from the reference's.
    """
    _check_motion(motion, "motion")
    if not isinstance(reference, PlausibilityReference):
        raise TypeError(f"reference must be a PlausibilityReference (fit_plausibility); got {type(reference).__name__}")
    R, X = motion.global_transforms()
    roles, q = _relative_rotations(motion, R)
    if roles != reference.roles:
        raise ValueError(f"motion has roles {roles}; the reference was fitted on {reference.roles}")
    excess = _angles_deg(q, reference.mean_rotations) - reference.angle_limit_deg   # (T, R)
    out = excess > 0
    geo = _leg_geometry(motion, X)
    lo, hi = reference.root_height_ratio
    h = geo["root_height_ratio"]
    result = {
        "rotation_out_of_range_ratio": float(np.mean(out.any(axis=1))),
        "rotation_out_of_range_per_joint": {r: float(f) for r, f in zip(roles, out.mean(axis=0))},
        "max_angle_excess_deg": float(max(excess.max(), 0.0)),
        "feet_above_knees_ratio": float(np.mean(geo["feet_above_knees"])),
        "foot_above_hip_ratio": float(np.mean(geo["foot_above_hip"])),
        "root_height_ratio_range": float(np.mean((h < lo - reference.height_margin) |
                                                 (h > hi + reference.height_margin))),
        "root_height_ratio_min": float(h.min()),
        "root_height_ratio_max": float(h.max()),
    }
    allowed = {"rotation_out_of_range_ratio": 0.0, "root_height_ratio_range": 0.0,
               "feet_above_knees_ratio": reference.feet_above_knees_ratio,
               "foot_above_hip_ratio": reference.foot_above_hip_ratio}
    failed = [k for k, base in allowed.items() if result[k] > base + reference.max_fraction]
    result["failed_checks"] = failed
    result["plausible"] = not failed
    return result


def gait_checks(figures: dict) -> list[tuple[str, str]]:
    """Which gait checks a motion fails, each with its reason.

    Parameters
    ----------
    figures : dict
        :func:`sdtg.metrics.gait_reference.compare_gait` of the motion against its captures.

    Returns
    -------
    list of (str, str)
        ``(check, reason)`` for each failed check, among ``"not_stepping"`` (a glide: some foot
        does not alternate contact and swing at a rate within the captures' range,
        ``steps == 0``), ``"stomping"`` (:data:`MAX_ANKLE_ACCEL_PEAK_RATIO`,
        :data:`MAX_ANKLE_ACCEL_P95_RATIO`), ``"sinking"`` (:data:`MAX_FLOOR_PENETRATION_SHARE`)
        and ``"curving"`` (:data:`MAX_HEADING_CHANGE_DEG_PER_10M`).  A figure that is NaN (a
        refused ratio, a root that never moves) fails nothing.
    """
    def above(key, bound):
        v = figures.get(key)
        return v is not None and np.isfinite(v) and v > bound

    failed = []
    if figures.get("steps") == 0.0:
        rates = ", ".join(f"{r:.2f}" for r in figures.get("stride_rate_hz", []))
        failed.append(("not_stepping", f"the feet stride at [{rates}] Hz, outside the captures' range: it glides "
                                       "or shuffles instead of stepping"))
    stomp = [f"{key} {figures[key]:.2f} > {bound:g}" for key, bound in
             (("ankle_accel_peak_ratio", MAX_ANKLE_ACCEL_PEAK_RATIO), ("ankle_accel_p95_ratio", MAX_ANKLE_ACCEL_P95_RATIO))
             if above(key, bound)]
    if stomp:
        failed.append(("stomping", "; ".join(stomp)))
    if above("floor_penetration_share", MAX_FLOOR_PENETRATION_SHARE):
        failed.append(("sinking", f"an ankle more than 1 cm below the captures' floor in "
                                  f"{figures['floor_penetration_share']:.1%} of frames > {MAX_FLOOR_PENETRATION_SHARE:.0%} "
                                  f"(deepest {figures.get('floor_penetration_depth_cm', float('nan')):.1f} cm)"))
    if above("heading_change_deg_per_10m", MAX_HEADING_CHANGE_DEG_PER_10M):
        failed.append(("curving", f"heading change {figures['heading_change_deg_per_10m']:.1f} deg per 10 m > "
                                  f"{MAX_HEADING_CHANGE_DEG_PER_10M:g}"))
    return failed
