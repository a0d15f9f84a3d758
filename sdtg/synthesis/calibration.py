"""Requests in physical units: a monotone map from theta to the synthesised motion's measured style.

The model's theta is linear in the pose means, but a style measure of the synthesised motion
(hand height through forward kinematics, speed through the root's integration) is not linear in
theta, so "theta = 0.5" need not give the measure halfway between the training takes'.  A
:class:`StyleCalibration` is fitted on motion *synthesised* along a theta grid only (never on
held-out captures): per style dimension, the isotonic regression
(:func:`scipy.optimize.isotonic_regression`) of the measured value on theta, in the direction of
the least-squares slope, interpolated linearly between the grid's thetas.  Its inverse turns a
request in the measure's unit into the theta that the synthesis, by that map, meets.

For P > 1 each dimension is calibrated on its own against its own measure, pooling the grid's
other dimensions (the map is the mean response; the cross-effect of one dimension on the
other's measure is not modelled).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class StyleCalibration:
    """A fitted monotone map theta -> measured style, per dimension.

    Attributes
    ----------
    thetas_ : list of ndarray
        Per dimension, the knots: distinct grid thetas, increasing.
    values_ : list of ndarray
        Per dimension, the monotone fit at each knot (measure units).
    increasing_ : ndarray of bool (P,)
        Whether the measure rises with theta on that dimension.
    """

    thetas_: list
    values_: list
    increasing_: np.ndarray

    @property
    def n_style(self) -> int:
        return len(self.thetas_)

    @classmethod
    def fit(cls, thetas, measured) -> "StyleCalibration":
        """Fit on synthesised motion: ``measured[g, p]`` is dimension ``p``'s measure of the motion at ``thetas[g]``.

        Parameters
        ----------
        thetas : array_like (G,) or (G, P)
        measured : array_like (G,) or (G, P)
            NaN entries (a measure the synthesis did not have) are left out.

        Raises
        ------
        ValueError
            Shapes disagree, or a dimension has fewer than two distinct thetas with a finite measure.
        """
        from scipy.optimize import isotonic_regression

        th = np.asarray(thetas, dtype=float)
        th = th[:, None] if th.ndim == 1 else th
        y = np.asarray(measured, dtype=float)
        y = y[:, None] if y.ndim == 1 else y
        if th.ndim != 2 or th.shape != y.shape:
            raise ValueError(f"thetas and measured must both be (G,) or (G, P) with one measure per theta; got "
                             f"{np.shape(thetas)} and {np.shape(measured)}")
        knots, values, rising = [], [], []
        for p in range(th.shape[1]):
            ok = np.isfinite(th[:, p]) & np.isfinite(y[:, p])
            x, v = th[ok, p], y[ok, p]
            grid, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
            if grid.size < 2:
                raise ValueError(f"dimension {p}: the calibration needs a finite measure at two or more distinct "
                                 f"thetas; got {grid.size}")
            means = np.bincount(inverse, weights=v) / counts
            slope = np.polyfit(x, v, 1)[0]
            up = bool(slope >= 0)
            fitted = isotonic_regression(means, weights=counts.astype(float), increasing=up).x
            knots.append(grid)
            values.append(np.asarray(fitted, dtype=float))
            rising.append(up)
        return cls(knots, values, np.array(rising))

    def _check(self, value, name: str) -> np.ndarray:
        a = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
        if a.shape != (self.n_style,) or not np.isfinite(a).all():
            raise ValueError(f"{name} must be {self.n_style} finite value(s); got {np.asarray(value).tolist()}")
        return a

    def measure_at(self, theta) -> np.ndarray:
        """The calibrated measure at ``theta`` (P,), held constant beyond the grid's ends."""
        theta = self._check(theta, "theta")
        return np.array([np.interp(t, k, v) for t, k, v in zip(theta, self.thetas_, self.values_)])

    def reach(self) -> np.ndarray:
        """(P, 2): the lowest and highest measure the calibrated synthesis reaches on each dimension."""
        return np.array([[v.min(), v.max()] for v in self.values_])

    def theta_for(self, target) -> tuple[np.ndarray, np.ndarray]:
        """The theta whose calibrated measure is ``target`` (P,), and whether it is within reach.

        A target between two knots' values is interpolated linearly; one on a flat stretch of the
        fit (several thetas, one value: the synthesis did not rise there) takes the stretch's middle
        theta, and one between a flat stretch and the next value is interpolated from the stretch's
        last knot (where the measure was seen to rise); one beyond the values the grid reached is
        answered with the theta of the nearest end and ``reachable`` False.

        Returns
        -------
        theta : ndarray (P,)
        reachable : ndarray of bool (P,)
        """
        target = self._check(target, "target")
        theta, reachable = np.empty(self.n_style), np.empty(self.n_style, dtype=bool)
        for p, (t, k, v) in enumerate(zip(target, self.thetas_, self.values_)):
            if not self.increasing_[p]:
                k, v = k[::-1], v[::-1]
            # flat stretches of the isotonic fit (where the synthesis' measure did not rise): a target on
            # one answers with its middle; one between two stretches crosses between the lower's last
            # knot and the upper's first, where the measure was seen to rise
            levels, start = np.unique(v, return_index=True)
            ends = np.append(start[1:], len(v)) - 1
            reachable[p] = bool(levels[0] <= t <= levels[-1])
            i = int(np.searchsorted(levels, t))
            if i < levels.size and levels[i] == t:
                theta[p] = 0.5 * (k[start[i]] + k[ends[i]])
            elif i == 0:
                theta[p] = k[0]
            elif i == levels.size:
                theta[p] = k[-1]
            else:
                a, b = k[ends[i - 1]], k[start[i]]
                theta[p] = a + (t - levels[i - 1]) / (levels[i] - levels[i - 1]) * (b - a)
        return theta, reachable
