"""The Setup section: the store and sweep, the training takes, the configuration grid, the environment."""
from __future__ import annotations

import importlib.metadata
import os
import platform
import sys

import numpy as np
import pandas as pd

from reports.collect import param, tag
from reports.document import Bullets, Heading, Paragraph, Section, Table, text
from reports.replication import replication_line
from reports.stats import format_number
from reports.tables import INTERVAL_NOTE, seed_identical, single_value
from reports.units import measure_display

#: Packages whose versions the setup section lists.
PACKAGES = ("sdtg", "numpy", "scipy", "pandas", "mpmath", "matplotlib", "mlflow", "hydra-core", "pillow")


def setup_section(builder) -> Section:
    """The store and sweep, run counts, seed variation, training takes, the grid, fixed settings, environment."""
    d, runs = builder.data, builder.runs
    s = Section("setup", "Setup")
    counts = {"runs": len(runs), "usable": int(runs["ok"].sum()), "fit failures": int(runs["failed"].sum()),
              "crashed": int(runs["crashed"].sum()), "reused from earlier sweeps": int(runs["reused"].sum()),
              "still running or killed (not counted)": len(d.incomplete),
              "older duplicates replaced": d.n_duplicates}
    items = [f"Tracking store: {d.tracking_uri}; experiment {d.experiment_name!r} (id {d.experiment_id}).",
             f"Sweep: {d.sweep_id} ({d.parent.get(tag('mlflow.runName'), '')}, {d.parent.get('status')})"
             if d.parent is not None else "Sweep: none (every job and single run of the experiment).",
             "Runs: " + "; ".join(f"{v} {k}" for k, v in counts.items()) + "."]
    n_cfg, n_same = seed_identical(runs)
    if n_cfg == 0:
        items.append("Seeds: no configuration has usable fits on two or more seeds, so the report shows no "
                     "seed variation.")
    elif n_same == 0:
        items.append(f"Seeds: in each of the {n_cfg} configurations with usable fits on several seeds, the seeds "
                     "gave different fits.")
    else:
        items.append(f"Seeds: in {n_same} of the {n_cfg} configurations with usable fits on several seeds, every "
                     "seed gave the same fit (zero-width intervals there show no seed variation, not certainty).")
    if d.parent is not None and isinstance(d.parent.get(param("sweep.overrides")), str):
        items.append(f"Sweep command-line overrides: {d.parent[param('sweep.overrides')]}")
    s.add(Bullets(items))
    params = sorted(c for c in runs.columns if c.startswith("params."))
    fixed, grid = [], []
    for c in params:
        values = sorted({str(v) for v in runs[c] if isinstance(v, str)})
        (fixed if len(values) == 1 else grid).append((c, values))
    s.add(Heading("Training takes", "training-takes"))
    s.add(training_takes_table(builder))
    s.add(Heading("Configuration grid", "grid"))
    s.add(Table("grid-table", "Parameters that vary across the runs",
                ["parameter", "values"], [[text(c[len("params."):]), text(", ".join(sorted_values(v)))]
                                          for c, v in grid] or [[text("-"), text("(one configuration)")]]))
    s.add(Heading("Data and fixed settings", "fixed"))
    s.add(Table("fixed-table", "Parameters shared by every run (data, features, structure, EM, synthesis, "
                "metrics)", ["parameter", "value"], [[text(c[len("params."):]), text(v[0])] for c, v in fixed]))
    s.add(Heading("Environment", "environment"))
    commits = sorted({str(v) for v in runs.get(tag("sdtg.git_commit"), pd.Series(dtype=object)).dropna()})
    hosts = sorted({str(v) for v in runs.get(tag("sdtg.host"), pd.Series(dtype=object)).dropna()})
    rows = [[text("git commit of the runs"), text(", ".join(commits) or "-")],
            [text("hosts of the runs"), text(", ".join(hosts) or "-")],
            [text("report built on"), text(f"{platform.system()} {platform.release()} {platform.machine()}, "
                                            f"{os.cpu_count()} CPUs, Python {sys.version.split()[0]}")]]
    rows += [[text(f"version at build: {r[0].text}"), r[1]] for r in environment_versions()]
    s.add(Table("environment-table", "Code and machine", ["item", "value"], rows,
                "Versions are those of the environment that built the report."))
    s.add(Paragraph("Aggregation: a group's value is the mean of its replicate values (reports/stats.py, "
                    "reports/replication.py): each seed's mean over the group's configurations, then, when the runs "
                    "come from several training data units (pairs of takes, data sets), each unit's mean over its "
                    "seeds. " + replication_line(runs) + " " + INTERVAL_NOTE))
    return s


def training_takes_table(builder):
    """The training takes of the runs: name, label, measured style and theta, from the params
    ``data.train.<i>.*`` (else the features/train.npz artifact of a run)."""
    runs = builder.runs
    parts = [c.split(".") for c in runs.columns if c.startswith("params.data.train.")]
    idx = sorted({int(p[3]) for p in parts if len(p) == 5 and p[3].isdigit()
                  and p[4] in ("name", "label", "theta", "measured")})
    rows, source = [], "params data.train.<i>.*"
    measure = single_value(runs, param("metrics.style_measure")) or "style measure"
    scale, unit = measure_display(measure)
    if idx:
        for i in idx:
            vals = {}
            for field in ("name", "label", "theta", "measured"):
                col = param(f"data.train.{i}.{field}")
                seen = sorted({str(v) for v in runs.get(col, pd.Series(dtype=object)).dropna()})
                if field == "measured":
                    seen = [scaled_text(v, scale) for v in seen]
                vals[field] = ", ".join(seen) if seen else "-"
            rows.append([text(str(i)), text(vals["name"]), text(vals["label"]), text(vals["theta"]),
                         text(vals["measured"])])
    else:
        for rid in runs["run_id"]:
            frames = builder.training_features(rid)
            if frames is not None:
                source = f"artifact features/train.npz of run {rid}"
                for i in range(len(frames.lengths)):
                    rows.append([text(str(i)), text(str(frames.names[i])), text(str(frames.labels[i]) or "-"),
                                 text(", ".join(f"{v:g}" for v in np.atleast_1d(frames.theta[i]))), text("-")])
                break
    if not rows:
        return Paragraph("The runs name no training takes (no data.train.<i> params, no features/train.npz).")
    held = sorted({str(v) for c in runs.columns if c.startswith("params.data.heldout.") and c.endswith(".name")
                   for v in runs[c].dropna()})
    return Table("training-takes", "Training takes" + (f" (held out: {', '.join(held)})" if held else ""),
                 ["#", "take", "label", "theta", f"measured {measure}{f' ({unit})' if unit else ''}"], rows,
                 f"From {source}.")


def environment_versions() -> list:
    """(name, version) cells of Python and :data:`PACKAGES` in the environment that builds the report."""
    rows = [[text("python"), text(platform.python_version())]]
    for name in PACKAGES:
        try:
            v = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            v = "not installed"
        rows.append([text(name), text(v)])
    return rows


def scaled_text(value: str, scale: float) -> str:
    """A tracked number (text) times ``scale``, formatted; other text unchanged."""
    try:
        return format_number(float(value) * scale)
    except ValueError:
        return value


def sorted_values(values: list[str]) -> list[str]:
    """Numbers numerically, the rest alphabetically after them."""
    def key(v):
        try:
            return (0, float(v), v)
        except ValueError:
            return (1, 0.0, v)
    return sorted(values, key=key)

