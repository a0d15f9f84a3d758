"""The report's figures of style over time and over a two-dimensional theta plane (issue 23 items 2 and 5).

- :func:`style_path_figure`: the per-cycle measured style of each run's style-path walk
  (``style_path.json``, :mod:`experiments.style_path_run`) against the requested curve, one
  panel per structure and measure, one line per run;
- :func:`theta_plane_figure`: small multiples of stick figures over the theta plane (P = 2): one
  panel per grid theta, placed at its (theta_1, theta_2), each a few poses of the walk synthesised
  there, side view, the right arm in red.

Both take plain inputs (records, motions) and return PNG bytes (:mod:`reports.figure_style`).
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from reports.figure_style import STYLE, empty_figure, palette, panel_grid, png  # noqa: E402
from reports.units import measure_display  # noqa: E402


def style_path_figure(records: list[dict]) -> bytes:
    """Requested against measured style per gait cycle along each run's style-path walk.

    Parameters
    ----------
    records : list of dict
        Each a run's ``style_path.json`` with ``label`` (its structure) added.
    """
    if not records:
        return empty_figure("no usable run recorded a style path (style_path.json)")
    labels = list(dict.fromkeys(r["label"] for r in records))
    measures = list(dict.fromkeys(m for r in records for m in r["measures"]))
    colors = palette(labels)
    panels = [(lab, m) for lab in labels for m in measures]
    with plt.rc_context(STYLE):
        fig, axes = panel_grid(len(panels), ncols=min(4, max(2, len(measures))), size=(3.6, 2.9))
        for ax, (lab, m) in zip(axes, panels):
            mine = [r for r in records if r["label"] == lab and m in r["measures"]]
            scale, unit = measure_display(m)
            for k, r in enumerate(mine):
                p = r["measures"].index(m)
                cycles = np.arange(1, r["n_cycles"] + 1)
                if k == 0:
                    ax.plot(cycles, np.asarray(r["requested"])[:, p] * scale, "k--", lw=1.5, label="requested")
                ax.plot(cycles, np.asarray(r["measured"])[:, p] * scale, "o-", ms=3, color=colors[lab], alpha=0.8,
                        label="theta path" if k == 0 else None)
                if "calibrated_measured" in r:
                    ax.plot(cycles, np.asarray(r["calibrated_measured"])[:, p] * scale, "s:", ms=3, color="0.4",
                            alpha=0.8, label="calibrated request" if k == 0 else None)
            method = ", ".join(sorted({r.get("method", "keypose") for r in mine}))
            ax.set_title(f"{lab} ({method}): {len(mine)} runs", fontsize=10)
            ax.set_xlabel("gait cycle along the walk")
            ax.set_ylabel(m.replace("_", " ") + (f" ({unit})" if unit else ""))
        handles, names = axes[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="lower center", ncol=len(names), frameon=False)
        fig.tight_layout(rect=(0, 0.08, 1, 1))
        return png(fig)


def theta_plane_figure(thetas, motions, axis_names=("theta 1", "theta 2"), n_poses: int = 3,
                       title: str = "") -> bytes:
    """Stick figures over the theta plane: one panel per grid theta (P = 2) at its place in the grid.

    Parameters
    ----------
    thetas : sequence of array_like (2,)
        The grid's thetas.
    motions : sequence of Motion
        The walk synthesised at each.
    axis_names : (str, str)
        The dimensions' names (columns: the first, rows: the second, rising upwards).
    n_poses : int
        Poses per panel, evenly spaced over the walk's first gait cycle-ish stretch, side by side.
    """
    from reports.motion_figures import _arm_segments, _side_view

    th = np.array([np.atleast_1d(t).astype(float) for t in thetas])
    if not len(motions) or th.ndim != 2 or th.shape[1] != 2:
        return empty_figure("no two-dimensional grid of synthesised walks (synth/theta_<a>,<b>.bvh)")
    cols, rows = np.unique(th[:, 0]), np.unique(th[:, 1])[::-1]
    views = [_side_view(m) for m in motions]
    height = max(float(np.ptp(up)) or 1.0 for _, up in views)
    floor = min(float(up.min()) for _, up in views)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(len(rows), len(cols), figsize=(2.3 * len(cols), 2.0 * len(rows)), squeeze=False)
        for ax in axes.ravel():
            ax.set_axis_off()
        for t, motion, (fwd, up) in zip(th, motions, views):
            ax = axes[int(np.flatnonzero(rows == t[1])[0]), int(np.flatnonzero(cols == t[0])[0])]
            arm = _arm_segments(motion)
            parents = motion.skeleton.parents
            # a stretch of about one gait cycle from the walk's middle (a second at 30 fps)
            mid, span = len(fwd) // 2, min(len(fwd) - 1, int(round(1.0 / motion.frame_time)))
            frames = np.linspace(mid - span // 2, mid + span // 2, n_poses).round().astype(int).clip(0, len(fwd) - 1)
            for i, f in enumerate(frames):
                x = fwd[f] - fwd[f, 0] + i * 0.6 * height
                for j, p in enumerate(parents):
                    if p >= 0:
                        ax.plot([x[p], x[j]], [up[f, p], up[f, j]], color="tab:red" if j in arm else "tab:blue",
                                lw=1.2)
            ax.axhline(floor, color="0.7", lw=0.8)
            ax.set_xlim(-0.5 * height, (n_poses - 0.4) * 0.6 * height)
            ax.set_ylim(floor - 0.05 * height, floor + 1.1 * height)
            ax.set_aspect("equal")
            ax.set_title(f"({t[0]:g}, {t[1]:g})", fontsize=9)
        fig.suptitle((title + "\n" if title else "") + f"columns: {axis_names[0]} rising to the right; rows: "
                     f"{axis_names[1]} rising upwards", fontsize=10)
        fig.tight_layout()
        return png(fig)
