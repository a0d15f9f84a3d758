"""A walk whose style follows a keyframed path (``synthesis.style_path``), measured cycle by cycle.

Wiring only: :func:`sdtg.synthesis.style_path.synthesize_style_path` at the run's model, the style
measured per cycle (:func:`~sdtg.synthesis.style_path.measure_per_cycle`) against the requested
curve in the measure's unit -- the path's theta at each cycle's middle on the straight line through
the training takes (theta 0 and 1 are the training range's ends) -- and

- metrics ``style_path_error`` (worst cycle and dimension, fraction of the training takes' measured
  range) and ``style_path_error/<measure>``;
- with ``synthesis.targets`` (a calibration exists): ``calibrated_style_path_error[/<measure>]``, the same
  curve requested in the measure's unit through the calibration (keyframes at every cycle's middle);
  and, to tell a walk that lags or blends away from its keyframes from one asked beyond the synthesis'
  reach (the ramp's end cycles request 6 % and 94 % of the training range, the constant requests only
  25-75 %):

  - ``calibrated_style_path_unreachable``: cycles whose request lies beyond the calibration's reach;
  - ``calibrated_style_path_error_reachable[/<measure>]``: the worst cycle among the others;
  - ``style_path_tracking_error[/<measure>]`` and ``calibrated_style_path_tracking_error[/<measure>]``:
    each cycle's measure against what the calibration (constant-theta synthesis on its grid) gives at
    that cycle's theta: near 0 when the walk follows its path as constant-theta walks would;
  - P >= 2 with the joint grid map (``synthesis.joint_calibration`` has ``grid``):
    ``calibrated_style_path_error_grid[/<measure>]``, the same curve through that map (the pooled
    per-dimension map reads hand height at the grid's average speed), with
    ``calibrated_style_path_unreachable_grid`` and ``calibrated_style_path_error_grid_reachable[/<measure>]``;
- artifacts ``style_path.json`` (per cycle: theta, requested, measured), ``style_path.png`` (requested
  against measured along the walk) and ``style_path.bvh``.

``synthesis.style_path``: null, or ``{times: [...], thetas: [...], n_cycles: n}`` with keyframe times in
cycles (e.g. ``{times: [0, 8], thetas: [0, 1], n_cycles: 8}``: a ramp over eight cycles).
"""
from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from experiments.errors import ConfigError

ARTIFACT = "style_path.json"
PER_DIMENSION_PREFIXES = ("style_path_error/", "calibrated_style_path_error/",
                          "calibrated_style_path_error_reachable/", "style_path_tracking_error/",
                          "calibrated_style_path_tracking_error/", "calibrated_style_path_error_grid/",
                          "calibrated_style_path_error_grid_reachable/")
#: Run metrics beside the per-dimension ones (experiments.pipeline's list of metric names).
METRICS = ("style_path_error", "calibrated_style_path_error", "calibrated_style_path_unreachable",
           "calibrated_style_path_error_reachable", "style_path_tracking_error",
           "calibrated_style_path_tracking_error", "calibrated_style_path_error_grid",
           "calibrated_style_path_unreachable_grid", "calibrated_style_path_error_grid_reachable")


def parse_style_path(value, n_style: int):
    """``synthesis.style_path`` as ``(times (K,), thetas (K, P), n_cycles)`` or None."""
    if value is None:
        return None
    if not isinstance(value, Mapping) or set(value) != {"times", "thetas", "n_cycles"}:
        raise ConfigError("synthesis.style_path", value, "expected null or {times: [...], thetas: [...], n_cycles: n} "
                                                         "(keyframe times in cycles)")
    n = value["n_cycles"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError("synthesis.style_path.n_cycles", n, "expected an integer >= 1")
    try:
        times = np.asarray(value["times"], dtype=float)
        thetas = np.asarray(value["thetas"], dtype=float).reshape(len(times), n_style)
    except (TypeError, ValueError):
        raise ConfigError("synthesis.style_path", value, f"expected as many thetas as times, each {n_style} "
                                                         "number(s)") from None
    if times.ndim != 1 or times.size < 1 or np.any(np.diff(times) <= 0) or not np.isfinite(times).all() \
            or not np.isfinite(thetas).all():
        raise ConfigError("synthesis.style_path.times", value["times"], "expected finite, strictly increasing "
                                                                      "keyframe times (cycles)")
    return times, thetas, int(n)


def _log_worst(error: np.ndarray, measures, name: str, into: dict) -> None:
    """``<name>/<measure>`` (the worst cycle per dimension) and ``<name>`` (over every dimension) of ``error`` (n, P)."""
    for p, m in enumerate(measures):
        if np.isfinite(error[:, p]).all():
            into[f"{name}/{m}"] = float(error[:, p].max())
    if np.isfinite(error).all():
        into[name] = float(error.max())


def calibration_of(record: dict | None):
    """The :class:`~sdtg.synthesis.calibration.StyleCalibration` of a ``calibration.json`` record, or None."""
    if not record:
        return None
    from sdtg.synthesis.calibration import StyleCalibration

    knots = record["knots"]
    return StyleCalibration([np.asarray(k["theta"]) for k in knots], [np.asarray(k["measured"]) for k in knots],
                            np.array([k["increasing"] for k in knots]))


def grid_calibration_of(record: dict | None):
    """The joint :class:`~sdtg.synthesis.calibration.GridStyleCalibration` of a ``calibration.json`` record
    (``synthesis.joint_calibration`` with ``grid``), or None."""
    grid = ((record or {}).get("joint") or {}).get("grid")
    if not grid:
        return None
    from sdtg.synthesis.calibration import GridStyleCalibration

    values = np.asarray(grid["values"], dtype=float)
    flat = values.reshape(-1, values.shape[-1])
    return GridStyleCalibration([np.asarray(a, dtype=float) for a in grid["axes"]], values,
                                np.asarray(grid["increasing"], dtype=bool), flat.max(axis=0) - flat.min(axis=0))


def run_style_path(model, encoder, data, scfg: Mapping, measures, art: Path, into: dict, plots: bool = True,
                   bvh: bool = True, train_measured: Callable | None = None, calibration: dict | None = None,
                   side: Mapping | None = None) -> dict | None:
    """Synthesise the configured style path, measure it per cycle, log and write what the module docstring lists.

    The walk is made as the run's grid is (``synthesis.method``): the paper's key poses, or the ML
    trajectory with each frame's means at its own theta and the run's side models ``side``
    (``contacts``, ``accelerations``, ``floor``: :func:`sdtg.synthesis.style_path.synthesize_style_path`);
    ``side["durations"]`` (the run's holds: an (N,) array, or a StateDurations whose holds follow theta(t)
    per visit) times the path, else the expected holds capped at ``max_state_frames``.
    With ``calibration`` (the run's ``calibration.json`` record, :mod:`experiments.calibrated_requests`)
    a second walk requests the same curve in the measure's unit: keyframes at every cycle's middle at the
    theta the calibration gives for the requested value (``calibrated_style_path_error``)."""
    from sdtg.motion.styles import STYLE_MEASURES
    from sdtg.synthesis import expected_durations
    from sdtg.synthesis.style_path import measure_per_cycle, style_at, synthesize_style_path

    spec = parse_style_path(scfg.get("style_path"), data.n_styles)
    if spec is None or measures is None:
        return None
    times, thetas, n = spec
    # the run's holds (synthesis.durations: by_style follows theta(t) per visit), else the expected ones, capped
    durations = (side or {}).get("durations")
    if durations is None:
        durations = np.minimum(expected_durations(model.transmat_), float(scfg["max_state_frames"]))

    method = scfg.get("method", "keypose")
    if method == "mlpg":
        options = {"method": "mlpg", "mode": scfg["mixture"] if scfg["mixture"] in ("dominant", "em") else "dominant",
                   "contact_sigma": float(scfg.get("planted_sigma_m_s", 0.02)),
                   **{k: v for k, v in (side or {}).items() if k in ("contacts", "accelerations", "floor", "phase_means")}}
    else:
        options = {"mode": scfg["mixture"] if scfg["mixture"] in ("dominant", "weighted") else "dominant"}
    if (side or {}).get("heading") is not None:
        options["heading"] = side["heading"]

    def walk(key_times, key_thetas):
        return synthesize_style_path(model, key_times, key_thetas, encoder, n_cycles=n, durations=durations,
                                     cycle=scfg.get("cycle", "probable"), **options)

    result = walk(times, thetas)
    theta_mid = style_at(times, thetas, np.arange(n) + 0.5)                       # (n, P)
    K = np.stack([np.atleast_1d(t.theta).astype(float) for t in data.train])        # (K, P)
    M = train_measured(data, data.n_styles)                                         # (K, P)
    lines = [np.polyfit(K[:, p], M[:, p], 1) for p in range(data.n_styles)]
    requested = np.column_stack([np.polyval(lines[p], theta_mid[:, p]) for p in range(data.n_styles)])
    span = M.max(axis=0) - M.min(axis=0)

    def per_cycle_error(walked, name):
        # windowed on the walk's own cycles (unequal when the holds follow theta(t))
        measured = np.column_stack([measure_per_cycle(walked.motion, STYLE_MEASURES[m], n, walked.cycle_edges)
                                    for m in measures])
        error = np.abs(measured - requested) / span
        _log_worst(error, measures, name, into)
        return measured, error

    measured, error = per_cycle_error(result, "style_path_error")
    record = {"measures": list(measures), "method": method,
              "keyframes": {"times": times.tolist(), "thetas": thetas.tolist()},
              "n_cycles": n, "theta": theta_mid.tolist(), "requested": requested.tolist(),
              "measured": measured.tolist(), "error": error.tolist(),
              "error_unit": "fraction of the training takes' measured range"}
    cal = calibration_of(calibration)
    if cal is not None:
        # the map's own figure at each cycle's theta: does the walk follow its path as constant-theta walks do?
        joint = grid_calibration_of(calibration) if data.n_styles > 1 else None
        expected_of = joint.measure_at if joint is not None else cal.measure_at
        record["expected"] = np.stack([expected_of(t) for t in theta_mid]).tolist()
        _log_worst(np.abs(measured - np.asarray(record["expected"])) / span, measures, "style_path_tracking_error",
                   into)
        solved = [cal.theta_for(r) for r in requested]
        cal_theta = np.stack([t for t, _ in solved])                                # (n, P)
        reachable = np.stack([ok for _, ok in solved]).all(axis=1)                  # (n,)
        calibrated = walk(np.arange(n) + 0.5, cal_theta)
        c_measured, c_error = per_cycle_error(calibrated, "calibrated_style_path_error")
        c_expected = np.stack([expected_of(t) for t in cal_theta])
        _log_worst(np.abs(c_measured - c_expected) / span, measures, "calibrated_style_path_tracking_error", into)
        into["calibrated_style_path_unreachable"] = int((~reachable).sum())
        if reachable.any():
            _log_worst(c_error[reachable], measures, "calibrated_style_path_error_reachable", into)
        record.update(calibrated_theta=cal_theta.tolist(), calibrated_measured=c_measured.tolist(),
                      calibrated_error=c_error.tolist(), calibrated_reachable=reachable.tolist(),
                      calibrated_expected=c_expected.tolist())
        if joint is not None:
            g_solved = [joint.theta_for(r) for r in requested]
            g_theta = np.stack([t for t, _ in g_solved])
            g_reachable = np.stack([ok for _, ok in g_solved]).all(axis=1)
            g_walk = walk(np.arange(n) + 0.5, g_theta)
            g_measured = np.column_stack([measure_per_cycle(g_walk.motion, STYLE_MEASURES[m], n, g_walk.cycle_edges)
                                          for m in measures])
            g_error = np.abs(g_measured - requested) / span
            _log_worst(g_error, measures, "calibrated_style_path_error_grid", into)
            into["calibrated_style_path_unreachable_grid"] = int((~g_reachable).sum())
            if g_reachable.any():
                _log_worst(g_error[g_reachable], measures, "calibrated_style_path_error_grid_reachable", into)
            record.update(grid_theta=g_theta.tolist(), grid_measured=g_measured.tolist(), grid_error=g_error.tolist(),
                          grid_reachable=g_reachable.tolist())
    (Path(art) / ARTIFACT).write_text(json.dumps(record, indent=2))
    if bvh:
        from sdtg.motion import write_bvh

        write_bvh(result.motion, Path(art) / "style_path.bvh")
    if plots:
        from experiments.plots import style_path_figure

        style_path_figure(record, Path(art) / "style_path.png")
    return record
