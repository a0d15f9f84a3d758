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
other's measure is not modelled).  :class:`JointStyleCalibration` fits every measure on all of
theta at once (a plane or a quadric with the dimensions' products) and meets a request jointly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _grid_columns(thetas, measured) -> tuple[np.ndarray, np.ndarray]:
    """``thetas`` and ``measured`` as (G, P) float arrays (a (G,) pair as P = 1), checked to agree in shape."""
    th = np.asarray(thetas, dtype=float)
    th = th[:, None] if th.ndim == 1 else th
    y = np.asarray(measured, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    if th.ndim != 2 or th.shape != y.shape:
        raise ValueError(f"thetas and measured must both be (G,) or (G, P) with one measure per theta; got "
                         f"{np.shape(thetas)} and {np.shape(measured)}")
    return th, y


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

        th, y = _grid_columns(thetas, measured)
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
        answered, with ``reachable`` False, by the theta where the fit first reaches its nearest end
        level: the end stretch's knot next to where the measure rose, not its far end.  A synthesis that
        turns over (the hand rising to its peak at theta 1 and sinking again at 1.25 and 1.5) is pooled
        into one flat stretch from its peak on; the stretch's far end is where the synthesis has sunk
        furthest, its first knot the peak that comes closest to the request.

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
            elif i == 0:                  # below the lowest level: the bottom stretch's knot next to the rise
                theta[p] = k[ends[0]]
            elif i == levels.size:        # above the highest: where the fit first reaches it
                theta[p] = k[start[-1]]
            else:
                a, b = k[ends[i - 1]], k[start[i]]
                theta[p] = a + (t - levels[i - 1]) / (levels[i] - levels[i - 1]) * (b - a)
        return theta, reachable


def measure_turnover(thetas, measured) -> np.ndarray:
    """How far each measure falls back along its own dimension on the grid: the non-monotone part of the map.

    Per dimension ``p``, the grid's points are grouped into lines along ``p`` (the points sharing every
    other dimension's theta; one line for P = 1), repeated thetas averaged, each line ordered by
    ``theta_p`` in the direction of measure ``p``'s least-squares slope over the grid.  The turnover is
    the largest fall below the line's running maximum, ``max_i (max_{k <= i} y_k - y_i)``, over all the
    lines: 0 for a map that never turns back, and the height a request loses when the synthesis turns
    over (a raised hand that sinks again as theta rises further).  The isotonic fits of
    :class:`StyleCalibration` and :class:`GridStyleCalibration` flatten such a stretch: the reach above
    it is then capped by the peak, not by the grid's box.

    Parameters
    ----------
    thetas : array_like (G,) or (G, P)
    measured : array_like (G,) or (G, P)
        Rows with a NaN are left out.

    Returns
    -------
    ndarray (P,)
        In the measures' units, >= 0.

    Raises
    ------
    ValueError
        Shapes disagree.
    """
    th, y = _grid_columns(thetas, measured)
    ok = np.isfinite(th).all(axis=1) & np.isfinite(y).all(axis=1)
    th, y = th[ok], y[ok]
    P = th.shape[1]
    out = np.zeros(P)
    for p in range(P):
        if np.unique(th[:, p]).size < 2:
            continue
        rising = np.polyfit(th[:, p], y[:, p], 1)[0] >= 0
        others = np.delete(th, p, axis=1)
        line_of = np.unique(others, axis=0, return_inverse=True)[1].ravel() if P > 1 else np.zeros(len(th), int)
        for line in np.unique(line_of):
            x, v = th[line_of == line, p], y[line_of == line, p]
            knots, inverse = np.unique(x, return_inverse=True)
            means = np.bincount(inverse, weights=v) / np.bincount(inverse)
            means = means if rising else means[::-1]
            out[p] = max(out[p], float(np.max(np.maximum.accumulate(means) - means)))
    return out


#: Degrees of the joint calibration's polynomial: a plane, or a quadric with the dimensions' products.
JOINT_DEGREES = {"linear": 1, "quadratic": 2}


def _poly_features(theta: np.ndarray, degree: int) -> np.ndarray:
    """(G, F): 1, theta_p, and for degree 2 every theta_p theta_q (p <= q), of thetas (G, P)."""
    G, P = theta.shape
    cols = [np.ones(G), *theta.T]
    if degree == 2:
        cols += [theta[:, p] * theta[:, q] for p in range(P) for q in range(p, P)]
    return np.column_stack(cols)


def _poly_jacobian(theta: np.ndarray, coef: np.ndarray, degree: int) -> np.ndarray:
    """(P_out, P): d measure / d theta of the polynomial ``coef`` (F, P_out) at one theta (P,)."""
    P = theta.size
    dF = np.zeros((coef.shape[0], P))                 # d feature / d theta_r
    dF[1:P + 1] = np.eye(P)
    if degree == 2:
        k = P + 1
        for p in range(P):
            for q in range(p, P):
                dF[k, p] += theta[q]
                dF[k, q] += theta[p]
                k += 1
    return coef.T @ dF


@dataclass
class JointStyleCalibration:
    """A map theta (P,) -> measured style (P,) fitted jointly over the grid, for P >= 2.

    :class:`StyleCalibration` calibrates each dimension on its own, pooling the grid's other
    dimensions: where one dimension moves another's measure (the cross-effect) or the two interact
    (hand height that depends on theta_hand differently at each speed), the pooled map is off
    everywhere but at the grid's average.  Here every measure is one least-squares polynomial in
    all of theta (``degree`` 1: a plane; 2: a quadric with the products theta_p theta_q), fitted on
    the synthesised grid only; a request is met by the theta in the grid's box whose fitted
    measures are the request (bounded least squares, :func:`scipy.optimize.least_squares`).

    Attributes
    ----------
    coef_ : ndarray (F, P)
        Column p: measure p's coefficients on :func:`_poly_features`.
    degree_ : int
    lower_, upper_ : ndarray (P,)
        The grid's box: requests are met inside it, never by extrapolation.
    span_ : ndarray (P,)
        The fitted measures' range over the grid (the scale a miss is judged on).
    grid_ : ndarray (G, P)
        The grid's thetas (starting points of the inversion).
    monotone_ : ndarray of bool (P,)
        Measure p's slope along its own dimension keeps one sign over the whole box (for a
        quadric the slope is linear in theta: checked at the box's corners).
    """

    coef_: np.ndarray
    degree_: int
    lower_: np.ndarray
    upper_: np.ndarray
    span_: np.ndarray
    grid_: np.ndarray
    monotone_: np.ndarray

    @property
    def n_style(self) -> int:
        return self.coef_.shape[1]

    @classmethod
    def fit(cls, thetas, measured, kind: str = "quadratic") -> "JointStyleCalibration":
        """Fit on synthesised motion: ``measured[g, p]`` is measure ``p`` of the motion at ``thetas[g]``.

        Parameters
        ----------
        thetas : array_like (G, P)
        measured : array_like (G, P)
            Rows with a NaN are left out.
        kind : {"linear", "quadratic"}
            The polynomial (:data:`JOINT_DEGREES`).

        Raises
        ------
        ValueError
            Shapes disagree, ``kind`` is unknown, or the finite rows cannot determine the polynomial
            (fewer distinct thetas than coefficients, or a grid that does not span the dimensions).
        """
        if kind not in JOINT_DEGREES:
            raise ValueError(f"kind must be one of {sorted(JOINT_DEGREES)}; got {kind!r}")
        degree = JOINT_DEGREES[kind]
        th = np.asarray(thetas, dtype=float)
        y = np.asarray(measured, dtype=float)
        if th.ndim != 2 or y.shape != th.shape:
            raise ValueError(f"thetas and measured must both be (G, P) with one measure per dimension; got "
                             f"{np.shape(thetas)} and {np.shape(measured)}")
        ok = np.isfinite(th).all(axis=1) & np.isfinite(y).all(axis=1)
        th, y = th[ok], y[ok]
        X = _poly_features(th, degree)
        if len(np.unique(th, axis=0)) < X.shape[1] or np.linalg.matrix_rank(X) < X.shape[1]:
            raise ValueError(f"a {kind} joint calibration of {th.shape[1]} dimensions has {X.shape[1]} coefficients "
                             f"per measure; the grid's {len(th)} finite rows do not determine them (use a grid "
                             f"with more distinct thetas, spanning every dimension, or kind='linear')")
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        lower, upper = th.min(axis=0), th.max(axis=0)
        fitted = X @ coef
        corners = np.array(np.meshgrid(*zip(lower, upper), indexing="ij")).reshape(th.shape[1], -1).T
        slopes = np.array([np.diag(_poly_jacobian(c, coef, degree)) for c in corners])    # (2^P, P)
        monotone = (slopes > 0).all(axis=0) | (slopes < 0).all(axis=0)
        return cls(coef, degree, lower, upper, np.ptp(fitted, axis=0), th, monotone)

    def measure_at(self, theta) -> np.ndarray:
        """The fitted measures (P,) at ``theta`` (P,)."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float)).ravel()
        if theta.shape != (self.n_style,) or not np.isfinite(theta).all():
            raise ValueError(f"theta must be {self.n_style} finite values; got {np.asarray(theta).tolist()}")
        return (_poly_features(theta[None, :], self.degree_) @ self.coef_)[0]

    def theta_for(self, target, tol: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
        """The theta in the grid's box whose fitted measures are ``target`` (P,), and whether each is met.

        Bounded least squares on the misses scaled by :attr:`span_`, started at the grid point whose
        fitted measures are nearest the target (a quadric may meet a target twice; the start picks
        the branch the grid saw).  A dimension is *reachable* when its fitted miss at the answer is
        under ``tol`` of its span; otherwise the answer is the box's nearest point.

        Returns
        -------
        theta : ndarray (P,)
        reachable : ndarray of bool (P,)
        """
        from scipy.optimize import least_squares

        target = np.atleast_1d(np.asarray(target, dtype=float)).ravel()
        if target.shape != (self.n_style,) or not np.isfinite(target).all():
            raise ValueError(f"target must be {self.n_style} finite values; got {np.asarray(target).tolist()}")
        scale = np.where(self.span_ > 0, self.span_, 1.0)
        fitted = _poly_features(self.grid_, self.degree_) @ self.coef_
        start = self.grid_[np.argmin((((fitted - target) / scale) ** 2).sum(axis=1))]
        found = least_squares(lambda t: (self.measure_at(t) - target) / scale, start,
                              jac=lambda t: _poly_jacobian(t, self.coef_, self.degree_) / scale[:, None],
                              bounds=(self.lower_, self.upper_), xtol=1e-12, ftol=1e-12, gtol=1e-12)
        theta = np.clip(found.x, self.lower_, self.upper_)
        miss = np.abs(self.measure_at(theta) - target) / scale
        return theta, miss < tol


@dataclass
class GridStyleCalibration:
    """A monotone map theta (P,) -> measured style (P,) over a tensor grid, fitted jointly, for P >= 2.

    Each measure's values on the grid's tensor product of thetas (one mean per grid point), made
    monotone along the measure's own dimension on every grid line (isotonic regression, in the
    direction of the least-squares slope), interpolated multilinearly between the grid points
    (:class:`scipy.interpolate.RegularGridInterpolator`).  Unlike :class:`StyleCalibration` it does
    not pool the other dimensions: hand height at theta_hand is read at the requested speed, so a
    cross-effect or an interaction of the dimensions is in the map; unlike a polynomial
    (:class:`JointStyleCalibration`) it assumes no shape along a dimension.  A request is met by the
    theta in the grid's box whose interpolated measures are the request (bounded least squares).

    Attributes
    ----------
    axes_ : list of ndarray
        Per dimension, the grid's distinct thetas, increasing.
    values_ : ndarray (n_0, ..., n_{P-1}, P)
        The monotone values of every measure at every grid point.
    increasing_ : ndarray of bool (P,)
    span_ : ndarray (P,)
        Each measure's range over the grid.
    """

    axes_: list
    values_: np.ndarray
    increasing_: np.ndarray
    span_: np.ndarray

    @property
    def n_style(self) -> int:
        return len(self.axes_)

    @classmethod
    def fit(cls, thetas, measured) -> "GridStyleCalibration":
        """Fit on synthesised motion over a tensor grid (every combination of each dimension's values).

        Raises
        ------
        ValueError
            Shapes disagree, a dimension has fewer than two values, or a combination of the grid's
            values has no finite measure (not a tensor grid).
        """
        from scipy.optimize import isotonic_regression

        th = np.asarray(thetas, dtype=float)
        y = np.asarray(measured, dtype=float)
        if th.ndim != 2 or y.shape != th.shape:
            raise ValueError(f"thetas and measured must both be (G, P) with one measure per dimension; got "
                             f"{np.shape(thetas)} and {np.shape(measured)}")
        ok = np.isfinite(th).all(axis=1) & np.isfinite(y).all(axis=1)
        th, y = th[ok], y[ok]
        P = th.shape[1]
        axes, index = [], []
        for p in range(P):
            values, inverse = np.unique(th[:, p], return_inverse=True)
            if values.size < 2:
                raise ValueError(f"dimension {p}: a grid calibration needs two or more values; got {values.tolist()}")
            axes.append(values)
            index.append(inverse)
        shape = tuple(a.size for a in axes)
        flat = np.ravel_multi_index(tuple(index), shape)
        counts = np.bincount(flat, minlength=int(np.prod(shape)))
        if (counts == 0).any():
            raise ValueError(f"a grid calibration needs a finite measure at every combination of the grid's values "
                             f"({' x '.join(map(str, shape))}); {int((counts == 0).sum())} are missing")
        values = np.stack([np.bincount(flat, weights=y[:, p], minlength=counts.size) / counts
                           for p in range(P)], axis=-1).reshape(*shape, P)
        rising = np.empty(P, dtype=bool)
        for p in range(P):
            rising[p] = bool(np.polyfit(th[:, p], y[:, p], 1)[0] >= 0)
            lines = np.moveaxis(values[..., p], p, -1)                     # (..., n_p): the lines along p
            fitted = np.array([isotonic_regression(line, increasing=bool(rising[p])).x
                               for line in lines.reshape(-1, shape[p])]).reshape(lines.shape)
            values[..., p] = np.moveaxis(fitted, -1, p)
        span = values.reshape(-1, P).max(axis=0) - values.reshape(-1, P).min(axis=0)
        return cls(axes, values, rising, span)

    def measure_at(self, theta) -> np.ndarray:
        """The interpolated measures (P,) at ``theta`` (P,), inside the grid's box."""
        from scipy.interpolate import RegularGridInterpolator

        theta = np.atleast_1d(np.asarray(theta, dtype=float)).ravel()
        if theta.shape != (self.n_style,) or not np.isfinite(theta).all():
            raise ValueError(f"theta must be {self.n_style} finite values; got {np.asarray(theta).tolist()}")
        inside = np.clip(theta, [a[0] for a in self.axes_], [a[-1] for a in self.axes_])
        return RegularGridInterpolator(tuple(self.axes_), self.values_)(inside[None, :])[0]

    def theta_for(self, target, tol: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
        """The theta in the grid's box whose interpolated measures are ``target`` (P,), and whether each is met.

        Bounded least squares on the misses scaled by :attr:`span_`, started at the grid point whose
        values are nearest the target; a dimension is reachable when its miss is under ``tol`` of its span.
        """
        from scipy.optimize import least_squares

        target = np.atleast_1d(np.asarray(target, dtype=float)).ravel()
        if target.shape != (self.n_style,) or not np.isfinite(target).all():
            raise ValueError(f"target must be {self.n_style} finite values; got {np.asarray(target).tolist()}")
        scale = np.where(self.span_ > 0, self.span_, 1.0)
        points = np.array(np.meshgrid(*self.axes_, indexing="ij")).reshape(self.n_style, -1).T
        flat = self.values_.reshape(-1, self.n_style)
        start = points[np.argmin((((flat - target) / scale) ** 2).sum(axis=1))]
        lower, upper = np.array([a[0] for a in self.axes_]), np.array([a[-1] for a in self.axes_])
        # a kink of the interpolation sits on every grid line: start just inside the box
        start = np.clip(start, lower + 1e-9 * (upper - lower), upper - 1e-9 * (upper - lower))
        found = least_squares(lambda t: (self.measure_at(t) - target) / scale, start, bounds=(lower, upper),
                              diff_step=1e-6, xtol=1e-12, ftol=1e-12, gtol=1e-12)
        theta = np.clip(found.x, lower, upper)
        miss = np.abs(self.measure_at(theta) - target) / scale
        return theta, miss < tol


#: Joint calibrations by name (``synthesis.joint_calibration``): a tensor grid, a plane or a quadric.
JOINT_KINDS = ("grid", "linear", "quadratic")


def fit_joint_calibration(thetas, measured, kind: str):
    """A joint calibration of ``kind`` (:data:`JOINT_KINDS`) fitted on the synthesised grid."""
    if kind == "grid":
        return GridStyleCalibration.fit(thetas, measured)
    if kind in JOINT_DEGREES:
        return JointStyleCalibration.fit(thetas, measured, kind)
    raise ValueError(f"kind must be one of {JOINT_KINDS}; got {kind!r}")
