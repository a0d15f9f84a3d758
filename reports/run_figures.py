"""The figures of the report's fixed sections drawn from the run table: outcomes, skate, style, cost, EM.

Every function takes the run table of :mod:`reports.collect` (and the metric histories) and
returns PNG bytes (:mod:`reports.figure_style`).  Aggregation follows :mod:`reports.stats`:
bars are means over seeds of per-seed means, error bars the interval over seeds.  The
``*_omission`` functions return the one-line reason the report prints instead of a figure
that would have nothing to show, or None to draw it.
"""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from reports.collect import metric, thetas_of  # noqa: E402
from reports.figure_style import STYLE, TRAIN_COLOR, empty_figure, finite_values, palette, panel_grid, png  # noqa: E402
from reports.stats import seed_estimate  # noqa: E402


# -- when a figure has nothing to show ------------------------------------------------------------
# Each returns the one-line reason the report prints instead of the figure, or None to draw it.

def heatmap_omission(runs: pd.DataFrame):
    """Heatmaps with one cell each (one configuration) are left out."""
    runs = runs[~runs["crashed"]]
    Ns, Ms = sorted(set(runs["N"].dropna().astype(int))), sorted(set(runs["M"].dropna().astype(int)))
    if len(Ns) <= 1 and len(Ms) <= 1:
        cfg = f"N = {Ns[0]}, M = {Ms[0]}" if Ns and Ms else "no (N, M)"
        return (f"the sweep has one configuration ({cfg}), so every heatmap would be a single cell; the table "
                "below gives the failure counts.")
    return None


def skate_omission(runs: pd.DataFrame):
    """No skate ratio tracked: nothing to draw."""
    if not len(finite_values(runs, metric("skate_ratio_synth"))) and \
            not len(finite_values(runs, metric("skate_ratio_train"))):
        return "no run tracked a skate ratio."
    return None


def penetration_omission(runs: pd.DataFrame):
    """Nothing tracked, or nothing penetrates at all: nothing to draw."""
    cols = [metric(c) for c in ("penetration_max_cm", "penetration_ratio", "penetration_max_cm_train",
                                "penetration_ratio_train")]
    every = np.concatenate([finite_values(runs[runs["ok"]] if "train" not in c else runs, c) for c in cols])
    if not every.size:
        return "no run tracked penetration."
    if np.all(every == 0):
        return ("no synthesised or training motion penetrates at all (every depth and share is 0); the table "
                "confirms it.")
    return None


def cost_omission(runs: pd.DataFrame):
    """Every run has the same N, D and T: nothing to plot seconds against."""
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
        return empty_figure("no runs")
    Ns = sorted(set(runs["N"].dropna().astype(int)))
    Ms = sorted(set(runs["M"].dropna().astype(int)))
    with plt.rc_context(STYLE):
        fig, axes = panel_grid(len(labels), 4, size=(1.9 + 0.35 * len(Ms), 1.5 + 0.3 * len(Ns)), layout="constrained")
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


def _legend_in_headroom(ax, share: float = 0.3) -> None:
    """The legend in a band added above the data (``share`` of the y range): never over a bar, an
    error bar or a line, which ``loc="best"`` does not promise for error bars."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + share * (hi - lo))
    ax.legend(loc="upper right", fontsize=8.5)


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
            _legend_in_headroom(ax)
    ax.set_xticks(xs, labels, rotation=30, ha="right")
    ax.set_ylabel(ylabel)


def skate(runs: pd.DataFrame) -> bytes:
    """Foot skate of the synthesised motion per structure and against PCA k, beside the training motion's."""
    labels = list(dict.fromkeys(runs["label"]))
    colors = palette(labels)
    pca = runs[(runs["structure"] == "pca") & runs["ok"]]
    ks = sorted(set(pca["k"].dropna()))
    with plt.rc_context(STYLE):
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
            _legend_in_headroom(ax, 0.45)            # three entries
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
        return empty_figure("no usable run carries per-theta style measures")
    colors = palette(list(dict.fromkeys(runs["label"])))
    name = str(measure).replace("_", " ")
    rows = [("synth_measure/", "synth_target/", f"{name} ({unit})" if unit else name, scale)]
    if thetas_of(ok, "synth_speed/"):
        rows.append(("synth_speed/", "synth_speed_target/", "forward speed (m/s)", 1.0))
    implaus = pd.to_numeric(ok.get(metric("implausible_thetas"), pd.Series(np.nan, index=ok.index)),
                            errors="coerce") > 0
    with plt.rc_context(STYLE):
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
                ax.set_title(f"{lab}: {len(g)} run{'s' if len(g) != 1 else ''}"
                             + (f", {n_bad} implausible" if n_bad else ""))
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
    with plt.rc_context(STYLE):
        # a panel wide enough for its tick labels: they overlapped with many or long structure labels
        longest = max((len(str(lab)) for lab in labels), default=0)
        width = max(4.8, 0.32 * len(labels) * max(1.0, longest / 6) + 1.2)
        rotation = 30 if longest <= 8 and len(labels) <= 8 else 45
        fig, axes = plt.subplots(1, len(columns), figsize=(width * len(columns), 3.2 + 0.05 * longest), squeeze=False)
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
            ax.set_xticks(range(len(labels)), labels, rotation=rotation, ha="right", rotation_mode="anchor")
            ax.set_xlim(-0.6, len(labels) - 0.4)     # room for a "no usable fit" label at either end
            ax.set_title(title)
            ax.set_ylabel(ylabel)
        fig.tight_layout()
        return png(fig)


def penetration(runs: pd.DataFrame) -> bytes:
    """Arm-leg capsule penetration of the synthesised motion per structure, beside the training motion's."""
    labels = list(dict.fromkeys(runs["label"]))
    colors = palette(labels)
    with plt.rc_context(STYLE):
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
    with plt.rc_context(STYLE):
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

    Colour: n_states (one N: the seed, so that seeds are told apart); line style: n_mix.  A failed
    fit ends in a cross.
    """
    runs = runs[~runs["crashed"]]
    labels = list(dict.fromkeys(runs["label"]))
    h = histories[histories["key"] == key]
    have = [lab for lab in labels if h["run_id"].isin(runs.loc[runs["label"] == lab, "run_id"]).any()]
    if not have:
        return empty_figure("no EM histories were tracked")
    Ns = sorted(set(runs["N"].dropna().astype(int)))
    Ms = sorted(set(runs["M"].dropna().astype(int)))
    cmap = plt.get_cmap("viridis")
    ncolor = {n: cmap(i / max(len(Ns) - 1, 1) * 0.85) for i, n in enumerate(Ns)}
    seeds = sorted(set(runs["seed"].dropna().astype(int))) if "seed" in runs else []
    by_seed = len(Ns) == 1 and len(seeds) > 1          # colour is free: it tells the seeds apart
    scolor = {s: plt.get_cmap("tab10")(i % 10) for i, s in enumerate(seeds)}

    def color(row):
        return scolor[int(row["seed"])] if by_seed and row["seed"] == row["seed"] else ncolor[int(row["N"])]

    styles = ["-", "--", ":", "-."]
    mstyle = {m: styles[i % len(styles)] for i, m in enumerate(Ms)}
    with plt.rc_context(STYLE):
        fig, axes = panel_grid(len(have), 4, size=(3.6, 3.0))
        for ax, lab in zip(axes, have):
            for _, row in runs[runs["label"] == lab].iterrows():
                c = h[h["run_id"] == row["run_id"]]
                if c.empty:
                    continue
                ax.plot(c["step"], c["value"], mstyle[int(row["M"])], color=color(row), lw=1)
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
        handles += [Line2D([], [], color=scolor[s], label=f"seed {s}") for s in seeds] if by_seed else []
        handles += [Line2D([], [], color="k", ls=mstyle[m], label=f"M={m}") for m in Ms] if len(Ms) > 1 else []
        if handles:
            axes[0].legend(handles=handles, loc="lower right", fontsize=8.5)
        fixed = ([f"N = {Ns[0]}"] if len(Ns) == 1 else []) + ([f"M = {Ms[0]}"] if len(Ms) == 1 else [])
        if fixed:
            fig.suptitle("every run: " + ", ".join(fixed) + "; one line per seed"
                         + (" (colour)" if by_seed else ""), fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / fig.get_figheight()) if fixed else (0, 0, 1, 1))
        return png(fig)
