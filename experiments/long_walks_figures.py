"""``python -m experiments.long_walks_figures``: a long root top view, ankle height tracks and stick figures.

    python -m experiments.long_walks_figures --tracking-uri sqlite:////abs/long.db --experiment long_walks \\
        --pair tired_001 --n-states 4 --seed 0 --theta 0.5 --out docs/figures
    python -m experiments.long_walks_figures ... --structure pca10 --data cmu_tpose --prefix long_walks_cmu_pca10

For one pair, structure, N and seed of the preset ``experiment=long_walks`` (on one data set,
``data.label``), draws every synthesis the store holds (each method with and without its side
terms) at one theta from the tracked BVH artifacts, beside the captures as the model saw them
(the run's training takes encoded and decoded with its feature settings):
``<prefix>_root_top_view.png`` (the root's floor path of the whole synthesis, every path from the
origin), ``<prefix>_ankle_heights.png`` (both ankles' heights above the captures' floor over the
first 6 s, the floor and 1 cm under it marked) and ``<prefix>_stick_figures.png`` (one gait
cycle's poses from the side, the capture first).  The figures' numbers are the study view's
(``python -m reports.studies --study long_walks``): this command only draws.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from functools import lru_cache
from pathlib import Path
from urllib.parse import unquote, urlparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from reports.studies.long_walks import synthesis_label  # noqa: E402

#: Seconds of ankle height shown (about five gait cycles: the swing shapes stay readable).
TRACK_SECONDS = 6.0
#: Seconds of motion the stick figures span (about one gait cycle of the shared takes).
STICK_SECONDS = 1.2
#: An ankle this far (m) below the captures' floor penetrates it (issue 21).
PENETRATION_M = 0.01
#: Percentile of each ankle's captured heights taken as its floor (sdtg.metrics.gait's rule).
FLOOR_PERCENTILE = 5.0


def _short(name: str) -> str:
    m = re.match(r"^dataset-1_walk_(.+)\.bvh$", str(name))
    return m.group(1) if m else str(name)


def _artifact_dir(uri: str) -> Path:
    parsed = urlparse(uri)
    return Path(unquote(parsed.path)) if parsed.scheme in ("", "file") else Path(uri)


def _ankles(motion) -> list[str]:
    from sdtg.motion.presets import role_map

    roles = role_map(motion.joint_names)
    return [roles["l_foot"], roles["r_foot"]]


def _heights_m(motion) -> np.ndarray:
    from sdtg.motion.motion import metres_per_unit

    idx = [motion.joint_names.index(n) for n in _ankles(motion)]
    return motion.world_positions()[:, idx, 1] * metres_per_unit(motion.unit)


@lru_cache(maxsize=16)
def _captures(folder: str, files: tuple, features: tuple, unit: str):
    """(decoded takes, ankle floor (F,) m) of a run's training takes as its model saw them."""
    from sdtg.motion.bvh import read_bvh
    from sdtg.motion.features import PoseEncoder

    f = dict(features)
    kw = {} if unit in ("", "None", "null") else {"unit": float(unit) if re.match(r"^[0-9.eE+-]+$", unit) else unit}
    takes = [read_bvh(Path(folder) / name, **kw) for name in files]
    enc = PoseEncoder(joints=f["joints"], root=f["root"], fps=float(f["fps"]), chart=f.get("chart", "mean"),
                      heading_smoothing=float(f.get("heading_smoothing", 0.0))).fit(takes)
    decoded = [enc.inverse_transform(enc.transform(m), **enc.initial_state(m)) for m in takes]
    floor = np.percentile(np.concatenate([_heights_m(m) for m in decoded]), FLOOR_PERCENTILE, axis=0)
    return decoded, floor


def _structure(p: dict) -> str:
    s = p.get("structure.name", "?")
    if s != "pca":
        return s
    return s + str(p.get("structure.n_components", "")) + ("z" if p.get("structure.standardize") == "True" else "")


def _runs(uri, experiment, pair, n_states, seed, structure="dtg", data=None):
    from experiments.tracking import Store

    out = {}
    for run in Store(uri, experiment).search("attributes.status = 'FINISHED'"):
        p = run.data.params
        files = json.loads(p.get("data.files", "[]") or "[]")
        if (pair in {_short(f) for f in files} and p.get("hmm.n_states") == str(n_states)
                and p.get("hmm.seed") == str(seed) and _structure(p) == structure
                and (data is None or p.get("data.label") == data)):
            out.setdefault(p.get("data.label"), {}).setdefault(synthesis_label(p), run)
    if len(out) > 1:                # one data set per figure: two skeletons' units and floors do not mix
        raise SystemExit(f"runs of pair {pair!r} {structure} N={n_states} seed={seed} on {len(out)} data sets "
                         f"({', '.join(sorted(map(str, out)))}); pick one with --data")
    return next(iter(out.values()), {})


def _synth_file(artifacts: Path, theta: str) -> Path:
    """The run's ``synth/theta_<t>.bvh`` whose t equals ``theta`` as a number (``1`` and ``1.0`` alike)."""
    files = sorted((artifacts / "synth").glob("theta_*.bvh"))
    for f in files:
        try:
            if float(f.stem[len("theta_"):]) == float(theta):
                return f
        except ValueError:  # a P >= 2 grid's "theta_a,b": compared as text
            if f.stem[len("theta_"):] == theta:
                return f
    names = [f.stem[len("theta_"):] for f in files]
    have = ", ".join(sorted(names, key=lambda t: (0, float(t), "") if t.replace(".", "", 1).isdigit() else (1, 0.0, t)))
    raise SystemExit(f"--theta {theta}: no synthesis {artifacts / 'synth'}/theta_{theta}.bvh (the run has: {have})")


def main(argv=None) -> int:
    from experiments.plots import root_top_view, stick_figures
    from sdtg.motion.bvh import read_bvh

    ap = argparse.ArgumentParser(prog="python -m experiments.long_walks_figures", description=__doc__.splitlines()[0])
    ap.add_argument("--tracking-uri", required=True)
    ap.add_argument("--experiment", default="long_walks")
    ap.add_argument("--pair", default="tired_001", help="a take of the pair, short name (e.g. tired_001)")
    ap.add_argument("--n-states", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--structure", default="dtg", help="dtg, diag, pca10, ... (pca + its n_components; "
                    "+ 'z' with structure.standardize, e.g. pca10z)")
    ap.add_argument("--data", default=None, help="the runs' data.label (the data folder's name, e.g. "
                    "bandai_dataset1_walk, cmu_tpose); needed when the store has the pair on several")
    ap.add_argument("--theta", default="0.5", help="as in the artifact's name theta_<theta>.bvh")
    ap.add_argument("--out", type=Path, default=Path("."))
    ap.add_argument("--prefix", default="long_walks", help="file names <prefix>_root_top_view.png, ...")
    args = ap.parse_args(argv)
    runs = _runs(args.tracking_uri, args.experiment, args.pair, args.n_states, args.seed, args.structure, args.data)
    if not runs:
        print(f"no finished run of pair {args.pair!r} {args.structure} N={args.n_states} seed={args.seed}"
              f"{'' if args.data is None else ' data ' + repr(args.data)} in {args.experiment!r}", file=sys.stderr)
        return 1
    labels = sorted(runs)
    p = runs[labels[0]].data.params
    files = tuple(json.loads(p["data.files"]))
    features = tuple(sorted((k.split(".", 1)[1], v) for k, v in p.items() if k.startswith("features.")))
    captures, floor = _captures(p["data.folder"], files, features, str(p.get("data.unit", "")))
    motions = [read_bvh(_synth_file(_artifact_dir(runs[k].info.artifact_uri), args.theta), unit=captures[0].unit)
               for k in labels]
    title = (f"{p.get('data.label', '')}: {' / '.join(_short(f) for f in files)}, {args.structure} N={args.n_states} "
             f"seed {args.seed}, theta={args.theta}")
    args.out.mkdir(parents=True, exist_ok=True)
    out = {k: args.out / f"{args.prefix}_{k}.png" for k in ("root_top_view", "ankle_heights", "stick_figures")}
    root_top_view(motions, labels, out["root_top_view"], title=f"{title}: {p.get('synthesis.n_cycles')} cycles",
                  training=captures, training_labels=[f"capture {_short(f)}" for f in files])

    shown = [(f"capture {_short(files[0])}", captures[0])] + list(zip(labels, motions))
    fig, axes = plt.subplots(len(shown), 1, figsize=(9.0, 1.7 * len(shown)), sharex=True, sharey=True)
    for ax, (label, m) in zip(np.atleast_1d(axes), shown):
        h = (_heights_m(m) - floor[None, :]) * 100.0
        n = min(len(h), int(TRACK_SECONDS * m.fps))
        t = np.arange(n) / m.fps
        ax.plot(t, h[:n, 0], lw=1.2, label="left ankle")
        ax.plot(t, h[:n, 1], lw=1.2, label="right ankle")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.axhline(-100.0 * PENETRATION_M, color="r", lw=0.6, ls=":")
        ax.set_title(label, fontsize=8, loc="left")
        ax.set_ylabel("cm")
        ax.grid(True, lw=0.3, alpha=0.5)
    np.atleast_1d(axes)[0].legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("s")
    fig.suptitle(f"{title}: ankle height above the captures' floor (dotted: 1 cm under it)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out["ankle_heights"], dpi=80)
    plt.close(fig)

    # one gait cycle from the side, a second into the clip (past the first frames' settling)
    def cycle(m):
        start = min(int(1.0 * m.fps), max(m.n_frames - 2, 0))
        return m.slice(start, start + int(STICK_SECONDS * m.fps))

    stick_figures([cycle(m) for _, m in shown], [label for label, _ in shown], out["stick_figures"], n_poses=8,
                  title=f"{title}: {STICK_SECONDS:g} s from 1 s in")
    print("wrote " + ", ".join(str(v) for v in out.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
