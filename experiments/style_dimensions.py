"""P >= 2 measured style dimensions: ``data.style_measure`` as a list (e.g. ``[speed, hand_height_right]``).

:func:`experiments.data.load_bvh` chooses the takes on the first measure (every selection rule
is one-dimensional); :func:`with_style_dimensions` then gives every take its value of each
further measure, scaled like the first (``data.scale=unit``: the training takes' range of that
measure onto 0..1, refused below ``data.min_style_gap`` in any dimension), so theta is
``(P,)`` end to end: the fit, the synthesis grid (``synthesis.thetas`` of P-value lists),
estimation and the report.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from experiments.errors import ConfigError


def style_measures(value) -> list[str]:
    """``data.style_measure`` as a list of known measure names (one name or a non-empty list, no repeats)."""
    from sdtg.motion.styles import STYLE_MEASURES

    names = [value] if isinstance(value, str) else value
    if isinstance(names, str) or not isinstance(names, Sequence) or not names:
        raise ConfigError("data.style_measure", value, "expected a style measure or a non-empty list of them")
    allowed = sorted(STYLE_MEASURES)
    for n in names:
        if n not in allowed:
            raise ConfigError("data.style_measure", n, f"not a style measure; allowed: {', '.join(allowed)}")
    if len(set(names)) != len(names):
        raise ConfigError("data.style_measure", list(names), "names a measure twice; each style dimension needs its own")
    return [str(n) for n in names]


def with_style_dimensions(cfg: Mapping, load: Callable):
    """``load(cfg)`` on the first measure, then theta and ``Take.measures`` over every measure of the list.

    Parameters
    ----------
    cfg : mapping
        The ``data`` config (``kind: bvh``).
    load : callable
        :func:`experiments.data.load_bvh`.

    Returns
    -------
    experiments.data.Dataset
        For one measure exactly ``load(cfg)``; for P measures, ``style_keys`` the measures, every
        take's ``theta`` (P,) and ``measures`` (P,) (measure units), ``scale`` ``(lo, hi)`` arrays.
    """
    from sdtg.motion.styles import STYLE_MEASURES

    measures = style_measures(cfg.get("style_measure"))
    data = load({**cfg, "style_measure": measures[0]})
    if len(measures) == 1:
        return data
    if cfg.get("n_train_takes") is not None:
        raise ConfigError("data.n_train_takes", cfg["n_train_takes"], "scales theta over every candidate of one "
                                                                      "measure; with several style measures expected null")
    if cfg.get("styles") is not None:
        raise ConfigError("data.styles", cfg.get("styles"), "gives one value per file: with several style measures "
                                                          "(data.style_measure is a list) the styles are measured")
    takes = data.train + data.heldout
    for t in takes:
        t.measures = np.array([t.measured] + [float(STYLE_MEASURES[m](t.motion)) for m in measures[1:]])
    scale = None
    if cfg.get("scale") == "unit":
        from experiments.style_messages import style_gap_message

        values = np.stack([t.measures for t in data.train])
        lo, hi = values.min(axis=0), values.max(axis=0)
        for p, m in enumerate(measures):
            if hi[p] - lo[p] < float(cfg["min_style_gap"]):
                raise ConfigError("data.style_measure", m, style_gap_message(m, hi[p] - lo[p], cfg["min_style_gap"]))
        scale = (lo, hi)
        for t in takes:
            t.theta = (t.measures - lo) / (hi - lo)
    else:
        for t in takes:
            t.theta = t.measures.copy()
    data.style_keys, data.scale = list(measures), scale
    return data
