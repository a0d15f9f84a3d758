"""A walk whose style follows a keyframed path (``synthesis.style_path``), measured cycle by cycle.

Wiring only: :func:`sdtg.synthesis.style_path.synthesize_style_path` at the run's model, the style
measured per cycle (:func:`~sdtg.synthesis.style_path.measure_per_cycle`) against the requested
curve in the measure's unit -- the path's theta at each cycle's middle on the straight line through
the training takes (theta 0 and 1 are the training range's ends) -- and

- metrics ``style_path_error`` (worst cycle and dimension, fraction of the training takes' measured
  range) and ``style_path_error/<measure>``;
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
PER_DIMENSION_PREFIXES = ("style_path_error/",)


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


def run_style_path(model, encoder, data, scfg: Mapping, measures, art: Path, into: dict, plots: bool = True,
                   bvh: bool = True, train_measured: Callable | None = None) -> dict | None:
    """Synthesise the configured style path, measure it per cycle, log and write what the module docstring lists."""
    from sdtg.motion.styles import STYLE_MEASURES
    from sdtg.synthesis import expected_durations
    from sdtg.synthesis.style_path import measure_per_cycle, style_at, synthesize_style_path

    spec = parse_style_path(scfg.get("style_path"), data.n_styles)
    if spec is None or measures is None:
        return None
    times, thetas, n = spec
    durations = np.minimum(expected_durations(model.transmat_), float(scfg["max_state_frames"]))
    result = synthesize_style_path(model, times, thetas, encoder, n_cycles=n, durations=durations,
                                   mode=scfg["mixture"] if scfg["mixture"] in ("dominant", "weighted") else "dominant",
                                   cycle=scfg.get("cycle", "probable"))
    theta_mid = style_at(times, thetas, np.arange(n) + 0.5)                       # (n, P)
    K = np.stack([np.atleast_1d(t.theta).astype(float) for t in data.train])        # (K, P)
    M = train_measured(data, data.n_styles)                                         # (K, P)
    lines = [np.polyfit(K[:, p], M[:, p], 1) for p in range(data.n_styles)]
    requested = np.column_stack([np.polyval(lines[p], theta_mid[:, p]) for p in range(data.n_styles)])
    measured = np.column_stack([measure_per_cycle(result.motion, STYLE_MEASURES[m], n) for m in measures])
    span = M.max(axis=0) - M.min(axis=0)
    error = np.abs(measured - requested) / span
    for p, m in enumerate(measures):
        if np.isfinite(error[:, p]).all():
            into[f"style_path_error/{m}"] = float(error[:, p].max())
    if np.isfinite(error).all():
        into["style_path_error"] = float(error.max())
    record = {"measures": list(measures), "keyframes": {"times": times.tolist(), "thetas": thetas.tolist()},
              "n_cycles": n, "theta": theta_mid.tolist(), "requested": requested.tolist(),
              "measured": measured.tolist(), "error": error.tolist(),
              "error_unit": "fraction of the training takes' measured range"}
    (Path(art) / ARTIFACT).write_text(json.dumps(record, indent=2))
    if bvh:
        from sdtg.motion import write_bvh

        write_bvh(result.motion, Path(art) / "style_path.bvh")
    if plots:
        from experiments.plots import style_path_figure

        style_path_figure(record, Path(art) / "style_path.png")
    return record
