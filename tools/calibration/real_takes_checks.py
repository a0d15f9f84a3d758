"""Penetration and plausibility on the shared real takes: clean, and edited to be wrong.

Not a speed benchmark and not a study of the model (no fit): the table of what the two checks read
on real motion capture, a calibration of the metrics, so it lives in tools/ (results in benchmarks/results/).

* every shared take, clean: penetration (max depth cm, mean depth cm, fraction of frames)
  and its closest capsule gap (centre-line distance minus radii, cm);
* leave-one-out plausibility: each take against a reference fitted on the others;
* edited takes (normal_001 and the walker): frames 40-59 with the left upper arm pointed
  through the chest joint, or the left thigh through the right thigh's midpoint; the whole
  take with the left thigh turned by pi about the lateral axis (pointing up the body).

Run:  PYTHONPATH=. python tools/calibration/real_takes_checks.py [--quick] [--mocap DIR]
``--quick`` does the leave-one-out on 4 takes only.  Writes
benchmarks/results/real_takes_checks.csv and prints the table.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "real_takes_checks.csv"
DEFAULT_MOCAP = Path(__file__).resolve().parents[3] / "shared" / "data" / "mocap" / "bandai_dataset1_walk"
EDITED = range(40, 60)


def _ix(m, role):
    from sdtg.motion.presets import joint_for_role
    return m.joint_names.index(joint_for_role(m.joint_names, role))


def point_bone_through(m, role, child, target, frames):
    """Local rotation of ``role`` changed so its bone to ``child`` points at ``target(X_t)``."""
    from sdtg.motion.motion import Motion
    j, c = _ix(m, role), _ix(m, child)
    p = m.skeleton.parents[j]
    R, X = m.global_transforms()
    q = m.rotations.copy()
    for t in frames:
        align, _ = Rotation.align_vectors([target(X[t]) - X[t, j]], [X[t, c] - X[t, j]])
        q[t, j] = Rotation.from_matrix(R[t, p].T @ align.as_matrix() @ R[t, j]).as_quat()
    return Motion(m.skeleton, m.frame_time, q, m.translations.copy(), m.unit)


def edits(m):
    chest = lambda X: X[_ix(m, "chest")]  # noqa: E731
    mid = lambda X: (X[_ix(m, "r_upleg")] + X[_ix(m, "r_leg")]) / 2  # noqa: E731
    up = lambda X: 2 * X[_ix(m, "l_upleg")] - X[_ix(m, "l_leg")]  # noqa: E731
    return {"arm through torso (frames 40-59)": point_bone_through(m, "l_upperarm", "l_forearm", chest, EDITED),
            "leg through leg (frames 40-59)": point_bone_through(m, "l_upleg", "l_leg", mid, EDITED),
            "thigh turned by pi (all frames)": point_bone_through(m, "l_upleg", "l_leg", up, range(m.n_frames))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="leave-one-out on 4 takes only")
    ap.add_argument("--mocap", type=Path, default=DEFAULT_MOCAP)
    args = ap.parse_args(argv)
    from sdtg.metrics import default_capsules, fit_plausibility, motion_penetration, plausibility
    from sdtg.motion import read_bvh
    from sdtg.motion.walker import generate_walk

    files = sorted(args.mocap.glob("*.bvh"))
    if not files:
        print(f"no BVH files in {args.mocap}", file=sys.stderr)
        return 2
    takes = {p.stem.replace("dataset-1_walk_", ""): read_bvh(p) for p in files}
    rows = []
    loo = list(takes) if not args.quick else ["musical_001", "proud_002", "normal_001", "giant_001"]
    for name, m in takes.items():
        r = motion_penetration(m)
        caps = default_capsules(m.joint_names, m.world_positions(), m.unit)
        gap = r["distance_cm"] - 100 * (caps.radii[caps.pairs[:, 0]] + caps.radii[caps.pairs[:, 1]])
        k = int(np.argmin(gap.min(axis=0)))
        row = {"motion": name, "max_depth_cm": r["max_depth_cm"], "mean_depth_cm": r["mean_depth_cm"],
               "penetration_ratio": r["penetration_ratio"], "closest_gap_cm": float(gap.min()),
               "closest_pair": r["pairs"][k], "plausible_loo": "", "failed_checks": ""}
        if name in loo:
            p = plausibility(m, fit_plausibility([t for n, t in takes.items() if n != name]))
            row["plausible_loo"], row["failed_checks"] = p["plausible"], " ".join(p["failed_checks"])
        rows.append(row)
    normal = takes["normal_001"]
    ref = fit_plausibility([t for n, t in takes.items() if n != "normal_001"])
    walker = generate_walk(n_frames=120)
    wref = fit_plausibility(walker)
    for base, m, reference in (("normal_001", normal, ref), ("walker", walker, wref)):
        for label, e in {"clean": m, **edits(m)}.items():
            r, p = motion_penetration(e), plausibility(e, reference)
            k = int(np.argmax(r["max_depth_cm_per_pair"]))
            rows.append({"motion": f"{base}: {label}", "max_depth_cm": r["max_depth_cm"],
                         "mean_depth_cm": r["mean_depth_cm"], "penetration_ratio": r["penetration_ratio"],
                         "closest_gap_cm": float("nan"), "closest_pair": r["pairs"][k] if r["max_depth_cm"] else "",
                         "plausible_loo": p["plausible"], "failed_checks": " ".join(p["failed_checks"])})
    import pandas as pd

    df = pd.DataFrame(rows)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(RESULTS, index=False, float_format="%.4g")
    with pd.option_context("display.width", 200, "display.max_rows", 200, "display.max_colwidth", 40):
        print(df.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"\nwrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
