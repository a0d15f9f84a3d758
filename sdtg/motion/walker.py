"""Procedural stylized walker: the embedded default data set, with exact style ground truth.

A parametric gait on a fixed 19-joint skeleton (Bandai's joint names, so
:func:`sdtg.motion.presets.role_map` serves it).  The style knobs of :class:`WalkStyle`
(right-arm raise, stride length, speed, hip sway, arm swing, bounce) are known exactly,
so interpolation between styles has ground truth (DESIGN section 5, "exact error on the
procedural walker"), and the gait is built so that it is physically honest:

* **feet** follow world trajectories: during stance the ankle sits at a fixed footprint
  (``ANKLE_HEIGHT`` above the floor ``y = 0``, foot flat, so the toe End Site is on the
  floor); during swing the foot first lifts straight up, travels to the next footprint
  only while its toe is at least ``SWING_CLEARANCE`` cm above the floor, then sets straight
  down.  A planted foot therefore never slides, and a foot within 5 cm of the floor never
  moves horizontally;
* **hips** move forward at exactly ``speed`` with a vertical bob (highest at mid-stance,
  as an inverted pendulum) and a lateral sway toward the stance foot; the pelvis yaws and
  lists a few degrees;
* **legs** are solved by analytic two-bone inverse kinematics in the leg plane (the knee
  is a hinge about the thigh's lateral axis), so the planted feet are exact;
* **arms** swing counter-phase to the legs; the right arm is raised in proportion to
  ``arm_raise`` (the paper's "cat walk", where the actress had her right arm raised).

Footprints lie exactly ``stride_length`` apart and the hips advance exactly ``speed``
metres per second, so the style measures of :mod:`sdtg.motion.styles` recover the knobs.

Conventions: lengths in cm, Y up, walking along +Z, the walker's left is +X.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np
from scipy.ndimage import correlate1d
from scipy.spatial.transform import Rotation

from sdtg.motion.motion import Motion, Skeleton, canonical_quaternions

# -- body proportions (cm), a ~170 cm adult -----------------------------------------------
THIGH = 42.0            #: hip joint to knee
SHIN = 42.0             #: knee to ankle
ANKLE_HEIGHT = 7.0      #: ankle joint above the floor with the foot flat
TOE_LENGTH = 19.0       #: ankle to toe tip, forward
HIP_DROP = 5.0          #: hip joints below the Hips (pelvis) joint
HIP_HALF_WIDTH = 9.0    #: hip joints either side of the Hips joint
FOOT_TRACK_HALF = 7.0   #: footprints either side of the walking line

# -- gait constants (not style knobs) -------------------------------------------------------
DUTY_FACTOR = 0.52      #: fraction of the gait cycle a foot is planted (0.5 = no double support)
FOOT_LIFT = 12.0        #: peak lift of the swing foot (cm)
SWING_CLEARANCE = 6.0   #: the swing foot moves horizontally only while its toe is this high (cm)
MID_STANCE_KNEE = 15.0  #: knee flexion at mid-stance when the stride allows it (degrees)
MAX_REACH = 0.99        #: the leg never extends beyond this fraction of THIGH + SHIN
PELVIS_YAW = 4.0        #: pelvic rotation amplitude (degrees)
PELVIS_LIST = 3.0       #: pelvic list amplitude (degrees): the swing side drops
THORAX_YAW = 3.0        #: counter-rotation of the chest (degrees)
TRUNK_LEAN = 2.0        #: forward lean of the spine (degrees)
ARM_LAG = 0.05          #: arm swing lag behind the legs (gait cycles)
ARM_ABDUCTION = 5.0     #: hanging arms held this far out from the body (degrees)
ELBOW_BASE = 15.0       #: elbow flexion of a hanging arm (degrees)
ELBOW_SWING = 0.25      #: extra elbow flexion per degree of forward arm swing
RAISE_SHOULDER = 80.0   #: right upper-arm elevation at arm_raise = 1 (degrees)
RAISE_ELBOW = 75.0      #: extra right elbow flexion at arm_raise = 1 (degrees)
RAISE_CLAVICLE = 12.0   #: right clavicle elevation at arm_raise = 1 (degrees)
RAISE_PLANE = 45.0      #: the arm is raised in the plane this far forward of sideways (degrees)
RAISED_SWING = 0.8      #: fraction of the right arm's swing lost at arm_raise = 1
NOISE_SMOOTHING = 2.0   #: temporal correlation of joint-angle noise (Gaussian sigma, frames)

_ROT3 = ("Zrotation", "Xrotation", "Yrotation")
_ROOT6 = ("Xposition", "Yposition", "Zposition") + _ROT3

# name, parent, offset (cm) in the rest pose (standing, arms hanging, feet flat)
_JOINTS = (
    ("Hips", None, (0.0, HIP_DROP + THIGH + SHIN + ANKLE_HEIGHT, 0.0)),
    ("Spine", "Hips", (0.0, 8.0, 0.0)),
    ("Chest", "Spine", (0.0, 16.0, 0.0)),
    ("Neck", "Chest", (0.0, 22.0, 0.0)),
    ("Head", "Neck", (0.0, 10.0, 0.0)),
    ("Shoulder_L", "Chest", (3.0, 17.0, 0.0)),
    ("UpperArm_L", "Shoulder_L", (14.0, 2.0, 0.0)),
    ("LowerArm_L", "UpperArm_L", (0.0, -30.0, 0.0)),
    ("Hand_L", "LowerArm_L", (0.0, -25.0, 0.0)),
    ("Shoulder_R", "Chest", (-3.0, 17.0, 0.0)),
    ("UpperArm_R", "Shoulder_R", (-14.0, 2.0, 0.0)),
    ("LowerArm_R", "UpperArm_R", (0.0, -30.0, 0.0)),
    ("Hand_R", "LowerArm_R", (0.0, -25.0, 0.0)),
    ("UpperLeg_L", "Hips", (HIP_HALF_WIDTH, -HIP_DROP, 0.0)),
    ("LowerLeg_L", "UpperLeg_L", (0.0, -THIGH, 0.0)),
    ("Foot_L", "LowerLeg_L", (0.0, -SHIN, 0.0)),
    ("UpperLeg_R", "Hips", (-HIP_HALF_WIDTH, -HIP_DROP, 0.0)),
    ("LowerLeg_R", "UpperLeg_R", (0.0, -THIGH, 0.0)),
    ("Foot_R", "LowerLeg_R", (0.0, -SHIN, 0.0)),
)
_END_SITES = {
    "Head": (0.0, 18.0, 0.0),                          # top of the head: 170 cm standing
    "Hand_L": (0.0, -18.0, 0.0),                       # fingertips
    "Hand_R": (0.0, -18.0, 0.0),
    "Foot_L": (0.0, -ANKLE_HEIGHT, TOE_LENGTH),        # toe tip, on the floor with the foot flat
    "Foot_R": (0.0, -ANKLE_HEIGHT, TOE_LENGTH),
}
_UPPER_BODY = ("Spine", "Chest", "Neck", "Head", "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
               "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R")


@dataclass(frozen=True)
class WalkStyle:
    """The walker's style knobs.

    Parameters
    ----------
    arm_raise : float, default 0.0
        Right-arm raise in [0, 1]: 0 is a normal hanging, swinging arm; 1 is the paper's
        "cat walk" arm, the upper arm elevated ``RAISE_SHOULDER`` (80) degrees in a plane
        45 degrees forward of sideways, the elbow bent a further ``RAISE_ELBOW`` (75)
        degrees and the clavicle lifted.  Every angle is linear in the knob, so the
        measured right-hand height rises monotonically (and nearly linearly) with it; the
        raised arm also loses ``RAISED_SWING`` of its swing.
    stride_length : float, default 1.3
        Metres covered by one full gait cycle (two steps); footprints of the same foot are
        exactly this far apart.
    speed : float, default 1.2
        Forward speed of the hips, metres per second.  Cadence follows:
        ``120 * speed / stride_length`` steps per minute, which must lie in
        ``CADENCE_RANGE`` (40 to 200).
    hip_sway : float, default 2.5
        Amplitude of the lateral hip motion toward the stance foot, cm.
    arm_swing : float, default 20.0
        Amplitude of the shoulder's fore-aft swing, degrees.
    bounce : float, default 2.5
        Amplitude of the vertical hip bob (twice per cycle, highest at mid-stance), cm.
    """

    arm_raise: float = 0.0
    stride_length: float = 1.3
    speed: float = 1.2
    hip_sway: float = 2.5
    arm_swing: float = 20.0
    bounce: float = 2.5

    #: allowed cadence, steps per minute: 120 * speed / stride_length (a linear blend of two
    #: valid styles stays valid, since the ratio of two linear functions is monotone)
    CADENCE_RANGE = (40.0, 200.0)
    #: allowed range of each knob (inclusive)
    RANGES = {
        "arm_raise": (0.0, 1.0),
        "stride_length": (0.3, 1.8),
        "speed": (0.1, 2.5),
        "hip_sway": (0.0, 10.0),
        "arm_swing": (0.0, 60.0),
        "bounce": (0.0, 6.0),
    }

    def __post_init__(self):
        for name in self.knobs():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise TypeError(f"WalkStyle.{name} must be a number; got {value!r}")
            lo, hi = self.RANGES[name]
            if not (np.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"WalkStyle.{name} = {value!r} is outside its range [{lo}, {hi}]")
            object.__setattr__(self, name, float(value))
        lo, hi = self.CADENCE_RANGE
        if not lo <= self.cadence <= hi:
            raise ValueError(
                f"WalkStyle speed={self.speed} m/s with stride_length={self.stride_length} m means "
                f"{self.cadence:.0f} steps per minute; a walk needs [{lo}, {hi}]"
            )

    @classmethod
    def knobs(cls) -> tuple[str, ...]:
        """Names of the style knobs, in declaration order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def coerce(cls, style) -> "WalkStyle":
        """A WalkStyle from a WalkStyle, a dict of knob values, or None (the defaults).

        Raises
        ------
        ValueError
            If the dict names a knob that does not exist (the message lists the knobs).
        """
        if style is None:
            return cls()
        if isinstance(style, cls):
            return style
        if isinstance(style, dict):
            unknown = sorted(set(style) - set(cls.knobs()))
            if unknown:
                raise ValueError(f"unknown walk style knob(s) {unknown}; the knobs are {list(cls.knobs())}")
            return cls(**style)
        raise TypeError(f"style must be a WalkStyle, a dict of knob values or None; got {type(style).__name__}")

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @property
    def cadence(self) -> float:
        """Steps per minute implied by speed and stride length."""
        return 120.0 * self.speed / self.stride_length

    @staticmethod
    def interpolate(a, b, t: float) -> "WalkStyle":
        """Knob-wise linear blend ``(1 - t) * a + t * b`` of two styles (WalkStyle or dict)."""
        a, b = WalkStyle.coerce(a), WalkStyle.coerce(b)
        return WalkStyle(**{k: (1.0 - t) * getattr(a, k) + t * getattr(b, k) for k in WalkStyle.knobs()})


def walker_skeleton() -> Skeleton:
    """The walker's 19-joint skeleton (cm, Y up, facing +Z, rest pose standing with arms down).

    Joint names are Bandai's for the paper's 19 roles (:data:`sdtg.motion.presets.PAPER19_ROLES`
    order).  The root ``Hips`` has 6 channels (``Xposition Yposition Zposition Zrotation
    Xrotation Yrotation``), every other joint 3 rotation channels in ZXY order.  End Sites:
    top of the head, fingertips, and the toe tips (``ANKLE_HEIGHT`` below and
    ``TOE_LENGTH`` ahead of the ankle, so a flat foot's toe touches the floor).
    """
    names = [j[0] for j in _JOINTS]
    parents = [-1 if p is None else names.index(p) for _, p, _ in _JOINTS]
    offsets = np.array([o for _, _, o in _JOINTS], dtype=float)
    channels = [_ROOT6 if p is None else _ROT3 for _, p, _ in _JOINTS]
    end_sites = {names.index(n): np.array(o, dtype=float) for n, o in _END_SITES.items()}
    return Skeleton(names, parents, offsets, channels, end_sites)


# -- gait construction ------------------------------------------------------------------------

def _rx(deg):
    return Rotation.from_rotvec(np.radians(np.asarray(deg, float))[..., None] * np.array([1.0, 0.0, 0.0]))


def _rz(deg):
    return Rotation.from_rotvec(np.radians(np.asarray(deg, float))[..., None] * np.array([0.0, 0.0, 1.0]))


def _euler(order, *deg):
    return Rotation.from_euler(order, np.column_stack([np.asarray(d, float) for d in deg]), degrees=True)


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _pelvis(cycles, style):
    """Hips position without its mean height (cm) and rotation, from the cycle coordinate."""
    d = DUTY_FACTOR
    x = style.hip_sway * np.cos(2 * np.pi * (cycles - d / 2))            # toward the stance foot
    y = style.bounce * np.cos(4 * np.pi * (cycles - d / 2))              # highest at mid-stance
    yaw = -PELVIS_YAW * np.cos(2 * np.pi * cycles)                       # swing-side hip leads
    roll = PELVIS_LIST * np.cos(2 * np.pi * (cycles - d / 2))            # swing side drops
    rot = _euler("YZ", yaw, roll)
    return np.column_stack([x, y, np.zeros_like(x)]), rot, yaw, roll


def _ankle_targets(cycles, shift, side, stride):
    """World ankle positions (cm) relative to the hips' forward travel, for one foot.

    ``cycles`` is the gait-cycle coordinate relative to the clip start (so the hips are at
    ``z = stride * cycles``); ``shift`` is 0 for the left foot and 0.5 for the right.
    Footprint ``k`` of the foot is placed under the hips at its mid-stance.
    """
    d = DUTY_FACTOR
    c = cycles - shift
    k = np.floor(c)
    frac = c - k
    footprint = stride * (k + shift + d / 2)
    u = np.clip((frac - d) / (1.0 - d), 0.0, 1.0)                        # swing progress
    a = np.arcsin(SWING_CLEARANCE / FOOT_LIFT) / np.pi                   # vertical lift-off part
    z = footprint + stride * _smoothstep((u - a) / (1.0 - 2.0 * a))
    y = ANKLE_HEIGHT + FOOT_LIFT * np.sin(np.pi * u) * (frac >= d)
    x = np.full_like(z, side * FOOT_TRACK_HALF)
    return np.column_stack([x, y, z])


def _hip_joint_offsets(rot):
    """Hip joints relative to the Hips joint (cm) under the pelvis rotation ``rot``."""
    offsets = {name: offset for name, _, offset in _JOINTS}
    return {s: rot.apply(np.array(offsets[f"UpperLeg_{s}"])) for s in "LR"}


def _root_height(style):
    """Mean Hips height (cm): bent MID_STANCE_KNEE at mid-stance, lowered if the stride needs it.

    Evaluated on one analytic gait cycle (independent of clip length and phase), so that the
    leg never needs more than ``MAX_REACH`` of its length.
    """
    a, b = THIGH, SHIN
    mid = np.sqrt(a * a + b * b + 2 * a * b * np.cos(np.radians(MID_STANCE_KNEE)))
    nominal = ANKLE_HEIGHT + mid + HIP_DROP - style.bounce
    reach = MAX_REACH * (a + b)
    cyc = np.linspace(0.0, 1.0, 1441)
    stride = 100.0 * style.stride_length
    pos, rot, _, _ = _pelvis(cyc, style)
    pos[:, 2] = stride * cyc
    offs = _hip_joint_offsets(rot)
    limit = np.inf
    for s, side, shift in (("L", 1.0, 0.0), ("R", -1.0, 0.5)):
        hip = pos + offs[s]
        ankle = _ankle_targets(cyc, shift, side, stride)
        horiz2 = (hip[:, 0] - ankle[:, 0]) ** 2 + (hip[:, 2] - ankle[:, 2]) ** 2
        if np.any(horiz2 >= reach ** 2):
            raise ValueError(
                f"stride_length={style.stride_length} m is too long for the walker's legs "
                f"({a + b:.0f} cm): a footprint lies out of reach"
            )
        limit = min(limit, float(np.min(ankle[:, 1] - hip[:, 1] + np.sqrt(reach ** 2 - horiz2))))
    return min(nominal, limit)


def _two_bone_ik(hip, ankle, forward, a, b):
    """World rotation matrices of thigh and shin putting the ankle at ``ankle``.

    The leg plane contains the hip-ankle line and ``forward``; the knee bends forward in it.
    The thigh frame maps the rest bone axis +Y to knee->hip and +X to the plane normal, so
    the knee is a pure hinge about the thigh's X axis.
    """
    d = ankle - hip
    D = np.linalg.norm(d, axis=1, keepdims=True)
    D_safe = np.clip(D, abs(a - b) + 1e-9, (a + b) * (1.0 - 1e-12))
    dhat = d / D
    cos_beta = np.clip((a * a + D_safe ** 2 - b * b) / (2 * a * D_safe), -1.0, 1.0)
    beta = np.arccos(cos_beta)
    k = forward - np.sum(forward * dhat, axis=1, keepdims=True) * dhat
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    u = np.cos(beta) * dhat + np.sin(beta) * k                          # hip -> knee
    knee = hip + a * u
    s = (ankle - knee) / b                                              # knee -> ankle
    x_axis = np.cross(k, dhat)
    x_axis /= np.linalg.norm(x_axis, axis=1, keepdims=True)
    thigh = np.stack([x_axis, -u, np.cross(x_axis, -u)], axis=2)       # columns X, Y, Z
    shin = np.stack([x_axis, -s, np.cross(x_axis, -s)], axis=2)
    return thigh, shin


def _smooth_noise(rng, shape, std_deg):
    """Gaussian noise (degrees) correlated over NOISE_SMOOTHING frames, per-sample std ``std_deg``."""
    sigma = NOISE_SMOOTHING
    radius = int(4.0 * sigma + 0.5)
    x = np.arange(-radius, radius + 1)
    w = np.exp(-0.5 * (x / sigma) ** 2)
    w /= w.sum()
    white = rng.standard_normal(shape)
    return std_deg * correlate1d(white, w, axis=0, mode="wrap") / np.sqrt(np.sum(w * w))


def generate_walk(style=None, n_frames: int = 200, fps: float = 33.3, seed: int = 0,
                  noise: float = 0.0, phase: float = 0.0) -> Motion:
    """A straight walk along +Z on the walker skeleton.

    Parameters
    ----------
    style : WalkStyle, dict or None
        Style knobs (a dict may set any subset; None gives the defaults).
    n_frames : int, default 200
    fps : float, default 33.3
        Frame rate (the paper's capture rate).
    seed : int, default 0
        Seed of the joint-angle noise; the motion is a deterministic function of all arguments.
    noise : float, default 0.0
        Standard deviation (degrees) of temporally smooth Gaussian noise added, as a rotation
        vector, to every upper-body joint (spine to hands).  The pelvis and legs receive none,
        so the feet stay exactly planted.
    phase : float, default 0.0
        Gait-cycle fraction at frame 0; 0 is the left foot's touchdown.

    Returns
    -------
    Motion
        Unit ``"cm"``, frame time ``1 / fps``.  The hips start at ``x = z = 0`` (plus sway)
        and advance ``100 * style.speed`` cm per second; the floor is ``y = 0``.

    Raises
    ------
    ValueError
        On an unknown knob, a knob out of range, or bad ``n_frames``/``fps``/``noise``.
    """
    style = WalkStyle.coerce(style)
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 2:
        raise ValueError(f"n_frames must be an integer >= 2; got {n_frames!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number; got {fps!r}")
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be a non-negative number of degrees; got {noise!r}")
    if not np.isfinite(phase):
        raise ValueError(f"phase must be a finite gait-cycle fraction; got {phase!r}")

    sk = walker_skeleton()
    J = sk.n_joints
    idx = {n: i for i, n in enumerate(sk.names)}
    T = int(n_frames)
    t = np.arange(T) / fps
    stride = 100.0 * style.stride_length                                   # cm
    cycles = phase + t * style.speed / style.stride_length                 # gait-cycle coordinate

    rot = [Rotation.identity(T)] * J

    # pelvis: forward at `speed`, bob, sway; yaw and list
    pos, root_rot, yaw, roll = _pelvis(cycles, style)
    pos[:, 1] += _root_height(style)
    pos[:, 2] = stride * (cycles - phase)
    rot[0] = root_rot

    # legs: world ankle targets, then two-bone IK; feet stay level (flat, facing +Z)
    forward = np.tile([0.0, 0.0, 1.0], (T, 1))
    root_m = root_rot.as_matrix()
    hip_offsets = _hip_joint_offsets(root_rot)
    for s, side, shift in (("L", 1.0, 0.0), ("R", -1.0, 0.5)):
        ankle = _ankle_targets(cycles, shift, side, stride) - np.array([0.0, 0.0, stride * phase])
        thigh, shin = _two_bone_ik(pos + hip_offsets[s], ankle, forward, THIGH, SHIN)
        rot[idx[f"UpperLeg_{s}"]] = Rotation.from_matrix(np.transpose(root_m, (0, 2, 1)) @ thigh)
        rot[idx[f"LowerLeg_{s}"]] = Rotation.from_matrix(np.transpose(thigh, (0, 2, 1)) @ shin)
        rot[idx[f"Foot_{s}"]] = Rotation.from_matrix(np.transpose(shin, (0, 2, 1)))

    # trunk: thorax counter-rotates against the pelvis; head keeps facing forward
    chest_yaw = THORAX_YAW * np.cos(2 * np.pi * cycles)
    half_twist = (chest_yaw - yaw) / 2
    rot[idx["Spine"]] = _euler("YZX", half_twist, -roll / 2, np.full(T, TRUNK_LEAN))
    rot[idx["Chest"]] = _euler("YZX", half_twist, -roll / 2, np.zeros(T))
    rot[idx["Neck"]] = _euler("YX", -chest_yaw / 2, np.full(T, -TRUNK_LEAN / 2))
    rot[idx["Head"]] = _euler("YX", -chest_yaw / 2, np.full(T, -TRUNK_LEAN / 2))

    # arms: shoulder swing counter-phase to the legs (left arm back at left touchdown)
    swing = style.arm_swing * np.cos(2 * np.pi * (cycles - ARM_LAG))     # right arm forward angle
    r = style.arm_raise
    swing_r = swing * (1.0 - RAISED_SWING * r)
    amp_r = style.arm_swing * (1.0 - RAISED_SWING * r)
    rot[idx["UpperArm_L"]] = _rz(np.full(T, ARM_ABDUCTION)) * _rx(swing)            # forward = -X rotation
    rot[idx["LowerArm_L"]] = _rx(-(ELBOW_BASE + ELBOW_SWING * (style.arm_swing - swing)))
    # right arm: raised in the plane RAISE_PLANE forward of sideways, about the axis that
    # carries the hanging direction (-Y) toward the raise direction
    plane = np.radians(RAISE_PLANE)
    raise_dir = np.array([-np.cos(plane), 0.0, np.sin(plane)])
    axis = np.cross([0.0, -1.0, 0.0], raise_dir)
    axis /= np.linalg.norm(axis)
    raise_rot = Rotation.from_rotvec(np.radians(RAISE_SHOULDER * r) * axis)
    rot[idx["Shoulder_R"]] = _rz(np.full(T, -RAISE_CLAVICLE * r))
    rot[idx["UpperArm_R"]] = raise_rot * _rz(np.full(T, -ARM_ABDUCTION)) * _rx(-swing_r)
    rot[idx["LowerArm_R"]] = _rx(-(ELBOW_BASE + ELBOW_SWING * (amp_r + swing_r) + RAISE_ELBOW * r))

    if noise > 0:
        rng = np.random.default_rng(seed)
        jitter = _smooth_noise(rng, (T, len(_UPPER_BODY), 3), noise)
        for n, name in enumerate(_UPPER_BODY):
            rot[idx[name]] = rot[idx[name]] * Rotation.from_rotvec(np.radians(jitter[:, n]))

    quats = np.stack([rt.as_quat() for rt in rot], axis=1)
    translations = np.broadcast_to(sk.offsets, (T, J, 3)).copy()
    translations[:, 0] = pos
    return Motion(sk, 1.0 / fps, canonical_quaternions(quats), translations, unit="cm")
