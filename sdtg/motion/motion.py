"""Skeleton and Motion: the in-memory form of a motion capture take.

A :class:`Motion` stores, for every frame, each joint's *local* rotation (as a unit
quaternion in scipy's scalar-last ``(x, y, z, w)`` order) and each joint's *local*
translation relative to its parent (the BVH OFFSET, or the joint's position channels
where it has them).  World joint positions come from forward kinematics.

Rotations are kept as quaternions, not Euler angles, so that nothing ever averages or
interpolates raw angles (DESIGN section 3).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")


def forward_kinematics(parents, rotations, translations, rotations_of=None):
    """World joint positions, and world rotations of chosen joints, by forward kinematics.

    ``R_j = R_parent @ L_j`` and ``p_j = p_parent + R_parent @ t_j`` down the tree (a root's
    ``R`` and ``p`` are its own ``L`` and ``t``), frame by frame in one compiled loop
    (:mod:`sdtg.motion._fk_kernel`, numba; the vector operations on per-joint component
    blocks it replaced spent most of their time copying the blocks in and out), and only the
    joints that have children (or whose rotation is asked for) get a world rotation at all.
    The kernel performs the block code's floating-point operations in its order, so the
    results are the same bit for bit.

    Parameters
    ----------
    parents : array-like of int, shape (J,)
        Parent of each joint, ``-1`` for a root; parents come before children.
    rotations : ndarray, shape (T, J, 4)
        Local rotations as quaternions ``(x, y, z, w)`` (any non-zero norm).
    translations : ndarray, shape (T, J, 3)
        Local translations (a root's is its world position).
    rotations_of : array-like of int, optional
        Joints whose world rotation matrices to return.

    Returns
    -------
    positions : ndarray, shape (T, J, 3)
    world_rotations : ndarray, shape (T, len(rotations_of), 3, 3), or None
        ``None`` when ``rotations_of`` is not given.

    Raises
    ------
    ValueError
        A quaternion whose rotation is used (a joint with children, or one in
        ``rotations_of``) is zero; a leaf's rotation moves nothing and is not looked at.
    """
    parents = np.ascontiguousarray(parents, dtype=np.int64)     # the kernel's one signature
    rotations = np.asarray(rotations, dtype=float)
    translations = np.asarray(translations, dtype=float)
    T, J = rotations.shape[:2]
    need = np.zeros(J, dtype=bool)  # joints whose world rotation is needed
    need[parents[parents >= 0]] = True
    wanted = None
    if rotations_of is not None:
        wanted = np.asarray(rotations_of, dtype=int).reshape(-1)
        need[wanted] = True
        wanted = np.where(wanted < 0, wanted + J, wanted)
    positions = np.empty((T, J, 3))
    world = np.empty((T, 0 if wanted is None else len(wanted), 3, 3))
    from sdtg.motion._fk_kernel import forward_kinematics_into

    bad = forward_kinematics_into(parents, need, np.ascontiguousarray(rotations),
                                  np.ascontiguousarray(translations),
                                  np.zeros(0, dtype=np.int64) if wanted is None else wanted.astype(np.int64),
                                  positions, world)
    if bad >= 0:
        raise ValueError("rotations contain a zero quaternion; expected non-zero (x, y, z, w)")
    if wanted is None:
        world = None
    return positions, world


@dataclass
class Skeleton:
    """A joint hierarchy.

    Parameters
    ----------
    names : list of str
        Joint names, parents before children (depth-first order as in a BVH file).
    parents : ndarray of int, shape (J,)
        Index of each joint's parent; ``-1`` for the root.
    offsets : ndarray, shape (J, 3)
        Rest offset of each joint from its parent, in the file's unit.
    channels : list of tuple of str
        Channel names of each joint in file order (e.g. ``("Zrotation", "Xrotation",
        "Yrotation")``); position channels, where present, replace the offset.
    end_sites : dict of int to ndarray, shape (3,)
        End Site offsets, keyed by the index of the joint that carries them.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        self.names = list(self.names)
        self.parents = np.asarray(self.parents, dtype=int)
        self.offsets = np.asarray(self.offsets, dtype=float).reshape(-1, 3)
        self.channels = [tuple(c) for c in self.channels]
        n = len(self.names)
        if not (len(self.parents) == len(self.offsets) == len(self.channels) == n):
            raise ValueError(
                f"skeleton arrays disagree: {n} names, {len(self.parents)} parents, "
                f"{len(self.offsets)} offsets, {len(self.channels)} channel lists"
            )
        for j, p in enumerate(self.parents):
            if not (-1 <= p < j):
                raise ValueError(
                    f"joint {self.names[j]!r} has parent index {p}; parents must come "
                    "before children (expected -1 <= parent < joint index)"
                )
        if n and self.parents[0] != -1:
            raise ValueError("the first joint must be the root (parent -1)")

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (KeyError listing the joints if absent)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint {name!r}; joints are {self.names}") from None

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    def rotation_order(self, j: int) -> str:
        """Intrinsic Euler order of joint ``j`` for scipy (e.g. ``'ZXY'``), '' if none."""
        return "".join(c[0] for c in self.channels[j] if c in ROTATION_CHANNELS)

    def has_position_channels(self, j: int) -> bool:
        return any(c in POSITION_CHANNELS for c in self.channels[j])

    def copy(self) -> "Skeleton":
        return Skeleton(
            list(self.names),
            self.parents.copy(),
            self.offsets.copy(),
            list(self.channels),
            {k: v.copy() for k, v in self.end_sites.items()},
        )


@dataclass
class Motion:
    """A motion: a skeleton plus per-frame local rotations and translations.

    Parameters
    ----------
    skeleton : Skeleton
    frame_time : float
        Seconds per frame.
    rotations : ndarray, shape (T, J, 4)
        Local joint rotations as unit quaternions, scipy order ``(x, y, z, w)``.
    translations : ndarray, shape (T, J, 3)
        Local joint translations relative to the parent joint's frame. For the root
        this is the root position in world coordinates.
    unit : str or float
        Length unit of offsets and translations: a name of :data:`UNIT_TO_METRES`
        (``"m"``, ``"cm"``, ``"mm"``, ``"in"``) or a positive number of metres per file unit
        (e.g. 0.0564 for the common CMU conversions); :func:`sdtg.motion.skeleton.guess_unit`
        guesses it from the skeleton.
    """

    skeleton: Skeleton
    frame_time: float
    rotations: np.ndarray
    translations: np.ndarray
    unit: str | float = "cm"

    def __post_init__(self):
        self.rotations = np.asarray(self.rotations, dtype=float)
        self.translations = np.asarray(self.translations, dtype=float)
        J = self.skeleton.n_joints
        if self.rotations.ndim != 3 or self.rotations.shape[1:] != (J, 4):
            raise ValueError(f"rotations must have shape (T, {J}, 4); got {self.rotations.shape}")
        if self.translations.shape != self.rotations.shape[:2] + (3,):
            raise ValueError(
                f"translations must have shape {self.rotations.shape[:2] + (3,)}; "
                f"got {self.translations.shape}"
            )
        if not (np.isfinite(self.frame_time) and self.frame_time > 0):
            raise ValueError(f"frame_time must be a positive number of seconds; got {self.frame_time}")
        metres_per_unit(self.unit)           # a known name or a positive number, else ValueError
        if not isinstance(self.unit, str):
            self.unit = float(self.unit)

    # -- basic properties -------------------------------------------------
    @property
    def joint_names(self) -> list[str]:
        return self.skeleton.names

    @property
    def n_frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def n_joints(self) -> int:
        return self.skeleton.n_joints

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def root_translation(self) -> np.ndarray:
        """Root position per frame, shape (T, 3)."""
        return self.translations[:, 0]

    def __len__(self) -> int:
        return self.n_frames

    # -- kinematics --------------------------------------------------------
    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """World rotation matrices (T, J, 3, 3) and positions (T, J, 3) of every joint."""
        p, R = forward_kinematics(self.skeleton.parents, self.rotations, self.translations,
                                  rotations_of=np.arange(self.n_joints))
        return R, p

    def world_positions(self) -> np.ndarray:
        """World joint positions by forward kinematics, shape (T, J, 3), in ``self.unit``."""
        return forward_kinematics(self.skeleton.parents, self.rotations, self.translations)[0]

    def end_site_positions(self) -> dict[int, np.ndarray]:
        """World positions (T, 3) of each End Site, keyed by its joint index."""
        js = sorted(self.skeleton.end_sites)
        p, R = forward_kinematics(self.skeleton.parents, self.rotations, self.translations,
                                  rotations_of=np.array(js, dtype=int))
        return {j: p[:, j] + R[:, k] @ self.skeleton.end_sites[j] for k, j in enumerate(js)}

    # -- conversions -------------------------------------------------------
    def euler_degrees(self, j: int, order: str | None = None) -> np.ndarray:
        """Joint ``j``'s local rotation as intrinsic Euler angles in degrees (T, 3)."""
        order = order or self.skeleton.rotation_order(j) or "ZXY"
        from scipy.spatial.transform import Rotation   # here: a BVH read needs no scipy.spatial

        return Rotation.from_quat(self.rotations[:, j]).as_euler(order, degrees=True)

    def to_unit(self, unit: str | float) -> "Motion":
        """The same motion with lengths expressed in ``unit`` (a name or metres per unit)."""
        s = metres_per_unit(self.unit) / metres_per_unit(unit)
        sk = self.skeleton.copy()
        sk.offsets = sk.offsets * s
        sk.end_sites = {k: v * s for k, v in sk.end_sites.items()}
        return Motion(sk, self.frame_time, self.rotations.copy(), self.translations * s, unit)

    def slice(self, start: int | None = None, stop: int | None = None) -> "Motion":
        """Frames ``start:stop`` as a new Motion."""
        sl = slice(start, stop)
        return Motion(self.skeleton.copy(), self.frame_time, self.rotations[sl].copy(),
                      self.translations[sl].copy(), self.unit)


UNIT_TO_METRES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


def metres_per_unit(unit: str | float) -> float:
    """Metres in one ``unit``: a key of :data:`UNIT_TO_METRES`, or itself a number of metres.

    Parameters
    ----------
    unit : str or float
        ``"m"``, ``"cm"``, ``"mm"``, ``"in"``, or a positive finite number of metres per file
        unit (a skeleton in an arbitrary scale, e.g. 0.0564 for CMU conversions).

    Raises
    ------
    ValueError
        If the unit is an unknown name or not a positive finite number.
    """
    if isinstance(unit, str):
        if unit in UNIT_TO_METRES:
            return float(UNIT_TO_METRES[unit])
    elif isinstance(unit, numbers.Real) and not isinstance(unit, bool) and math.isfinite(unit) and unit > 0:
        return float(unit)
    raise ValueError(f"unit must be one of {sorted(UNIT_TO_METRES)} or a positive number of metres per unit; "
                     f"got {unit!r}")


def format_length(value: float, unit: str | float) -> str:
    """A length in ``unit`` for a message: ``"0.261 cm"`` for a named unit, ``"1.47 cm (0.261 file
    units of 0.0564 m)"`` for a numeric one (a bare number of metres per unit reads as a length)."""
    if isinstance(unit, str):
        return f"{value:.3g} {unit}"
    return f"{value * metres_per_unit(unit) * 100:.3g} cm ({value:.3g} file units of {float(unit):.3g} m)"


def canonical_quaternions(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs along axis 0 so consecutive frames lie in one hemisphere."""
    q = np.array(q, dtype=float)
    if len(q) < 2:
        return q
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    q[1:] *= flips[..., None]
    return q
