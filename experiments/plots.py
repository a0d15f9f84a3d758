"""Figures logged with every run (matplotlib, Agg backend: no display needed).

- :func:`stick_figures`: a filmstrip of stick figures, one row per synthesised style value
  (the paper's Figure 7c layout), seen from the side (Z forward, Y up).
- :func:`learning_curve`: log-likelihood per frame against EM iteration, and seconds per
  iteration.
- :func:`root_top_view`: the root's path seen from above, synthesis beside the training takes,
  each turned so it sets off along +Z (a walk that curves bends away from the others).
- :func:`ankle_heights`: each ankle's height above the captures' floor over time, synthesis
  against the training takes (stance plateaus, swing shape, stomps and sinking).
"""
from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def stick_figures(motions, labels, path: Path, n_poses: int = 6, title: str = "") -> Path:
    """Save a filmstrip: ``len(motions)`` rows of ``n_poses`` evenly spaced frames.

    Parameters
    ----------
    motions : list of sdtg.motion.Motion
    labels : list of str
        Row labels (e.g. ``"theta = 0.25"``).
    path : Path
        PNG destination.
    n_poses : int
        Frames drawn per row, evenly spaced over the motion.
    title : str
    """
    from matplotlib.collections import LineCollection

    rows = max(len(motions), 1)
    fig, axes = plt.subplots(rows, 1, figsize=(2.0 * n_poses, 2.4 * rows), squeeze=False)
    for ax, motion, label in zip(axes[:, 0], motions, labels):
        pos = motion.world_positions()
        parents = motion.skeleton.parents
        child = np.flatnonzero(parents >= 0)
        frames = np.linspace(0, len(pos) - 1, n_poses).round().astype(int)
        # Poses side by side, each centred on its own root, spaced by the body's height.
        height = float(np.ptp(pos[..., 1])) or 1.0
        p = pos[frames]                                              # (n_poses, J, 3)
        x = p[:, :, 2] - p[:, :1, 2] + (np.arange(n_poses) * 0.9 * height)[:, None]
        y = p[:, :, 1]
        segs = np.stack([np.stack([x[:, parents[child]], y[:, parents[child]]], -1),
                         np.stack([x[:, child], y[:, child]], -1)], axis=2).reshape(-1, 2, 2)
        ax.add_collection(LineCollection(segs, colors="tab:blue", linewidths=1.5))
        ax.plot(x.ravel(), y.ravel(), ".", color="k", ms=2)
        ax.set_xlim(x.min() - 0.3 * height, x.max() + 0.3 * height)
        ax.set_ylim(min(0.0, y.min()) - 5, y.max() + 5)
        ax.set_aspect("equal")
        ax.axhline(float(pos[..., 1].min()), color="0.7", lw=0.8)
        # No ticks: tick labels cost most of the drawing time, and the poses carry no scale.
        ax.axis("off")
        ax.set_title(label, loc="left", fontsize=9, pad=2)     # above the row, not over its first pose
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(left=0.05, right=0.98, bottom=0.03, top=0.92 if title else 0.97, hspace=0.35)
    fig.savefig(path, dpi=60)
    plt.close(fig)
    return path


def learning_curve(history, n_frames: int, path: Path, title: str = "", failure: str = "") -> Path:
    """Save the EM learning curve from ``StyleHMM.history_`` records.

    Parameters
    ----------
    history : list of dict
        Records with ``iter``, ``log_likelihood``, ``seconds``.
    n_frames : int
        Training frames (the curve is per frame, comparable across data sizes).
    path : Path
    title : str
    failure : str
        Outcome to print on the figure when the fit failed.
    """
    it = np.array([h["iter"] for h in history], dtype=float)
    ll = np.array([h["log_likelihood"] for h in history], dtype=float) / max(n_frames, 1)
    sec = np.array([h["seconds"] for h in history], dtype=float)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.2))
    a1.plot(it, ll, "o-", ms=3)
    a1.set_xlabel("EM iteration")
    a1.set_ylabel("log-likelihood per frame")
    a2.plot(it, sec, "s-", ms=3, color="tab:gray")
    a2.set_xlabel("EM iteration")
    a2.set_ylabel("seconds")
    if failure:
        a1.text(0.02, 0.05, failure, transform=a1.transAxes, color="tab:red", fontsize=8, wrap=True)
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.16, top=0.86 if title else 0.95, wspace=0.3)
    fig.savefig(path, dpi=72)
    plt.close(fig)
    return path


def _set_off_along_z(xz: np.ndarray, fps: float, period_s: float) -> np.ndarray:
    """Floor path ``xz`` (T, 2) from the origin, turned so its first cycle's chord points along +Z."""
    xz = xz - xz[0]
    w = int(np.clip(round(period_s * fps), 1, len(xz) - 1)) if len(xz) > 1 else 0
    chord = xz[w] - xz[0] if w else np.zeros(2)
    if np.hypot(*chord) < 1e-9:
        return xz
    a = np.arctan2(chord[0], chord[1])                   # heading from +Z toward +X
    c, s = np.cos(a), np.sin(a)
    return xz @ np.array([[c, s], [-s, c]])


def root_top_view(motions, labels, path: Path, title: str = "", training=None, training_labels=None,
                  period_s: float = 1.0) -> Path:
    """Save the root's path on the floor (top view, X across, Z forward), one line per motion.

    Synthesised motions are solid, training takes dashed.  Each path starts at the origin and is
    turned so its first ``period_s`` (about one gait cycle) heads along +Z: a straight walk then
    runs up the vertical axis, a curving one bends away from it, and their lengths compare (a
    walk that shuttles in place shows as a short scribble).  The legend gives each motion's net
    forward speed (m/s) and its heading change per 10 m (:func:`sdtg.metrics.gait.path_turning`).
    """
    from sdtg.metrics.gait import path_turning

    fig, ax = plt.subplots(figsize=(6.0, 6.5))
    groups = [(motions, labels, "-")]
    if training:
        groups.append((training, training_labels or [f"training {i}" for i in range(len(training))], "--"))
    for items, names, style in groups:
        for motion, label in zip(items, names):
            p = motion.world_positions()[:, 0]
            xz = _set_off_along_z(p[:, [0, 2]] * _metres(motion), motion.fps, period_s)
            turn = path_turning(p, motion.fps, motion.unit, period_s=period_s)
            speed = turn["net_speed_m_s"]
            heading = turn["heading_change_deg_per_10m"]
            # long synthesis labels wrapped, so the legend (below the axes) is not cut at the figure's edge
            ax.plot(xz[:, 0], xz[:, 1], style, lw=1.4,
                    label=textwrap.fill(f"{label} ({speed:.2f} m/s, {heading:.0f} deg/10 m)", 70))
            ax.plot(xz[-1, 0], xz[-1, 1], "o", ms=3, color=ax.lines[-1].get_color())
    ax.set_xlabel("x (m), across the first cycle's direction")
    ax.set_ylabel("z (m), along it")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1))
    ax.set_title(textwrap.fill(title or "root path, top view", 70), fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return path


def ankle_heights(motions, labels, path: Path, floor, unit, title: str = "", seconds: float = 4.0,
                  contacts=None, penetration_cm: float = 1.0) -> Path:
    """Save each ankle's height above the captures' floor over time, one panel per motion.

    Left ankle solid, right dashed; contact frames shaded in two strips 4-5 cm (left) and
    2.5-3.5 cm (right) below the floor; the floor at 0 and the penetration line ``-penetration_cm`` dotted.  All panels
    share the height axis, so a synthesis' swing clearance, plateau height and drops read
    against the takes' directly.  Only the first ``seconds`` are drawn (about three cycles: a
    swing's shape, not the whole run).

    Parameters
    ----------
    motions : list of Motion
        E.g. the training takes then the synthesis at a few thetas; each with ``l_foot`` and
        ``r_foot`` roles.
    labels : list of str
    path : Path
    floor : array_like, shape (2,)
        Left and right ankle floor in ``unit`` (the captures'; ``GaitReference.floor``).
    unit : str or float
        The motions' length unit.
    title : str
    seconds : float
    contacts : list of ndarray (T, 2) of bool, optional
        Per motion, the contacts to shade.
    penetration_cm : float
    """
    from sdtg.motion.motion import metres_per_unit
    from sdtg.motion.presets import role_map

    s = 100.0 * metres_per_unit(unit)
    floor_cm = np.asarray(floor, dtype=float) * s
    rows = max(len(motions), 1)
    fig, axes = plt.subplots(rows, 1, figsize=(8.0, 1.6 * rows + 0.6), squeeze=False, sharex=True, sharey=True)
    for k, (ax, motion, label) in enumerate(zip(axes[:, 0], motions, labels)):
        roles = role_map(motion.joint_names)
        P = motion.world_positions()
        n = min(motion.n_frames, int(round(seconds * motion.fps)) + 1)
        t = np.arange(n) * motion.frame_time
        for side, (role, style) in enumerate((("l_foot", "-"), ("r_foot", "--"))):
            h = P[:n, motion.joint_names.index(roles[role]), 1] * s - floor_cm[side]
            ax.plot(t, h, style, lw=1.2, color="tab:blue" if side == 0 else "tab:orange",
                    label="left ankle" if side == 0 else "right ankle")
            if contacts is not None:
                c = np.asarray(contacts[k])[:n, side]
                ax.fill_between(t, -5.0 + 1.5 * side, -4.0 + 1.5 * side, where=c, step="mid", alpha=0.25,
                                color="tab:blue" if side == 0 else "tab:orange", lw=0)
        ax.axhline(0.0, color="0.4", lw=0.8)
        ax.axhline(-penetration_cm, color="tab:red", lw=0.8, ls=":")
        ax.text(0.005, 0.95, label, transform=ax.transAxes, fontsize=8, va="top")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_ylabel("cm")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title or "ankle height above the captures' floor (shaded: contact; dotted: 1 cm below the floor)",
                 fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _metres(motion) -> float:
    from sdtg.motion.motion import metres_per_unit

    return float(metres_per_unit(motion.unit))


def style_path_figure(record: dict, path: Path) -> Path:
    """Requested against measured style per cycle along a style-path walk (``style_path.json``), one panel per measure."""
    from sdtg.motion.styles import measure_unit

    measures = record["measures"]
    requested, measured = np.asarray(record["requested"]), np.asarray(record["measured"])
    cycles = np.arange(1, record["n_cycles"] + 1)
    fig, axes = plt.subplots(1, len(measures), figsize=(4.2 * len(measures), 3.0), squeeze=False)
    for p, (ax, m) in enumerate(zip(axes[0], measures)):
        unit = measure_unit(m)
        scale, shown = (100.0, "cm") if unit == "m" else (1.0, unit)
        ax.plot(cycles, requested[:, p] * scale, "k--", label="requested")
        ax.plot(cycles, measured[:, p] * scale, "o-", label="measured, theta ramp")
        if "calibrated_measured" in record:
            ax.plot(cycles, np.asarray(record["calibrated_measured"])[:, p] * scale, "s-",
                    label="measured, calibrated request")
        ax.set_xlabel("gait cycle")
        ax.set_ylabel(f"{m.replace('_', ' ')} ({shown})")
    axes[0, 0].legend(frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)
    return path
