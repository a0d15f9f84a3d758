"""The paper's experiment on real takes: pairs of shared Bandai walks, several seeds.

For each training pair (theta = right-hand height scaled to 0..1 over the pair), fit
StyleHMM(N=4, M=2) on the 19 joints at 33.3 fps, synthesise at theta = 0, .25, .5, .75, 1 and
measure what issue 10 judges:

- hand height and forward speed of the synthesised walk against the linear interpolation of
  the two training takes (interior error as a fraction of the pair's span; speed relative error);
- theta = 0 and 1 against their own takes (style error over the span, DTW per-joint error, cm);
- components fed by one take only (``unidentified_components``);
- plausibility of the synthesised motion against the training takes;
- ``estimate_style`` on held-out takes: Spearman rank correlation with their measured hand height.

    python benchmarks/real_pairs.py                      # all pairs, seeds 0 1 2, the defaults below
    python benchmarks/real_pairs.py --quick              # one pair, one seed
    python benchmarks/real_pairs.py --option init=phase --option style_tying=state --tag phase+tied
    python benchmarks/real_pairs.py --option init=phase --cycle mean --tag phase_mean   # experiments' cycle

Writes ``benchmarks/results/real_pairs[_<tag>].csv`` and prints a table.  Needs the shared mocap
(``$SDTG_MOCAP_DIR`` or ``../shared/data/mocap``).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sdtg.metrics import dtw_mpjpe  # noqa: E402
from sdtg.model import StyleHMM  # noqa: E402
from sdtg.motion.bvh import read_bvh  # noqa: E402
from sdtg.motion.features import PoseEncoder  # noqa: E402
from sdtg.motion.styles import STYLE_MEASURES  # noqa: E402
from sdtg.synthesis import ExtrapolationWarning, expected_durations, synthesize  # noqa: E402

PAIRS = [  # (theta = 0, theta = 1): low and high right hand, spanning styles and speeds
    ("normal_001", "musical_002"),   # the shared pair of `experiment=paper data=bvh`
    ("tired_001", "happy_002"),
    ("sad_001", "proud_002"),
    ("feminine_001", "childish_002"),
    ("masculinity_002", "not-confident_001"),
]
HELDOUT = ["tired_002", "normal_002", "chimpira_002", "happy_001", "childish_002", "musical_001"]
# (held-out right-hand heights -0.096 .. 0.313 m: they span the training pairs' range)
GRID = [0.0, 0.25, 0.5, 0.75, 1.0]
FPS = 1000 / 30


def mocap_dir() -> Path:
    env = os.environ.get("SDTG_MOCAP_DIR")
    return Path(env) if env else ROOT.parent / "shared" / "data" / "mocap"


def load(name: str):
    return read_bvh(mocap_dir() / "bandai_dataset1_walk" / f"dataset-1_walk_{name}.bvh")


def parse_options(pairs: list[str]) -> dict:
    out = {}
    for p in pairs:
        k, v = p.split("=", 1)
        try:
            v = float(v) if "." in v or "e" in v else int(v)
        except ValueError:
            pass
        out[k] = v
    return out


#: best_path's cycle (--cycle): the library's default, the paper's most probable one, or "mean"
CYCLE = {"cycle": "probable"}


def synth(model, theta, enc, method):
    durations = np.minimum(expected_durations(model.transmat_), 100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        kw = {} if method == "keypose" else {"method": method}
        return synthesize(model, [theta], enc, n_cycles=2, durations=durations, cycle=CYCLE["cycle"], **kw)


def run_one(pair, seed, structure, root, options, method, held_cache):
    hand, speed = STYLE_MEASURES["hand_height_right"], STYLE_MEASURES["speed"]
    takes = [load(n) for n in pair]
    h = np.array([hand(m) for m in takes])
    v = np.array([speed(m) for m in takes])
    enc = PoseEncoder(joints="paper19", root=root, fps=FPS).fit(takes)
    X = enc.transform(takes)
    theta = np.array([0.0, 1.0])
    t0 = time.perf_counter()
    row = {"pair": f"{pair[0]}/{pair[1]}", "seed": seed, "structure": structure, "root": root,
           "method": method}
    try:
        model = StyleHMM(n_states=4, n_mix=2, structure=structure, random_state=seed,
                         **options).fit(X, theta)
    except Exception as e:  # a failed fit is a result
        row.update(status=f"{type(e).__name__}: {str(e)[:60]}")
        return row
    row["fit_s"] = time.perf_counter() - t0
    row["status"] = "ok"
    row["unidentified"] = int(getattr(model, "unidentified_components_", np.nan))
    res = [synth(model, th, enc, method) for th in GRID]
    hs = np.array([hand(r.motion) for r in res])
    vs = np.array([speed(r.motion) for r in res])
    target_h = h[0] + np.array(GRID) * (h[1] - h[0])
    target_v = v[0] + np.array(GRID) * (v[1] - v[0])
    span = abs(h[1] - h[0])
    row["hand_interior_err"] = float(np.max(np.abs(hs[1:-1] - target_h[1:-1])) / span)
    row["hand_end_err"] = float(np.max(np.abs(hs[[0, -1]] - target_h[[0, -1]])) / span)
    row["speed_rel_err_max"] = float(np.max(np.abs(vs - target_v) / target_v))
    vspan = abs(v[1] - v[0])
    row["speed_interior_err_span"] = float(np.max(np.abs(vs[1:-1] - target_v[1:-1])) / max(vspan, 1e-9))
    # theta = 0 / 1 against their own takes (decoded through the encoder: same joints, same rate)
    dec = enc.inverse_transform(X)
    row["dtw_mpjpe_cm_ends"] = float(np.mean([
        dtw_mpjpe(res[i].motion.world_positions(), dec[k].world_positions(), dec[k].unit, band=0.5)
        for i, k in ((0, 0), (-1, 1))]))
    try:
        from sdtg.metrics.plausibility import fit_plausibility, plausibility
    except ImportError:
        fit_plausibility = None
    if fit_plausibility is not None:
        ref = fit_plausibility(dec)
        pl = [plausibility(r.motion, ref) for r in res]
        row["implausible_thetas"] = int(sum(not p["plausible"] for p in pl))
        row["rot_out_of_range_max"] = float(max(p["rotation_out_of_range_ratio"] for p in pl))
    # estimate_style on held-out takes
    est, meas = [], []
    for name in HELDOUT:
        if name not in held_cache:
            held_cache[name] = load(name)
        m = held_cache[name]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                th, _ = model.estimate_style(enc.transform(m))
            except Exception as e:  # noqa: BLE001 -- a crash is a result here
                row["estimate_error"] = f"{type(e).__name__}"
                th = [np.nan]
        est.append(float(np.atleast_1d(th)[0]))
        meas.append(hand(m))
    est = np.array(est)
    row["estimate_abs_max"] = float(np.nanmax(np.abs(est))) if np.isfinite(est).any() else np.nan
    row["estimate_spearman"] = float(spearmanr(est, meas).statistic) if np.isfinite(est).all() else np.nan
    row["synth_speed"] = ";".join(f"{x:.2f}" for x in vs)
    row["target_speed"] = ";".join(f"{x:.2f}" for x in target_v)
    return row


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub table of ``df`` (numbers to 3 significant digits)."""
    def cell(v):
        return f"{v:.3g}" if isinstance(v, float) else str(v)
    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def floor_table() -> pd.DataFrame:
    """Hand-height interior error of the straight line between each pair's two mean poses.

    No model: the two takes' mean pose vectors, mixed linearly at the theta grid and decoded, are
    what a model linear in theta would give if it learned each take's mean exactly.  Their hand
    height still misses the linear target, because hand height is a nonlinear (forward
    kinematics) function of the rotations: a floor for models of the paper's form.
    """
    hand = STYLE_MEASURES["hand_height_right"]
    rows = []
    for a, b in PAIRS:
        takes = [load(a), load(b)]
        enc = PoseEncoder(joints="paper19", root="heading", fps=FPS).fit(takes)
        ma, mb = (x.mean(axis=0) for x in enc.transform(takes))
        hs = np.array([hand(enc.inverse_transform(np.tile((1 - t) * ma + t * mb, (40, 1)))) for t in GRID])
        target = hs[0] + np.array(GRID) * (hs[-1] - hs[0])
        rows.append({"pair": f"{a}/{b}",
                     "linear-pose hand interior error / span": float(np.abs(hs - target)[1:-1].max()
                                                                     / abs(hs[-1] - hs[0]))})
    return pd.DataFrame(rows)


def figures(options, method, root, seed, tag):
    """Fit the first pair and draw what the synthesis looks like (docs/real_data.md's figures)."""
    from experiments.plots import root_top_view, stick_figures

    takes = [load(n) for n in PAIRS[0]]
    enc = PoseEncoder(joints="paper19", root=root, fps=FPS).fit(takes)
    X = enc.transform(takes)
    model = StyleHMM(n_states=4, n_mix=2, structure="dtg", random_state=seed, **options).fit(X, [0.0, 1.0])
    motions = [synth(model, th, enc, method).motion for th in GRID]
    labels = [f"theta = {th:g}" for th in GRID]
    out = ROOT / "docs" / "figures"
    out.mkdir(parents=True, exist_ok=True)
    title = f"{PAIRS[0][0]} (0) / {PAIRS[0][1]} (1): dtg N=4 M=2, {method}, {root} root, seed {seed}"
    stick_figures(motions, labels, out / f"{tag}_stick_figures.png", title=title)
    root_top_view(motions, labels, out / f"{tag}_root_top_view.png", title=title,
                  training=enc.inverse_transform(X), training_labels=list(PAIRS[0]))
    print(f"wrote {out}/{tag}_stick_figures.png, {tag}_root_top_view.png")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--structure", nargs="+", default=["dtg"])
    ap.add_argument("--root", default="heading")
    ap.add_argument("--method", default="keypose")
    ap.add_argument("--option", action="append", default=[], help="StyleHMM keyword, key=value")
    ap.add_argument("--tag", default="")
    ap.add_argument("--cycle", default="probable", choices=["probable", "mean"],
                    help="synthesis cycle: the paper's most probable (default) or the best mean per transition")
    ap.add_argument("--pairs", type=int, default=len(PAIRS), help="use the first n pairs")
    ap.add_argument("--floor", action="store_true", help="only the no-model floor of the hand-height error")
    ap.add_argument("--figures", action="store_true",
                    help="stick figures and root top view of the first pair into docs/figures/")
    args = ap.parse_args(argv)
    CYCLE["cycle"] = args.cycle
    if args.figures:
        figures(parse_options(args.option), args.method, args.root, args.seeds[0], args.tag or "real_pair")
        return
    if args.floor:
        df = floor_table()
        out = ROOT / "benchmarks" / "results" / "real_pairs_floor.csv"
        df.to_csv(out, index=False)
        print(markdown_table(df))
        print(f"saved {out}")
        return
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    pairs = PAIRS[:1] if args.quick else PAIRS[:args.pairs]
    seeds = args.seeds[:1] if args.quick else args.seeds
    options = parse_options(args.option)
    rows, cache = [], {}
    for structure in args.structure:
        for pair in pairs:
            for seed in seeds:
                row = run_one(pair, seed, structure, args.root, options, args.method, cache)
                row["options"] = " ".join(args.option) or "defaults"
                row["cycle"] = args.cycle
                rows.append(row)
                print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
    df = pd.DataFrame(rows)
    out = ROOT / "benchmarks" / "results" / f"real_pairs{'_' + args.tag if args.tag else ''}.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    cols = [c for c in ("pair", "seed", "structure", "status", "unidentified", "hand_interior_err",
                        "hand_end_err", "speed_rel_err_max", "dtw_mpjpe_cm_ends", "implausible_thetas",
                        "estimate_spearman", "estimate_abs_max") if c in df]
    print(markdown_table(df[cols]))
    print(f"saved {out}")


if __name__ == "__main__":
    main()
