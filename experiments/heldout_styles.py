"""Where the fitted model places each held-out take on the style axes: metrics and the run's artifact.

Wiring only: :func:`sdtg.metrics.style_placement.place_styles` on the held-out takes, their
measured values from :class:`experiments.data.Dataset`, and

- metrics ``heldout_style_spearman/<measure>`` (Spearman of theta_hat with the measured value,
  over the placeable takes, per style dimension), ``heldout_style_spearman`` (the lowest over the
  dimensions: every dimension must rank the takes; for P = 1 the one value) and
  ``heldout_style_not_placeable`` (takes not placeable on some dimension);
- the same Spearman over the takes of each held-out kind (:data:`experiments.data.HELDOUT_KINDS`):
  ``heldout_style_spearman/<kind>`` (lowest over the dimensions) and
  ``heldout_style_spearman/<measure>/<kind>``, where a kind has enough takes to rank;
- the artifact ``style_estimates.json`` (the per-take rows, the correlations, the rule) and the
  same rows as ``style_estimates.csv``.

The takes are placed once (:func:`place_heldout`): the same estimates give the held-out style
estimate error of :mod:`experiments.pipeline` and these placements.  A take that is not placeable
is logged with its reason and recorded with ``theta_hat`` empty.
"""
from __future__ import annotations

import csv
import json
import logging
import math
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

#: The run artifacts this module writes.
ESTIMATES_JSON = "style_estimates.json"
ESTIMATES_CSV = "style_estimates.csv"
#: Per-dimension metrics: ``heldout_style_spearman/<measure>`` (and ``.../<measure>/<kind>``), and the
#: reference the style label alone reaches (:func:`label_spearman`).
PER_DIMENSION_PREFIXES = ("heldout_style_spearman/", "heldout_style_spearman_by_label/")
#: :func:`label_spearman`'s lowest over the dimensions.
LABEL_METRIC = "heldout_style_spearman_by_label"
#: The Spearman over each held-out kind's takes (lowest over the dimensions), as
#: :data:`experiments.data.HELDOUT_KINDS` names them.
KIND_METRICS = ("heldout_style_spearman/within_style", "heldout_style_spearman/other_style")


def spearman_parts(name: str, prefix: str = "heldout_style_spearman") -> tuple[str, str] | None:
    """``(dimension, kind)`` of a Spearman metric's name, each "" when absent, or None for another metric.

    ``heldout_style_spearman`` -> ("", ""); ``.../speed`` -> ("speed", ""); ``.../within_style`` ->
    ("", "within_style"); ``.../speed/within_style`` -> ("speed", "within_style").  ``prefix`` lets a caller
    pass names as its table spells them (e.g. ``metrics.heldout_style_spearman``).
    """
    from experiments.data import HELDOUT_KINDS

    if name == prefix:
        return "", ""
    if not name.startswith(prefix + "/"):
        return None
    parts = name[len(prefix) + 1:].split("/")
    kind = parts.pop() if parts[-1] in HELDOUT_KINDS else ""
    if len(parts) > 1 or (parts and not parts[0]):
        return None
    return (parts[0] if parts else ""), kind


def _to_units(data, p: int):
    """theta -> measure units of dimension ``p`` when theta is the measure rescaled (``data.scale``)."""
    scale = getattr(data, "scale", None)
    if scale is None:
        return None
    lo, hi = np.atleast_1d(scale[0]).astype(float), np.atleast_1d(scale[1]).astype(float)
    a, b = float(lo[min(p, lo.size - 1)]), float(hi[min(p, hi.size - 1)])
    return lambda theta: a + theta * (b - a)


def _no_nan(value):
    """``value`` with every NaN float replaced by None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _no_nan(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_no_nan(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def measured_matrix(takes, n_styles: int) -> np.ndarray:
    """(H, P) measured values of the takes: ``Take.measured`` per dimension (one value for P = 1)."""
    from experiments.calibrated_requests import take_measures

    rows = [take_measures(t) for t in takes]
    return np.array([r if r.size == n_styles else np.full(n_styles, np.nan) for r in rows]).reshape(len(rows),
                                                                                                   n_styles)


#: ``metrics.style_estimator``: the HMM likelihood's maximum, or the between-take estimate.
STYLE_ESTIMATORS = ("likelihood", "between_takes")


#: ``metrics.between_takes_directions``: every dimension of a component's mean, or only the directions the
#: style measures depend on (their gradients through the encoder, sdtg.model.between_takes.measure_directions).
DIRECTIONS = ("all", "measures")
#: Finite-difference step of the measures' gradients, in training standard deviations of each dimension.
GRADIENT_STEP = 1e-3
#: ``metrics.between_takes_reading`` (with ``between_takes_directions: measures``): the measures read along their
#: gradients at each component's pose (linear), or to second order about the model's pose at theta (quadratic,
#: sdtg.model.between_takes.TakeSpread.reading_curved).
READINGS = ("linear", "quadratic")


def take_spread(model, X, thetas, mcfg, encoder=None, measures=None) -> object | None:
    """The training takes' :class:`~sdtg.model.between_takes.TakeSpread` when ``metrics.style_estimator`` is
    ``between_takes`` (shrinkage ``metrics.between_takes_shrinkage``, deviations
    ``metrics.between_takes_residuals``), else None.  With ``metrics.between_takes_directions: measures``
    the estimate reads only the gradients of the style measures ``measures`` (one per dimension) through
    ``encoder`` at each component's pose (:meth:`~sdtg.model.between_takes.TakeSpread.reading`), and with
    ``metrics.between_takes_reading: quadratic`` to second order about the model's pose at theta
    (:meth:`~sdtg.model.between_takes.TakeSpread.reading_curved`).

    Too few training takes for a spread (fewer than P + 2) fall back to the likelihood, with a warning
    that names the key: the walker's two-take runs keep their estimates.
    """
    from experiments.errors import ConfigError
    from sdtg.model.between_takes import DEFAULT_SHRINKAGE, TakeSpread

    estimator = mcfg.get("style_estimator", "likelihood")
    if estimator not in STYLE_ESTIMATORS:
        raise ConfigError("metrics.style_estimator", estimator, f"one of {', '.join(STYLE_ESTIMATORS)}")
    if estimator == "likelihood":
        return None
    P = np.asarray(thetas).reshape(len(X), -1).shape[1]
    if len(X) < P + 2:
        log.warning("metrics.style_estimator=between_takes needs at least %d training takes (P + 2); this run has "
                    "%d: the held-out takes are placed by the HMM likelihood", P + 2, len(X))
        return None
    shrinkage = mcfg.get("between_takes_shrinkage", DEFAULT_SHRINKAGE)
    spread = TakeSpread.learn(model, X, thetas, shrinkage=float(shrinkage),
                              residuals=mcfg.get("between_takes_residuals", "in_sample"))
    directions = mcfg.get("between_takes_directions", "all")
    if directions not in DIRECTIONS:
        raise ConfigError("metrics.between_takes_directions", directions, f"one of {', '.join(DIRECTIONS)}")
    if directions == "all":
        if mcfg.get("between_takes_reading", "linear") != "linear":
            raise ConfigError("metrics.between_takes_reading", mcfg.get("between_takes_reading"),
                              "linear unless metrics.between_takes_directions=measures (a second-order reading is "
                              "of the style measures)")
        return spread
    if encoder is None or not measures:
        raise ConfigError("metrics.between_takes_directions", directions,
                          "all for a run whose style dimensions have no measure (the walker's knobs)")
    reading = mcfg.get("between_takes_reading", "linear")
    if reading not in READINGS:
        raise ConfigError("metrics.between_takes_reading", reading, f"one of {', '.join(READINGS)}")
    from sdtg.model.between_takes import held_pose_measures, measure_curvatures, measure_directions

    steps = GRADIENT_STEP * np.maximum(np.concatenate(X).std(axis=0), 1e-9)
    pose_measures = held_pose_measures(encoder, measures)
    if reading == "quadratic":
        return spread.reading_curved(measure_curvatures(model, pose_measures, steps))
    return spread.reading(measure_directions(model, pose_measures, steps))


def place_heldout(model, X_held, data, spread=None) -> list:
    """Every held-out take's :class:`~sdtg.metrics.style_placement.StylePlacement`, its estimation warnings
    logged with the take's name (empty without held-out takes).

    Parameters
    ----------
    model : StyleHMM
        Fitted.
    X_held : list of ndarray
        The held-out takes encoded as the model was trained.
    data : experiments.data.Dataset
    spread : TakeSpread, optional
        :func:`take_spread`: place by the between-take estimate.
    """
    from sdtg.metrics.style_placement import place_styles

    if not data.heldout:
        return []
    placements = place_styles(model, X_held, [t.name for t in data.heldout], spread=spread)
    for pl in placements:
        for message in pl.warnings:
            log.warning("estimate_style on %s: %s", pl.name, message)
    return placements


def spearman_by_kind(placements, measured, kinds, dims) -> dict:
    """``{kind: ndarray (P,)}``: :func:`~sdtg.metrics.style_placement.placement_spearman` over each held-out
    kind's takes (:data:`experiments.data.HELDOUT_KINDS`), for the kinds present."""
    from experiments.data import HELDOUT_KINDS
    from sdtg.metrics.style_placement import placement_spearman

    out = {}
    kinds = np.asarray(kinds, dtype=object)
    for kind in HELDOUT_KINDS:
        idx = np.flatnonzero(kinds == kind)
        if idx.size:
            out[kind] = placement_spearman([placements[i] for i in idx], np.asarray(measured)[idx])
    return out


def label_spearman(data, n_styles: int) -> np.ndarray:
    """What the style label alone ranks: Spearman (per dimension) of the held-out takes' measured values with
    the mean measured value of their style's training takes, over the held-out takes whose label trains.

    No estimator sees this: it says how far a style's takes agree with one another on the measure.  When two
    takes of one style differ as much as two styles do (hand height on the shared walks), no placement by
    style can rank the held-out takes much better than this.  NaN per dimension with fewer than three such takes.
    """
    from sdtg.metrics.interpolation import spearman
    from sdtg.metrics.style_placement import MIN_RANKED_TAKES

    by_label = {}
    for t in data.train:
        if t.label is not None:
            by_label.setdefault(t.label, []).append(measured_matrix([t], n_styles)[0])
    held = [t for t in data.heldout if t.label in by_label]
    rho = np.full(n_styles, np.nan)
    if len(held) < MIN_RANKED_TAKES:
        return rho
    y = measured_matrix(held, n_styles)
    ref = np.stack([np.mean(by_label[t.label], axis=0) for t in held])
    for p in range(n_styles):
        ok = np.isfinite(y[:, p]) & np.isfinite(ref[:, p])
        if ok.sum() >= MIN_RANKED_TAKES and np.ptp(y[ok, p]) > 0 and np.ptp(ref[ok, p]) > 0:
            rho[p] = spearman(ref[ok, p], y[ok, p])
    return rho


def record_placements(placements, data, art: Path, measure: str, into: dict) -> list[dict]:
    """Put the metrics of the held-out takes' placements into ``into`` and write the artifacts.

    Parameters
    ----------
    placements : list of StylePlacement
        :func:`place_heldout` of the run's model on ``data.heldout``.
    data : experiments.data.Dataset
    art : Path
        The run's artifact folder.
    measure : str
        ``metrics.style_measure``: names the dimension of one walker knob
        (:func:`experiments.calibrated_requests.style_dimensions`).
    into : dict
        The run's metrics.

    Returns
    -------
    list of dict
        The rows of :func:`sdtg.metrics.style_placement.placement_rows` (empty without held-out takes).
    """
    from sdtg.metrics.style_placement import MIN_PROFILE_NATS, placement_rows, placement_spearman

    if not data.heldout:
        return []
    from experiments.calibrated_requests import style_dimensions

    dims = style_dimensions(data, measure) or list(data.style_keys)
    if len(placements) != len(data.heldout):
        raise ValueError(f"placements must hold one placement per held-out take ({len(data.heldout)}); "
                         f"got {len(placements)}")
    measured = measured_matrix(data.heldout, len(dims))
    thetas = np.stack([np.atleast_1d(t.theta).astype(float) for t in data.heldout])
    converters = [_to_units(data, p) for p in range(len(dims))]
    kinds = [getattr(t, "heldout_kind", None) for t in data.heldout]
    rows = placement_rows(placements, measured, thetas, dims,
                          to_units=converters if all(c is not None for c in converters) else None,
                          kinds=kinds)
    for row in rows:
        if not row["placeable"]:
            log.warning("estimate_style on %s: %s", row["take"], row["status"])
    rho = placement_spearman(placements, measured)
    for dim, r in zip(dims, rho):
        if np.isfinite(r):
            into[f"heldout_style_spearman/{dim}"] = float(r)
    if rho.size and np.isfinite(rho).all():
        into["heldout_style_spearman"] = float(rho.min())
    into["heldout_style_not_placeable"] = int(sum(not pl.placeable.all() for pl in placements))
    by_label = label_spearman(data, len(dims))
    for dim, r in zip(dims, by_label):
        if np.isfinite(r):
            into[f"{LABEL_METRIC}/{dim}"] = float(r)
    if by_label.size and np.isfinite(by_label).all():
        into[LABEL_METRIC] = float(by_label.min())
    by_kind = spearman_by_kind(placements, measured, kinds, dims)
    for kind, rho_k in by_kind.items():
        for dim, r in zip(dims, rho_k):
            if np.isfinite(r):
                into[f"heldout_style_spearman/{dim}/{kind}"] = float(r)
        if rho_k.size and np.isfinite(rho_k).all():
            into[f"heldout_style_spearman/{kind}"] = float(rho_k.min())
    record = {"dimensions": dims, "spearman": {d: (float(r) if np.isfinite(r) else None) for d, r in zip(dims, rho)},
              "spearman_by_label": {d: (float(r) if np.isfinite(r) else None) for d, r in zip(dims, by_label)},
              "spearman_by_kind": {kind: {d: (float(r) if np.isfinite(r) else None) for d, r in zip(dims, rho_k)}
                                   for kind, rho_k in by_kind.items()},
              "rule": f"placeable when the log-likelihood profile along the axis ranges over at least "
                      f"{MIN_PROFILE_NATS:.2f} nats across the search box; Spearman over placeable takes only",
              "takes": rows}
    (Path(art) / ESTIMATES_JSON).write_text(json.dumps(_no_nan(record), indent=2, allow_nan=False))
    with open(Path(art) / ESTIMATES_CSV, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows({k: ("" if v is None or (isinstance(v, float) and math.isnan(v)) else v)
                          for k, v in row.items()} for row in rows)
    return rows
