"""The ablation report built from a real (tiny) sweep of the experiment app.

One module-scoped sweep: ``python -m experiments.run -m`` over full, dtg, pca5 and pca40 with
two seeds on short walker data, tracked in a temporary SQLite store; then
``python -m reports.build``.  The tests read the store back with ``MlflowClient`` (not through
the report's own code) and check the report against it; the browser test opens the HTML in
headless Chromium over the DevTools protocol (no console errors, every image decoded) and
saves a full-page screenshot under the pytest tmp dir.
"""
from __future__ import annotations

import base64
import io
import json
import os
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from support.chromium import CHROMIUM   # None when the browser is not installed

REPO = Path(__file__).resolve().parents[1]
SECTIONS = ["claims", "setup", "singularity", "skate", "interpolation", "style-placement", "density", "penetration",
            "cost",
            "learning", "paper-figures", "runs"]
TITLES = ["Claims", "Setup", "Singularity failures", "Foot skate", "Interpolation accuracy",
          "Where held-out takes sit on the style axes", "Held-out log-likelihood",
          "Penetration", "Cost", "Learning curves", "The paper's figures, regenerated", "All runs"]
STRUCTURES = "full,dtg,pca5,pca40"
SEEDS = (0, 1)


# -- fixtures ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A real sweep of the experiment app in a temp store: (tracking uri, sweep id, folder)."""
    tmp = tmp_path_factory.mktemp("report-sweep")
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    cmd = [sys.executable, "-m", "experiments.run", "-m", f"structure={STRUCTURES}", "hmm.n_states=2",
           "hmm.n_mix=1", "hmm.seed=" + ",".join(map(str, SEEDS)), "hmm.n_iter=3", "data.n_frames=60",
           f"tracking.uri={uri}", f"tracking.artifact_location={tmp / 'artifacts'}",
           f"hydra.sweep.dir={tmp / 'multirun'}"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("walker")
    parents = client.search_runs([exp.experiment_id], "tags.`sdtg.role` = 'sweep'")
    assert len(parents) == 1
    return uri, parents[0].info.run_id, tmp


@pytest.fixture(scope="module")
def built(sweep):
    """``python -m reports.build`` on the sweep (in-process ``main``): the output folder."""
    from reports.build import main

    uri, sweep_id, tmp = sweep
    out = tmp / "report"
    assert main(["--tracking-uri", uri, "--sweep-id", sweep_id, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def client(sweep):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=sweep[0])


@pytest.fixture(scope="module")
def tracked(sweep, client):
    """The sweep's job runs straight from MlflowClient: {run_id: Run}."""
    exp = client.get_experiment_by_name("walker")
    runs = client.search_runs([exp.experiment_id], f"tags.`sdtg.sweep_id` = '{sweep[1]}' AND "
                                                   "tags.`sdtg.role` = 'job'")
    assert len(runs) == len(STRUCTURES.split(",")) * len(SEEDS)
    return {r.info.run_id: r for r in runs}


class _Doc(HTMLParser):
    """Sections, images and table cells of the report's HTML."""

    def __init__(self):
        super().__init__()
        self.sections, self.h2, self.images, self.cells, self.tables = [], [], [], [], {}
        self._table, self._row, self._cell, self._h2 = None, None, None, False

    def handle_starttag(self, t, attrs):
        a = dict(attrs)
        if t == "section":
            self.sections.append(a.get("id"))
        elif t == "h2":
            self._h2 = True
            self.h2.append("")
        elif t == "img":
            self.images.append(a)
        elif t == "table":
            self._table = a.get("id")
            self.tables[self._table] = []
        elif t == "tr" and self._table:
            self._row = []
        elif t == "td" and self._row is not None:
            self._cell = {**a, "text": ""}

    def handle_endtag(self, t):
        if t == "h2":
            self._h2 = False
        elif t == "td" and self._cell is not None:
            self._row.append(self._cell)
            self.cells.append(self._cell)
            self._cell = None
        elif t == "tr" and self._row is not None:
            if self._row:
                self.tables[self._table].append(self._row)
            self._row = None
        elif t == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data
        if self._h2:
            self.h2[-1] += data


@pytest.fixture(scope="module")
def doc(built):
    d = _Doc()
    d.feed((built / "report.html").read_text(encoding="utf-8"))
    return d


def _label(run) -> str:
    p = run.data.params
    return p["structure.name"] + (p["structure.n_components"] if p["structure.name"] == "pca" else "")


def _usable(run) -> bool:
    return run.data.metrics.get("fit_failed") == 0.0


def _plausible(run) -> bool:
    """Claims 3 (a) and 4 score a run only if no theta of its synthesis failed a plausibility check
    (pose ranges or, since issue 21, the gait checks); a run without the check is kept."""
    return run.data.metrics.get("implausible_thetas", 0.0) == 0.0


# -- content ---------------------------------------------------------------------------------------

@pytest.mark.slow
def test_sections_present(doc, built):
    assert doc.sections == SECTIONS
    assert doc.h2 == TITLES
    md = (built / "report.md").read_text(encoding="utf-8")
    assert [line[3:] for line in md.splitlines() if line.startswith("## ")] == doc.h2


@pytest.mark.slow
def test_run_cells_equal_mlflow_values(doc, tracked):
    checked = 0
    for cell in doc.cells:
        rid, key = cell.get("data-run-id"), cell.get("data-key")
        if not rid or not key:
            continue
        run = tracked[rid]
        if key.startswith("metrics."):
            want = run.data.metrics.get(key[len("metrics."):])
            if want is None:
                assert "data-value" not in cell and cell["text"] == "-"
            else:
                assert float(cell["data-value"]) == want, (rid, key)
        elif key.startswith(("params.", "tags.")):
            kind, name = key.split(".", 1)
            want = (run.data.params if kind == "params" else run.data.tags).get(name)
            assert cell.get("data-value") == want, (rid, key)
        elif key == "run_name":
            assert cell["data-value"] == run.info.run_name
        elif key == "status":
            assert cell["data-value"] == run.info.status
        else:
            pytest.fail(f"unexpected data-key {key}")
        checked += 1
    # the all-runs table alone holds 8 runs x (8 + metric) columns
    assert checked >= len(tracked) * 12


@pytest.mark.slow
def test_aggregate_tables_equal_recomputed_from_mlflow(doc, tracked):
    """Skate and log-likelihood tables: mean over seeds of per-seed means, recomputed here."""
    def expected(label, key, usable_only=True):
        per_seed = {}
        for r in tracked.values():
            if _label(r) != label or (usable_only and not _usable(r)) or key not in r.data.metrics:
                continue
            per_seed.setdefault(r.data.params["hmm.seed"], []).append(r.data.metrics[key])
        return np.mean([np.mean(v) for _, v in sorted(per_seed.items())]) if per_seed else None

    table = doc.tables["skate-table"]
    assert [row[0]["text"] for row in table] == ["full", "dtg", "pca5", "pca40"]
    for row in table:
        label = row[0]["text"]
        for cell, key, usable in ((row[2], "skate_ratio_synth", True), (row[4], "skate_ratio_train", False)):
            want = expected(label, key, usable)
            if want is None:
                assert cell["text"] == "-"
            else:
                assert float(cell["data-value"]) == pytest.approx(want, rel=1e-12, abs=1e-15)
        n_ok = sum(_usable(r) for r in tracked.values() if _label(r) == label)
        assert row[1]["text"] == f"{n_ok} / {len(SEEDS)}"
    for row in doc.tables["loglik-table"]:
        want = expected(row[0]["text"], "heldout_loglik_per_frame")
        if want is not None:
            assert float(row[5]["data-value"]) == pytest.approx(want, rel=1e-12)


def _seed_interval(per_seed: dict):
    """Mean and 95% t-interval over seeds of {seed: value} (NaN bounds with fewer than 2)."""
    v = np.array([x for _, x in sorted(per_seed.items())], dtype=float)
    if len(v) < 2:
        return (v.mean() if len(v) else np.nan), np.nan, np.nan
    half = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))
    return v.mean(), v.mean() - half, v.mean() + half


def _verdict(lo, hi, threshold, side):
    """The report's verdict rule, restated: the whole interval on one side of the threshold."""
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "inconclusive"
    if side == ">=":
        return "supported" if lo >= threshold else "refuted" if hi < threshold else "inconclusive"
    if side == ">":
        return "supported" if lo > threshold else "refuted" if hi <= threshold else "inconclusive"
    return "supported" if hi <= threshold else "refuted" if lo > threshold else "inconclusive"


def _seed_means(runs, value) -> dict:
    by_seed = {}
    for r in runs:
        by_seed.setdefault(r.data.params["hmm.seed"], []).append(value(r))
    return {s: float(np.mean(v)) for s, v in by_seed.items()}


def _config(run) -> tuple:
    p = run.data.params
    return p["hmm.n_states"], p["hmm.n_mix"], p.get("data.holdout", "null")


def _crashed(run) -> bool:
    return run.data.tags.get("sdtg.outcome") == "error"


def _deciding(row):
    return float(row[3]["data-value"]) if "data-value" in row[3] else None


@pytest.mark.slow
def test_claims_follow_their_rules(doc, tracked):
    from reports.claims.claim_linear_interpolation import INTERP_RELATIVE_ERROR

    rows = doc.tables["claims-table"]
    assert [r[0]["text"] for r in rows] == ["1", "2", "3", "4", "5"]
    runs = [r for r in tracked.values() if not _crashed(r)]
    structure = lambda r: r.data.params["structure.name"]  # noqa: E731
    singular = lambda r: float(r.data.tags["sdtg.outcome"] == "singular")  # noqa: E731

    # claim 1: full runs with fewer frames per component than dims, singular rate per seed
    few = [r for r in runs if structure(r) == "full" and r.data.metrics["n_train_frames"]
           / (int(r.data.params["hmm.n_states"]) * int(r.data.params["hmm.n_mix"])) < r.data.metrics["n_features"]]
    # ... minus the singular rate of diag/tree/dtg in the same configurations (Newcombe) > 0
    from reports.stats import newcombe_difference

    others = [r for r in runs if structure(r) in ("diag", "tree", "dtg") and _config(r) in {_config(f) for f in few}]
    diff = newcombe_difference(int(sum(map(singular, few))), len(few), int(sum(map(singular, others))), len(others))
    assert diff.mean == pytest.approx(np.mean([singular(r) for r in few]) - np.mean([singular(r) for r in others]))
    assert _deciding(rows[0]) == pytest.approx(diff.mean)
    # (b) the control: full runs with at least D frames per component; this sweep has none, so (b) is
    # inconclusive and the claim at best inconclusive, saying the control is missing
    many = [r for r in runs if structure(r) == "full" and r not in few]
    assert not many and "no control" in rows[0][4]["text"]
    part_a = _verdict(diff.lo, diff.hi, 0.0, ">")
    assert rows[0][2]["data-value"] == ("refuted" if part_a == "refuted" else "inconclusive")
    # one training set whose walker noise follows the seed: the interval is over runs, and says so
    assert "runs, each seed a new draw of the data (data.seed follows hmm.seed)" in rows[0][4]["text"]

    # claim 2: in the configurations where a full run turned singular, (a) the DTG's usable-fit rate
    # minus full's (Newcombe, its own closed-form test in test_report_rules.py) > 0 and (b) the
    # DTG's held-out log-likelihood per frame minus the best usable diag/pca run of the same
    # configuration and seed, t-interval over seeds, > 0; the deciding number is (b)'s mean
    from reports.stats import newcombe_difference

    bad = {_config(r) for r in runs if structure(r) == "full" and singular(r)}
    dtg = [r for r in runs if structure(r) == "dtg" and (not bad or _config(r) in bad)]
    full = [r for r in runs if structure(r) == "full" and _config(r) in {_config(d) for d in dtg}]
    a = newcombe_difference(sum(map(_usable, dtg)), len(dtg), sum(map(_usable, full)), len(full))
    part_a = _verdict(a.lo, a.hi, 0.0, ">")

    # judged on the within-style held-out walks (the walker's at the training thetas 0 and 1) when the
    # runs log them, as the claim's rule says; the plain figure over every held-out walk otherwise
    within = "heldout_loglik_per_frame/within_style"
    key = within if any(within in r.data.metrics for r in dtg) else "heldout_loglik_per_frame"

    def best_baseline_gap(r):
        pool = [b for b in runs if structure(b) in ("diag", "pca") and _usable(b) and _config(b) == _config(r)
                and b.data.params["hmm.seed"] == r.data.params["hmm.seed"] and key in b.data.metrics]
        best = max(b.data.metrics[key] for b in pool)
        return r.data.metrics[key] - best

    mean, lo, hi = _seed_interval(_seed_means([r for r in dtg if _usable(r)], best_baseline_gap))
    part_b = _verdict(lo, hi, 0.0, ">")
    assert _deciding(rows[1]) == pytest.approx(mean, rel=1e-9)
    want = "refuted" if "refuted" in (part_a, part_b) else \
        "supported" if (part_a, part_b) == ("supported", "supported") else "inconclusive"
    assert rows[1][2]["data-value"] == want

    # claim 3: pca5 vs pca40, paired over seeds: (a) skate or penetration higher at the smallest
    # k than at the largest that fits, (b) singular rate higher at the largest k
    pca = [r for r in runs if structure(r) == "pca"]
    k_of = lambda r: int(r.data.params["structure.n_components"])  # noqa: E731
    ks = sorted({k_of(r) for r in pca})
    assert ks == [5, 40]
    fitted = [k for k in ks if any(_usable(r) for r in pca if k_of(r) == k)]
    parts = []
    if fitted and fitted[-1] != ks[0]:
        # skate, limb penetration and the deepest ankle under the floor, on the plausible runs; a measure
        # no run logged is skipped, one reading 0 on every run is inconclusive (it cannot refute)
        sub, first = [], None
        scored = [[r for r in pca if k_of(r) == k and _usable(r) and _plausible(r)] for k in (ks[0], fitted[-1])]
        for key in ("skate_ratio_synth", "penetration_max_cm", "floor_penetration_depth_cm"):
            logged = [r.data.metrics[key] for r in scored[0] + scored[1] if key in r.data.metrics]
            if not logged:
                continue
            a, b = (_seed_means(rs, lambda r: r.data.metrics[key]) for rs in scored)
            mean_k, lo_k, hi_k = _seed_interval({s: a[s] - b[s] for s in set(a) & set(b)})
            sub.append("inconclusive" if all(v == 0 for v in logged) else _verdict(lo_k, hi_k, 0.0, ">"))
            first = mean_k if first is None else first
        if first is not None and np.isfinite(first):
            assert _deciding(rows[2]) == pytest.approx(first)
        parts.append("supported" if "supported" in sub else "refuted" if sub and set(sub) == {"refuted"}
                     else "inconclusive")
        excluded = [r for r in pca if k_of(r) in (ks[0], fitted[-1]) and _usable(r) and not _plausible(r)]
        if excluded:
            assert "usable pca runs excluded as implausible" in rows[2][4]["text"]
    else:
        parts.append("inconclusive")
        assert _deciding(rows[2]) is None
    # (b) singular rate at the largest k minus at the smallest, Newcombe over runs
    big, small = ([r for r in pca if k_of(r) == k] for k in (ks[-1], ks[0]))
    d = newcombe_difference(int(sum(map(singular, big))), len(big), int(sum(map(singular, small))), len(small))
    part_b = _verdict(d.lo, d.hi, 0.0, ">")
    # the walker sweep has no synthesis.method axis: keypose only, which is not the evidence claim 3 is
    # about (the ML trajectory), so (a) is never decided by it, and the reason says so
    assert rows[2][4]["text"].startswith("judged on the keypose synthesis") and "no mlpg runs" in rows[2][4]["text"]
    assert rows[2][2]["data-value"] == ("refuted" if part_b == "refuted" else "inconclusive")
    if parts[0] != "inconclusive":
        assert f"(a) taken as inconclusive, not {parts[0]}" in rows[2][4]["text"]

    # claim 4: usable dtg runs; mean over the interior thetas of |measure - target| / target span
    usable_dtg = [r for r in runs if structure(r) == "dtg" and _usable(r)]
    assert usable_dtg, "the sweep's dtg runs should fit"
    excluded = [r for r in usable_dtg if not _plausible(r)]
    usable_dtg = [r for r in usable_dtg if _plausible(r)]
    if excluded:
        assert f"{len(excluded)} of {len(excluded) + len(usable_dtg)} runs excluded as implausible" in rows[3][4]["text"]

    def interior_error(r):
        m = r.data.metrics
        grid = sorted(float(k.split("/", 1)[1]) for k in m if k.startswith("synth_measure/")
                      if f"synth_target/{k.split('/', 1)[1]}" in m)
        assert len(grid) >= 3, sorted(m)
        key = lambda t: f"{t:g}"  # noqa: E731
        span = abs(m[f"synth_target/{key(grid[-1])}"] - m[f"synth_target/{key(grid[0])}"])
        return np.mean([abs(m[f"synth_measure/{key(t)}"] - m[f"synth_target/{key(t)}"]) for t in grid[1:-1]]) / span

    if usable_dtg:
        # on the walker, against its exact truth: walker_style_mae over the linear target's span, per seed;
        # two seeds: the percentile bootstrap of two values is their range
        def truth_error(r):
            m = r.data.metrics
            grid = sorted(float(k.split("/", 1)[1]) for k in m if k.startswith("synth_target/"))
            return m["walker_style_mae"] / abs(m[f"synth_target/{grid[-1]:g}"] - m[f"synth_target/{grid[0]:g}"])

        assert interior_error(usable_dtg[0]) >= 0        # the linear target is still computed, and shown beside
        per_seed = _seed_means(usable_dtg, truth_error)
        v = np.array([x for _, x in sorted(per_seed.items())])
        assert _deciding(rows[3]) == pytest.approx(v.mean(), rel=1e-9)
        assert rows[3][2]["data-value"] == _verdict(v.min(), v.max(), INTERP_RELATIVE_ERROR, "<=")
        assert rows[3][4]["text"].startswith("against the walker's exact truth")
    else:
        assert rows[3][2]["data-value"] == "inconclusive" and "none is scored" in rows[3][4]["text"]

    # claim 5 is computed at build time and says so
    assert rows[4][6]["text"] == "computed at build time"
    assert float(rows[4][3]["data-value"]) < 1e-10


@pytest.fixture(scope="module")
def sweep_without_features(tmp_path_factory):
    """A real one-job sweep whose run has no training-features artifact, as a run logged before
    the artifact existed: the job runs as usual, then its ``features/train.npz`` is deleted from
    the artifact store.  (tracking uri, sweep id, run id)."""
    tmp = tmp_path_factory.mktemp("report-old-run")
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    cmd = [sys.executable, "-m", "experiments.run", "-m", "structure=dtg", "hmm.n_states=2", "hmm.n_mix=1",
           "hmm.seed=0", "hmm.n_iter=3", "data.n_frames=60", "artifacts.plots=false", "synthesis.n_cycles=2",
           f"tracking.uri={uri}",
           f"tracking.artifact_location={tmp / 'artifacts'}", f"hydra.sweep.dir={tmp / 'multirun'}"]
    proc = subprocess.run(cmd, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("walker")
    (parent,) = client.search_runs([exp.experiment_id], "tags.`sdtg.role` = 'sweep'")
    (job,) = client.search_runs([exp.experiment_id], "tags.`sdtg.role` = 'job'")
    saved = list((tmp / "artifacts").rglob("features/train.npz"))
    assert len(saved) == 1 and job.info.run_id in str(saved[0])
    saved[0].unlink()
    assert "features/train.npz" not in {f.path for f in client.list_artifacts(job.info.run_id, "features")}
    return uri, parent.info.run_id, job.info.run_id


@pytest.mark.slow
def test_figure_7b_overlays_the_training_frames_when_the_run_saved_them(built, tracked, client):
    html = (built / "report.html").read_text(encoding="utf-8")
    rid = re.search(r"From run [\w\[\]-]+ \((\w+)\)", html).group(1)
    caption = re.search(r'<figure id="fig7b-state-densities">.*?<figcaption>(.*?)</figcaption>', html, re.S).group(1)
    frames = int(tracked[rid].data.metrics["n_train_frames"])
    assert f"the run&#x27;s {frames} training frames (artifact features/train.npz)" in caption
    assert "draws from the model" not in caption
    assert "features/train.npz" in {f.path for f in client.list_artifacts(rid, "features")}


@pytest.mark.slow
def test_figure_7b_draws_from_the_model_for_a_run_without_training_features(sweep_without_features):
    from reports.assembly import ReportBuilder
    from reports.collect import collect
    from reports.sections.paper_figures import paper_figures_section

    uri, sweep_id, rid = sweep_without_features
    with collect(uri, "walker", sweep_id) as data:
        builder = ReportBuilder(data, "Generated <time>", float64_checks=[])
        assert builder.training_features(rid) is None
        (fig,) = [b for b in paper_figures_section(builder).blocks if getattr(b, "id", "") == "fig7b-state-densities"]
        # the report says what it could not read instead of silently switching Figure 7b's source
        assert (rid, "features/train.npz") in {(r, p) for r, p, _ in data.artifact_errors}
        last = builder.build().sections[-1].blocks
        listed = [b for b in last if type(b).__name__ == "Bullets"]
        assert listed and any(f"run {rid[:8]}: features/train.npz" in item for item in listed[-1].items)
    assert "draws from the model at theta = 0 and 1" in fig.caption and "training frames" not in fig.caption


@pytest.mark.slow
def test_claim3_shows_each_structures_motion_over_a_long_look(built, doc, tracked):
    """Under claim 3, the long-look table (a row per synthesis method and structure of the usable runs,
    each gait figure the mean over seeds of what the runs logged) and per usable structure one run's
    own root_top_view.png and ankle_heights.png, captioned with its gait figures (issue 21 item 5)."""
    md = (built / "report.md").read_text(encoding="utf-8")
    assert "the motion over a long look" in md
    usable = [r for r in tracked.values() if not _crashed(r) and _usable(r)]
    method = {r.data.params.get("synthesis.method", "keypose") for r in usable}
    assert len(method) == 1
    method = method.pop()
    for lab in {_label(r) for r in usable}:
        for suffix in ("top-view", "ankles"):
            assert f"figures/claim-3-{suffix}-{method}-{lab}.png" in md, (lab, suffix)
    assert "heading change" in md and "deg/10 m" in md
    rows = {r[1]["text"]: r for r in doc.tables["claim-3-long-look-table"]}
    assert set(rows) == {_label(r) for r in usable} | {""}
    for lab, row in rows.items():
        if not lab:
            continue
        runs = [r for r in usable if _label(r) == lab]
        assert row[2]["text"] == str(len(runs))
        # column 3: heading change per 10 m, the mean over seeds of each run's mean over its thetas
        mean, _, _ = _seed_interval(_seed_means(runs, lambda r: r.data.metrics["heading_change_deg_per_10m"]))
        assert float(row[3]["data-value"]) == pytest.approx(mean, rel=1e-9)


@pytest.mark.slow
def test_images_decode(doc):
    from PIL import Image

    assert len(doc.images) >= 9     # a one-configuration sweep omits its 3 degenerate figures (with a reason)
    kinds = set()
    for img in doc.images:
        m = re.fullmatch(r"data:(image/(png|gif));base64,([A-Za-z0-9+/=]+)", img["src"])
        assert m, img["src"][:60]
        im = Image.open(io.BytesIO(base64.b64decode(m.group(3), validate=True)))
        im.load()
        assert im.width > 100 and im.height > 50
        assert im.format.lower() == m.group(2)
        kinds.add(im.format)
        if im.format == "GIF":
            assert im.n_frames > 10            # animated
    assert kinds == {"PNG", "GIF"}


@pytest.mark.slow
def test_markdown_figures_and_logged_artifacts(built, doc, client, sweep):
    from PIL import Image

    md = (built / "report.md").read_text(encoding="utf-8")
    refs = re.findall(r"!\[[^\]]*\]\((figures/[^)]+)\)", md)
    assert len(refs) == len(doc.images)
    for ref in refs:
        Image.open(built / ref).load()
    for verdict_cell in doc.tables["claims-table"]:
        assert f"| {verdict_cell[2]['text']} |" in md
    logged = {f.path for f in client.list_artifacts(sweep[1], "report")}
    assert {"report/report.html", "report/report.md", "report/figures"} <= logged
    assert len(client.list_artifacts(sweep[1], "report/figures")) == len(refs)


def _strip_timestamp(text: str) -> str:
    return re.sub(r"Generated \d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC", "Generated <time>", text)


@pytest.mark.slow
def test_same_runs_same_report(sweep, built):
    from reports.build import main

    uri, sweep_id, tmp = sweep
    again = tmp / "report-again"
    assert main(["--tracking-uri", uri, "--sweep-id", sweep_id, "--out", str(again), "--no-log"]) == 0
    for name in ("report.html", "report.md"):
        a = (built / name).read_text(encoding="utf-8")
        b = (again / name).read_text(encoding="utf-8")
        assert a.count("Generated ") == 1
        assert _strip_timestamp(a) == _strip_timestamp(b), name
    assert sorted(p.name for p in (again / "figures").iterdir()) == sorted(p.name for p in (built / "figures").iterdir())


@pytest.mark.slow
def test_cli_reports_a_missing_experiment_in_one_line(sweep, tmp_path, capsys):
    from reports.build import EXIT_NOTHING_TO_REPORT, main

    code = main(["--tracking-uri", sweep[0], "--experiment", "nope", "--out", str(tmp_path / "out")])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("reports.build:")]
    assert code == EXIT_NOTHING_TO_REPORT == 2
    assert len(err) == 1 and err[0] == "reports.build: experiment 'nope' not found in the tracking store; " \
                                      "experiments there: Default, walker"
    assert not (tmp_path / "out").exists()


def test_the_cli_computes_with_numpys_default_blas_threads():
    """``python -m reports.build`` loads numpy before the experiments package, which would pin BLAS to
    one thread: the thread count changes the last digits of claim 5's float64 scores and Figure 7b's
    pixels (313085.05986982444 against ...415 for a walker model), and the reports built so far used
    numpy's default."""
    pytest.importorskip("threadpoolctl")
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                            "MKL_NUM_THREADS")}
    probe = ("{}; import threadpoolctl; print(max(i['num_threads'] for i in threadpoolctl.threadpool_info() "
             "if i['user_api'] == 'blas'))")
    # reports.build imports nothing heavy at import (--help is fast); main() loads numpy first, then the rest
    cli = "import reports.build as b; b._load_numpy_first(); import reports.collect, reports.redaction"
    threads = [subprocess.run([sys.executable, "-c", probe.format(code)], cwd=REPO, env=env, capture_output=True,
                              text=True, timeout=300, check=True).stdout.strip() for code in ("import numpy", cli)]
    assert threads[1] == threads[0], threads


def test_cli_refuses_a_missing_store_without_creating_it(tmp_path, capsys):
    from reports.build import main

    db = tmp_path / "nowhere" / "mlflow.db"
    assert main(["--tracking-uri", f"sqlite:///{db}"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("reports.build:")]
    assert err == [f"reports.build: tracking store {db} does not exist; run a sweep first "
                   "(python -m experiments.run -m ...) or pass --tracking-uri"]
    assert not db.exists() and not db.parent.exists()


def _build_cli(args, tmp_path) -> tuple[subprocess.CompletedProcess, set]:
    """``python -X importtime -m reports.build ARGS``: the process and the modules it imported."""
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "reports.build", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)
    imported = {ln.rsplit("|", 1)[1].strip() for ln in done.stderr.splitlines() if ln.startswith("import time:")}
    done.stderr = "\n".join(ln for ln in done.stderr.splitlines() if not ln.startswith("import time:"))
    return done, imported


#: What the answer to a store with nothing in it must not wait for (the message is redacted: numpy first,
#: then the experiments package's redaction; --help loads neither)
BUILD_HEAVY = {"pandas", "mlflow", "matplotlib", "sqlalchemy", "scipy"}


@pytest.mark.parametrize("kind", ["no runs", "no tables", "file store", "plain path"])
def test_cli_refuses_a_store_with_nothing_to_report_in_one_line_before_mlflow_loads(kind, tmp_path):
    import sqlite3

    db = tmp_path / "mlflow.db"
    if kind == "no runs":                      # MLflow's runs table, empty
        con = sqlite3.connect(db)
        con.execute("CREATE TABLE runs (run_uuid TEXT, lifecycle_stage TEXT)")
        con.commit()
        con.close()
        uri, reason = f"sqlite:///{db}", f"tracking store {db} holds no runs; run a sweep first"
    elif kind == "no tables":                  # an empty file, e.g. left by an interrupted first run
        db.write_bytes(b"")
        uri, reason = f"sqlite:///{db}", f"tracking store {db} holds no MLflow runs table"
    else:
        uri = f"file://{tmp_path}/mlruns" if kind == "file store" else f"{tmp_path}/mlruns"
        reason = (f"--tracking-uri {uri}: a file:// or plain-path store (MLflow's file store) is not supported; "
                  "expected sqlite:////abs/path/mlflow.db or an http:// tracking server")
    done, imported = _build_cli(["--tracking-uri", uri, "--out", str(tmp_path / "out")], tmp_path)
    assert done.returncode == 2, done.stderr[-3000:]
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith(f"reports.build: {reason}"), line
    assert not imported & BUILD_HEAVY, sorted(imported & BUILD_HEAVY)
    assert not (tmp_path / "out").exists() and not (tmp_path / "mlruns").exists()


def test_cli_help_is_plain_text_says_where_the_report_goes_and_loads_nothing_heavy(tmp_path):
    done, imported = _build_cli(["--help"], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    text = done.stdout
    assert "``" not in text and ":mod:" not in text and ":func:" not in text        # no reST markup
    assert "By default the report is also written into the tracking store" in text
    for option in ("--tracking-uri", "--experiment", "--sweep-id", "--run-id", "--out", "--no-log", "--quiet"):
        assert option in text
    assert not imported & (BUILD_HEAVY | {"numpy", "experiments"}), sorted(imported & (BUILD_HEAVY | {"numpy"}))


# -- headless Chromium over the DevTools protocol (tests/support/chromium.py) -----------------------

@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (CI installs it: .ci/setup.d/20-chromium.sh)")
def test_html_in_headless_chromium(built, tmp_path_factory):
    from support.chromium import Page, headless_chromium

    profile = tmp_path_factory.mktemp("chromium-profile")
    shots = tmp_path_factory.mktemp("report-screenshot")
    with headless_chromium(profile, shots / "chromium-stderr.txt") as cdp:
        page = Page(cdp)
        page.navigate((built / "report.html").as_uri())
        status = page.evaluate("Promise.all(Array.from(document.images).map(i => i.decode().then(() => "
                               "[i.naturalWidth, i.naturalHeight, i.closest('figure').id], "
                               "e => [0, 0, i.closest('figure').id + ': ' + e])))", await_promise=True)
        path = page.screenshot(shots / "report.png", full_page=True)
        print(f"report screenshot: {path}")
        errors = page.errors()
    assert errors == []
    assert len(status) >= 9     # a one-configuration sweep omits its 3 degenerate figures (with a reason)
    assert all(w > 0 and h > 0 for w, h, _ in status), status
    from PIL import Image

    im = Image.open(path)
    assert im.width == 1400 and im.height > 3000
