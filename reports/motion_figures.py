"""The report's figures drawn from a run's artifacts: the paper's Figure 7b and 7c, walks, root paths, feet.

Every function takes plain inputs -- a loaded model, the run's training features, decoded
motions -- and returns PNG or GIF bytes (:mod:`reports.figure_style`); every random draw is
seeded, so the same artifacts give byte-identical figures.
"""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from reports.figure_style import STYLE, empty_figure, panel_grid, png  # noqa: E402


# -- the paper's figures -------------------------------------------------------------------------

def _projection(model, thetas):
    """Per state: (centre, scale, U) of the standardised top-2 principal axes of its output density.

    The density is pooled over the state's components and the style values ``thetas``; each
    dimension is divided by its pooled standard deviation first, so dimensions in cm (root
    position) do not drown those in radians.
    """
    from sdtg.model import emissions as em

    out = []
    omegas = em.style_design(np.asarray(thetas, dtype=float).reshape(len(thetas), -1))
    for j in range(model.n_states):
        w = model.weights_[j]
        covs = [model.covariances_[j][m].covariance() for m in range(model.n_mix)]
        means = np.array([[model.means_[j, m] @ om for om in omegas] for m in range(model.n_mix)])  # (M, K, D)
        centre = np.einsum("m,mkd->d", w, means) / len(omegas)
        pooled = sum(w[m] * covs[m] for m in range(model.n_mix))
        dev = means - centre
        pooled = pooled + np.einsum("m,mkd,mke->de", w, dev, dev) / len(omegas)
        scale = np.sqrt(np.clip(np.diag(pooled), 1e-300, None))
        corr = pooled / np.outer(scale, scale)
        vals, vecs = np.linalg.eigh(0.5 * (corr + corr.T))
        U = vecs[:, ::-1][:, :2]
        U = U * np.where(U[np.argmax(np.abs(U), axis=0), [0, 1]] < 0, -1.0, 1.0)   # deterministic sign
        out.append((centre, scale, U, covs, vals[::-1][:2] / vals.sum()))
    return out


def viterbi_frames(model, frames) -> list:
    """The training frames of each state: Viterbi-decode every sequence at its own style.

    Parameters
    ----------
    model : StyleHMM
    frames : experiments.training_features.TrainingFeatures

    Returns
    -------
    list of (ndarray (T_j, D), ndarray (T_j, P))
        Per state j, the frames whose Viterbi state is j and their sequences' style vectors.
    """
    seqs = frames.sequences()
    paths = [model.predict(x, th) for x, th in zip(seqs, frames.theta)]
    path = np.concatenate(paths)
    theta = np.repeat(np.asarray(frames.theta, dtype=float).reshape(len(seqs), -1), frames.lengths, axis=0)
    return [(frames.X[path == j], theta[path == j]) for j in range(model.n_states)]


def state_density_figure(model, thetas=(0.0, 1.0), frames=None, n_samples: int = 300, seed: int = 0):
    """Figure 7b as a matplotlib figure (see :func:`state_densities`).

    With ``frames``, panel j's training frames are its only scatter collection
    (``fig.axes[j].collections``), so callers can check which frames were drawn where.
    """
    N, M = model.weights_.shape
    # P >= 2: a scalar theta stands for that value on every dimension; colours follow the first dimension
    P = model.means_.shape[-1] - 1
    thetas = [np.full(P, float(t)) if np.ndim(t) == 0 else np.asarray(t, dtype=float).ravel() for t in thetas]
    proj = _projection(model, thetas)
    colors = plt.get_cmap("coolwarm")(np.linspace(0.05, 0.95, len(thetas)))
    lo, hi = min(float(t[0]) for t in thetas), max(float(t[0]) for t in thetas)
    if frames is not None:
        # Each frame coloured by its style on the same colour scale as the contours.
        points = []
        for Xj, thj in viterbi_frames(model, frames):
            u = (thj[:, 0] - lo) / (hi - lo) if hi > lo else np.full(len(thj), 0.5)
            points.append([(Xj, plt.get_cmap("coolwarm")(0.05 + 0.9 * np.clip(u, 0.0, 1.0)))])
    else:
        points = [[] for _ in range(N)]
        for i, th in enumerate(thetas):
            X, states = model.sample(n_samples * N, np.atleast_1d(th), random_state=seed + i)
            for j in range(N):
                points[j].append((X[states == j], colors[i]))
    ls = ["-", "--", ":", "-."]
    with plt.rc_context(STYLE):
        fig, axes = panel_grid(N, 4, size=(3.6, 3.2))
        for j, ax in enumerate(axes):
            centre, scale, U, covs, frac = proj[j]
            for Xj, color in points[j]:
                Z = ((Xj - centre) / scale) @ U
                if frames is not None:
                    ax.scatter(Z[:, 0], Z[:, 1], s=6, c=color, alpha=0.6, linewidths=0)
                else:
                    ax.plot(Z[:, 0], Z[:, 1], ".", ms=1.5, color=color, alpha=0.35)
            for m in range(M):
                path = []
                for i, th in enumerate(thetas):
                    om = np.append(np.atleast_1d(th), 1.0)
                    mu = ((model.means_[j, m] @ om - centre) / scale) @ U
                    S = U.T @ (covs[m] / np.outer(scale, scale)) @ U
                    vals, vecs = np.linalg.eigh(0.5 * (S + S.T))
                    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
                    for r in (1.0, 2.0):
                        ax.add_patch(Ellipse(mu, 2 * r * math.sqrt(max(vals[1], 0)), 2 * r * math.sqrt(max(vals[0], 0)),
                                             angle=angle, fill=False, color=colors[i], ls=ls[m % 4], lw=1.2))
                    path.append(mu)
                path = np.array(path)
                ax.plot(path[:, 0], path[:, 1], "-", color="k", lw=0.8)
                ax.plot(path[-1, 0], path[-1, 1], ">", color="k", ms=3)
            title = f"state {j + 1}: w = " + ", ".join(f"{w:.2f}" for w in model.weights_[j])
            if frames is not None:
                title += f"; {sum(len(X) for X, _ in points[j])} frames"
            ax.set_title(title)
            ax.set_xlabel(f"principal axis 1 ({100 * frac[0]:.0f}%)")
            ax.set_ylabel(f"principal axis 2 ({100 * frac[1]:.0f}%)")
            ax.autoscale_view()
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=colors[i], label="theta = " + ", ".join(f"{v:g}" for v in th))
                   for i, th in enumerate(thetas)]
        handles += [Line2D([], [], color="0.3", ls=ls[m % 4], label=f"component {m + 1}") for m in range(M)]
        handles.append(Line2D([], [], ls="", marker=".", color="0.4",
                              label="training frames" if frames is not None else "model draws"))
        axes[0].legend(handles=handles, loc="best", fontsize=7)
        fig.tight_layout()
        return fig


def state_densities(model, thetas=(0.0, 1.0), frames=None, n_samples: int = 300, seed: int = 0) -> bytes:
    """Figure 7b: each state's output density on its two principal (standardised) dimensions.

    Per state: 1- and 2-sigma contours of every mixture component at each style value in
    ``thetas`` (colour), the path of each component mean as theta runs between them (the
    axis of W_jm), and dots: with ``frames`` (the run's training features,
    :class:`experiments.training_features.TrainingFeatures`) the training frames whose Viterbi state
    is that state, coloured by their style on the contours' colour scale -- the paper's
    figure; without them (runs older than the artifact) ``n_samples`` draws from the model
    per state at each style (seeded).
    """
    return png(state_density_figure(model, thetas, frames, n_samples, seed))


def _hips_roles(motion):
    """Indices of the (hips, left hip, right hip) joints, or None for a skeleton without those roles."""
    from sdtg.motion.presets import role_map

    try:
        roles = role_map(motion.joint_names)
    except KeyError:
        return None
    return tuple(motion.joint_names.index(roles[r]) for r in ("hips", "l_upleg", "r_upleg"))


def _floor_axes(motion):
    """World positions (T, J, 3) and the walker's forward and left unit vectors in the floor plane (x, z).

    Forward is the hips' main horizontal travel direction (the root joint's when the skeleton's roles
    are unknown; a raw Bandai take's root is a joint on the floor that never moves); for a walk in
    place, the way the hips face (left hip minus right hip is the body's left), else the horizontal
    axis the body spreads least along. Left is forward turned a quarter turn about the up axis (Y),
    ``(f_z, -f_x)``: with Y up, a body facing +Z has its left at +X.
    """
    pos = motion.world_positions()
    hips = _hips_roles(motion)
    root = pos[:, 0 if hips is None else hips[0], [0, 2]]
    travel = root[-1] - root[0]
    f = None
    if np.linalg.norm(travel) > 1e-6 * max(1.0, float(np.abs(root).max())):
        f = travel / np.linalg.norm(travel)
    elif hips is not None:
        # in place: the least-spread axis can be the forward one (arms held out sideways spread the
        # body widest across), so the hips say which way the body faces
        left = (pos[:, hips[1]] - pos[:, hips[2]])[:, [0, 2]].mean(axis=0)
        if np.linalg.norm(left) > 0:
            f = np.array([-left[1], left[0]]) / np.linalg.norm(left)
    if f is None:
        spread = pos[..., [0, 2]].reshape(-1, 2)
        vals, vecs = np.linalg.eigh(np.cov(spread.T))
        f = vecs[:, 0]
    return pos, f, np.array([f[1], -f[0]])


def _side_view(motion):
    """World positions (T, J, 3) -> (forward, up) coordinates: forward = main horizontal travel direction."""
    pos, f, _ = _floor_axes(motion)
    return pos[..., 0] * f[0] + pos[..., 2] * f[1], pos[..., 1]


def _front_view(motion):
    """World positions (T, J, 3) -> (across, up) coordinates as seen from ahead of the walker, facing it:
    ``across`` grows toward the walker's left, which the viewer sees on the right, so the walker's
    right arm is drawn on the left of the picture (as in a photograph taken from the front)."""
    pos, _, left = _floor_axes(motion)
    return pos[..., 0] * left[0] + pos[..., 2] * left[1], pos[..., 1]


def _arm_segments(motion) -> set:
    """Joints whose parent segment belongs to the right arm (highlighted: the paper's style)."""
    from sdtg.motion.presets import role_map

    try:
        roles = role_map(motion.joint_names)
    except KeyError:
        return set()
    names = [roles[r] for r in ("r_upperarm", "r_forearm", "r_hand") if r in roles]
    return {motion.joint_names.index(n) for n in names}


def _draw_poses(ax, motion, across, up, frames, spacing: float, floor: float, height: float, n_slots: int) -> None:
    """Stick figures of ``frames`` side by side (slot ``i`` centred at ``i * spacing``, each on its own
    hips, else its root joint)."""
    parents = motion.skeleton.parents
    arm = _arm_segments(motion)
    hips = _hips_roles(motion)
    centre = 0 if hips is None else hips[0]
    body = _subtree(parents, centre)     # not the bone to a root joint left on the floor (raw Bandai takes)
    for i, t in enumerate(frames):
        x = across[t] - across[t, centre] + i * spacing
        for j, p in enumerate(parents):
            if p >= 0 and p in body:
                ax.plot([x[p], x[j]], [up[t, p], up[t, j]], color="tab:red" if j in arm else "tab:blue",
                        lw=1.8 if j in arm else 1.3, solid_capstyle="round")
    ax.axhline(floor, color="0.75", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(-0.5 * spacing, (n_slots - 0.5) * spacing)
    ax.set_ylim(floor - 0.05 * height, floor + 1.15 * height)
    ax.set_xticks([])
    ax.set_yticks([])
    for sp in ax.spines.values():
        sp.set_visible(False)


def _subtree(parents, top: int) -> set:
    """Joint ``top`` and every joint below it (``parents[j]`` is ``j``'s parent, -1 for a root)."""
    inside = {top}
    for j in range(len(parents)):          # parents precede their children in a BVH skeleton
        if parents[j] in inside:
            inside.add(j)
    return inside


#: Poses the front view of :func:`filmstrips` shows per row (the style holds along the walk; a few suffice).
FRONT_POSES = 3
#: Body heights between the front view's poses: arms held out sideways span about one (the musical walk's do).
FRONT_SPACING = 1.0


def filmstrip_figure(motions, labels, n_poses: int = 6, n_front: int = FRONT_POSES):
    """Figure 7c as a matplotlib figure (see :func:`filmstrips`): per motion, ``axes[2 * i]`` is the
    side view and ``axes[2 * i + 1]`` the front view."""
    with plt.rc_context(STYLE):
        height = max(float(np.ptp(_side_view(m)[1])) or 1.0 for m in motions)
        floor = min(float(_side_view(m)[1].min()) for m in motions)
        side_w, front_w = 0.85 * n_poses, FRONT_SPACING * n_front     # the panels' widths, in body heights
        row_in = 1.9                                               # inches per row; a panel is 1.2 heights tall
        width_in = row_in * (side_w + front_w) / 1.2 * 1.04
        fig, axes = plt.subplots(len(motions), 2, figsize=(width_in, row_in * len(motions)), squeeze=False,
                                 gridspec_kw={"width_ratios": [side_w, front_w]})
        # equal-aspect panels sized to their data (tight_layout cannot place them): margins for the titles only
        fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=1 - 0.22 / len(motions), wspace=0.03,
                            hspace=0.18)
        for (side, front), motion, label in zip(axes, motions, labels):
            fwd, up = _side_view(motion)
            _draw_poses(side, motion, fwd, up, np.linspace(0, len(fwd) - 1, n_poses).round().astype(int),
                        0.85 * height, floor, height, n_poses)
            # above the row, flush left: a label left of an equal-aspect axes was clipped ("heta = 0.25")
            side.set_title(f"{label}: side", loc="left", fontsize=9, pad=2)
            across, up = _front_view(motion)
            # a raised or swung-out arm is a foreshortened stub from the side: the front view shows it
            _draw_poses(front, motion, across, up, np.linspace(0, len(across) - 1, n_front).round().astype(int),
                        FRONT_SPACING * height, floor, height, n_front)
            front.set_title("front", loc="left", fontsize=9, pad=2)
    return fig


def filmstrips(motions, labels, n_poses: int = 6, n_front: int = FRONT_POSES) -> bytes:
    """Figure 7c: stick figures of each motion (one row per style value), seen from the side and from the front.

    Side view: ``n_poses`` poses evenly spaced over the motion, laid side by side, each centred on
    its own root. Front view (beside it, seen from ahead of the walker, so its right arm is on the
    picture's left): ``n_front`` poses the same way -- a style that moves a limb sideways or up
    (a raised hand, a wide arm swing, sway) reads there, where the side view foreshortens it. The right
    arm (the paper's style) is drawn in red, the floor as a grey line.
    """
    if not motions:
        return empty_figure("no synthesised motion")
    return png(filmstrip_figure(motions, labels, n_poses, n_front))


def walk_animation(motions, labels, n_frames: int = 40, fps: float = 10.0, dpi: int = 60) -> bytes:
    """An animated GIF of the motions side by side (one panel per style value), walking in place.

    Uses matplotlib's PillowWriter (Pillow is a dependency of matplotlib).  Frames are
    sampled evenly over the shortest motion.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    if not motions:
        raise ValueError("walk_animation needs at least one motion")
    views = [_side_view(m) for m in motions]
    T = min(len(f) for f, _ in views)
    frames = np.unique(np.linspace(0, T - 1, min(n_frames, T)).round().astype(int))
    height = max(float(np.ptp(u)) or 1.0 for _, u in views)
    floor = min(float(u.min()) for _, u in views)
    from matplotlib.collections import LineCollection

    gap = 1.1 * height     # one axes for all panels (cheap to redraw): panel i is centred at i * gap
    with plt.rc_context(STYLE):
        fig = plt.figure(figsize=(1.6 * len(motions), 2.4))
        ax = fig.add_axes((0, 0, 1, 0.88))
        panels = []
        for i, (motion, label) in enumerate(zip(motions, labels)):
            arm = _arm_segments(motion)
            segs = np.array([(p, j) for j, p in enumerate(motion.skeleton.parents) if p >= 0])
            colors = ["tab:red" if j in arm else "tab:blue" for j in segs[:, 1]]
            lines = LineCollection([], colors=colors, linewidths=2, capstyle="round")
            ax.add_collection(lines)
            panels.append((i * gap, segs, lines))
            fig.text((i + 0.5) / len(motions), 0.93, label, ha="center", va="center")
        ax.axhline(floor, color="0.75", lw=0.8)
        ax.set_xlim(-0.55 * gap, (len(motions) - 0.45) * gap)
        ax.set_ylim(floor - 0.05 * height, floor + 1.1 * height)
        ax.axis("off")

        def draw(t):
            for (fwd, up), (x0, segs, lines) in zip(views, panels):
                x = fwd[t] - fwd[t, 0] + x0
                pts = np.stack([x, up[t]], axis=1)
                lines.set_segments(np.stack([pts[segs[:, 0]], pts[segs[:, 1]]], axis=1))
            return [lines for _, _, lines in panels]

        anim = FuncAnimation(fig, draw, frames=list(frames), blit=False)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "walk.gif"
            anim.save(str(path), writer=PillowWriter(fps=fps), dpi=dpi)
            data = path.read_bytes()
        plt.close(fig)
        return data


# -- motion over time and on the floor -------------------------------------------------------------

def _metres(motion) -> float:
    from sdtg.motion.motion import metres_per_unit

    return float(metres_per_unit(motion.unit))


def root_paths(panels) -> bytes:
    """Top view of the root's path on the floor (m), one panel per structure.

    Parameters
    ----------
    panels : list of (title, thetas, motions)
        Each motion's root path is drawn from the origin, coloured by theta; the legend gives
        its net forward speed (m/s: net horizontal displacement over duration), so a root
        that shuttles in place reads near 0.
    """
    if not panels:
        return empty_figure("no synthesised motion")
    cmap = plt.get_cmap("coolwarm")
    with plt.rc_context(STYLE):
        fig, axes = panel_grid(len(panels), 3, size=(4.2, 3.9))
        for ax, (title, thetas, motions) in zip(axes, panels):
            lo, hi = min(thetas), max(thetas)
            for th, motion in zip(thetas, motions):
                p = motion.world_positions()[:, 0] * _metres(motion)
                xz = p[:, [0, 2]] - p[0, [0, 2]]
                duration = max((len(p) - 1) * motion.frame_time, 1e-12)
                speed = float(np.hypot(*xz[-1]) / duration)
                color = cmap(0.05 + 0.9 * ((th - lo) / (hi - lo) if hi > lo else 0.5))
                ax.plot(xz[:, 0], xz[:, 1], "-", lw=1.4, color=color, label=f"theta {th:g}: {speed:.2f} m/s")
                ax.plot(xz[-1, 0], xz[-1, 1], "o", ms=3.5, color=color)
            ax.plot(0, 0, "k+", ms=8)
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, lw=0.4, alpha=0.5)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("z (m)")
            ax.set_title(title)
            ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        return png(fig)


def foot_heights(motion):
    """Per foot (``l_foot``, ``r_foot`` roles): (time s, height above its own floor cm, contact mask).

    The floor of a foot is its :data:`sdtg.motion.styles.FLOOR_QUANTILE` height quantile over
    the motion (so the ankle's height above the ground cancels); contact is the footfall runs
    of :func:`sdtg.motion.styles.footfalls` (height and horizontal speed thresholds).
    """
    from sdtg.motion import styles
    from sdtg.motion.presets import role_map

    roles = role_map(motion.joint_names)
    pos = motion.world_positions() * _metres(motion)
    t = np.arange(len(pos)) * motion.frame_time
    out = {}
    for side, role in (("left", "l_foot"), ("right", "r_foot")):
        y = pos[:, motion.joint_names.index(roles[role]), 1]
        h = 100.0 * (y - np.quantile(y, styles.FLOOR_QUANTILE))
        f = styles.footfalls(motion, side)
        contact = np.zeros(len(y), dtype=bool)
        for a, b in zip(f.start, f.stop):
            contact[a:b] = True
        out[side] = (t, h, contact)
    return out


def foot_contact(motions) -> bytes:
    """Foot height (cm above each foot's own floor) over time with detected contact shaded, one
    panel per (label, motion); both feet per panel, same axes across panels, each cut to the
    duration of the shortest motion so their steps compare."""
    if not motions:
        return empty_figure("no motion")
    span = min((m.n_frames - 1) * m.frame_time for _, m in motions)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(len(motions), 1, figsize=(11, 2.6 * len(motions)), squeeze=False, sharex=True,
                                 sharey=True)
        colors = {"left": "tab:blue", "right": "tab:red"}
        for ax, (label, motion) in zip(axes[:, 0], motions):
            try:
                feet = foot_heights(motion)
            except (KeyError, ValueError) as e:
                ax.text(0.5, 0.5, f"feet not found: {e}", ha="center", va="center", transform=ax.transAxes)
                continue
            for side, (t, h, contact) in feet.items():
                keep = t <= span + 1e-9
                t, h, contact = t[keep], h[keep], contact[keep]
                ax.plot(t, h, color=colors[side], lw=1.3, label=f"{side} foot")
                ax.fill_between(t, 0, 1, where=contact, color=colors[side], alpha=0.12, step="mid",
                                transform=ax.get_xaxis_transform(), lw=0)
            ax.set_title(f"{label}: shaded = contact detected (left blue, right red)")
            ax.set_ylabel("height (cm)")
            ax.legend(loc="upper right", fontsize=8.5)
        axes[-1, 0].set_xlabel(f"time (s), first {span:.1f} s of each motion")
        fig.tight_layout()
        return png(fig)
