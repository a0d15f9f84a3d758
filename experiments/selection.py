"""Which takes train, by measured style: training pairs, and subsets spread over the style range.

Two deterministic rules, both on the measured value of ``data.style_measure`` (never on file
labels alone), documented in ``docs/experiments.md`` ("Training pairs", "Training size"):

- :func:`training_pairs` (``data.select=pair``): pairs of takes of two different styles whose
  measured values differ by at least a minimum span, the widest first, no style in two pairs.
- :func:`spread_order` (``data.n_train_takes``; the other-style held-out subset of a pair):
  an order of takes in which every prefix spreads over the measured range -- the lowest and
  highest value first, then repeatedly the middle of each gap -- so K takes are always the
  first K of one list (a smaller training set is a subset of a larger one).

Pure functions of names, labels and numbers: no I/O, no config.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from sdtg.motion.styles import MEASURE_UNITS  # one table of units, beside the measures


def measure_unit(measure: str) -> str:
    """The unit of a style measure's values (``measure units`` for one this table does not know)."""
    return MEASURE_UNITS.get(measure, "measure units")


@dataclass(frozen=True)
class TrainingPair:
    """Two takes of two different styles: the lower measured value trains at theta 0, the higher at 1.

    Attributes
    ----------
    low, high : str
        Take names.
    low_style, high_style : str
        Their style labels.
    low_value, high_value : float
        Their measured values (measure units).
    """

    low: str
    high: str
    low_style: str
    high_style: str
    low_value: float
    high_value: float

    @property
    def span(self) -> float:
        """``high_value - low_value`` (measure units)."""
        return self.high_value - self.low_value

    @property
    def styles(self) -> tuple[str, str]:
        return self.low_style, self.high_style


def training_pairs(names, labels, values, min_span: float) -> list[TrainingPair]:
    """The training pairs of a set of candidate takes, widest first.

    Rule: among the takes of styles not used yet, the two takes of *different* styles whose
    measured values differ most form the next pair (a tie goes to the pair whose names sort
    first); both styles are then used.  Drawing stops when fewer than two unused styles are
    left or the widest remaining span is below ``min_span``.  So each pair is as distinct on
    the style axis as the data allow, the first pairs reach both ends of the measured range,
    and no style trains in two pairs (a folder of S styles gives at most S // 2 pairs).

    Parameters
    ----------
    names : sequence of str (n,)
        Candidate take names (distinct).
    labels : sequence of str (n,)
        Each take's style label.
    values : array_like (n,)
        Each take's measured value (finite).
    min_span : float
        Smallest allowed difference of a pair's two values (measure units, >= 0).

    Returns
    -------
    list of TrainingPair
    """
    names, labels = list(map(str, names)), list(map(str, labels))
    values = np.asarray(values, dtype=float).reshape(-1)
    if not len(names) == len(labels) == values.size:
        raise ValueError(f"names, labels and values must have one entry per take; got {len(names)}, "
                         f"{len(labels)} and {values.size}")
    if not np.all(np.isfinite(values)):
        bad = names[int(np.flatnonzero(~np.isfinite(values))[0])]
        raise ValueError(f"measured value of {bad} is not finite")
    # sort by (value, name): the first maximal pair in this order is the tie-break of the rule
    order = sorted(range(len(names)), key=lambda i: (values[i], names[i]))
    names = [names[i] for i in order]
    labels = [labels[i] for i in order]
    values = values[order]
    style = np.array(labels, dtype=object)
    span = values[None, :] - values[:, None]                  # span[i, j] = v_j - v_i, >= 0 for i < j
    allowed = np.triu(style[:, None] != style[None, :], k=1)
    used: set[str] = set()
    pairs = []
    while True:
        free = np.array([lab not in used for lab in labels])
        candidates = np.where(allowed & free[:, None] & free[None, :], span, -np.inf)
        best = candidates.max(initial=-np.inf)
        if not np.isfinite(best) or best < min_span:
            return pairs
        ties = np.argwhere(candidates == best)
        i, j = min(ties.tolist(), key=lambda ij: (names[ij[0]], names[ij[1]]))
        pairs.append(TrainingPair(names[i], names[j], labels[i], labels[j], float(values[i]), float(values[j])))
        used.update((labels[i], labels[j]))


def spread_order(values, names=None) -> list[int]:
    """Indices of ``values`` in an order whose every prefix spreads over their range.

    The values are ranked (ties by ``names``, then by position); the order is the lowest
    rank, the highest, then breadth first the middle rank of every gap ((a + b) // 2 between
    ranks a and b already taken).  Every index appears once.

    Examples
    --------
    >>> spread_order([5.0, 1.0, 3.0, 2.0, 4.0])      # ranks 0, 4, 2, 1, 3
    [1, 0, 2, 3, 4]
    """
    values = np.asarray(values, dtype=float).reshape(-1)
    n = values.size
    names = [""] * n if names is None else list(names)
    ranked = sorted(range(n), key=lambda i: (values[i], names[i], i))
    if n == 0:
        return []
    ranks = [0] + ([n - 1] if n > 1 else [])
    gaps = deque([(0, n - 1)])
    while gaps:
        a, b = gaps.popleft()
        if b - a >= 2:
            m = (a + b) // 2
            ranks.append(m)
            gaps.extend(((a, m), (m, b)))
    return [ranked[r] for r in ranks]


def describe_pairs(pairs, short: dict, measure: str, scale: float = 1.0, unit: str | None = None) -> str:
    """One line listing pairs: ``0: tired_002 (-0.096 m) + musical_002 (0.331 m), span 0.427 m; 1: ...``.

    ``scale`` and ``unit`` show the values in another unit (e.g. 100 and ``cm`` for metres).
    """
    unit = unit or measure_unit(measure)
    parts = [f"{k}: {short.get(p.low, p.low)} ({p.low_value * scale:.3g} {unit}) + "
             f"{short.get(p.high, p.high)} ({p.high_value * scale:.3g} {unit}), span {p.span * scale:.3g} {unit}"
             for k, p in enumerate(pairs)]
    return "; ".join(parts) if parts else "none"
