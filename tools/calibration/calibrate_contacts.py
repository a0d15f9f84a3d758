"""Calibrate foot-contact detection on the shared real walks and on the walker.

A calibration of a metric on the captures (the detector's thresholds), not a timing and not a
study of the model: it lives in tools/, its results stay in benchmarks/results/ where docs/contacts.md
links them. Its last part (synthesised walks before/after foot_lock) fits models directly; the
framework's measure of the same is the planted_feet study (``experiment=planted_feet``, its
mlpg+lock rows; docs/mlpg.md).

For each detector setting (height above each foot's own floor, speed bound, trim) and for
GMD's 5 cm height-only test, on every shared Bandai take (ankles and toes) and on the
procedural walker (whose planted feet never slide: true skate 0):

* contact fraction, GMD skate ratio and median contact-foot speed of the capture itself
  (a real walk barely slides: its figure should be near 0);
* sensitivity: the same take with its whole body gliding forward at an extra 50 / 100 cm/s
  (planted feet then slide at that speed): the median contact-foot speed the metric reads
  (should be the glide) and the skate ratio at 100 cm/s (should be high).

Then the per-take table at the library defaults (sdtg.motion.contact), foot_lock on every
take made to glide at +30 cm/s (and on the capture itself), and one plot of foot height,
speed and contact over time for a real take.

Run (from the repository root):

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python tools/calibration/calibrate_contacts.py [--quick] [--docs]

Last, synthesised walks (paper setting, three pairs of takes) beside their captures: skate
raw and after foot_lock with either anchor, and a before/after plot.

``--quick``: 6 takes, 4 settings, one pair.  ``--no-synth``: skip the model fits.
``--calibrated``: only the table of thresholds calibrated per take (issue 21, contacts_calibrated.csv).
``--docs``: rewrite the tables in docs/contacts.md.
Writes benchmarks/results/contacts_grid.csv, contacts_takes.csv, contacts_footlock.csv,
contacts_synth.csv, contacts_normal_001.png, contacts_footlock_synth.png (``_quick`` before ``.csv`` in quick mode).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from plot_contacts import plot_foot_contacts, plot_foot_lock  # noqa: E402

from sdtg.metrics import foot_skate, root_jumps  # noqa: E402
from sdtg.motion import read_bvh  # noqa: E402
from sdtg.motion import contact as ct  # noqa: E402
from sdtg.motion.footlock import foot_lock  # noqa: E402
from sdtg.metrics import motion_foot_skate  # noqa: E402
from sdtg.motion.walker import generate_walk  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
DOCS = ROOT / "docs" / "contacts.md"
PLOT_TAKE = "dataset-1_walk_normal_001.bvh"
GLIDES_CM_S = (50.0, 100.0)
WALKER_STYLES = {"walker default": {}, "walker slow": {"speed": 0.8, "stride_length": 0.9},
                 "walker fast": {"speed": 1.6, "stride_length": 1.5}}

# a setting: (height m, speed m/s, trim s, edge speed factor); inf = no peeling of fast run ends
INF = float("inf")
ENDS = ((0.0, INF), (1 / 30, INF), (0.0, ct.EDGE_SPEED_FACTOR))
FULL_GRID = [(h, v, trim, k) for h in (0.02, 0.03, 0.05) for v in (0.75, 1.0, 1.5, 2.0) for trim, k in ENDS]
QUICK_GRID = [(0.03, 1.0, 0.0, INF), (0.03, 1.5, 0.0, INF), (0.03, 1.5, 1 / 30, INF), (0.03, 1.5, 0.0, 3.0)]
DEFAULT = (ct.HEIGHT_THRESHOLD_M, ct.SPEED_THRESHOLD_M_S, ct.TRIM_S, ct.EDGE_SPEED_FACTOR)


def find_mocap() -> Path:
    env = os.environ.get("SDTG_MOCAP_DIR")
    for c in ([Path(env)] if env else []) + [ROOT.parent / "shared" / "data" / "mocap", Path("/work/shared/data/mocap")]:
        if (c / "bandai_dataset1_walk").is_dir():
            return c / "bandai_dataset1_walk"
    sys.exit("shared mocap not found: set SDTG_MOCAP_DIR")


class Take:
    """World positions of one motion's feet and hips, cached once."""

    def __init__(self, name, motion):
        self.name = name
        self.fps = motion.fps
        self.unit = motion.unit
        self.n_frames = motion.n_frames
        self.feet = ct.foot_joint_names(motion.joint_names)
        P = motion.world_positions()
        hips = motion.skeleton.index("Hips")
        self.P = P[:, [motion.skeleton.index(n) for n in self.feet] + [hips]]    # feet ..., hips

    def glide(self, speed_cm_s):
        """Positions with the whole body gliding forward at an extra ``speed_cm_s`` (a root glide)."""
        hips = self.P[:, -1]
        fwd = hips[-1, [0, 2]] - hips[0, [0, 2]]
        fwd = fwd / max(np.linalg.norm(fwd), 1e-12)
        shift = speed_cm_s / 100.0 / ct.metres_per_unit(self.unit) * np.arange(self.n_frames) / self.fps
        Q = self.P.copy()
        Q[..., 0] += (fwd[0] * shift)[:, None]
        Q[..., 2] += (fwd[1] * shift)[:, None]
        return Q


def skate(take, setting, P=None):
    """Skate figures of a take (optionally re-positioned) under a setting; None = GMD height-only."""
    P = take.P if P is None else P
    F = len(take.feet)
    ex = root_jumps(P[:, -1], take.fps, take.unit)
    idx = list(range(F))
    if setting is None:
        return foot_skate(P, take.fps, take.unit, idx, exclude=ex)
    h, v, trim, k = setting
    mask = ct.detect_contacts(P[:, :F], take.fps, take.unit, height_threshold=h, speed_threshold=v, trim=trim,
                              edge_speed_factor=k)
    return foot_skate(P, take.fps, take.unit, idx, contact=mask, exclude=ex)


def label(setting):
    if setting is None:
        return "GMD: height < 5 cm only"
    h, v, trim, k = setting
    ends = (f"ends peeled above {k:g}x run median (>= {ct.EDGE_SPEED_FLOOR_M_S:g} m/s)" if np.isfinite(k)
            else f"ends trimmed {round(trim * 30):d}/30 s" if trim else "ends kept")
    return f"h < {100 * h:g} cm, v < {v:g} m/s, {ends}"


def grid_rows(takes, walkers, grid):
    rows = []
    for setting in [None] + grid:
        real = [skate(t, setting) for t in takes]
        glides = {g: [skate(t, setting, t.glide(g)) for t in takes] for g in GLIDES_CM_S}
        walk = [skate(w, setting) for w in walkers]
        rows.append({
            "setting": label(setting) + (" (default)" if setting == DEFAULT else ""),
            "contact": np.mean([r["contact_ratio"] for r in real]),
            "skate_median": np.median([r["skate_ratio"] for r in real]),
            "skate_max": np.max([r["skate_ratio"] for r in real]),
            "speed_median": np.nanmedian([r["median_contact_speed_cm_s"] for r in real]),
            "walker_skate_max": np.max([r["skate_ratio"] for r in walk]),
            "glide50_speed": np.nanmedian([r["median_contact_speed_cm_s"] for r in glides[50.0]]),
            "glide100_speed": np.nanmedian([r["median_contact_speed_cm_s"] for r in glides[100.0]]),
            "glide100_skate": np.median([r["skate_ratio"] for r in glides[100.0]]),
            "glide100_contact": np.mean([r["contact_ratio"] for r in glides[100.0]]),
        })
    return rows


GRID_COLUMNS = [("setting", "setting", "{}"), ("contact", "contact fraction", "{:.2f}"),
                ("skate_median", "skate ratio (median take)", "{:.3f}"), ("skate_max", "skate ratio (worst take)", "{:.3f}"),
                ("speed_median", "median contact-foot speed (cm/s)", "{:.1f}"),
                ("walker_skate_max", "walker skate ratio (worst of 3)", "{:.3f}"),
                ("glide50_speed", "+50 cm/s glide: median contact speed (cm/s)", "{:.1f}"),
                ("glide100_speed", "+100 cm/s glide: median contact speed (cm/s)", "{:.1f}"),
                ("glide100_skate", "+100 cm/s glide: skate ratio", "{:.2f}"),
                ("glide100_contact", "+100 cm/s glide: contact fraction", "{:.2f}")]

TAKE_COLUMNS = [("take", "take", "{}"), ("frames", "frames", "{:d}"), ("contact", "contact fraction", "{:.2f}"),
                ("skate", "skate ratio", "{:.3f}"), ("median_speed", "median contact-foot speed (cm/s)", "{:.1f}"),
                ("mean_speed", "mean slide speed (cm/s)", "{:.1f}"), ("excluded", "root-jump pairs left out", "{:d}"),
                ("gmd_skate", "GMD 5 cm height-only skate ratio", "{:.3f}")]


def take_rows(takes, walkers):
    rows = []
    for t in list(takes) + list(walkers):
        r, g = skate(t, DEFAULT), skate(t, None)
        rows.append({"take": t.name.replace("dataset-1_walk_", "").replace(".bvh", ""), "frames": t.n_frames,
                     "contact": r["contact_ratio"], "skate": r["skate_ratio"],
                     "median_speed": r["median_contact_speed_cm_s"], "mean_speed": r["slide_speed_cm_s"],
                     "excluded": r["n_excluded_frames"], "gmd_skate": g["skate_ratio"]})
    return rows


LOCK_GLIDE_CM_S = 30.0
LOCK_COLUMNS = [("take", "take", "{}"), ("before", "median ankle contact speed, glided (cm/s)", "{:.1f}"),
                ("after", "after foot_lock (cm/s)", "{:.2g}"), ("capture", "capture itself (cm/s)", "{:.1f}"),
                ("capture_locked", "capture after foot_lock (cm/s)", "{:.2g}"),
                ("drop", "max root drop, glided (cm)", "{:.1f}"),
                ("shift", "capture: max ankle shift by foot_lock (cm)", "{:.1f}"),
                ("bone", "max bone-length change (cm)", "{:.1e}")]


def glided_motion(m, speed_cm_s):
    """The motion with its whole body gliding forward at an extra ``speed_cm_s``: planted feet slide."""
    out = m.slice()
    P = m.world_positions()
    hips = m.skeleton.index("Hips")
    fwd = P[-1, hips, [0, 2]] - P[0, hips, [0, 2]]
    fwd = fwd / max(np.linalg.norm(fwd), 1e-12)
    shift = speed_cm_s / 100.0 / ct.metres_per_unit(m.unit) * np.arange(m.n_frames) / m.fps
    out.translations[:, 0, 0] += fwd[0] * shift
    out.translations[:, 0, 2] += fwd[1] * shift
    return out


def _bones(m):
    P = m.world_positions()
    par = m.skeleton.parents
    return np.linalg.norm(P[:, 1:] - P[:, par[1:]], axis=-1)


def lock_rows(motions):
    """foot_lock on each take glided by LOCK_GLIDE_CM_S, and on the capture itself (ankles)."""
    rows = []
    for name, m in motions.items():
        contacts = ct.foot_contacts(m, use_toes=False)
        g = glided_motion(m, LOCK_GLIDE_CM_S)
        locked = foot_lock(g, contacts)
        cap_locked = foot_lock(m, contacts)
        fig = {k: motion_foot_skate(x, contacts=contacts)["median_contact_speed_cm_s"]
               for k, x in (("before", g), ("after", locked), ("capture", m), ("capture_locked", cap_locked))}
        ankles = [m.skeleton.index(n) for n in contacts]
        shift = np.linalg.norm(cap_locked.world_positions()[:, ankles] - m.world_positions()[:, ankles], axis=-1)
        rows.append({"take": name.replace("dataset-1_walk_", "").replace(".bvh", ""), **fig, "shift": float(shift.max()),
                     "drop": float(np.max(g.translations[:, 0, 1] - locked.translations[:, 0, 1])),
                     "bone": float(np.max(np.abs(_bones(locked) - _bones(g))))})
    return rows


SYNTH_PAIRS = [("normal_001", "musical_002"), ("proud_001", "tired_001"), ("angry_002", "sad_001")]
SYNTH_COLUMNS = [("pair", "pair (theta 0 / 1)", "{}"), ("motion", "motion", "{}"), ("skate", "skate ratio", "{:.3f}"),
                 ("median", "median contact-foot speed (cm/s)", "{:.1f}"), ("contact", "contact fraction", "{:.2f}"),
                 ("lock_start", "lock on detected contacts, anchor start: median (cm/s) / root drop (cm)", "{}"),
                 ("lock_mean", "... anchor mean: median / root drop", "{}"),
                 ("lock_mean_redetected", "... anchor mean, re-detected: skate / median", "{}"),
                 ("state_contact", "state contacts (p >= 0.5): fraction", "{:.2f}"),
                 ("lock_state", "lock on state contacts, anchor mean, re-detected: skate / median / root drop", "{}")]


def _frame_states(result):
    """The state of each synthesised frame: that of the nearest key pose."""
    t = np.arange(result.motion.n_frames) * result.frame_time
    return result.state_path[np.argmin(np.abs(t[:, None] - result.key_times[None]), axis=1)]


def synth_rows(folder, pairs, plot_path=None):
    """Synthesised walks (paper setting: 33.3 fps, N = 4, M = 2; diag covariances, heading root)
    beside their training captures, on the paper's 19 joints: skate raw and after foot_lock, with
    contacts detected on the motion itself or taken from the HMM states (contact probability per
    state from the training takes' Viterbi paths, sdtg.motion.contact.state_contact_probabilities)."""
    from sdtg.model import StyleHMM
    from sdtg.motion import resample, select_joints
    from sdtg.motion.features import PoseEncoder
    from sdtg.synthesis import synthesize

    rows = []
    for a, b in pairs:
        walks = [resample(read_bvh(folder / f"dataset-1_walk_{n}.bvh"), 1000 / 30) for n in (a, b)]
        enc = PoseEncoder(joints="paper19", root="heading").fit(walks)
        X = enc.transform(walks)
        model = StyleHMM(n_states=4, n_mix=2, structure="diag", random_state=0).fit(X, [0.0, 1.0])
        captures = [select_joints(w) for w in walks]
        paths = [model.predict(x, [th]) for x, th in zip(X, (0.0, 1.0))]
        masks = [np.column_stack(list(ct.foot_contacts(m, use_toes=False).values())) for m in captures]
        feet = list(ct.foot_contacts(captures[0], use_toes=False))
        if any(len(p) != len(c) for p, c in zip(paths, masks)):
            raise SystemExit(f"{a}/{b}: Viterbi paths and contact masks differ in length")
        probs = ct.state_contact_probabilities(paths, masks, model.n_states)
        items = [(f"capture {n}", m, p) for n, m, p in zip((a, b), captures, paths)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for th in (0.0, 0.5, 1.0):
                res = synthesize(model, [th], enc, n_cycles=3)
                items.append((f"synthesised theta={th:g}", res.motion, _frame_states(res)))
        for label_, m, states in items:
            r = motion_foot_skate(m)
            c = ct.foot_contacts(m, use_toes=False)
            row = {"pair": f"{a} / {b}", "motion": label_, "skate": r["skate_ratio"],
                   "median": r["median_contact_speed_cm_s"], "contact": r["contact_ratio"]}
            for anchor in ("start", "mean"):
                L = foot_lock(m, c, anchor=anchor)
                lr = motion_foot_skate(L, contacts=c)
                drop = float(np.max(m.translations[:, 0, 1] - L.translations[:, 0, 1]))
                row[f"lock_{anchor}"] = f"{lr['median_contact_speed_cm_s']:.2g} / {drop:.1f}"
                if anchor == "mean":
                    rd = motion_foot_skate(L)
                    row["lock_mean_redetected"] = f"{rd['skate_ratio']:.3f} / {rd['median_contact_speed_cm_s']:.1f}"
                if plot_path is not None and anchor == "mean" and label_ == "synthesised theta=0.5" and not rows_plotted(rows):
                    _plot_lock(m, L, c, plot_path, f"{a} / {b}, {label_}: foot_lock (anchor mean)")
            cs = ct.contacts_from_states(states, probs, feet)
            row["state_contact"] = float(np.mean([v.mean() for v in cs.values()]))
            Ls = foot_lock(m, cs, anchor="mean")
            rs = motion_foot_skate(Ls)
            drop = float(np.max(m.translations[:, 0, 1] - Ls.translations[:, 0, 1]))
            row["lock_state"] = f"{rs['skate_ratio']:.3f} / {rs['median_contact_speed_cm_s']:.1f} / {drop:.1f}"
            rows.append(row)
    return rows


def rows_plotted(rows):
    return any(r["motion"] == "synthesised theta=0.5" for r in rows)


def _plot_lock(m, L, contacts, path, title):
    names = list(contacts)
    idx = [m.skeleton.index(n) for n in names]
    P, Q = m.world_positions(), L.world_positions()
    hips = m.skeleton.index("Hips")
    fwd = P[-1, hips, [0, 2]] - P[0, hips, [0, 2]]
    fwd = fwd / max(np.linalg.norm(fwd), 1e-12)
    s = ct.metres_per_unit(m.unit) * 100.0
    along = lambda X: (X[:, idx][..., [0, 2]] @ fwd) * s   # noqa: E731
    plot_foot_lock(np.arange(m.n_frames) / m.fps, along(P), along(Q), np.column_stack([contacts[n] for n in names]),
                   names, P[:, hips, 1] * s, Q[:, hips, 1] * s, path, title=title)


CALIBRATED_COLUMNS = [("take", "take", "{}"), ("height", "contact height (cm)", "{:.2f}"),
                      ("skate_speed", "skate speed (cm/s)", "{:.1f}"),
                      ("contact", "contact fraction", "{:.2f}"), ("skate", "skate ratio, calibrated", "{:.3f}"),
                      ("skate_fixed", "skate ratio, 3 cm / 0.5 m/s", "{:.3f}"),
                      ("glide", "+30 cm/s glide: skate ratio, calibrated", "{:.2f}"),
                      ("glide_fixed", "+30 cm/s glide: skate ratio, 3 cm / 0.5 m/s", "{:.2f}"),
                      ("glide_speed", "+30 cm/s glide: median contact-foot speed (cm/s)", "{:.1f}")]


def calibrated_rows(motions, walkers):
    """Per take (and walker): the thresholds calibrated on it alone, its own skate under them and under
    the fixed 3 cm / 0.5 m/s, and the same take gliding forward at an extra 30 cm/s under both."""
    rows = []
    for name, m in list(motions.items()) + list(walkers.items()):
        if m.n_frames < 60:
            continue
        t = ct.calibrate_contact_thresholds(m)
        slide = glided_motion(m, LOCK_GLIDE_CM_S) if "Hips" in m.joint_names else None
        own, fixed = motion_foot_skate(m, thresholds=t), motion_foot_skate(m, speed_threshold=0.5)
        g = motion_foot_skate(slide, thresholds=t) if slide is not None else None
        gf = motion_foot_skate(slide, speed_threshold=0.5) if slide is not None else None
        rows.append({"take": name.replace("dataset-1_walk_", "").replace(".bvh", ""), "height": 100 * t.height_m,
                     "skate_speed": 100 * t.skate_speed_m_s, "contact": own["contact_ratio"],
                     "skate": own["skate_ratio"], "skate_fixed": fixed["skate_ratio"],
                     "glide": g["skate_ratio"] if g else float("nan"),
                     "glide_fixed": gf["skate_ratio"] if gf else float("nan"),
                     "glide_speed": g["median_contact_speed_cm_s"] if g else float("nan")})
    return rows


def markdown(rows, columns):
    head = "| " + " | ".join(c[1] for c in columns) + " |"
    sep = "|" + "|".join("---" if i == 0 else "---:" for i in range(len(columns))) + "|"
    def cell(value, fmt):
        return "no contact" if isinstance(value, float) and np.isnan(value) else fmt.format(value)

    body = ["| " + " | ".join(cell(r[k], fmt) for k, _, fmt in columns) + " |" for r in rows]
    return "\n".join([head, sep] + body)


def write_csv(rows, columns, path):
    import csv

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([c[0] for c in columns])
        for r in rows:
            w.writerow([r[k] for k, _, _ in columns])


def replace_block(text, tag, content):
    start, end = f"<!-- {tag}:start -->", f"<!-- {tag}:end -->"
    if start not in text or end not in text:
        raise SystemExit(f"{DOCS}: markers {start} / {end} not found")
    a, b = text.index(start) + len(start), text.index(end)
    return text[:a] + "\n" + content + "\n" + text[b:]


def plot(take_motion, path):
    t = Take(PLOT_TAKE, take_motion)
    F = len(t.feet)
    s = ct.metres_per_unit(t.unit) * 100.0
    h = (t.P[:, :F, 1] - np.percentile(t.P[:, :F, 1], ct.FLOOR_PERCENTILE, axis=0)) * s
    v = np.linalg.norm(np.gradient(t.P[:, :F], axis=0), axis=-1) * t.fps * s
    mask = ct.detect_contacts(t.P[:, :F], t.fps, t.unit)
    r = skate(t, DEFAULT)
    assert np.array_equal(r["contact"], mask[:-1] & mask[1:])   # the plot shows what the metric used
    skating = np.r_[r["skating"], False]
    plot_foot_contacts(np.arange(t.n_frames) / t.fps, h, v, mask, t.feet, path,
                       title=f"{PLOT_TAKE}: height above each foot's own floor, speed, contact (shaded); "
                             f"skate ratio {r['skate_ratio']:.3f}",
                       height_threshold_cm=ct.HEIGHT_THRESHOLD_M * 100, speed_threshold_cm_s=ct.SPEED_THRESHOLD_M_S * 100,
                       skating=skating)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="6 takes, 4 settings")
    ap.add_argument("--docs", action="store_true", help="rewrite the tables in docs/contacts.md")
    ap.add_argument("--mocap", type=Path, default=None, help="folder of the Bandai walk BVH files")
    ap.add_argument("--no-synth", action="store_true", help="skip the synthesised walks (model fits)")
    ap.add_argument("--calibrated", action="store_true", help="only the table of per-take calibrated thresholds")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", "All-NaN slice", RuntimeWarning)   # settings with no contact at all
    t0 = time.perf_counter()
    folder = args.mocap or find_mocap()
    files = sorted(folder.glob("*.bvh"))
    if args.quick:
        files = files[:: max(1, len(files) // 6)][:6]
    motions = {p.name: read_bvh(p) for p in files}
    takes = [Take(n, m) for n, m in motions.items()]
    walkers = [Take(n, generate_walk(s, n_frames=300)) for n, s in WALKER_STYLES.items()]
    grid = QUICK_GRID if args.quick else FULL_GRID
    RESULTS.mkdir(parents=True, exist_ok=True)
    suffix = "_quick" if args.quick else ""
    cr = calibrated_rows(motions, {n: generate_walk(s, n_frames=300) for n, s in WALKER_STYLES.items()})
    write_csv(cr, CALIBRATED_COLUMNS, RESULTS / f"contacts_calibrated{suffix}.csv")
    c_md = markdown(cr, CALIBRATED_COLUMNS)
    print(c_md, flush=True)
    if args.calibrated:
        if args.docs:
            DOCS.write_text(replace_block(DOCS.read_text(), "contacts-calibrated", c_md))
            print(f"rewrote the calibrated table in {DOCS}")
        return
    print(f"{len(takes)} takes, {len(walkers)} walkers, {len(grid)} settings", flush=True)

    gr = grid_rows(takes, walkers, grid)
    tr = take_rows(takes, walkers)
    write_csv(gr, GRID_COLUMNS, RESULTS / f"contacts_grid{suffix}.csv")
    write_csv(tr, TAKE_COLUMNS, RESULTS / f"contacts_takes{suffix}.csv")
    lr = lock_rows(motions)
    write_csv(lr, LOCK_COLUMNS, RESULTS / f"contacts_footlock{suffix}.csv")
    g_md, t_md, l_md = markdown(gr, GRID_COLUMNS), markdown(tr, TAKE_COLUMNS), markdown(lr, LOCK_COLUMNS)
    print(g_md, t_md, l_md, sep="\n\n")
    s_md = None
    if not args.no_synth:
        sr = synth_rows(folder, SYNTH_PAIRS[:1] if args.quick else SYNTH_PAIRS,
                        plot_path=RESULTS / "contacts_footlock_synth.png")
        write_csv(sr, SYNTH_COLUMNS, RESULTS / f"contacts_synth{suffix}.csv")
        s_md = markdown(sr, SYNTH_COLUMNS)
        print("", s_md, sep="\n")
    if PLOT_TAKE in motions:
        plot(motions[PLOT_TAKE], RESULTS / "contacts_normal_001.png")
    if args.docs:
        text = DOCS.read_text()
        text = replace_block(text, "contacts-calibrated", c_md)
        text = replace_block(text, "contacts-grid", g_md)
        text = replace_block(text, "contacts-takes", t_md)
        text = replace_block(text, "contacts-footlock", l_md)
        if s_md is not None:
            text = replace_block(text, "contacts-synth", s_md)
        DOCS.write_text(text)
        print(f"rewrote the tables in {DOCS}")
    print(f"{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
