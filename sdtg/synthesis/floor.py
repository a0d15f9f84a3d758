"""Feet on the floor: the captures' floor and contact heights as terms of the ML trajectory (issue 21).

The model's Gaussians know nothing of a floor: on the shared Bandai walks the ML trajectory puts
an ankle 1-3 cm below the captures' floor in a fifth to a half of its frames (diag and PCA worst),
and a planted foot may hover.  :class:`FloorLevels` holds, per foot joint, two heights read off the
training takes as the encoder decodes them: the **floor** (a low percentile of the joint's
heights) and the **contact height** (its median height while in contact).
:class:`FloorContact` adds two terms to the MLPG objective,

    - sum_{t,f} [h_tf < floor_f] (h_tf - floor_f)^2 / (2 sigma_floor^2)       (one-sided: never below)
    - sum_{t,f} c_tf (h_tf - contact_f)^2 / (2 sigma_contact^2)              (planted: at the contact height)

with h_tf the world height of foot joint f at frame t through exact forward kinematics and c_tf 1
where the states put the foot down (:meth:`~sdtg.synthesis.contacts.StateContacts.frame_contacts`).
h is nonlinear in the unknowns: it is linearised at the previous solution (Gauss-Newton, the FK
Jacobian of :mod:`~sdtg.synthesis.foot_kinematics`), and the floor's active set -- the frames
under the floor there -- is chosen again at every relinearisation, in the same fixed point as the
exp-map Jacobians and the planted feet.  Each term touches one frame only, so the band does not
grow.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdtg.motion.motion import metres_per_unit
from sdtg.synthesis.mlpg.band import FrameBlocks
from sdtg.synthesis.foot_kinematics import ancestor_rotation_dims, foot_indices, foot_positions

#: Percentile of a foot joint's heights over the training takes taken as its floor (as
#: :func:`sdtg.metrics.skate.estimate_floor`: a foot is planted for well over 5% of a walk).
FLOOR_PERCENTILE = 5.0
#: Standard deviation (m) of a foot's height below its floor: one-sided and stiff (5 mm left feet 1.4 cm under
#: on a real N = 4 fit, 0.3 mm no longer reached its fixed point in 60 solves; 1 mm: 2 mm at most, 13 solves).
SIGMA_FLOOR_M = 0.001
#: Standard deviation (m) of a planted foot's height about the captures' contact height.
SIGMA_CONTACT_M = 0.01


@dataclass
class FloorLevels:
    """The captures' floor and contact height of each foot joint.

    Attributes
    ----------
    feet : tuple of str
        Foot joint names of the encoder's skeleton.
    floor : ndarray (F,)
        Lowest steady height of each (encoder unit): a low percentile over the training takes.
    contact : ndarray (F,)
        Median height of each while in contact (encoder unit); the floor where never in contact.
    unit : str or float
        Length unit of the heights (the encoder's).
    """

    feet: tuple
    floor: np.ndarray
    contact: np.ndarray
    unit: str | float

    def __post_init__(self):
        self.feet = tuple(str(f) for f in self.feet)
        self.floor = np.asarray(self.floor, dtype=float).ravel()
        self.contact = np.asarray(self.contact, dtype=float).ravel()
        F = len(self.feet)
        if self.floor.shape != (F,) or self.contact.shape != (F,):
            raise ValueError(f"floor and contact need one height per foot ({F}); got {self.floor.shape}, "
                             f"{self.contact.shape}")
        if not (np.all(np.isfinite(self.floor)) and np.all(np.isfinite(self.contact))):
            raise ValueError("floor and contact heights must be finite")
        metres_per_unit(self.unit)          # a known unit, else ValueError

    @classmethod
    def learn(cls, encoder, motions, feet=None, *, percentile: float = FLOOR_PERCENTILE,
              use_toes: bool = True, **detector) -> "FloorLevels":
        """Read them off training motions as the encoder decodes them.

        Parameters
        ----------
        encoder : PoseEncoder
            Fitted; the heights are those of its skeleton and unit, after its resampling.
        motions : sequence of Motion
            The training takes.
        feet : sequence of str, optional
            Foot joints; default :func:`sdtg.motion.contact.foot_joint_names` of the encoder's
            skeleton (ankles, and toes where kept and ``use_toes``).
        percentile : float
            Percentile (0-100) of each joint's pooled heights taken as its floor.
        use_toes : bool
        **detector
            Passed to :func:`sdtg.motion.contact.foot_contacts` (``height_threshold``, ...).
        """
        from sdtg.motion.contact import foot_contacts, foot_joint_names

        if not 0 <= percentile <= 100:
            raise ValueError(f"percentile must be in [0, 100]; got {percentile!r}")
        motions = list(motions)
        if not motions:
            raise ValueError("motions is empty: the floor is read off training takes")
        feet = list(feet) if feet is not None else foot_joint_names(list(encoder.skeleton_.names), use_toes)
        idx = foot_indices(encoder, feet)
        heights, down = [], []
        for m in motions:
            decoded = encoder.inverse_transform(encoder.transform(m), **encoder.initial_state(m))
            heights.append(decoded.world_positions()[:, idx, 1])
            c = foot_contacts(decoded, feet=feet, **detector)
            down.append(np.column_stack([c[f] for f in feet]))
        h, c = np.concatenate(heights), np.concatenate(down)
        floor = np.percentile(h, percentile, axis=0)
        in_contact = np.where(c, h, np.nan)
        with np.errstate(all="ignore"):
            contact = np.where(c.any(axis=0), np.nanmedian(np.where(c.any(axis=0), in_contact, 0.0), axis=0), floor)
        return cls(tuple(feet), floor, contact, encoder.unit_)

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {"feet": list(self.feet), "floor": self.floor.tolist(), "contact": self.contact.tolist(),
                "unit": self.unit}


class FloorContact:
    """The floor and contact-height terms' Gauss-Newton model, for ``mlpg_trajectory(penalty=...)``.

    Parameters
    ----------
    encoder : PoseEncoder
        Fitted; decodes frames.
    levels : FloorLevels
        The captures' floor and contact heights (in the encoder's unit).
    planted : ndarray (T, F) of bool or float, optional
        c_tf: 1 where the states put foot ``levels.feet[f]`` down at frame t (e.g.
        :meth:`~sdtg.synthesis.contacts.StateContacts.frame_contacts`); None: the floor term only.
    sigma_floor, sigma_contact : float
        Standard deviations (m) of the two terms.
    """

    #: Each term touches one frame.
    reach = 0

    def __init__(self, encoder, levels: FloorLevels, planted=None, sigma_floor: float = SIGMA_FLOOR_M,
                 sigma_contact: float = SIGMA_CONTACT_M):
        for name, v in (("sigma_floor", sigma_floor), ("sigma_contact", sigma_contact)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive length in metres; got {v!r}")
        if metres_per_unit(levels.unit) != metres_per_unit(encoder.unit_):
            raise ValueError(f"levels are in {levels.unit!r}, the encoder in {encoder.unit_!r}")
        self.encoder, self.levels = encoder, levels
        self.foot_idx = foot_indices(encoder, levels.feet)
        F = len(levels.feet)
        self.planted = None
        if planted is not None:
            c = np.asarray(planted, dtype=float)
            if c.ndim != 2 or c.shape[1] != F or not np.all(np.isfinite(c)) or c.min(initial=0.0) < 0:
                raise ValueError(f"planted must be (T, {F}) finite weights >= 0; got shape {c.shape}")
            self.planted = c
        dims = ancestor_rotation_dims(encoder, self.foot_idx)
        self.height_dim = int(encoder._dims("height")[0] if encoder.root == "heading" else encoder._dims("pos")[1])
        dims.add(self.height_dim)
        self.dims = np.array(sorted(dims), dtype=int)
        scale = 1.0 / metres_per_unit(encoder.unit_)
        self.sigma_floor, self.sigma_contact = sigma_floor * scale, sigma_contact * scale   # encoder unit

    def heights(self, Y) -> np.ndarray:
        """(T, F) world heights of the feet at pose vectors ``Y``, encoder unit."""
        return foot_positions(self.encoder, Y, self.foot_idx, self.dims, jacobian=False)[0][..., 1]

    def _weights_and_targets(self, h):
        """Per frame and foot: the weight 1/sigma^2 of each active term and its target height, the
        planted term replacing the floor's where both apply (the contact height lies above the floor)."""
        below = h < self.levels.floor
        w = np.where(below, 1.0 / self.sigma_floor ** 2, 0.0)
        target = np.broadcast_to(self.levels.floor, h.shape).copy()
        if self.planted is not None:
            if len(self.planted) != len(h):
                raise ValueError(f"planted has {len(self.planted)} frames; the trajectory has {len(h)}")
            c = self.planted > 0
            w = np.where(c, self.planted / self.sigma_contact ** 2 + w, w)
            # both active: the sum of the two quadratics, whose minimum is their weighted target
            both = c & below
            wc, wf = self.planted / self.sigma_contact ** 2, 1.0 / self.sigma_floor ** 2
            target = np.where(c, self.levels.contact, target)
            target = np.where(both, (wc * self.levels.contact + wf * self.levels.floor) / (wc + wf), target)
        return w, target

    def __call__(self, Y, free):
        """Quadratic model (H, g) on the unknowns x = Y[:, free] (row-major) about ``Y``: H is
        :meth:`frame_blocks`' as ``scipy.sparse``."""
        (blocks,), g = self.frame_blocks(Y, free)
        return blocks.to_sparse(g.size), g

    def frame_blocks(self, Y, free):
        """The quadratic model of :meth:`__call__` as ([FrameBlocks], g): one dense block per
        frame, sum_f w_tf J_tf' J_tf on the dims that move the feet's heights."""
        Y = np.asarray(Y, dtype=float)
        free = np.asarray(free, dtype=int)
        T, nF = Y.shape[0], free.size
        pos = np.full(Y.shape[1], -1)
        pos[free] = np.arange(nF)
        if np.any(pos[self.dims] < 0):
            raise ValueError("the floor term needs its dims among the unknowns (static dims)")
        p, J = foot_positions(self.encoder, Y, self.foot_idx, self.dims)
        h, Jh = p[..., 1], J[:, :, 1, :]                                   # (T, F), (T, F, K)
        w, target = self._weights_and_targets(h)
        positions = pos[self.dims]
        blocks = np.einsum("tfk,tf,tfl->tkl", Jh, w, Jh)
        at = np.arange(T)[:, None] * nF + positions[None, :]
        residual = np.einsum("tfk,tk->tf", Jh, Y[:, free].ravel()[at]) - (h - target)   # J x0 - (h - target)
        g = np.bincount(at.ravel(), weights=np.einsum("tfk,tf->tk", Jh, w * residual).ravel(), minlength=T * nF)
        return [FrameBlocks(np.arange(T), positions, blocks, nF)], g

    def cost(self, Y) -> float:
        """The terms' value at ``Y``: sum w (h - target)^2 / 2 over the active ones."""
        h = self.heights(Y)
        w, target = self._weights_and_targets(h)
        return float(0.5 * np.sum(w * (h - target) ** 2))
