"""Foot height and contact over time: one figure, arrays in, PNG out (no sdtg imports).

Used by tools/calibration/calibrate_contacts.py; the report can call it on any motion's feet.
"""
from __future__ import annotations

import numpy as np


def plot_foot_contacts(time_s, heights_cm, speeds_cm_s, contacts, names, path, *, title="",
                       height_threshold_cm=None, speed_threshold_cm_s=None, skating=None):
    """Two stacked panels sharing the time axis: height above each foot's own floor, and speed;
    contact frames shaded per foot (one colour per foot), skating frames marked in red.

    Parameters
    ----------
    time_s : array_like, shape (T,)
    heights_cm : array_like, shape (T, F)
        Height of each foot joint above its own floor, cm.
    speeds_cm_s : array_like, shape (T, F)
        Speed of each foot joint, cm/s.
    contacts : array_like of bool, shape (T, F)
    names : sequence of str, length F
    path : str or Path
        PNG to write.
    title : str
    height_threshold_cm, speed_threshold_cm_s : float, optional
        Drawn as dashed lines.
    skating : array_like of bool, shape (T,), optional
        Frames counted as skating; marked on the speed panel.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(time_s, float)
    h = np.asarray(heights_cm, float)
    v = np.asarray(speeds_cm_s, float)
    c = np.asarray(contacts, bool)
    F = h.shape[1]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(F + 1, 1, figsize=(12, 2.0 * (F + 1) + 0.6), sharex=True,
                             gridspec_kw={"height_ratios": [1.0] * F + [1.4]})
    dt = np.median(np.diff(t)) if len(t) > 1 else 1.0
    for f in range(F):
        ax = axes[f]
        col = colours[f % len(colours)]
        ax.plot(t, h[:, f], color=col, lw=1.4)
        ax.fill_between(t, 0, 1, where=c[:, f], transform=ax.get_xaxis_transform(), color=col, alpha=0.18,
                        step="mid", lw=0)
        if height_threshold_cm is not None:
            ax.axhline(height_threshold_cm, color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"{names[f]}\nheight (cm)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.text(0.995, 0.92, f"contact {c[:, f].mean():.0%} of frames (shaded)", transform=ax.transAxes,
                ha="right", va="top", fontsize=9)
    ax = axes[-1]
    for f in range(F):
        ax.plot(t, v[:, f], color=colours[f % len(colours)], lw=1.2, label=names[f])
    if speed_threshold_cm_s is not None:
        ax.axhline(speed_threshold_cm_s, color="k", ls="--", lw=0.8, label="contact speed bound")
    if skating is not None and np.any(skating):
        s = np.asarray(skating, bool)
        ax.plot(t[s], np.zeros(s.sum()), "|", color="red", ms=14, mew=2, label="skating frame")
    ax.set_ylim(0, np.percentile(v, 99) * 1.1 if v.size else 1)
    ax.set_ylabel("speed (cm/s)", fontsize=10)
    ax.set_xlabel("time (s)", fontsize=10)
    ax.set_xlim(t[0] - dt / 2, t[-1] + dt / 2)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=9, ncol=F + 2)
    if title:
        fig.suptitle(title, fontsize=12)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_foot_lock(time_s, forward_raw_cm, forward_locked_cm, contacts, names, root_height_raw_cm,
                   root_height_locked_cm, path, *, title=""):
    """Before/after a foot lock: each ankle's position along the walking direction (contacts
    shaded: a planted foot is a flat line), and the root's height (how far it was lowered).

    Parameters
    ----------
    time_s : array_like, shape (T,)
    forward_raw_cm, forward_locked_cm : array_like, shape (T, F)
        Ankle positions along the walking direction, cm, before and after.
    contacts : array_like of bool, shape (T, F)
    names : sequence of str, length F
    root_height_raw_cm, root_height_locked_cm : array_like, shape (T,)
    path : str or Path
        PNG to write.
    title : str
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(time_s, float)
    raw, locked = np.asarray(forward_raw_cm, float), np.asarray(forward_locked_cm, float)
    c = np.asarray(contacts, bool)
    F = raw.shape[1]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(F + 1, 1, figsize=(12, 2.3 * F + 2.2), sharex=True)
    for f in range(F):
        ax = axes[f]
        col = colours[f % len(colours)]
        ax.fill_between(t, 0, 1, where=c[:, f], transform=ax.get_xaxis_transform(), color=col, alpha=0.15,
                        step="mid", lw=0, label="contact")
        ax.plot(t, raw[:, f], color="0.55", lw=1.2, ls="--", label="before")
        ax.plot(t, locked[:, f], color=col, lw=1.6, label="after foot_lock")
        ax.set_ylabel(f"{names[f]}\nforward (cm)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=9)
    ax = axes[-1]
    ax.plot(t, root_height_raw_cm, color="0.55", ls="--", lw=1.2, label="before")
    ax.plot(t, root_height_locked_cm, color="k", lw=1.4, label="after foot_lock")
    ax.set_ylabel("root height (cm)", fontsize=10)
    ax.set_xlabel("time (s)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=12)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
