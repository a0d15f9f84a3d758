"""``python -m experiments.long_walks_figures``: a long root top view and ankle height tracks, before/after.

    python -m experiments.long_walks_figures --tracking-uri sqlite:////abs/long.db --experiment long_walks \\
        --pair tired_001 --n-states 4 --seed 0 --theta 0.5 --out docs/figures

For one pair, N and seed of the preset ``experiment=long_walks``, draws every synthesis the store
holds (each method with and without its side terms) at one theta from the tracked BVH artifacts,
beside the captures as the model saw them: ``long_walks_root_top_view.png`` (the root's floor path
of the whole synthesis, every path from the origin) and ``long_walks_ankle_heights.png`` (both
ankles' heights above the captures' floor over the first 6 s, the floor and 1 cm under it marked).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.long_walks_table import (PENETRATION_M, _artifact_dir, _captures, _heights_m, _short,  # noqa: E402
                                          synthesis_label)

#: Seconds of ankle height shown (about five gait cycles: the swing shapes stay readable).
TRACK_SECONDS = 6.0


def _runs(uri, experiment, pair, n_states, seed):
    from experiments.tracking import Store

    out = {}
    for run in Store(uri, experiment).search("attributes.status = 'FINISHED'"):
        p = run.data.params
        files = json.loads(p.get("data.files", "[]") or "[]")
        if (pair in {_short(f) for f in files} and p.get("hmm.n_states") == str(n_states)
                and p.get("hmm.seed") == str(seed)):
            out.setdefault(synthesis_label(p), run)
    return out


def main(argv=None) -> int:
    from experiments.plots import root_top_view
    from sdtg.motion.bvh import read_bvh

    ap = argparse.ArgumentParser(prog="python -m experiments.long_walks_figures", description=__doc__.splitlines()[0])
    ap.add_argument("--tracking-uri", required=True)
    ap.add_argument("--experiment", default="long_walks")
    ap.add_argument("--pair", default="tired_001", help="a take of the pair, short name (e.g. tired_001)")
    ap.add_argument("--n-states", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--theta", default="0.5", help="as in the artifact's name theta_<theta>.bvh")
    ap.add_argument("--out", type=Path, default=Path("."))
    args = ap.parse_args(argv)
    runs = _runs(args.tracking_uri, args.experiment, args.pair, args.n_states, args.seed)
    if not runs:
        print(f"no finished run of pair {args.pair!r} N={args.n_states} seed={args.seed} in {args.experiment!r}",
              file=sys.stderr)
        return 1
    labels = sorted(runs)
    p = runs[labels[0]].data.params
    files = tuple(json.loads(p["data.files"]))
    features = tuple(sorted((k.split(".", 1)[1], v) for k, v in p.items() if k.startswith("features.")))
    captures, floor, *_ = _captures(p["data.folder"], files, features)
    motions = [read_bvh(_artifact_dir(runs[k].info.artifact_uri) / "synth" / f"theta_{args.theta}.bvh") for k in labels]
    title = f"{' / '.join(_short(f) for f in files)}, dtg N={args.n_states} seed {args.seed}, theta={args.theta}"
    args.out.mkdir(parents=True, exist_ok=True)
    root_top_view(motions, labels, args.out / "long_walks_root_top_view.png",
                  title=f"{title}: {p.get('synthesis.n_cycles')} cycles", training=captures,
                  training_labels=[f"capture {_short(f)}" for f in files])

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
    fig.savefig(args.out / "long_walks_ankle_heights.png", dpi=80)
    plt.close(fig)
    print(f"wrote {args.out / 'long_walks_root_top_view.png'} and {args.out / 'long_walks_ankle_heights.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
