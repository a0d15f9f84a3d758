"""The report's figures (matplotlib, Agg backend), returned as PNG or GIF bytes.

Every function takes plain inputs -- the run table of :mod:`reports.collect`, a loaded
model, decoded motions -- and returns bytes, so figures are easy to test and embed.  PNGs
are written without a software/date stamp and every random draw is seeded, so the same
runs give byte-identical figures.

Aggregation follows :mod:`reports.stats`: bars are means over seeds of per-seed means,
error bars the t-interval over seeds.
"""
from __future__ import annotations

import io
import math
import tempfile
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from reports.collect import metric, thetas_of  # noqa: E402
from reports.stats import seed_estimate  # noqa: E402

DPI = 100
_STYLE = {"font.size": 11, "axes.titlesize": 11, "axes.labelsize": 11, "legend.fontsize": 9.5,
          "xtick.labelsize": 10, "ytick.labelsize": 10, "axes.spines.top": False, "axes.spines.right": False}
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


def _empty(message: str, size=(6, 1.2)) -> bytes:
    with plt.rc_context(_STYLE):
        fig, ax = plt.subplots(figsize=size)
        ax.axis("off")
        ax.text(0.5, 0.5, message, ha="center", va="center", color="0.3", wrap=True)
        return png(fig)


def _grid(n: int, ncols: int = 4, size=(3.0, 2.4), layout=None):
    ncols = max(1, min(ncols, n))
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False,
                             layout=layout)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    return fig, axes.ravel()[:n]


# -- when a figure has nothing to show ------------------------------------------------------------
# Each returns the one-line reason the report prints instead of the figure, or None to draw it.

def _values(runs: pd.DataFrame, column: str) -> np.ndarray:
    if column not in runs:
        return np.zeros(0)
    v = pd.to_numeric(runs[column], errors="coerce").to_numpy(dtype=float)
    return v[np.isfinite(v)]


def heatmap_omission(runs: pd.DataFrame):
    runs = runs[~runs["crashed"]]
    Ns, Ms = sorted(set(runs["N"].dropna().astype(int))), sorted(set(runs["M"].dropna().astype(int)))
    if len(Ns) <= 1 and len(Ms) <= 1:
        cfg = f"N = {Ns[0]}, M = {Ms[0]}" if Ns and Ms else "no (N, M)"
        return (f"the sweep has one configuration ({cfg}), so every heatmap would be a single cell; the table "
                "below gives the failure counts.")
    return None


def skate_omission(runs: pd.DataFrame):
    if not len(_values(runs, metric("skate_ratio_synth"))) and not len(_values(runs, metric("skate_ratio_train"))):
        return "no run tracked a skate ratio."
    return None


def penetration_omission(runs: pd.DataFrame):
    cols = [metric(c) for c in ("penetration_max_cm", "penetration_ratio", "penetration_max_cm_train",
                                "penetration_ratio_train")]
    every = np.concatenate([_values(runs[runs["ok"]] if "train" not in c else runs, c) for c in cols])
    if not every.size:
        return "no run tracked penetration."
    if np.all(every == 0):
        return ("no synthesised or training motion penetrates at all (every depth and share is 0); the table "
                "confirms it.")
    return None


def cost_omission(runs: pd.DataFrame):
    ok = runs[~runs["crashed"]]
    varying = ok["N"].nunique() > 1 or any(
        c in ok and pd.to_numeric(ok[c], errors="coerce").nunique() > 1
        for c in (metric("n_features"), metric("n_train_frames")))
    if not varying:
        return ("every run has the same N, D and T, so seconds per iteration has nothing to be plotted against "
                "(one point per structure); the table gives it per structure.")
    return None


# -- tables of runs ------------------------------------------------------------------------------

def singularity_heatmaps(runs: pd.DataFrame) -> bytes:
    """Fit-failure rate per structure (panel) x n_states (rows) x n_mix (columns), over seeds.

    Cells are annotated ``failed / runs``; crashed runs are left out.
    """
    runs = runs[~runs["crashed"]]
    labels = list(dict.fromkeys(runs["label"]))
    if not labels:
        return _empty("no runs")
    Ns = sorted(set(runs["N"].dropna().astype(int)))
    Ms = sorted(set(runs["M"].dropna().astype(int)))
    with plt.rc_context(_STYLE):
        fig, axes = _grid(len(labels), 4, size=(1.9 + 0.35 * len(Ms), 1.5 + 0.3 * len(Ns)), layout="constrained")
        image = None
        for ax, lab in zip(axes, labels):
            g = runs[runs["label"] == lab]
            rate = np.full((len(Ns), len(Ms)), np.nan)
            for i, n in enumerate(Ns):
                for j, m in enumerate(Ms):
                    cell = g[(g["N"] == n) & (g["M"] == m)]
                    if len(cell):
                        rate[i, j] = cell["failed"].mean()
                        ax.text(j, i, f"{int(cell['failed'].sum())}/{len(cell)}", ha="center", va="center",
                                fontsize=9, color="white" if rate[i, j] > 0.6 else "black")
            image = ax.pcolormesh(np.arange(len(Ms) + 1) - 0.5, np.arange(len(Ns) + 1) - 0.5,
                                  np.ma.masked_invalid(rate), cmap="Reds", vmin=0, vmax=1,
                                  edgecolors="0.75", linewidth=0.5)
            ax.set_xlim(-0.5, len(Ms) - 0.5)
            ax.set_ylim(len(Ns) - 0.5, -0.5)          # first N on top, as in a table
            for side in ("top", "right"):
                ax.spines[side].set_visible(True)
            ax.set_xticks(range(len(Ms)), [str(m) for m in Ms])
            ax.set_yticks(range(len(Ns)), [str(n) for n in Ns])
            ax.set_xlabel("n_mix M")
            ax.set_ylabel("n_states N")
            ax.set_title(lab)
        fig.colorbar(image, ax=list(axes), shrink=0.8, label="fit-failure rate")
        return png(fig)


def _bars(ax, runs, labels, column, colors, train_column=None, ylabel=""):
    ok = runs[runs["ok"]]
    xs, means, errs = [], [], []
    for i, lab in enumerate(labels):
        e = seed_estimate(ok[ok["label"] == lab], column)
        xs.append(i)
        means.append(e.mean if e.n else np.nan)
        errs.append([e.mean - e.lo, e.hi - e.mean] if e.has_interval else [0.0, 0.0])
    errs = np.array(errs).T if errs else None
    ax.bar(xs, np.nan_to_num(means), yerr=errs, color=[colors[lab] for lab in labels], capsize=3)
    for x, v in zip(xs, means):
        if not np.isfinite(v):   # inside the axes, clear of the tick labels
            ax.text(x, 0.5, "no\nusable\nfit", ha="center", va="center", fontsize=8.5, color="0.4",
                    transform=ax.get_xaxis_transform())
    if train_column is not None and train_column in runs:
        tr = seed_estimate(runs, train_column)
        if tr.n:
            ax.axhline(tr.mean, color=TRAIN_COLOR, ls="--", lw=1.2, label="training takes")
            ax.legend(loc="upper right")
    ax.set_xticks(xs, labels, rotation=30, ha="right")
    ax.set_ylabel(ylabel)


def skate(runs: pd.DataFrame) -> bytes:
    """Foot skate of the synthesised motion per structure and against PCA k, beside the training motion's."""
    labels = list(dict.fromkeys(runs["label"]))
    colors = palette(labels)
    pca = runs[(runs["structure"] == "pca") & runs["ok"]]
    ks = sorted(set(pca["k"].dropna()))
    with plt.rc_context(_STYLE):
        fig, axes = plt.subplots(1, 3 if len(ks) >= 2 else 2, figsize=(13 if len(ks) >= 2 else 9, 3.8))
        _bars(axes[0], runs, labels, metric("skate_ratio_synth"), colors, metric("skate_ratio_train"),
              "share of frames skating")
        axes[0].set_title("skate ratio")
        _bars(axes[1], runs, labels, metric("slide_speed_cm_s_synth"), colors, metric("slide_speed_cm_s_train"),
              "sliding speed (cm/s)")
        axes[1].set_title("mean sliding speed in contact")
        if len(ks) >= 2:    # against k only where the sweep has two k or more
            ax = axes[2]
            est = [seed_estimate(pca[pca["k"] == k], metric("skate_ratio_synth")) for k in ks]
            mean = np.array([e.mean for e in est])
            err = np.array([[e.mean - e.lo, e.hi - e.mean] if e.has_interval else [0, 0] for e in est]).T
            ax.errorbar(ks, mean, yerr=err, marker="o", capsize=3, color=colors.get(f"pca{ks[0]:g}", "C0"),
                        label="pca (synthesised)")
            tr = seed_estimate(runs, metric("skate_ratio_train"))
            if tr.n:
                ax.axhline(tr.mean, color=TRAIN_COLOR, ls="--", lw=1.2, label="training takes")
            dtg = runs[(runs["structure"] == "dtg") & runs["ok"]]
            d = seed_estimate(dtg, metric("skate_ratio_synth"))
            if d.n:
                ax.axhline(d.mean, color=colors.get("dtg", "C3"), ls=":", lw=1.5, label="dtg (synthesised)")
            ax.set_xscale("log")
            ax.set_xticks(ks, [f"{k:g}" for k in ks])
            ax.minorticks_off()
            ax.legend(loc="best")
            ax.set_xlabel("PCA components k")
            ax.set_ylabel("share of frames skating")
            ax.set_title("skate ratio against PCA k")
        fig.tight_layout()
        return png(fig)


def style_vs_theta(runs: pd.DataFrame, measure: str = "style measure", scale: float = 1.0, unit: str = "") -> bytes:
    """Style measure (times ``scale``, in ``unit``) of the synthesised motion against theta per
    structure, beside the linear target; a second row gives the forward speed against its target
    where the runs track it (``synth_speed/``).  Runs whose synthesis failed the plausibility
    checks (``implausible_thetas > 0``) are drawn grey and left out of the mean."""
    ok = runs[runs["ok"]]
    labels = list(dict.fromkeys(ok["label"]))
    measures = thetas_of(ok, "synth_measure/")
    if not labels or not measures:
        return _empty("no usable run carries per-theta style measures")
    colors = palette(list(dict.fromkeys(runs["label"])))
    name = str(measure).replace("_", " ")
    rows = [("synth_measure/", "synth_target/", f"{name} ({unit})" if unit else name, scale)]
    if thetas_of(ok, "synth_speed/"):
        rows.append(("synth_speed/", "synth_speed_target/", "forward speed (m/s)", 1.0))
    implaus = pd.to_numeric(ok.get(metric("implausible_thetas"), pd.Series(np.nan, index=ok.index)),
                            errors="coerce") > 0
    with plt.rc_context(_STYLE):
        ncols = min(len(labels), 4)
        nblocks = math.ceil(len(labels) / ncols)
        fig, axes = plt.subplots(len(rows) * nblocks, ncols, figsize=(3.4 * ncols, 2.9 * len(rows) * nblocks),
                                 squeeze=False)
        for ax in axes.ravel():
            ax.axis("off")
        for i, lab in enumerate(labels):
            g = ok[ok["label"] == lab]
            bad = implaus[g.index]
            for r, (prefix, tprefix, ylabel, sc) in enumerate(rows):
                ax = axes[(i // ncols) * len(rows) + r, i % ncols]
                ax.axis("on")
                cols = thetas_of(g, prefix)
                targets = dict(thetas_of(g, tprefix))
                th = np.array([t for t, _ in cols])
                for idx, row in g.iterrows():
                    y = pd.to_numeric(pd.Series([row[c] for _, c in cols]), errors="coerce").to_numpy(float) * sc
                    ax.plot(th, y, color="0.6" if bad[idx] else colors[lab], alpha=0.8 if bad[idx] else 0.35,
                            lw=0.9, ls=":" if bad[idx] else "-")
                good = g[~bad]
                if not good.empty:
                    ax.plot(th, [seed_estimate(good, c).mean * sc for _, c in cols], "o-", color=colors[lab], lw=1.8,
                            ms=3.5, label="synthesised (mean, plausible runs)" if implaus.any()
                            else "synthesised (mean)")
                if all(t in targets for t in th):
                    ax.plot(th, [seed_estimate(g, targets[t]).mean * sc for t in th], "k--", lw=1.2,
                            label="linear target")
                n_bad = int(bad.sum())
                ax.set_title(f"{lab}: {len(g)} runs" + (f", {n_bad} implausible" if n_bad else ""))
                ax.set_xlabel("theta (style value)")
                ax.set_ylabel(ylabel)
                if prefix == "synth_speed/":
                    # From 0: a root that does not walk (speed near 0) must read as such, and a 0.1%
                    # wobble must not fill the axis.
                    top = max([abs(v) for line in ax.get_lines() for v in line.get_ydata()
                               if np.isfinite(v)] or [1.0])
                    ax.set_ylim(0, 1.15 * top)
        handles, names = axes.ravel()[0].get_legend_handles_labels()
        from matplotlib.lines import Line2D

        if implaus.any():        # a legend entry only for what the figure shows
            handles.append(Line2D([], [], color="0.6", ls=":", lw=0.9))
            names.append("implausible synthesis (not scored)")
        handles.append(Line2D([], [], color="0.3", alpha=0.35, lw=0.9))
        names.append("one run (seed)")
        fig.legend(handles, names, loc="lower center", ncol=len(names), frameon=False)
        fig.tight_layout(rect=(0, 0.07 if len(rows) * nblocks < 3 else 0.03, 1, 1))
        return png(fig)


def strip(runs: pd.DataFrame, columns: list, titles: list, ylabel: str) -> bytes:
    """One panel per column: each usable run a dot per structure, the seed mean a bar.

    A panel whose values spread far beyond their inter-quartile range (a diverging
    structure) switches to a symmetric-log axis so the rest stay readable.
    """
    ok = runs[runs["ok"]]
    labels = list(dict.fromkeys(runs["label"]))
    colors = palette(labels)
    with plt.rc_context(_STYLE):
        fig, axes = plt.subplots(1, len(columns), figsize=(4.8 * len(columns), 3.2), squeeze=False)
        for ax, col, title in zip(axes[0], columns, titles):
            every = []
            for i, lab in enumerate(labels):
                g = ok[ok["label"] == lab]
                v = pd.to_numeric(g[col], errors="coerce").to_numpy(dtype=float) if col in g else np.zeros(0)
                fin = np.isfinite(v)
                if fin.any():
                    offset = np.linspace(-0.2, 0.2, fin.sum()) if fin.sum() > 1 else np.zeros(1)
                    ax.plot(i + offset, v[fin], "o", ms=3, color=colors[lab], alpha=0.7)
                    ax.hlines(seed_estimate(g, col).mean, i - 0.3, i + 0.3, color="k", lw=1.5)
                    every.extend(v[fin])
                else:
                    ax.text(i, 0.5, "no\nusable\nfit", ha="center", va="center", fontsize=8.5, color="0.4",
                            transform=ax.get_xaxis_transform())
            if len(every) >= 4:
                q1, q3 = np.percentile(every, [25, 75])
                iqr = max(q3 - q1, 1e-12)
                if np.ptp(every) > 20 * iqr:
                    ax.set_yscale("symlog", linthresh=max(1.0, float(np.median(np.abs(every)))))
                    title += " (symmetric log scale)"
            ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
            ax.set_xlim(-0.6, len(labels) - 0.4)     # room for a "no usable fit" label at either end
            ax.set_title(title)
            ax.set_ylabel(ylabel)
        fig.tight_layout()
        return png(fig)


def penetration(runs: pd.DataFrame) -> bytes:
    """Arm-leg capsule penetration of the synthesised motion per structure, beside the training motion's."""
    labels = list(dict.fromkeys(runs["label"]))
    colors = palette(labels)
    with plt.rc_context(_STYLE):
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
        _bars(axes[0], runs, labels, metric("penetration_max_cm"), colors, metric("penetration_max_cm_train"), "cm")
        axes[0].set_title("maximum penetration depth")
        _bars(axes[1], runs, labels, metric("penetration_ratio"), colors, metric("penetration_ratio_train"),
              "fraction of frames")
        axes[1].set_title("frames with any penetration")
        fig.tight_layout()
        return png(fig)


def cost(runs: pd.DataFrame) -> bytes:
    """Seconds per EM iteration against n_states N, and against D (pose dims) and T (training
    frames) where the sweep varies them."""
    ok = runs[~runs["crashed"]]
    labels = list(dict.fromkeys(runs["label"]))
    colors = palette(labels)
    col = metric("seconds_per_iter")
    panels = [("N", "n_states N")]
    for xcol, xlabel in ((metric("n_features"), "pose dimension D"), (metric("n_train_frames"), "training frames T")):
        if xcol in ok and pd.to_numeric(ok[xcol], errors="coerce").nunique() > 1:
            panels.append((xcol, xlabel))
    with plt.rc_context(_STYLE):
        fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels) + 1.5, 3.2), squeeze=False)
        axes = axes[0]
        for ax, (xcol, xlabel) in zip(axes, panels):
            for lab in labels:
                g = ok[ok["label"] == lab]
                if col not in g or xcol not in g:
                    continue
                x = pd.to_numeric(g[xcol], errors="coerce").to_numpy(dtype=float)
                y = pd.to_numeric(g[col], errors="coerce").to_numpy(dtype=float)
                fin = np.isfinite(x) & np.isfinite(y) & (y > 0)
                if fin.any():
                    ax.plot(x[fin], y[fin], "o", ms=3.5, alpha=0.75, color=colors[lab], label=lab)
            xs = sorted(set(pd.to_numeric(ok.get(xcol, pd.Series(dtype=float)), errors="coerce").dropna()))
            if xs:
                ax.set_xscale("log")
                ax.set_xticks(xs, [f"{v:g}" for v in xs])
                ax.minorticks_off()
            ax.set_yscale("log")
            ax.set_xlabel(xlabel)
            ax.set_ylabel("seconds per EM iteration")
        handles, names = axes[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, names, loc="center right", frameon=False)
        fig.tight_layout(rect=(0, 0, 1 - 1.3 / fig.get_figwidth(), 1))
        return png(fig)


def learning_curves(runs: pd.DataFrame, histories: pd.DataFrame,
                    key: str = "em.log_likelihood_per_frame") -> bytes:
    """Log-likelihood per frame against EM iteration, one panel per structure, one line per run.

    Colour: n_states; line style: n_mix.  A failed fit ends in a cross.
    """
    runs = runs[~runs["crashed"]]
    labels = list(dict.fromkeys(runs["label"]))
    h = histories[histories["key"] == key]
    have = [lab for lab in labels if h["run_id"].isin(runs.loc[runs["label"] == lab, "run_id"]).any()]
    if not have:
        return _empty("no EM histories were tracked")
    Ns = sorted(set(runs["N"].dropna().astype(int)))
    Ms = sorted(set(runs["M"].dropna().astype(int)))
    cmap = plt.get_cmap("viridis")
    ncolor = {n: cmap(i / max(len(Ns) - 1, 1) * 0.85) for i, n in enumerate(Ns)}
    styles = ["-", "--", ":", "-."]
    mstyle = {m: styles[i % len(styles)] for i, m in enumerate(Ms)}
    with plt.rc_context(_STYLE):
        fig, axes = _grid(len(have), 4, size=(3.6, 3.0))
        for ax, lab in zip(axes, have):
            for _, row in runs[runs["label"] == lab].iterrows():
                c = h[h["run_id"] == row["run_id"]]
                if c.empty:
                    continue
                ax.plot(c["step"], c["value"], mstyle[int(row["M"])], color=ncolor[int(row["N"])], lw=1)
                if row["failed"]:
                    ax.plot(c["step"].iloc[-1], c["value"].iloc[-1], "x", color="tab:red", ms=6)
            ax.set_title(lab)
            ax.set_xlabel("EM iteration")
            ax.set_ylabel("log-likelihood / frame (nats)")
            ax.ticklabel_format(axis="y", useOffset=False)
            ax.xaxis.get_major_locator().set_params(integer=True)
        from matplotlib.lines import Line2D

        # A legend only for what varies (one N and one M: say it in the title instead).
        handles = [Line2D([], [], color=ncolor[n], label=f"N={n}") for n in Ns] if len(Ns) > 1 else []
        handles += [Line2D([], [], color="k", ls=mstyle[m], label=f"M={m}") for m in Ms] if len(Ms) > 1 else []
        if handles:
            axes[0].legend(handles=handles, loc="lower right", fontsize=8.5)
        fixed = ([f"N = {Ns[0]}"] if len(Ns) == 1 else []) + ([f"M = {Ms[0]}"] if len(Ms) == 1 else [])
        if fixed:
            fig.suptitle("every run: " + ", ".join(fixed) + "; one line per seed", fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / fig.get_figheight()) if fixed else (0, 0, 1, 1))
        return png(fig)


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
    proj = _projection(model, thetas)
    colors = plt.get_cmap("coolwarm")(np.linspace(0.05, 0.95, len(thetas)))
    lo, hi = float(np.min(thetas)), float(np.max(thetas))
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
    with plt.rc_context(_STYLE):
        fig, axes = _grid(N, 4, size=(3.6, 3.2))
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

        handles = [Line2D([], [], color=colors[i], label=f"theta = {th:g}") for i, th in enumerate(thetas)]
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


def _side_view(motion):
    """World positions (T, J, 3) -> (forward, up) coordinates: forward = main horizontal travel direction."""
    pos = motion.world_positions()
    root = pos[:, 0, [0, 2]]
    travel = root[-1] - root[0]
    if np.linalg.norm(travel) > 1e-6 * max(1.0, float(np.abs(root).max())):
        f = travel / np.linalg.norm(travel)
    else:   # walking in place: the horizontal axis the body spreads least along is the side axis
        spread = pos[..., [0, 2]].reshape(-1, 2)
        vals, vecs = np.linalg.eigh(np.cov(spread.T))
        f = vecs[:, 0]
    fwd = pos[..., 0] * f[0] + pos[..., 2] * f[1]
    return fwd, pos[..., 1]


def _arm_segments(motion) -> set:
    """Joints whose parent segment belongs to the right arm (highlighted: the paper's style)."""
    from sdtg.motion.presets import role_map

    try:
        roles = role_map(motion.joint_names)
    except KeyError:
        return set()
    names = [roles[r] for r in ("r_upperarm", "r_forearm", "r_hand") if r in roles]
    return {motion.joint_names.index(n) for n in names}


def filmstrips(motions, labels, n_poses: int = 6) -> bytes:
    """Figure 7c: stick figures of each motion (one row per style value), seen from the side.

    Poses are evenly spaced over the motion and laid side by side, each centred on its own
    root; the right arm (the paper's style) is drawn in red, the floor as a grey line.
    """
    if not motions:
        return _empty("no synthesised motion")
    with plt.rc_context(_STYLE):
        fig, axes = plt.subplots(len(motions), 1, figsize=(1.5 * n_poses, 1.9 * len(motions)), squeeze=False)
        heights = []
        for motion in motions:
            _, up = _side_view(motion)
            heights.append(float(np.ptp(up)) or 1.0)
        height = max(heights)
        floor = min(float(_side_view(m)[1].min()) for m in motions)
        for ax, motion, label in zip(axes[:, 0], motions, labels):
            fwd, up = _side_view(motion)
            parents = motion.skeleton.parents
            arm = _arm_segments(motion)
            frames = np.linspace(0, len(fwd) - 1, n_poses).round().astype(int)
            for i, t in enumerate(frames):
                x = fwd[t] - fwd[t, 0] + i * 0.85 * height
                for j, p in enumerate(parents):
                    if p >= 0:
                        ax.plot([x[p], x[j]], [up[t, p], up[t, j]], color="tab:red" if j in arm else "tab:blue",
                                lw=1.8 if j in arm else 1.3, solid_capstyle="round")
            ax.axhline(floor, color="0.75", lw=0.8)
            ax.set_aspect("equal")
            ax.set_xlim(-0.45 * height, (n_poses - 0.45) * 0.85 * height)
            ax.set_ylim(floor - 0.05 * height, floor + 1.15 * height)
            ax.set_xticks([])
            ax.set_yticks([])
            for s in ax.spines.values():
                s.set_visible(False)
            ax.set_ylabel(label, rotation=0, ha="right", va="center")
        fig.tight_layout()
        return png(fig)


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
    with plt.rc_context(_STYLE):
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
        return _empty("no synthesised motion")
    cmap = plt.get_cmap("coolwarm")
    with plt.rc_context(_STYLE):
        fig, axes = _grid(len(panels), 3, size=(4.2, 3.9))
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
        return _empty("no motion")
    span = min((m.n_frames - 1) * m.frame_time for _, m in motions)
    with plt.rc_context(_STYLE):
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


# -- claim 3: structures per synthesis method ---------------------------------------------------------

def structure_methods_omission(cmp):
    """Why claim 3's figure is left out (None to draw it)."""
    if not cmp.quantities or not any(cmp.labels.values()):
        return "no usable run carries the synthesis quantities claim 3 compares."
    return None


def structure_methods(cmp) -> bytes:
    """One panel per quantity of :class:`reports.claims.StructureComparison`: a bar per structure and
    synthesis method (mean over seeds, error bar its interval), the training takes' own value dashed."""
    labels = list(dict.fromkeys(lab for m in cmp.methods for lab in cmp.labels.get(m, [])))
    methods = [m for m in cmp.methods if cmp.labels.get(m)]
    colors = {m: plt.get_cmap("tab10")(i) for i, m in enumerate(methods)}
    width = 0.8 / max(len(methods), 1)
    with plt.rc_context(_STYLE):
        fig, axes = _grid(len(cmp.quantities), 4, size=(3.3, 2.9), layout="constrained")
        for ax, (name, col) in zip(axes, cmp.quantities):
            for j, m in enumerate(methods):
                xs, means, errs = [], [], []
                for i, lab in enumerate(labels):
                    e = cmp.values.get((m, lab, col))
                    if e is None or not e.n:
                        continue
                    xs.append(i + (j - (len(methods) - 1) / 2) * width)
                    means.append(e.mean)
                    errs.append([e.mean - e.lo, e.hi - e.mean] if e.has_interval else [0.0, 0.0])
                if xs:
                    ax.bar(xs, means, width=width, yerr=np.array(errs).T, capsize=2, color=colors[m],
                           label=f"{m} synthesis" + (" (judged)" if m == cmp.judged else ""))
            tr = cmp.training.get(col)
            if tr is not None and tr.n:
                ax.axhline(tr.mean, color=TRAIN_COLOR, ls="--", lw=1.2, label="training takes")
            ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
            ax.set_title(textwrap.fill(name, 30), fontsize=10)
        handles = {}
        for ax in axes:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(lab, h)
        fig.legend(list(handles.values()), list(handles), loc="outside upper center", ncol=len(handles))
        return png(fig)
