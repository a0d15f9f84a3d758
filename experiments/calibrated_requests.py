"""Requests in the measure's physical unit (``synthesis.targets``), met through a calibration.

Wiring only.  After the fit and the synthesis along ``synthesis.thetas``, a
:class:`sdtg.synthesis.calibration.StyleCalibration` is fitted on that synthesised motion alone
(theta -> its measured style; never on held-out captures).  Each request (measure units: m for
hand height, m/s for speed) becomes a theta by the calibration's inverse; the motion synthesised
there is measured, and so is the motion at the theta the training takes' straight line would
give (raw theta control, the paper's claim 4), side by side:

- ``calibrated_style_error``: the worst miss over the requests and dimensions, as a fraction of
  the training takes' measured range; ``calibrated_style_error/<measure>`` per dimension;
- ``uncalibrated_style_error`` (and ``/<measure>``): the same for raw theta control;
- ``calibrated_unreachable``: requests beyond what the synthesis reached along the grid;
- P >= 2: ``calibrated_outside_training_hull``, requests outside the convex hull of the training takes'
  measured styles (interior on every dimension alone, yet a combination no training take comes near:
  on the shared walks only one take raises the hand above the middle of its range, at a middling
  speed, so "fast with a raised hand" is an extrapolation of the fit); each request's
  ``inside_training_hull`` in the artifact, and the worst miss over the requests inside it,
  ``calibrated_style_error_in_hull`` and ``calibrated_style_error_<kind>_in_hull`` (``/<measure>`` too);
- why a request is out of reach (``/<measure>`` per dimension, fractions of the training range):
  ``calibration_reach`` -- the share of the training range the calibration grid's synthesis covers --
  and ``calibration_turnover`` -- how far the measure falls back along its own dimension where the
  map turns over (:func:`sdtg.synthesis.calibration.measure_turnover`; 0 for a monotone map): a low
  reach with no turnover asks for a wider grid, a turnover caps the reach whatever the grid's box;
- with ``synthesis.joint_calibration`` (a kind or a list of kinds: ``grid``, ``linear``,
  ``quadratic``): the same requests met through maps fitted jointly over every dimension on the same
  grid (:func:`sdtg.synthesis.calibration.fit_joint_calibration`: a cross-effect or an interaction
  of the dimensions is in the map, not pooled away): ``calibrated_style_error_<kind>[/<measure>]``,
  ``calibrated_unreachable_<kind>``;
- P >= 2: ``style_cross_effect``, the largest ``|S[p, q]| / |S[p, p]|`` of the grid's effect matrix
  (:mod:`sdtg.metrics.style_axes`: does each dimension move its own measure?);
- artifact ``calibration.json``: the knots, every request with both thetas, measures and errors.

``synthesis.targets``: null (no requests), ``interior`` (the training range at 25, 50 and 75 %),
or a list of values (P = 1) / of P-value lists.  ``synthesis.calibration_thetas``: the grid the
calibration is fitted on (null: ``synthesis.thetas``); a wider one reaches requests that the
synthesis between theta 0 and 1 does not.
"""
from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from experiments.errors import ConfigError

#: The fractions of the training range that ``synthesis.targets: interior`` requests.
INTERIOR_FRACTIONS = (0.25, 0.5, 0.75)
ARTIFACT = "calibration.json"
#: Per-dimension metrics: ``<prefix><measure>``.
#: ``synthesis.joint_calibration`` kinds (:data:`sdtg.synthesis.calibration.JOINT_KINDS`).
JOINT_KINDS = ("grid", "linear", "quadratic")
PER_DIMENSION_PREFIXES = ("calibrated_style_error/", "uncalibrated_style_error/", "calibration_reach/",
                          "calibration_turnover/", "calibrated_style_error_in_hull/",
                          *(f"calibrated_style_error_{k}/" for k in JOINT_KINDS),
                          *(f"calibrated_style_error_{k}_in_hull/" for k in JOINT_KINDS))
#: The metrics of the joint calibrations, one pair per kind.
JOINT_METRICS = tuple(f"{name}_{k}" for k in JOINT_KINDS for name in ("calibrated_style_error",
                                                                      "calibrated_unreachable")) + \
    tuple(f"calibrated_style_error_{k}_in_hull" for k in JOINT_KINDS)


def parse_joint_calibration(value) -> list[str]:
    """``synthesis.joint_calibration``: null (none), one kind, or a list of kinds (:data:`JOINT_KINDS`)."""
    kinds = [] if value is None else [value] if isinstance(value, str) else value
    if not isinstance(kinds, Sequence) or any(k not in JOINT_KINDS for k in kinds) or len(set(kinds)) < len(kinds):
        raise ConfigError("synthesis.joint_calibration", value, f"expected null, one of {list(JOINT_KINDS)} or a list "
                                                                "of them (maps fitted jointly over the style dimensions)")
    return list(kinds)


def parse_targets(value, n_style: int, train_range: np.ndarray | None = None) -> np.ndarray | None:
    """``synthesis.targets`` as an (R, P) array in measure units, or None for no requests.

    Parameters
    ----------
    value : None, "interior", or a list
    n_style : int
        P.
    train_range : ndarray (P, 2), optional
        The training takes' measured (lowest, highest) per dimension; needed for ``interior``.

    Raises
    ------
    ConfigError
        Naming ``synthesis.targets``, what was found and what is expected.
    """
    if value is None:
        return None
    if isinstance(value, str):
        if value != "interior":
            raise ConfigError("synthesis.targets", value, "expected null, interior, or a list of values in the "
                                                          "style measure's unit (m, m/s, steps/min)")
        if train_range is None:
            return np.full((len(INTERIOR_FRACTIONS), n_style), np.nan)     # validated; the values come with the data
        lo, hi = train_range[:, 0], train_range[:, 1]
        return np.array([lo + f * (hi - lo) for f in INTERIOR_FRACTIONS])
    if not isinstance(value, Sequence) or not value:
        raise ConfigError("synthesis.targets", value, "expected null, interior, or a non-empty list")
    rows = []
    for i, entry in enumerate(value):
        v = np.atleast_1d(np.asarray(entry, dtype=object)).ravel()
        if v.size != n_style or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                        and np.isfinite(x) for x in v):
            raise ConfigError(f"synthesis.targets[{i}]", entry,
                              f"expected {n_style} finite number(s) in the style measure's unit" +
                              (" (one list per request for P > 1)" if n_style > 1 else ""))
        rows.append(v.astype(float))
    return np.array(rows)


def _measure_all(measures: Sequence[str], motion) -> np.ndarray:
    from sdtg.metrics.style_control import style_measure

    return np.array([style_measure(m, motion) for m in measures])


def calibrated_requests(synthesise: Callable, grid, grid_motions, train_thetas, train_measured, measures,
                        targets_cfg, art: Path, into: dict, joint=None) -> dict | None:
    """Fit the calibration on the grid's synthesis, meet every request, log the metrics and the artifact.

    Parameters
    ----------
    synthesise : callable
        theta (P,) -> synthesised Motion (the run's own synthesis settings).
    grid : sequence of ndarray (P,)
        The thetas the grid was synthesised at.
    grid_motions : sequence of Motion
        The synthesis at each grid theta (calibration data: synthesised motion only).
    train_thetas : ndarray (K, P)
        The training takes' thetas.
    train_measured : ndarray (K, P)
        Their measured values per dimension (measure units): the training range, and raw control's line.
    measures : sequence of str (P,)
        The measure of each dimension.
    targets_cfg
        ``synthesis.targets``.
    art : Path
        The run's artifact folder.
    into : dict
        The run's metrics.
    joint : None, str or list of str
        Also meet the requests through the joint calibrations of these kinds (:data:`JOINT_KINDS`),
        fitted on the same grid (:func:`~sdtg.synthesis.calibration.fit_joint_calibration`).

    Returns
    -------
    dict or None
        The record written to ``calibration.json``; None without requests.
    """
    from sdtg.synthesis.calibration import StyleCalibration, fit_joint_calibration, measure_turnover

    P = len(measures)
    train_measured = np.asarray(train_measured, dtype=float).reshape(-1, P)
    train_thetas = np.asarray(train_thetas, dtype=float).reshape(-1, P)
    train_range = np.column_stack([np.nanmin(train_measured, axis=0), np.nanmax(train_measured, axis=0)])
    targets = parse_targets(targets_cfg, P, train_range)
    if targets is None:
        return None
    span = train_range[:, 1] - train_range[:, 0]
    grid_measured = np.array([_measure_all(measures, m) for m in grid_motions])
    cal = StyleCalibration.fit(np.array(grid), grid_measured)
    joint_cals = {kind: fit_joint_calibration(np.array(grid).reshape(-1, P), grid_measured.reshape(-1, P), kind)
                  for kind in parse_joint_calibration(joint)}
    # raw theta control: theta read off the straight line through the training takes (per dimension)
    slope = np.array([np.polyfit(train_thetas[:, p], train_measured[:, p], 1) for p in range(P)])   # (P, 2)
    requests = []
    inside = _inside_hull(train_measured, targets, span)
    for target, in_hull in zip(targets, inside):
        theta_cal, reachable = cal.theta_for(target)
        theta_raw = (target - slope[:, 1]) / np.where(slope[:, 0] != 0, slope[:, 0], np.nan)
        got_cal = _measure_all(measures, synthesise(theta_cal))
        got_raw = (_measure_all(measures, synthesise(theta_raw)) if np.isfinite(theta_raw).all()
                   else np.full(P, np.nan))
        requests.append({"target": target.tolist(), "theta_calibrated": theta_cal.tolist(),
                         "reachable": reachable.tolist(), "measured_calibrated": got_cal.tolist(),
                         "error_calibrated": (np.abs(got_cal - target) / span).tolist(),
                         "theta_raw": theta_raw.tolist(), "measured_raw": got_raw.tolist(),
                         "error_raw": (np.abs(got_raw - target) / span).tolist(),
                         "inside_training_hull": bool(in_hull)})
        for kind, jc in joint_cals.items():
            theta_joint, joint_reachable = jc.theta_for(target)
            got_joint = _measure_all(measures, synthesise(theta_joint))
            requests[-1].update({f"theta_{kind}": theta_joint.tolist(), f"reachable_{kind}": joint_reachable.tolist(),
                                 f"measured_{kind}": got_joint.tolist(),
                                 f"error_{kind}": (np.abs(got_joint - target) / span).tolist()})
    errors_of = [("error_calibrated", "calibrated_style_error"), ("error_raw", "uncalibrated_style_error")]
    for kind in joint_cals:
        errors_of.append((f"error_{kind}", f"calibrated_style_error_{kind}"))
        into[f"calibrated_unreachable_{kind}"] = int(sum(not all(r[f"reachable_{kind}"]) for r in requests))
    for key, name in errors_of:
        errors = np.array([r[key] for r in requests])                # (R, P)
        parts = [(name, errors)]
        if P > 1 and key != "error_raw" and inside.any():
            parts.append((f"{name}_in_hull", errors[inside]))
        for metric, rows in parts:
            for p, m in enumerate(measures):
                if np.isfinite(rows[:, p]).all():
                    into[f"{metric}/{m}"] = float(rows[:, p].max())
            if np.isfinite(rows).all():
                into[metric] = float(rows.max())
    into["calibrated_unreachable"] = int(sum(not all(r["reachable"]) for r in requests))
    if P > 1:
        into["calibrated_outside_training_hull"] = int((~inside).sum())
    reach, turnover = _reach_and_turnover(np.array(grid).reshape(-1, P), grid_measured.reshape(-1, P), train_range,
                                          measure_turnover)
    for name, values in (("calibration_reach", reach), ("calibration_turnover", turnover)):
        for p, m in enumerate(measures):
            into[f"{name}/{m}"] = float(values[p])
    into["calibration_reach"], into["calibration_turnover"] = float(reach.min()), float(turnover.max())
    effects = _effects(np.array(grid), grid_measured, into) if P > 1 else None
    record = {"measures": list(measures), "train_range": train_range.tolist(), "effects": effects,
              "knots": [{"theta": k.tolist(), "measured": v.tolist(), "increasing": bool(up)}
                        for k, v, up in zip(cal.thetas_, cal.values_, cal.increasing_)],
              "error_unit": "fraction of the training takes' measured range", "requests": requests,
              # the synthesis' own measures at every calibration theta, before any monotone fit
              "grid": {"thetas": np.array(grid).reshape(-1, P).tolist(),
                       "measured": grid_measured.reshape(-1, P).tolist()},
              "reach": reach.tolist(), "turnover": turnover.tolist()}
    if joint_cals:
        record["joint"] = {kind: _joint_record(jc) for kind, jc in joint_cals.items()}
    (Path(art) / ARTIFACT).write_text(json.dumps(record, indent=2, default=float))
    return record


def _inside_hull(train_measured: np.ndarray, targets: np.ndarray, span: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """(R,) whether each request lies in the convex hull of the training takes' measured styles (each
    dimension scaled by its training range): a convex combination of the takes meets it (non-negative
    least squares of the takes' styles with a row for the weights' sum), which also holds for too few
    takes to span the plane (a segment between two takes)."""
    from scipy.optimize import nnls

    lo = train_measured.min(axis=0)
    scaled = (train_measured - lo) / span                           # (K, P)
    weight = 1e3                                                    # the weights' sum held at 1 far more firmly
    A = np.vstack([scaled.T, np.full(len(scaled), weight)])
    inside = []
    for t in (targets - lo) / span:
        residual = nnls(A, np.append(t, weight))[1]
        inside.append(residual <= tol)
    return np.array(inside, dtype=bool)


def _reach_and_turnover(grid: np.ndarray, measured: np.ndarray, train_range: np.ndarray,
                        turnover_of: Callable) -> tuple[np.ndarray, np.ndarray]:
    """Per dimension, the share of the training range that the grid's synthesised measures cover, and the
    measure's turnover along its own dimension, as a fraction of the training range."""
    span = train_range[:, 1] - train_range[:, 0]
    lo, hi = np.nanmin(measured, axis=0), np.nanmax(measured, axis=0)
    covered = np.clip(np.minimum(hi, train_range[:, 1]) - np.maximum(lo, train_range[:, 0]), 0.0, None)
    return covered / span, turnover_of(grid, measured) / span


def _joint_record(jc) -> dict:
    """What ``calibration.json`` keeps of a joint calibration: its fitted map and whether it is monotone."""
    if hasattr(jc, "coef_"):           # a polynomial
        return {"coefficients": jc.coef_.tolist(), "box": [jc.lower_.tolist(), jc.upper_.tolist()],
                "monotone": jc.monotone_.tolist()}
    return {"axes": [a.tolist() for a in jc.axes_], "values": jc.values_.tolist(),
            "increasing": jc.increasing_.tolist(), "monotone": [True] * jc.n_style}


def _effects(grid: np.ndarray, grid_measured: np.ndarray, into: dict) -> list | None:
    """P >= 2: the grid's effect matrix (:func:`sdtg.metrics.style_axes.style_effects`) and the metric
    ``style_cross_effect``, the largest cross-effect over its direct effect; None when the grid does
    not span the dimensions."""
    from sdtg.metrics.style_axes import cross_effect_ratios, style_effects

    try:
        S = style_effects(grid, grid_measured)
    except ValueError:
        return None
    ratios = cross_effect_ratios(S)
    if np.isfinite(ratios[~np.eye(len(S), dtype=bool)]).all():
        into["style_cross_effect"] = float(np.nanmax(ratios))
    return S.tolist()


def style_dimensions(data, measure: str) -> list[str] | None:
    """The measure each style dimension is judged by: the data's measures for BVH (theta is a
    measured style), ``metrics.style_measure`` for one walker knob; None for several walker knobs
    (one measure cannot judge them all)."""
    if data.kind == "bvh":
        return list(data.style_keys)
    return [measure] if data.n_styles == 1 else None


def first_measure(value) -> str:
    """``metrics.style_measure``: the measure of the one-dimensional tests (the first of a list)."""
    return value[0] if isinstance(value, (list, tuple)) else value


def take_measures(take) -> np.ndarray:
    """A take's measured value per style dimension: ``Take.measures`` (P >= 2) or ``Take.measured``."""
    values = getattr(take, "measures", None)
    return np.atleast_1d(np.asarray(take.measured if values is None else values, dtype=float))


def train_measured(data, n_style: int) -> np.ndarray:
    """(K, P) measured values of the training takes."""
    return np.array([take_measures(t) for t in data.train]).reshape(-1, n_style)


def run_requests(model_synthesise: Callable, syn, data, scfg: Mapping, measure: str, art: Path,
                 into: dict) -> dict | None:
    """:func:`calibrated_requests` for a pipeline run (``syn`` the grid synthesis)."""
    if scfg.get("targets") is None:
        return None
    measures = style_dimensions(data, measure)
    if measures is None:
        return None
    thetas = np.stack([np.atleast_1d(t.theta).astype(float) for t in data.train])
    grid, motions = syn.grid, syn.motions
    if scfg.get("calibration_thetas") is not None:      # a grid of its own, e.g. wider to reach the training range
        grid = [np.atleast_1d(np.asarray(t, dtype=float)).reshape(data.n_styles) for t in scfg["calibration_thetas"]]
        done = {th.tobytes(): m for th, m in zip(syn.grid, syn.motions)}
        motions = [done[th.tobytes()] if th.tobytes() in done else model_synthesise(th) for th in grid]
    return calibrated_requests(model_synthesise, grid, motions, thetas, train_measured(data, data.n_styles),
                               measures, scfg.get("targets"), art, into, joint=scfg.get("joint_calibration"))
