"""The report's figures' common style: fonts, colours, PNG bytes, panel grids, placeholders.

Every figure module of the report (:mod:`reports.run_figures`, :mod:`reports.motion_figures`,
the claims' own figures) draws with matplotlib's Agg backend inside ``plt.rc_context(STYLE)``
and returns :func:`png` bytes: PNGs are written without a software/date stamp (and every
random draw is seeded), so the same runs give byte-identical figures.
"""
from __future__ import annotations

import io
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

#: Resolution of every PNG.
DPI = 100
#: matplotlib rc settings of every figure.
STYLE = {"font.size": 11, "axes.titlesize": 11, "axes.labelsize": 11, "legend.fontsize": 9.5,
         "xtick.labelsize": 10, "ytick.labelsize": 10, "axes.spines.top": False, "axes.spines.right": False}
#: Colour of the training takes' own value (a dashed line beside the synthesised motion's).
TRAIN_COLOR = "0.35"


def palette(labels) -> dict:
    """A fixed colour per structure label (in the given order)."""
    cmap = plt.get_cmap("tab10")
    return {lab: cmap(i % 10) for i, lab in enumerate(labels)}


def png(fig) -> bytes:
    """The figure as PNG bytes (no metadata stamp: identical input, identical bytes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def empty_figure(message: str, size=(6, 1.2)) -> bytes:
    """A placeholder PNG that says ``message`` where a figure has nothing to draw."""
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=size)
        ax.axis("off")
        ax.text(0.5, 0.5, message, ha="center", va="center", color="0.3", wrap=True)
        return png(fig)


def panel_grid(n: int, ncols: int = 4, size=(3.0, 2.4), layout=None):
    """A figure of ``n`` panels, ``ncols`` a row (each ``size`` inches), the unused cells blank: (fig, axes)."""
    ncols = max(1, min(ncols, n))
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False,
                             layout=layout)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    return fig, axes.ravel()[:n]


def finite_values(runs: pd.DataFrame, column: str) -> np.ndarray:
    """The finite values of ``column`` over the rows of ``runs`` (none when the column is absent)."""
    if column not in runs:
        return np.zeros(0)
    v = pd.to_numeric(runs[column], errors="coerce").to_numpy(dtype=float)
    return v[np.isfinite(v)]
