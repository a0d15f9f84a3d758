"""Where does a take sit on the style axes?  Style estimates of held-out takes, with their reliability.

For each held-out take the model's maximum-likelihood style theta_hat
(:func:`sdtg.model.style_estimation.estimate_style`) is recorded per dimension beside

- its *profile flatness*: the range of the log-likelihood along that axis through theta_hat,
  over the whole search box (:func:`sdtg.model.style_estimation.style_profile`), in nats per
  frame and in nats;
- its *zero-slope share*: how much of the take the components without a style slope explain
  (:func:`sdtg.model.style_estimation.zero_slope_share`).

A dimension is **placeable** when the profile's range reaches ``min_profile_nats`` (default
:data:`MIN_PROFILE_NATS`, the likelihood-ratio half-width of a 95 % interval for one
parameter, chi2(1, .95) / 2 = 1.92 nats): the take's own likelihood excludes part of the box.
Below it the estimate is whatever the search stopped at -- typically the bound, when a state
whose slope is zero absorbs the take -- and is reported as "not placeable", never as a number
that looks like a placement.

Across takes, :func:`placement_spearman` is Spearman's rank correlation of theta_hat with the
takes' measured style values, per dimension, over the placeable takes.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from sdtg.metrics.interpolation import spearman

#: Smallest profile range (nats) at which a take's likelihood places it on an axis: chi2(1, .95) / 2.
MIN_PROFILE_NATS = 1.920729410347062
#: Fewest placeable takes with distinct values on a dimension for a rank correlation.
MIN_RANKED_TAKES = 3


@dataclass
class StylePlacement:
    """One take's place on the style axes.

    Attributes
    ----------
    name : str
    theta_hat : ndarray (P,)
        The maximum-likelihood style (theta units), within the search box.
    log_likelihood : float
        log P(X | theta_hat).
    profile_range_nats : ndarray (P,)
        Range (max - min) of the log-likelihood along each axis through theta_hat over the box.
    profile_range_per_frame : ndarray (P,)
        The same divided by the take's frames.
    zero_slope_share : ndarray (P,)
        Share of the take's frames explained by components without a slope on that dimension.
    at_bound : ndarray of bool (P,)
        theta_hat lies on the search box's edge.
    placeable : ndarray of bool (P,)
        ``profile_range_nats >= min_profile_nats``.
    warnings : list of str
        What :func:`~sdtg.model.style_estimation.estimate_style` warned about this take.
    spread_distance : ndarray (P,), optional
        Between-take estimates: how far the take's component means stray from the model's line in the
        dimensions each measure depends on, in units of the training takes' spread (about 1 for a take
        like them; :func:`sdtg.model.between_takes.spread_distance`); None for the likelihood's.
    """

    name: str
    theta_hat: np.ndarray
    log_likelihood: float
    profile_range_nats: np.ndarray
    profile_range_per_frame: np.ndarray
    zero_slope_share: np.ndarray
    at_bound: np.ndarray
    placeable: np.ndarray
    warnings: list
    spread_distance: np.ndarray | None = None

    def reason(self, p: int, dimension: str = "") -> str:
        """Empty when dimension ``p`` is placeable; else why not, in words."""
        if self.placeable[p]:
            return ""
        where = f" on {dimension}" if dimension else ""
        share = self.zero_slope_share[p]
        why = (f"; {100 * share:.0f}% of its frames fall to components with zero style slope"
               if np.isfinite(share) and share > 0 else "")
        return (f"not placeable{where}: its log-likelihood varies by {self.profile_range_nats[p]:.3g} nats over "
                f"the whole search box (< {MIN_PROFILE_NATS:.2f}){why}")


def place_style(model, X, name: str = "sequence", bound: float = 1.0, n_points: int = 21,
                min_profile_nats: float = MIN_PROFILE_NATS, spread=None) -> StylePlacement:
    """Estimate one sequence's style and judge whether its likelihood determines it.

    With ``spread`` (a :class:`~sdtg.model.between_takes.TakeSpread` of the training takes) the style is
    the between-take estimate (:func:`~sdtg.model.between_takes.estimate_style_between_takes`: the take's
    component means against the training takes' spread about the line, so a take's own pose offset counts
    once, not once per frame) and the profile is that estimate's log-likelihood, a quadratic in theta;
    without it, the maximum of the HMM likelihood and its profile.

    Parameters
    ----------
    model : StyleHMM
        Fitted, P >= 1.
    X : ndarray (T, D)
        The take, encoded as the model was trained.
    name : str
        For the record.
    bound : float
        The search box: the training range widened by ``bound`` spans each side.
    n_points : int
        Values per axis of the likelihood profile.
    min_profile_nats : float
        A dimension is placeable when the profile's range reaches this many nats.
    spread : TakeSpread, optional
        Learnt on the model's training takes: estimate between takes (above).

    Returns
    -------
    StylePlacement
    """
    from sdtg.model.style_estimation import StyleEstimationWarning, style_box, style_profile, zero_slope_share

    if spread is not None:
        return _place_between_takes(model, X, name, bound, min_profile_nats, spread)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", StyleEstimationWarning)
        theta_hat, ll = model.estimate_style(X, bound=bound)
    theta_hat = np.atleast_1d(np.asarray(theta_hat, dtype=float))
    _, profile = style_profile(model, X, theta_hat, n_points=n_points, bound=bound)
    finite = np.where(np.isfinite(profile), profile, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)       # an all -inf axis: range NaN, not placeable
        ranges = np.nanmax(finite, axis=1) - np.nanmin(finite, axis=1)
    lo, hi = style_box(model, bound)
    span = hi - lo
    at_bound = (np.abs(theta_hat - lo) <= 1e-9 * span) | (np.abs(theta_hat - hi) <= 1e-9 * span)
    ranges = np.where(np.isfinite(ranges), ranges, 0.0)
    return StylePlacement(name, theta_hat, float(ll), ranges, ranges / len(X), zero_slope_share(model, X, theta_hat),
                          at_bound, ranges >= min_profile_nats, [str(w.message) for w in caught])


def _place_between_takes(model, X, name, bound, min_profile_nats, spread) -> StylePlacement:
    """:func:`place_style` with a between-take spread: the estimate, its quadratic profile's range."""
    from sdtg.model.between_takes import estimate_style_between_takes, spread_distance
    from sdtg.model.style_estimation import StyleEstimationWarning, _posteriors, style_box, zero_slope_share

    X = model._check_sequence(X)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", StyleEstimationWarning)
        est = estimate_style_between_takes(model, X, spread, bound=bound)
    theta_hat = est.theta
    lo, hi = style_box(model, bound)
    span = hi - lo
    at_bound = (np.abs(theta_hat - lo) <= 1e-9 * span) | (np.abs(theta_hat - hi) <= 1e-9 * span)
    ranges = np.where(np.isfinite(est.profile_range_nats), est.profile_range_nats, 0.0)
    ll = _posteriors(model, X, theta_hat)[0]
    distance = spread_distance(model, X, spread, theta_hat)
    return StylePlacement(name, theta_hat, float(ll), ranges, ranges / len(X), zero_slope_share(model, X, theta_hat),
                          at_bound, ranges >= min_profile_nats, [str(w.message) for w in caught],
                          distance if distance.size == theta_hat.size else None)


def place_styles(model, sequences, names=None, **options) -> list[StylePlacement]:
    """:func:`place_style` for every sequence (``names`` default ``sequence <h>``)."""
    sequences = list(sequences)
    names = [f"sequence {h}" for h in range(len(sequences))] if names is None else list(names)
    if len(names) != len(sequences):
        raise ValueError(f"names must name every sequence; got {len(names)} names for {len(sequences)} sequences")
    return [place_style(model, x, name, **options) for x, name in zip(sequences, names)]


def placement_spearman(placements, measured) -> np.ndarray:
    """Spearman's rank correlation of theta_hat with the measured style, per dimension.

    Only the placeable takes of a dimension count; with fewer than :data:`MIN_RANKED_TAKES` of
    them, or when theta_hat or the measured values are constant over them, the correlation is NaN.

    Parameters
    ----------
    placements : sequence of StylePlacement (H,)
    measured : array_like (H,) or (H, P)
        Each take's measured value of each dimension's measure (any increasing function of theta
        gives the same ranks).

    Returns
    -------
    ndarray (P,)
    """
    placements = list(placements)
    if not placements:
        return np.array([])
    P = placements[0].theta_hat.size
    y = np.asarray(measured, dtype=float)
    y = y.reshape(len(placements), -1) if y.size == len(placements) * P else y
    if y.shape != (len(placements), P):
        raise ValueError(f"measured must have one value per take and dimension ({len(placements)}, {P}); "
                         f"got shape {np.shape(measured)}")
    theta = np.stack([pl.theta_hat for pl in placements])
    ok = np.stack([pl.placeable for pl in placements]) & np.isfinite(y)
    rho = np.full(P, np.nan)
    for p in range(P):
        t, m = theta[ok[:, p], p], y[ok[:, p], p]
        if t.size >= MIN_RANKED_TAKES and np.ptp(t) > 0 and np.ptp(m) > 0:
            rho[p] = spearman(t, m)
    return rho


def placement_rows(placements, measured, thetas, dimensions, to_units=None, kinds=None) -> list[dict]:
    """One row per take and dimension, for a CSV/JSON artifact.

    Parameters
    ----------
    placements : sequence of StylePlacement (H,)
    measured : array_like (H, P)
        Each take's measured value per dimension (measure units).
    thetas : array_like (H, P)
        Each take's own theta (from its measured value).
    dimensions : sequence of str (P,)
        The dimensions' names (the measures).
    to_units : sequence of callable (P,), optional
        theta -> measure units per dimension (the data's scale), for ``theta_hat_measured``.
    kinds : sequence of str or None (H,), optional
        Each take's held-out kind.

    Returns
    -------
    list of dict
        ``take``, ``kind``, ``dimension``, ``theta``, ``theta_hat`` (None when not placeable),
        ``theta_hat_search`` (where the search stopped, always), ``theta_hat_measured``,
        ``measured``, ``profile_range_nats``, ``profile_range_per_frame``, ``zero_slope_share``,
        ``at_bound``, ``placeable``, ``status`` ("placed", or the reason it is not), ``spread_distance``
        (between-take estimates; else None).
    """
    placements = list(placements)
    y = np.asarray(measured, dtype=float).reshape(len(placements), -1)
    th = np.asarray(thetas, dtype=float).reshape(len(placements), -1)
    kinds = [None] * len(placements) if kinds is None else list(kinds)
    rows = []
    for h, pl in enumerate(placements):
        for p, dim in enumerate(dimensions):
            placed = bool(pl.placeable[p])
            value = float(pl.theta_hat[p])
            in_units = float(to_units[p](value)) if to_units is not None and placed else None
            rows.append({"take": pl.name, "kind": kinds[h], "dimension": dim, "theta": float(th[h, p]),
                         "theta_hat": value if placed else None, "theta_hat_search": value,
                         "theta_hat_measured": in_units, "measured": float(y[h, p]),
                         "profile_range_nats": float(pl.profile_range_nats[p]),
                         "profile_range_per_frame": float(pl.profile_range_per_frame[p]),
                         "zero_slope_share": float(pl.zero_slope_share[p]), "at_bound": bool(pl.at_bound[p]),
                         "placeable": placed, "status": "placed" if placed else pl.reason(p, dim),
                         "spread_distance": (float(pl.spread_distance[p]) if pl.spread_distance is not None
                                             else None)})
    return rows
