"""MLPG against the paper's keypose synthesis on pairs of the shared Bandai walks.

For each pair (the first take at theta = 0, the second at theta = 1): PoseEncoder(joints=
"paper19", root="heading", fps=33.3), StyleHMM(n_states=4 (--n-states), n_mix=2, structure="dtg"), then at
theta = 0, 0.5, 1

* ``keypose``: :func:`sdtg.synthesis.synthesize` (best cycle x 2, expected durations capped at
  100 frames, Hermite through the state means) -- the paper's method;
* ``mlpg-dominant`` / ``mlpg-em``: :func:`sdtg.synthesis.mlpg_trajectory` along the same state path
  and durations (:func:`sdtg.synthesis.state_sequence`);
* at theta = 0 also ``mlpg-viterbi``: MLPG along the Viterbi path of the theta = 0 take;
* on the encoder's features also ``mlpg-expmap-*``: the same with ``exp_maps`` (the joints'
  angvel modelled as J_r dr/dt, :func:`sdtg.synthesis.encoder_exp_maps`);

and the training takes themselves (decoded from their features).  Each pair twice: on the
encoder's features, and with the joints' angular velocities replaced by the forward
differences of their exp maps (the relation MLPG imposes; the decoder reads only the exp maps,
so the captures decode the same).  Columns: median
contact-foot horizontal speed (cm/s; per frame the lowest of the ankle/toe joints, in contact
when within 5 cm of that joint's own minimum height), the fraction of frames in contact,
the RMS acceleration of all joints (cm/s^2, smoothness), the model's log-likelihood per frame
of the trajectory along its state sequence (mixture, :func:`sdtg.synthesis.trajectory_log_likelihood`),
and the forward speed of the root (cm/s).  Stick figures:
benchmarks/results/mlpg_real_N<n>_<pair>_<velocity>.png.

Run:  .venv/bin/python benchmarks/mlpg_real_takes.py [--n-states 4] [--root heading|global] [--mocap DIR]
Writes benchmarks/results/mlpg_real_N<n>[_global].csv and prints the table.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
PAIRS = [("dataset-1_walk_normal_001.bvh", "dataset-1_walk_active_001.bvh"),
         ("dataset-1_walk_normal_001.bvh", "dataset-1_walk_feminine_001.bvh")]
THETAS = (0.0, 0.5, 1.0)
#: "angvel": the encoder's features (joint velocity = body-frame angular velocity);
#: "rotdiff": the joint velocity dims replaced by the forward differences of the exp maps,
#: the relation MLPG imposes (sdtg.synthesis.difference_velocities).
VELOCITIES = ("angvel", "rotdiff")
CONTACT_CM = 5.0


def foot_stats(motion) -> dict:
    """Median horizontal speed of the lowest foot joint while in contact, and friends."""
    from sdtg.metrics.skate import foot_joint_names
    from sdtg.motion.motion import metres_per_unit

    pos = motion.world_positions() * metres_per_unit(motion.unit) * 100.0      # cm
    feet = [motion.joint_names.index(n) for n in foot_joint_names(motion.joint_names, use_toes=True)]
    h = pos[:, feet, 1]
    lowest = np.argmin(h, axis=1)
    t = np.arange(len(pos) - 1)
    contact = (h[t, lowest[t]] - h.min(axis=0)[lowest[t]]) < CONTACT_CM
    joint = np.array(feet)[lowest[t]]
    step = pos[t + 1, joint] - pos[t, joint]
    speed = np.hypot(step[:, 0], step[:, 2]) * motion.fps
    acc = np.diff(pos, n=2, axis=0) * motion.fps ** 2
    root = pos[:, 0]
    fwd = np.hypot(*(root[-1, [0, 2]] - root[0, [0, 2]])) / ((len(pos) - 1) / motion.fps)
    return {"contact_speed_cm_s": float(np.median(speed[contact])) if contact.any() else np.nan,
            "contact_fraction": float(contact.mean()),
            "rms_acc_cm_s2": float(np.sqrt(np.mean(np.sum(acc ** 2, axis=-1)))),
            "root_speed_cm_s": float(fwd)}


def run(mocap: Path, out_dir: Path, n_states: int = 4, root: str = "heading"):
    import warnings

    import pandas as pd

    from experiments.plots import stick_figures
    from sdtg.model import StyleHMM
    from sdtg.motion import read_bvh
    from sdtg.motion.features import PoseEncoder
    from sdtg.synthesis import (ExtrapolationWarning, best_path, difference_velocities, encoder_exp_maps,
                                expected_durations, mlpg_trajectory, state_sequence, synthesize,
                                trajectory_log_likelihood)

    rows = []
    for (a, b), velocity in [(p, vel) for p in PAIRS for vel in VELOCITIES]:
        pair = f"{a.split('_')[2]}{a[-7:-4]}-{b.split('_')[2]}{b[-7:-4]}"
        takes = [read_bvh(mocap / a), read_bvh(mocap / b)]
        enc = PoseEncoder(joints="paper19", root=root, fps=1000 / 30).fit(takes)
        names = list(enc.get_feature_names_out())
        # Global root: the planar position integrates its velocity (no pull to absolute means).
        free = [names.index(f"{names[0].split('.')[0]}.pos.{a}") for a in "xz"] if root == "global" else []
        s, v = enc.velocity_pairs()
        dt = enc.frame_time_
        X = enc.transform(takes)
        if velocity == "rotdiff":   # angvel dims := forward differences of the exp maps
            X = difference_velocities(X, s, v, dt)
        # On the encoder's angvel, MLPG as plain differences and with the exp-map relation.
        variants = [("", None)] + ([("-expmap", encoder_exp_maps(enc))] if velocity == "angvel" else [])
        model = StyleHMM(n_states=n_states, n_mix=2, structure="dtg", random_state=0).fit(X, [0.0, 1.0])
        dur = np.minimum(expected_durations(model.transmat_), 100.0)
        start = int(np.argmax(model.startprob_))
        one = best_path(model.transmat_, start)
        path = one * 2 + [one[0]]
        q_path = state_sequence(path, dur[path])
        motions, labels = [], []

        def record(method, theta, Y, q, motion):
            st = foot_stats(motion)
            ll = trajectory_log_likelihood(model, [theta], q, Y) / len(Y) if q is not None else np.nan
            rows.append({"pair": pair, "n_states": n_states, "velocity": velocity, "method": method,
                         "theta": theta, "T": len(Y), **st, "loglik_per_frame": ll})
            print(f"{pair} {velocity} {method:14s} theta={theta:.2f} T={len(Y):4d} contact speed "
                  f"{st['contact_speed_cm_s']:6.1f} cm/s  LL/frame {ll:9.1f}", file=sys.stderr, flush=True)

        for k, (take, x) in enumerate(zip(takes, X)):
            q = model.predict(x, [float(k)])
            record("capture", float(k), x, q, enc.inverse_transform(x))
        for theta in THETAS:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ExtrapolationWarning)
                kp = synthesize(model, [theta], enc, n_cycles=2, durations=dur)
            # keypose drops the closing frame of its loop; its LL along the same frames of q_path
            record("keypose", theta, kp.poses, q_path[:len(kp.poses)] if len(kp.poses) <= len(q_path) else None,
                   kp.motion)
            for tag, em in variants:
                for mix in ("dominant", "em"):
                    Y = mlpg_trajectory(model, [theta], q_path, s, v, dt, mixture=mix, exp_maps=em,
                                        free_static=free)
                    m = enc.inverse_transform(Y)
                    record(f"mlpg{tag}-{mix}", theta, Y, q_path, m)
                    if mix == "em" and tag == variants[-1][0]:
                        motions.append(m)
                        labels.append(f"mlpg{tag}-em theta={theta}")
            if theta == 0.5:
                motions.append(kp.motion)
                labels.append("keypose theta=0.5")
        q0 = model.predict(X[0], [0.0])
        for tag, em in variants:
            Y = mlpg_trajectory(model, [0.0], q0, s, v, dt, mixture="em", exp_maps=em, free_static=free)
            record(f"mlpg{tag}-viterbi", 0.0, Y, q0, enc.inverse_transform(Y))
        motions.append(enc.inverse_transform(X[0]))
        labels.append("capture theta=0")
        suffix = "" if root == "heading" else f"_{root}"
        stick_figures(motions, labels, out_dir / f"mlpg_real_N{n_states}{suffix}_{pair}_{velocity}.png",
                      title=f"DTG N={n_states} M=2, {a} / {b}, velocity features: {velocity}")
    return pd.DataFrame(rows)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mocap", type=Path,
                        default=Path(os.environ.get("SDTG_MOCAP_DIR", Path(__file__).resolve().parents[2]
                                                    / "shared" / "data" / "mocap")) / "bandai_dataset1_walk")
    parser.add_argument("--n-states", type=int, default=4, help="HMM states N (the paper: 4)")
    parser.add_argument("--root", choices=("heading", "global"), default="heading",
                        help="encoder root; global: MLPG with the planar root position as free_static")
    args = parser.parse_args()
    import pandas as pd

    RESULTS.mkdir(parents=True, exist_ok=True)
    df = run(args.mocap, RESULTS, args.n_states, args.root)
    out = RESULTS / f"mlpg_real_N{args.n_states}{'' if args.root == 'heading' else '_' + args.root}.csv"
    df.to_csv(out, index=False)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(df.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    print(f"\nsaved {out}")


if __name__ == "__main__":
    main()
