"""Re-express BVH takes on a CMU-style 31-joint skeleton, in CMU's unit, at 120 fps.

Issue 21 judges the synthesis "on a second skeleton (CMU-style, 120 fps)". No CMU capture is on
this machine, so this tool makes one from takes that are: the same motion, re-expressed on the
hierarchy, joint names, channel order (ZYX), length unit (0.0254 / 0.45 m: the ASF's inches over
its 0.45 length scale) and frame rate (120 fps) of the CMU BVH conversions::

    python -m tools.cmu_like SRC_FOLDER DST_FOLDER                  # every *.bvh of SRC_FOLDER
    python -m tools.cmu_like SRC_FOLDER DST_FOLDER --files a.bvh b.bvh

What is preserved, and how (:func:`cmu_like`):

* **Frame rate.** The source is resampled first, on its own hierarchy
  (:func:`sdtg.motion.skeleton.resample`: local rotations by slerp, translations -- the root's
  path -- linearly), so a source frame at time ``k / fps`` is a converted frame wherever 120 is
  a multiple of the source's rate (30 fps: every 4th frame).
* **World positions of the mapped joints.** Each CMU joint that plays a role of
  :data:`sdtg.motion.presets.SKELETON_ROLE_MAPS` (``cmu``) takes the world position of the
  source joint with that role, exactly: its world rotation is the source joint's times a
  constant rest change ``C`` (below), and its OFFSET from its CMU parent is the source bone in
  that frame, constant because the source bones are.
* **The joints CMU has and the source has not** (``LHipJoint``, ``LowerBack``, ``Neck``, the
  finger and thumb joints, a missing toe) never rotate (zero rotation channels), so a mapped
  child below one lands where it did: a joint inserted into a source bone takes a share of that
  bone (:data:`INSERTED_SHARE`) and its child the rest; a leaf added below a joint continues
  that joint's own bone direction (:data:`LEAF_SHARE`).
* **Rest pose.** ``rest="tpose"`` (default): ``C`` turns each joint's bone to its first mapped
  child (legs, spine, arms, foot to toe) from its direction in the source joint's frame to the
  direction it has in CMU's T-pose (:data:`TPOSE_DIRECTIONS`: Y up, left along +X, facing +Z), a
  joint without such a bone taking its parent's ``C``; so every rotation zero is a T-pose and the
  OFFSETs are bones along the axes, as in a CMU file, and the local rotations the encoder reads are
  nothing like the source's.  ``C`` depends on the source skeleton only, never on a take's pose:
  takes of one source skeleton get one CMU skeleton (the pipeline decodes every take on the mean
  of their bones, and a CMU subject's takes share its ASF).  ``rest="source"``: ``C`` is identity
  and the local rotations are the source's (the root's re-expressed from world transforms).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from sdtg.motion.motion import Motion, Skeleton, metres_per_unit
from sdtg.motion.presets import SKELETON_ROLE_MAPS, role_map
from sdtg.motion.skeleton import resample

#: CMU's length unit in metres: the ASF files' inches divided by their length scale 0.45.
CMU_UNIT_M = 0.0254 / 0.45
#: CMU's capture rate, frames per second.
CMU_FPS = 120.0
#: The Euler channel order of every joint of the CMU BVH conversions.
CMU_ORDER = "ZYX"

_ROLE_NAME = SKELETON_ROLE_MAPS["cmu"]

#: The CMU hierarchy, parents before children: (joint, parent joint, source role or None for a
#: joint the source has not).  Names of roles come from the ``cmu`` role map.
CMU_HIERARCHY: tuple[tuple[str, str | None, str | None], ...] = (
    ("Hips", None, "hips"),
    ("LHipJoint", "Hips", None),
    (_ROLE_NAME["l_upleg"], "LHipJoint", "l_upleg"),
    (_ROLE_NAME["l_leg"], _ROLE_NAME["l_upleg"], "l_leg"),
    (_ROLE_NAME["l_foot"], _ROLE_NAME["l_leg"], "l_foot"),
    (_ROLE_NAME["l_toe"], _ROLE_NAME["l_foot"], "l_toe"),
    ("RHipJoint", "Hips", None),
    (_ROLE_NAME["r_upleg"], "RHipJoint", "r_upleg"),
    (_ROLE_NAME["r_leg"], _ROLE_NAME["r_upleg"], "r_leg"),
    (_ROLE_NAME["r_foot"], _ROLE_NAME["r_leg"], "r_foot"),
    (_ROLE_NAME["r_toe"], _ROLE_NAME["r_foot"], "r_toe"),
    ("LowerBack", "Hips", None),
    (_ROLE_NAME["spine"], "LowerBack", "spine"),
    (_ROLE_NAME["chest"], _ROLE_NAME["spine"], "chest"),
    ("Neck", _ROLE_NAME["chest"], None),
    (_ROLE_NAME["neck"], "Neck", "neck"),
    (_ROLE_NAME["head"], _ROLE_NAME["neck"], "head"),
    (_ROLE_NAME["l_shoulder"], _ROLE_NAME["chest"], "l_shoulder"),
    (_ROLE_NAME["l_upperarm"], _ROLE_NAME["l_shoulder"], "l_upperarm"),
    (_ROLE_NAME["l_forearm"], _ROLE_NAME["l_upperarm"], "l_forearm"),
    (_ROLE_NAME["l_hand"], _ROLE_NAME["l_forearm"], "l_hand"),
    ("LeftFingerBase", _ROLE_NAME["l_hand"], None),
    ("LeftHandIndex1", "LeftFingerBase", None),
    ("LThumb", _ROLE_NAME["l_hand"], None),
    (_ROLE_NAME["r_shoulder"], _ROLE_NAME["chest"], "r_shoulder"),
    (_ROLE_NAME["r_upperarm"], _ROLE_NAME["r_shoulder"], "r_upperarm"),
    (_ROLE_NAME["r_forearm"], _ROLE_NAME["r_upperarm"], "r_forearm"),
    (_ROLE_NAME["r_hand"], _ROLE_NAME["r_forearm"], "r_hand"),
    ("RightFingerBase", _ROLE_NAME["r_hand"], None),
    ("RightHandIndex1", "RightFingerBase", None),
    ("RThumb", _ROLE_NAME["r_hand"], None),
)

#: Share of the source bone an inserted joint takes (the rest is its child's OFFSET): CMU's hip
#: joints sit at the hips (their OFFSET is 0), its LowerBack and Neck part-way up the bone.
INSERTED_SHARE = {"LHipJoint": 0.0, "RHipJoint": 0.0, "LowerBack": 0.5, "Neck": 0.5}
#: Length of a leaf added below a joint, as a share of that joint's own bone, along it.
LEAF_SHARE = {"LeftFingerBase": 0.25, "LeftHandIndex1": 0.15, "LThumb": 0.15,
              "RightFingerBase": 0.25, "RightHandIndex1": 0.15, "RThumb": 0.15,
              _ROLE_NAME["l_toe"]: 0.25, _ROLE_NAME["r_toe"]: 0.25}
#: A source bone whose length changes by more than this (in the source's unit) over the frames
#: cannot become a CMU OFFSET (CMU joints below the root have no position channels).
BONE_TOLERANCE = 1e-6
REST_POSES = ("tpose", "source")
_X, _Y, _Z = np.eye(3)
#: CMU's T-pose: role -> (the role at the far end of its bone, the bone's direction at rest).
TPOSE_DIRECTIONS = {
    "hips": ("spine", _Y), "spine": ("chest", _Y), "chest": ("neck", _Y), "neck": ("head", _Y),
    "l_upleg": ("l_leg", -_Y), "l_leg": ("l_foot", -_Y), "l_foot": ("l_toe", _Z),
    "r_upleg": ("r_leg", -_Y), "r_leg": ("r_foot", -_Y), "r_foot": ("r_toe", _Z),
    "l_shoulder": ("l_upperarm", _X), "l_upperarm": ("l_forearm", _X), "l_forearm": ("l_hand", _X),
    "r_shoulder": ("r_upperarm", -_X), "r_upperarm": ("r_forearm", -_X), "r_forearm": ("r_hand", -_X),
}


def _turning(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction ``a`` to direction ``b`` (Rodrigues)."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    if c < -1.0 + 1e-12:                                # opposite: half a turn about any normal of a
        n = np.cross(a, _X if abs(a[0]) < 0.9 else _Y)
        n /= np.linalg.norm(n)
        return 2.0 * np.outer(n, n) - np.eye(3)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _from_matrix(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(R.shape[:-2] + (4,))


def cmu_like(motion: Motion, fps: float = CMU_FPS, rest: str = "tpose") -> Motion:
    """``motion`` re-expressed on the CMU 31-joint hierarchy, in CMU's unit, at ``fps``.

    Parameters
    ----------
    motion : Motion
        A take whose skeleton :func:`sdtg.motion.presets.role_map` knows (all 19 paper roles;
        toes optional), at least one frame, bones of constant length below its hips.
    fps : float, default :data:`CMU_FPS`
    rest : {"tpose", "source"}
        The rest pose of the CMU skeleton (module docstring).

    Returns
    -------
    Motion
        The 31 joints of :data:`CMU_HIERARCHY` in that order, unit :data:`CMU_UNIT_M`,
        ``frame_time = 1 / fps``; the root (``Hips``) has position channels then ``ZYX``
        rotation channels, every other joint ``ZYX`` rotation channels; End Sites on the leaves
        (head, toes, finger tips, thumbs) continue their bones.  At every frame, the world
        position of each mapped joint equals that of the source joint of its role in the source
        resampled to ``fps`` (to floating-point round-off, in metres).

    Raises
    ------
    KeyError
        The source skeleton is not one :func:`role_map` knows.
    ValueError
        ``rest`` is not one of :data:`REST_POSES`; the motion has no frames; a source bone below
        the hips changes length over the frames (named).
    """
    if rest not in REST_POSES:
        raise ValueError(f"rest must be one of {REST_POSES}; got {rest!r}")
    if motion.n_frames == 0:
        raise ValueError("motion has no frames; expected at least one to re-express")
    roles = role_map(motion.joint_names)
    src = resample(motion, fps)
    R, p = src.global_transforms()                      # (T, J, 3, 3), (T, J, 3), source unit
    T = src.n_frames
    scale = metres_per_unit(src.unit) / CMU_UNIT_M

    names = [n for n, _, _ in CMU_HIERARCHY]
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([-1 if par is None else index[par] for _, par, _ in CMU_HIERARCHY])
    source = [motion.skeleton.index(roles[r]) if r is not None and r in roles else None
              for _, _, r in CMU_HIERARCHY]
    children = {i: [c for c in range(len(names)) if parents[c] == i] for i in range(len(names))}

    rest_change = np.empty((len(names), 3, 3))          # C: source joint frame -> CMU joint frame
    for i, (_, _, role) in enumerate(CMU_HIERARCHY):
        far = TPOSE_DIRECTIONS.get(role, (None, None))[0]
        if rest == "tpose" and source[i] is not None and far in roles:
            s, c = source[i], motion.skeleton.index(roles[far])
            bone = R[0, s].T @ (p[0, c] - p[0, s])      # in s's frame: the skeleton's, whatever the pose
            rest_change[i] = _turning(bone, TPOSE_DIRECTIONS[role][1])
        elif rest == "tpose" and parents[i] >= 0:
            rest_change[i] = rest_change[parents[i]]
        else:
            rest_change[i] = np.eye(3)
    world = np.empty((T, len(names), 3, 3))             # each CMU joint's world rotation
    for i, s in enumerate(source):
        if s is None:                                   # never rotates: its parent's frame
            world[:, i] = world[:, parents[i]]
        else:
            world[:, i] = R[:, s] @ rest_change[i].T

    def mapped_below(i):
        """The mapped joints reached from ``i`` through unmapped joints (a chain's mapped end)."""
        out = []
        for c in children[i]:
            out += [c] if source[c] is not None else mapped_below(c)
        return out

    offsets = np.zeros((len(names), 3))                 # CMU unit
    for i, s in enumerate(source):
        if s is None or parents[i] < 0:
            continue
        q = parents[i]
        while source[q] is None:                        # the nearest mapped ancestor's frame
            q = parents[q]
        bone = np.einsum("tba,tb->ta", world[:, q], p[:, s] - p[:, source[q]])
        if float(np.ptp(bone, axis=0).max()) > BONE_TOLERANCE:
            raise ValueError(f"source joint {motion.joint_names[s]!r} moves against its parent "
                             f"{motion.joint_names[source[q]]!r} by {float(np.ptp(bone, axis=0).max()):.3g} "
                             f"{motion.unit} over the frames; expected a bone of constant length (a CMU joint "
                             "has no position channels)")
        bone = bone[0] * scale
        # the bone from q to s is shared along the inserted chain q -> e1 -> ... -> s
        chain, j = [], parents[i]
        while j != q:
            chain.append(j)
            j = parents[j]
        left = bone.copy()
        for e in reversed(chain):                       # from q down
            offsets[e] = INSERTED_SHARE.get(names[e], 0.5) * bone
            left -= offsets[e]
        offsets[i] = left

    def own_bone(i):
        """The OFFSET of ``i``'s nearest mapped joint (itself or an ancestor): the direction a leaf
        continues in (the skeleton's, never a pose's, so every take gets the same leaves)."""
        while source[i] is None:
            i = parents[i]
        return offsets[i] if parents[i] >= 0 else np.array([0.0, 1.0, 0.0])

    for i, s in enumerate(source):                      # leaves the source has not: along the bone
        if s is None and not mapped_below(i) and parents[i] >= 0:
            offsets[i] = LEAF_SHARE.get(names[i], 0.2) * own_bone(parents[i])

    local = np.empty((T, len(names), 4))
    local[:, 0] = _from_matrix(world[:, 0])
    local[:, 1:] = _from_matrix(np.einsum("tjba,tjbc->tjac", world[:, parents[1:]], world[:, 1:]))
    unmapped = np.array([s is None for s in source])
    local[:, unmapped] = [0.0, 0.0, 0.0, 1.0]           # exactly zero rotation, not round-off
    translations = np.broadcast_to(offsets, (T, len(names), 3)).copy()
    translations[:, 0] = p[:, source[0]] * scale
    offsets[0] = translations[0, 0]

    rot = tuple(a + "rotation" for a in CMU_ORDER)
    channels = [("Xposition", "Yposition", "Zposition") + rot] + [rot] * (len(names) - 1)
    end_sites = {i: LEAF_SHARE.get(names[i], 0.2) * own_bone(i) if source[i] is not None
                 else 0.5 * offsets[i] for i in range(len(names)) if not children[i]}
    skeleton = Skeleton(names, parents, offsets, channels, end_sites)
    return Motion(skeleton, 1.0 / float(fps), local, translations, CMU_UNIT_M)


def convert_folder(src: Path, dst: Path, files: list[str] | None = None, fps: float = CMU_FPS,
                   rest: str = "tpose") -> list[Path]:
    """Convert ``files`` (default every ``*.bvh``) of folder ``src`` into ``dst``, same names.

    Returns the written paths.  Raises FileNotFoundError naming a missing folder or file, and
    ValueError when ``dst`` is ``src`` (a conversion never overwrites its source).
    """
    from sdtg.motion.bvh import read_bvh, write_bvh

    src, dst = Path(src), Path(dst)
    if not src.is_dir():
        raise FileNotFoundError(f"source folder {src} does not exist")
    if dst.resolve() == src.resolve():
        raise ValueError(f"destination {dst} is the source folder; expected another folder")
    paths = [src / f for f in files] if files else sorted(src.glob("*.bvh"))
    missing = [str(q) for q in paths if not q.is_file()]
    if missing:
        raise FileNotFoundError(f"no such BVH file(s): {', '.join(missing)}")
    if not paths:
        raise FileNotFoundError(f"no *.bvh file in {src}")
    dst.mkdir(parents=True, exist_ok=True)
    out = []
    for q in paths:
        write_bvh(cmu_like(read_bvh(q), fps=fps, rest=rest), dst / q.name)
        out.append(dst / q.name)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.cmu_like", description=__doc__.splitlines()[0])
    ap.add_argument("src", type=Path, help="folder of BVH takes of a known skeleton (Bandai, the walker)")
    ap.add_argument("dst", type=Path, help="folder to write the CMU-like takes into (created; same file names)")
    ap.add_argument("--files", nargs="+", help="file names in SRC (default: every *.bvh)")
    ap.add_argument("--fps", type=float, default=CMU_FPS)
    ap.add_argument("--rest", choices=REST_POSES, default="tpose")
    args = ap.parse_args(argv)
    try:
        written = convert_folder(args.src, args.dst, args.files, args.fps, args.rest)
    except (FileNotFoundError, ValueError, KeyError) as e:
        print(f"python -m tools.cmu_like: {e}", file=sys.stderr)
        return 2
    print(f"wrote {len(written)} CMU-like take(s) ({CMU_FPS if args.fps == CMU_FPS else args.fps:g} fps, unit "
          f"{CMU_UNIT_M:.6g} m) to {args.dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
