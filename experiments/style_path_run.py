"""A walk whose style follows a keyframed path (``synthesis.style_path``), measured cycle by cycle.

Wiring only: :func:`sdtg.synthesis.style_path.synthesize_style_path` at the run's model, the style
measured per cycle (:func:`~sdtg.synthesis.style_path.measure_per_cycle`) against the requested
curve in the measure's unit -- the path's theta at each cycle's middle on the straight line through
the training takes (theta 0 and 1 are the training range's ends) -- and

- metrics ``style_path_error`` (worst cycle and dimension, fraction of the training takes' measured
  range) and ``style_path_error/<measure>``;
- with ``synthesis.targets`` (a calibration exists): ``calibrated_style_path_error[/<measure>]``, the same
  curve requested in the measure's unit through the calibration (keyframes at every cycle's middle);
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
PER_DIMENSION_PREFIXES = ("style_path_error/", "calibrated_style_path_error/")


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


def calibration_of(record: dict | None):
    """The :class:`~sdtg.synthesis.calibration.StyleCalibration` of a ``calibration.json`` record, or None."""
    if not record:
        return None
    from sdtg.synthesis.calibration import StyleCalibration

    knots = record["knots"]
    return StyleCalibration([np.asarray(k["theta"]) for k in knots], [np.asarray(k["measured"]) for k in knots],
                            np.array([k["increasing"] for k in knots]))


def run_style_path(model, encoder, data, scfg: Mapping, measures, art: Path, into: dict, plots: bool = True,
                   bvh: bool = True, train_measured: Callable | None = None, calibration: dict | None = None,
                   side: Mapping | None = None) -> dict | None:
    """Synthesise the configured style path, measure it per cycle, log and write what the module docstring lists.

    The walk is made as the run's grid is (``synthesis.method``): the paper's key poses, or the ML
    trajectory with each frame's means at its own theta and the run's side models ``side``
    (``contacts``, ``accelerations``, ``floor``: :func:`sdtg.synthesis.style_path.synthesize_style_path`).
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
    durations = np.minimum(expected_durations(model.transmat_), float(scfg["max_state_frames"]))

    method = scfg.get("method", "keypose")
    if method == "mlpg":
        options = {"method": "mlpg", "mode": scfg["mixture"] if scfg["mixture"] in ("dominant", "em") else "dominant",
                   "contact_sigma": float(scfg.get("planted_sigma_m_s", 0.02)),
                   **{k: v for k, v in (side or {}).items() if k in ("contacts", "accelerations", "floor")}}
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

    def per_cycle_error(motion, name):
        measured = np.column_stack([measure_per_cycle(motion, STYLE_MEASURES[m], n) for m in measures])
        error = np.abs(measured - requested) / span
        for p, m in enumerate(measures):
            if np.isfinite(error[:, p]).all():
                into[f"{name}/{m}"] = float(error[:, p].max())
        if np.isfinite(error).all():
            into[name] = float(error.max())
        return measured, error

    measured, error = per_cycle_error(result.motion, "style_path_error")
    record = {"measures": list(measures), "method": method,
              "keyframes": {"times": times.tolist(), "thetas": thetas.tolist()},
              "n_cycles": n, "theta": theta_mid.tolist(), "requested": requested.tolist(),
              "measured": measured.tolist(), "error": error.tolist(),
              "error_unit": "fraction of the training takes' measured range"}
    cal = calibration_of(calibration)
    if cal is not None:
        cal_theta = np.stack([cal.theta_for(r)[0] for r in requested])             # (n, P)
        calibrated = walk(np.arange(n) + 0.5, cal_theta)
        c_measured, c_error = per_cycle_error(calibrated.motion, "calibrated_style_path_error")
        record.update(calibrated_theta=cal_theta.tolist(), calibrated_measured=c_measured.tolist(),
                      calibrated_error=c_error.tolist())
    (Path(art) / ARTIFACT).write_text(json.dumps(record, indent=2))
    if bvh:
        from sdtg.motion import write_bvh

        write_bvh(result.motion, Path(art) / "style_path.bvh")
    if plots:
        from experiments.plots import style_path_figure

        style_path_figure(record, Path(art) / "style_path.png")
    return record
