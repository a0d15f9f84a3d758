"""Planted feet in the ML trajectory, measured on pairs of the shared Bandai walks (issue 12).

For each training pair (theta = right-hand height scaled to 0..1 over the pair, as in
benchmarks/real_pairs.py), each state count N (paper: 4; also 8 and 16) and seed: fit
StyleHMM(N, M=2, structure, init="phase") on the 19 joints at 33.3 fps (heading root), learn the
states' contact probabilities (per third of each hold) from the two takes (:meth:`sdtg.synthesis.StateContacts.learn`),
and synthesise two cycles (``cycle="mean"``, or the paper's ``--cycle probable``) at theta = 0, .25,
.5, .75, 1 with

* ``keypose``: the paper's Hermite curve through the state means;
* ``mlpg``: the maximum-likelihood trajectory, the model alone;
* ``mlpg+planted``: the same with the states' planted feet as a soft constraint
  (:class:`sdtg.synthesis.PlantedFeet`, sigma 2 cm/s);
* ``mlpg+lock``: ``mlpg`` cleaned by :func:`sdtg.motion.footlock.foot_lock` (IK).

Columns: the states on the synthesised cycle (``best_path``; fewer than N when the most probable
cycle skips states), the median contact-foot speed (cm/s, the calibrated detector on each motion,
:func:`sdtg.metrics.skate.motion_foot_skate`), its ratio to the two captures' mean, the worst
relative error of the forward speed against the linear interpolation of the takes, the worst
interior hand-height error over the span (issue 10's measures), and the model's
log-likelihood per frame of the trajectory along its own state sequence (mlpg rows only: keypose's
frames do not follow its state holds, and foot_lock's output is not a pose-vector trajectory).

    python benchmarks/planted_feet_real.py                     # 5 pairs, N = 4 8 16, seeds 0 1 2
    python benchmarks/planted_feet_real.py --quick             # 1 pair, N = 4, seed 0
    python benchmarks/planted_feet_real.py --figures           # also stick figures + foot tracks
    python benchmarks/planted_feet_real.py --states 4 --soft   # steps weighed by the probabilities

    python benchmarks/planted_feet_real.py --cycle probable    # the paper's most probable cycle
    python benchmarks/planted_feet_real.py --phase-bins 1      # one contact probability per state

Writes benchmarks/results/planted_feet_real[_<structure>][_soft][_probable].csv (one row per run and
method) and planted_feet_summary[...].md (the tables of docs/mlpg.md).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from real_pairs import FPS, PAIRS, load  # noqa: E402

from sdtg.metrics.skate import motion_foot_skate  # noqa: E402
from sdtg.model import StyleHMM  # noqa: E402
from sdtg.motion.contact import foot_contacts  # noqa: E402
from sdtg.motion.features import PoseEncoder  # noqa: E402
from sdtg.motion.footlock import foot_lock  # noqa: E402
from sdtg.motion.styles import STYLE_MEASURES  # noqa: E402
from sdtg.synthesis import (StateContacts, expected_durations, state_sequence, synthesize,  # noqa: E402
                            trajectory_log_likelihood)

RESULTS = ROOT / "benchmarks" / "results"
GRID = (0.0, 0.25, 0.5, 0.75, 1.0)
METHODS = ("keypose", "mlpg", "mlpg+planted", "mlpg+lock")


def contact_speed(motion) -> float:
    return float(motion_foot_skate(motion)["median_contact_speed_cm_s"])


def frame_states(result) -> np.ndarray:
    return state_sequence(result.state_path, result.durations)


def run(pair, n_states, seed, structure, figures=False, soft=False, cycle="mean", phase_bins=3):
    hand, speed = STYLE_MEASURES["hand_height_right"], STYLE_MEASURES["speed"]
    takes = [load(n) for n in pair]
    enc = PoseEncoder(joints="paper19", root="heading", fps=FPS).fit(takes)
    X = enc.transform(takes)
    h = np.array([hand(m) for m in takes])
    v = np.array([speed(m) for m in takes])
    decoded = [enc.inverse_transform(x, **enc.initial_state(m)) for x, m in zip(X, takes)]
    captures = float(np.mean([contact_speed(d) for d in decoded]))
    base = {"pair": f"{pair[0]}/{pair[1]}", "N": n_states, "seed": seed, "structure": structure,
            "capture_cm_s": captures}
    try:
        model = StyleHMM(n_states=n_states, n_mix=2, structure=structure, init="phase",
                         random_state=seed).fit(X, np.array([0.0, 1.0]))
    except Exception as e:  # noqa: BLE001 -- a failed fit is a result
        return [dict(base, method=m, status=f"{type(e).__name__}") for m in METHODS]
    contacts = StateContacts.learn(model, enc, takes, [0.0, 1.0], phase_bins=phase_bins)
    contacts.soft = soft
    dur = np.minimum(expected_durations(model.transmat_), 100.0)
    rows = []
    motions = {}
    for method in METHODS:
        speeds, hands, vs, lls, secs = [], [], [], [], []
        for th in GRID:
            t0 = time.perf_counter()
            kw = {"method": "keypose"} if method == "keypose" else {"method": "mlpg"}
            if method == "mlpg+planted":
                kw["contacts"] = contacts
            res = synthesize(model, [th], enc, n_cycles=2, durations=dur, cycle=cycle, **kw)
            m = res.motion
            if method == "mlpg+lock":
                m = foot_lock(m, foot_contacts(m, use_toes=False), anchor="mean")
            secs.append(time.perf_counter() - t0)
            speeds.append(contact_speed(m))
            hands.append(hand(m))
            vs.append(speed(m))
            if method in ("mlpg", "mlpg+planted"):    # keypose's frames do not follow its holds
                lls.append(trajectory_log_likelihood(model, [th], frame_states(res), res.poses) / len(res.poses))
            motions[(method, th)] = m
        hands, vs = np.array(hands), np.array(vs)
        target_h = h[0] + np.array(GRID) * (h[1] - h[0])
        target_v = v[0] + np.array(GRID) * (v[1] - v[0])
        rows.append(dict(base, method=method, status="ok", cycle_states=len(res.state_path) // 2,
                         contact_cm_s=float(np.median(speeds)), contact_cm_s_max=float(np.max(speeds)),
                         ratio=float(np.median(speeds)) / captures,
                         speed_rel_err=float(np.max(np.abs(vs - target_v) / target_v)),
                         hand_interior_err=float(np.max(np.abs(hands[1:-1] - target_h[1:-1])) / abs(h[1] - h[0])),
                         loglik_per_frame=float(np.mean(lls)) if lls else np.nan,
                         seconds=float(np.sum(secs))))
    if figures:
        plot(pair, n_states, seed, structure, decoded, motions, cycle)
    return rows


def plot(pair, n_states, seed, structure, decoded, motions, cycle):
    from experiments.plots import root_top_view, stick_figures

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tag = f"{pair[0]}_{pair[1]}_N{n_states}_s{seed}_{structure}_{cycle}"
    shown = [decoded[0], motions[("mlpg", 0.5)], motions[("mlpg+planted", 0.5)], motions[("mlpg+lock", 0.5)]]
    labels = [f"capture {pair[0]}", "mlpg theta=.5", "mlpg+planted theta=.5", "mlpg+lock theta=.5"]
    stick_figures(shown, labels, RESULTS / f"planted_sticks_{tag}.png", n_poses=8)
    root_top_view(shown[1:], labels[1:], RESULTS / f"planted_top_{tag}.png")
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for ax, m, lab in zip(axes, shown[1:], labels[1:]):
        P = m.world_positions() * (100.0 if m.unit == "m" else 1.0)
        for name, c in (("Foot_L", "tab:blue"), ("Foot_R", "tab:red")):
            j = m.skeleton.index(name)
            ax.plot(m.frame_time * np.arange(m.n_frames), P[:, j, 2], c, label=f"{name} forward")
            ax.plot(m.frame_time * np.arange(m.n_frames), 5 * P[:, j, 1], c, ls="--", lw=0.8,
                    label=f"{name} height x5")
        ax.set_title(lab, fontsize=9)
        ax.set_ylabel(m.unit)
        ax.legend(fontsize=6, ncol=4)
    axes[-1].set_xlabel("s")
    fig.tight_layout()
    fig.savefig(RESULTS / f"planted_feet_{tag}.png", dpi=80)
    plt.close(fig)


def summary(df: pd.DataFrame) -> str:
    ok = df[df.status == "ok"]
    lines = ["| N | method | median contact speed, cm/s (range over runs) | / captures: median (worst) "
             "| runs <= 1.5x | speed rel. err (worst) | hand interior err / span (worst) | loglik / frame "
             "| cycles skipping states |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for (n, method), g in ok.groupby(["N", "method"], sort=True):
        g_ll = g.loglik_per_frame.dropna()
        skips = f" {int((g.cycle_states < g.N).sum())}/{len(g)} |" if "cycle_states" in g else " |"
        lines.append(
            f"| {n} | {method} | {g.contact_cm_s.median():.1f} ({g.contact_cm_s.min():.1f}-{g.contact_cm_s.max():.1f}) "
            f"| {g.ratio.median():.2f} ({g.ratio.max():.2f}) | {int((g.ratio <= 1.5).sum())}/{len(g)} "
            f"| {g.speed_rel_err.median():.2f} ({g.speed_rel_err.max():.2f}) "
            f"| {g.hand_interior_err.median():.2f} ({g.hand_interior_err.max():.2f}) "
            f"| {g_ll.median():.1f} |" + skips if len(g_ll) else
            f"| {n} | {method} | {g.contact_cm_s.median():.1f} ({g.contact_cm_s.min():.1f}-{g.contact_cm_s.max():.1f}) "
            f"| {g.ratio.median():.2f} ({g.ratio.max():.2f}) | {int((g.ratio <= 1.5).sum())}/{len(g)} "
            f"| {g.speed_rel_err.median():.2f} ({g.speed_rel_err.max():.2f}) "
            f"| {g.hand_interior_err.median():.2f} ({g.hand_interior_err.max():.2f}) | |" + skips)
    failed = df[df.status != "ok"]
    if len(failed):
        lines.append(f"\n{len(failed) // len(METHODS)} fit(s) failed: "
                     + ", ".join(sorted(set(failed.pair + " N=" + failed.N.astype(str) + ": " + failed.status))))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one pair, N = 4, seed 0")
    ap.add_argument("--pairs", type=int, default=len(PAIRS))
    ap.add_argument("--states", type=int, nargs="+", default=[4, 8, 16])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--structure", default="dtg")
    ap.add_argument("--figures", action="store_true", help="stick figures and foot tracks of seed 0")
    ap.add_argument("--cycle", default="mean", choices=["mean", "probable"],
                    help="best_path's cycle: best mean per transition (experiments' default) or the paper's most probable")
    ap.add_argument("--phase-bins", type=int, default=3,
                    help="contact probability per part of a state's hold (StateContacts phase_bins; 1: per state)")
    ap.add_argument("--soft", action="store_true",
                    help="weigh each step by the states' contact probability instead of thresholding it at 0.5")
    a = ap.parse_args(argv)
    pairs, states, seeds = (PAIRS[:1], [4], [0]) if a.quick else (PAIRS[:a.pairs], a.states, a.seeds)
    warnings.simplefilter("ignore")   # extrapolation / convergence warnings are summarised by the columns
    RESULTS.mkdir(parents=True, exist_ok=True)
    rows = []
    todo = [(p, n, s) for p in pairs for n in states for s in seeds]
    for k, (p, n, s) in enumerate(todo, 1):
        t0 = time.perf_counter()
        new = run(p, n, s, a.structure, figures=a.figures and s == seeds[0], soft=a.soft, cycle=a.cycle,
                  phase_bins=a.phase_bins)
        rows += new
        got = {r["method"]: r.get("contact_cm_s", np.nan) for r in new}
        print(f"[{k}/{len(todo)}] {p[0]}/{p[1]} N={n} seed={s} ({time.perf_counter() - t0:.0f} s): captures "
              f"{new[0]['capture_cm_s']:.1f} cm/s; " + ", ".join(f"{m} {v:.1f}" for m, v in got.items()), flush=True)
    df = pd.DataFrame(rows)
    suffix = (("_quick" if a.quick else "") + ("" if a.structure == "dtg" else f"_{a.structure}")
              + ("_soft" if a.soft else "") + ("" if a.cycle == "mean" else f"_{a.cycle}")
              + ("" if a.phase_bins == 3 else f"_bins{a.phase_bins}"))
    df.to_csv(RESULTS / f"planted_feet_real{suffix}.csv", index=False)
    text = summary(df)
    (RESULTS / f"planted_feet_summary{suffix}.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
