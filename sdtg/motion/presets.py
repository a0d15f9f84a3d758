"""Named joint roles and the paper's 19-joint preset for the skeletons we know.

The paper models "the 19 major body joints".  Different capture skeletons name and
subdivide those joints differently, so every skeleton we support maps a fixed set of
*roles* (``"hips"``, ``"r_hand"``, ...) to its own joint names.  The ``paper19``
preset is the 19 roles below, in this order:

============  ==========================  =========================  ==============
role          Bandai (22 joints)          CMU (31 joints)            sdtg walker
============  ==========================  =========================  ==============
hips          Hips                        Hips                       Hips
spine         Spine                       Spine                      Spine
chest         Chest                       Spine1                     Chest
neck          Neck                        Neck1                      Neck
head          Head                        Head                       Head
l_shoulder    Shoulder_L                  LeftShoulder               Shoulder_L
l_upperarm    UpperArm_L                  LeftArm                    UpperArm_L
l_forearm     LowerArm_L                  LeftForeArm                LowerArm_L
l_hand        Hand_L                      LeftHand                   Hand_L
r_shoulder    Shoulder_R                  RightShoulder              Shoulder_R
r_upperarm    UpperArm_R                  RightArm                   UpperArm_R
r_forearm     LowerArm_R                  RightForeArm               LowerArm_R
r_hand        Hand_R                      RightHand                  Hand_R
l_upleg       UpperLeg_L                  LeftUpLeg                  UpperLeg_L
l_leg         LowerLeg_L                  LeftLeg                    LowerLeg_L
l_foot        Foot_L                      LeftFoot                   Foot_L
r_upleg       UpperLeg_R                  RightUpLeg                 UpperLeg_R
r_leg         LowerLeg_R                  RightLeg                   LowerLeg_R
r_foot        Foot_R                      RightFoot                  Foot_R
============  ==========================  =========================  ==============

Bandai's dropped joints are ``joint_Root`` (a floor-level parent of the hips) and the
toes; CMU's are ``LowerBack``, ``Neck``, the hand/finger/thumb joints and the toes.
Dropping a joint never breaks kinematics: :func:`sdtg.motion.skeleton.select_joints`
re-expresses the kept joints from world transforms.  The sdtg walker uses Bandai's
names, so one mapping serves both.
"""
from __future__ import annotations

PAPER19_ROLES = (
    "hips", "spine", "chest", "neck", "head",
    "l_shoulder", "l_upperarm", "l_forearm", "l_hand",
    "r_shoulder", "r_upperarm", "r_forearm", "r_hand",
    "l_upleg", "l_leg", "l_foot",
    "r_upleg", "r_leg", "r_foot",
)

_BANDAI = {
    "hips": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head",
    "l_shoulder": "Shoulder_L", "l_upperarm": "UpperArm_L", "l_forearm": "LowerArm_L", "l_hand": "Hand_L",
    "r_shoulder": "Shoulder_R", "r_upperarm": "UpperArm_R", "r_forearm": "LowerArm_R", "r_hand": "Hand_R",
    "l_upleg": "UpperLeg_L", "l_leg": "LowerLeg_L", "l_foot": "Foot_L", "l_toe": "Toes_L",
    "r_upleg": "UpperLeg_R", "r_leg": "LowerLeg_R", "r_foot": "Foot_R", "r_toe": "Toes_R",
}

_CMU = {
    "hips": "Hips", "spine": "Spine", "chest": "Spine1", "neck": "Neck1", "head": "Head",
    "l_shoulder": "LeftShoulder", "l_upperarm": "LeftArm", "l_forearm": "LeftForeArm", "l_hand": "LeftHand",
    "r_shoulder": "RightShoulder", "r_upperarm": "RightArm", "r_forearm": "RightForeArm", "r_hand": "RightHand",
    "l_upleg": "LeftUpLeg", "l_leg": "LeftLeg", "l_foot": "LeftFoot", "l_toe": "LeftToeBase",
    "r_upleg": "RightUpLeg", "r_leg": "RightLeg", "r_foot": "RightFoot", "r_toe": "RightToeBase",
}

SKELETON_ROLE_MAPS: dict[str, dict[str, str]] = {"bandai": _BANDAI, "cmu": _CMU}


def detect_skeleton(joint_names) -> str:
    """Name of the known skeleton whose paper19 joints are all in ``joint_names``."""
    names = set(joint_names)
    for kind, roles in SKELETON_ROLE_MAPS.items():
        if all(roles[r] in names for r in PAPER19_ROLES):
            return kind
    raise KeyError(
        "skeleton not recognised: none of the known mappings "
        f"({', '.join(SKELETON_ROLE_MAPS)}) has all 19 paper joints among {sorted(names)}; "
        "pass joint names explicitly"
    )


def role_map(joint_names) -> dict[str, str]:
    """Role -> joint name for the skeleton of ``joint_names`` (only roles it has)."""
    names = set(joint_names)
    roles = SKELETON_ROLE_MAPS[detect_skeleton(joint_names)]
    return {r: n for r, n in roles.items() if n in names}


def paper19_joints(joint_names) -> list[str]:
    """The 19 major joints of the paper, in :data:`PAPER19_ROLES` order."""
    roles = SKELETON_ROLE_MAPS[detect_skeleton(joint_names)]
    return [roles[r] for r in PAPER19_ROLES]


def joint_for_role(joint_names, role: str) -> str:
    """The joint that plays ``role`` (e.g. ``"r_hand"``) in this skeleton."""
    m = role_map(joint_names)
    if role not in m:
        raise KeyError(f"role {role!r} has no joint in this skeleton; roles present: {sorted(m)}")
    return m[role]
