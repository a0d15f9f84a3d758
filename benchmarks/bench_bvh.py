"""Cost of reading a large BVH file and running forward kinematics, ours against pybvh.

Generates, in a temporary directory, a 10,000-frame, 31-joint BVH (a CMU-like skeleton at
120 fps, smooth gait-like angles: sums of sinusoids at the step frequency and its
harmonics, 5-40 degrees, plus a little noise; ZYX channels; values at 6 decimals as most
exporters write them) in two layouts:

* ``root-only positions``: 6-channel root, 3-channel joints, which pybvh 0.9.0 reads too;
* ``mixed channels``: the same, but ``Spine`` has 6 channels with its positions *after* its
  rotations and ``LeftArm`` uses XYZ order (pybvh rejects non-root position channels, so
  only ours is timed on it).

Times (median and min wall time, median CPU time, of ``--runs`` runs): ``read_bvh``, ``Motion.world_positions`` and both
together for ours; ``pybvh.read_bvh_file``, ``pybvh.frames_to_node_positions`` (uncached FK)
and both for pybvh; plus ``write_bvh`` of the motion. It also reports the largest
difference between the two libraries' joint positions on the shared file.

The floor peer is ``np.loadtxt`` of the same numbers (the MOTION block alone, as a plain
text table in its own file): reading a BVH file and running forward kinematics cannot
cost less than parsing its numbers. Ours and it run interleaved in the same loop, and
the meta line gives the ratio of their medians (target: read + FK <= 1.5x np.loadtxt).

A second table (``bvh_joints.csv``) times ``read_bvh`` and ``world_positions`` on
generated deep (a chain) and wide (a star) hierarchies of 1,000 to 16,000 joints, two
frames each: parsing is linear in the joint count, so the time per joint stays flat.

BLAS threads are pinned to 1 (``--threads``): the target is one core.

Run:  .venv/bin/python benchmarks/bench_bvh.py [--frames 10000] [--runs 5] [--quick]
Writes benchmarks/results/bvh.csv and bvh_joints.csv (+ .meta.txt) and prints the tables.
``--quick`` (2,000 frames, 3 runs, hierarchies up to 4,000 joints) checks the script in
well under a minute; its results go to ``bvh_quick*.csv`` so the full ones stay.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
import warnings
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results" / "bvh.csv"
FPS = 120
TARGET_RATIO = 1.5  # read + FK over np.loadtxt of the same numbers (issue 15)

# CMU-like 31-joint skeleton: (name, parent, offset in cm)
JOINTS = [
    ("Hips", None, (0, 0, 0)),
    ("LHipJoint", "Hips", (0, 0, 0)),
    ("LeftUpLeg", "LHipJoint", (8.5, -8.0, 4.0)),
    ("LeftLeg", "LeftUpLeg", (0, -42.0, 0)),
    ("LeftFoot", "LeftLeg", (0, -41.0, 0)),
    ("LeftToeBase", "LeftFoot", (0, -4.0, 12.0)),
    ("RHipJoint", "Hips", (0, 0, 0)),
    ("RightUpLeg", "RHipJoint", (-8.5, -8.0, 4.0)),
    ("RightLeg", "RightUpLeg", (0, -42.0, 0)),
    ("RightFoot", "RightLeg", (0, -41.0, 0)),
    ("RightToeBase", "RightFoot", (0, -4.0, 12.0)),
    ("LowerBack", "Hips", (0, 0, 0)),
    ("Spine", "LowerBack", (0, 11.0, -1.0)),
    ("Spine1", "Spine", (0, 11.0, 0)),
    ("Neck", "Spine1", (0, 11.0, 0)),
    ("Neck1", "Neck", (0, 7.0, 1.0)),
    ("Head", "Neck1", (0, 7.0, 1.0)),
    ("LeftShoulder", "Spine1", (3.0, 9.0, 0)),
    ("LeftArm", "LeftShoulder", (15.0, 0, 0)),
    ("LeftForeArm", "LeftArm", (28.0, 0, 0)),
    ("LeftHand", "LeftForeArm", (24.0, 0, 0)),
    ("LeftFingerBase", "LeftHand", (3.0, 0, 0)),
    ("LeftHandIndex1", "LeftFingerBase", (3.0, 0, 0)),
    ("LThumb", "LeftHand", (2.0, 0, 2.0)),
    ("RightShoulder", "Spine1", (-3.0, 9.0, 0)),
    ("RightArm", "RightShoulder", (-15.0, 0, 0)),
    ("RightForeArm", "RightArm", (-28.0, 0, 0)),
    ("RightHand", "RightForeArm", (-24.0, 0, 0)),
    ("RightFingerBase", "RightHand", (-3.0, 0, 0)),
    ("RightHandIndex1", "RightFingerBase", (-3.0, 0, 0)),
    ("RThumb", "RightHand", (-2.0, 0, 2.0)),
]


def gait_angles(rng, n_frames, n_joints):
    """(T, J, 3) degrees: per joint and axis a sum of three harmonics of a 0.9 Hz step."""
    import numpy as np

    t = np.arange(n_frames)[:, None, None] / FPS
    step = 2 * np.pi * 0.9
    angles = np.zeros((n_frames, n_joints, 3))
    for h in (1, 2, 3):
        amp = rng.uniform(5, 40, (1, n_joints, 3)) / h
        phase = rng.uniform(0, 2 * np.pi, (1, n_joints, 3))
        angles += amp * np.sin(h * step * t + phase)
    return angles + rng.normal(0, 0.2, angles.shape)


def bvh_text(n_frames, mixed, seed=0):
    """BVH text in the peer layout (``mixed=False``) or the mixed-channel layout."""
    import numpy as np

    rng = np.random.default_rng(seed)
    names = [j[0] for j in JOINTS]
    children = {n: [c for c, p, _ in JOINTS if p == n] for n in names}
    angles = gait_angles(rng, n_frames, len(JOINTS))
    t = np.arange(n_frames) / FPS
    root = np.stack([130.0 * t, 95 + 2.5 * np.sin(2 * np.pi * 1.8 * t), 3 * np.sin(2 * np.pi * 0.9 * t)], 1)
    spine_offset = np.array(dict((n, o) for n, _, o in JOINTS)["Spine"], float)
    spine_pos = spine_offset + rng.normal(0, 0.3, (n_frames, 3))  # e.g. a stretchy solver joint

    lines, columns, fmts = ["HIERARCHY"], [], []

    def emit(name, depth):
        ind = "\t" * depth
        j = names.index(name)
        off = dict((n, o) for n, _, o in JOINTS)[name]
        lines.append(f"{ind}{'ROOT' if depth == 0 else 'JOINT'} {name}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        order = "XYZ" if (mixed and name == "LeftArm") else "ZYX"
        idx = {"Z": 0, "Y": 1, "X": 2}  # angles[..., k] is the k-th of Z, Y, X
        rot_names = [f"{a}rotation" for a in order]
        rot_cols = [angles[:, j, idx[a]] for a in order]
        if depth == 0:
            lines.append(f"{ind}\tCHANNELS 6 Xposition Yposition Zposition " + " ".join(rot_names))
            columns.extend([root[:, 0], root[:, 1], root[:, 2]] + rot_cols)
        elif mixed and name == "Spine":
            lines.append(f"{ind}\tCHANNELS 6 " + " ".join(rot_names) + " Xposition Yposition Zposition")
            columns.extend(rot_cols + [spine_pos[:, 0], spine_pos[:, 1], spine_pos[:, 2]])
        else:
            lines.append(f"{ind}\tCHANNELS 3 " + " ".join(rot_names))
            columns.extend(rot_cols)
        for c in children[name]:
            emit(c, depth + 1)
        if not children[name]:
            lines.extend([f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET 0.000000 3.000000 0.000000",
                          f"{ind}\t}}"])
        lines.append(f"{ind}}}")

    emit("Hips", 0)
    lines += ["MOTION", f"Frames: {n_frames}", f"Frame Time: {1 / FPS:.7f}"]
    values = np.column_stack(columns)
    row = " ".join(["%.6f"] * values.shape[1])
    body = "\n".join(row % tuple(r) for r in values.tolist())
    return "\n".join(lines) + "\n" + body + "\n"


def timed(fn, runs):
    """(median wall s, min wall s, median CPU s, last result) over ``runs`` calls.

    CPU time (``time.process_time``) is reported beside wall time because this code is
    single-threaded and a shared machine's load inflates wall time, not CPU time.
    """
    import numpy as np

    wall, cpu, result = [], [], None
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.min(wall)), float(np.median(cpu)), result


def timed_interleaved(fns: dict, runs: int) -> dict:
    """Like :func:`timed` for several functions, run in turn within each repeat, so that
    a shared machine's load changes hit all of them alike (their ratio is the number)."""
    import numpy as np

    wall = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    result = {}
    for _ in range(runs):
        for k, fn in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            result[k] = fn()
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    return {k: (float(np.median(wall[k])), float(np.min(wall[k])), float(np.median(cpu[k])), result[k])
            for k in fns}


def numbers_only(bvh: Path, out: Path) -> None:
    """The MOTION block of ``bvh`` (its frame lines, nothing else) as a plain text file."""
    text = bvh.read_text()
    head, _, rest = text.partition("Frame Time:")
    out.write_text(rest.partition("\n")[2])


def hierarchy_text(n_joints: int, shape: str, n_frames: int = 2) -> str:
    """A generated hierarchy: ``chain`` (each joint the child of the previous) or ``star``
    (every joint a child of the root); 3 rotation channels per joint, 6 on the root."""
    import numpy as np

    rot = "Zrotation Xrotation Yrotation"
    lines = ["HIERARCHY"]
    if shape == "chain":
        for j in range(n_joints):
            lines += [("ROOT" if j == 0 else "JOINT") + f" j{j}", "{", "OFFSET 0 1 0",
                      f"CHANNELS 6 Xposition Yposition Zposition {rot}" if j == 0 else f"CHANNELS 3 {rot}"]
        lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * n_joints
    else:
        lines += ["ROOT r", "{", "OFFSET 0 0 0", f"CHANNELS 6 Xposition Yposition Zposition {rot}"]
        for j in range(1, n_joints):
            lines += [f"JOINT j{j}", "{", "OFFSET 1 0 0", f"CHANNELS 3 {rot}", "}"]
        lines += ["}"]
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.01"]
    rng = np.random.default_rng(n_joints)
    for _ in range(n_frames):
        lines.append(" ".join(f"{v:.4f}" for v in rng.uniform(-5, 5, 3 * n_joints + 3)))
    return "\n".join(lines) + "\n"


def run_hierarchies(joint_counts, runs: int):
    import pandas as pd

    from sdtg.motion import read_bvh

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for shape in ("chain", "star"):
            for n in joint_counts:
                path = Path(tmp) / f"{shape}{n}.bvh"
                path.write_text(hierarchy_text(n, shape))
                m = read_bvh(path)
                for operation, fn in (("read_bvh", lambda: read_bvh(path)), ("world_positions", m.world_positions)):
                    med, best, cpu, _ = timed(fn, runs)
                    rows.append({"tool": "sdtg", "operation": operation, "hierarchy": shape, "joints": n,
                                 "frames": 2, "median_s": med, "min_s": best, "cpu_median_s": cpu,
                                 "cpu_ms_per_1000_joints": 1e6 * cpu / n, "runs": runs})
    return pd.DataFrame(rows)


def run(n_frames: int, runs: int):
    import numpy as np
    import pandas as pd
    import pybvh

    from sdtg.motion import read_bvh, write_bvh

    rows = []

    def add(tool, operation, layout, n_channels, med, best, cpu):
        rows.append({"tool": tool, "operation": operation, "file": layout, "frames": n_frames,
                     "joints": len(JOINTS), "channels": n_channels, "median_s": med, "min_s": best,
                     "cpu_median_s": cpu, "runs": runs})

    def quiet_pybvh_read(path):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return pybvh.read_bvh_file(path, world_up="+y")

    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        peer = Path(tmp) / "peer.bvh"
        mixed = Path(tmp) / "mixed.bvh"
        peer.write_text(bvh_text(n_frames, mixed=False))
        mixed.write_text(bvh_text(n_frames, mixed=True))
        size_mb = peer.stat().st_size / 1e6

        for layout, path in (("root-only positions", peer), ("mixed channels", mixed)):
            m = read_bvh(path)
            n_ch = sum(len(c) for c in m.skeleton.channels)
            numbers = Path(tmp) / f"{path.stem}_numbers.txt"
            numbers_only(path, numbers)
            both = timed_interleaved({"ours": lambda: read_bvh(path).world_positions(),
                                      "loadtxt": lambda: np.loadtxt(numbers)}, runs)
            if both["loadtxt"][3].shape != (n_frames, n_ch):
                raise RuntimeError(f"np.loadtxt read {both['loadtxt'][3].shape}; expected {(n_frames, n_ch)}")
            add(f"numpy {np.__version__}", "np.loadtxt (same numbers)", layout, n_ch, *both["loadtxt"][:3])
            add("sdtg", "read_bvh", layout, n_ch, *timed(lambda: read_bvh(path), runs)[:3])
            add("sdtg", "world_positions", layout, n_ch, *timed(m.world_positions, runs)[:3])
            med, best, cpu, ours = both["ours"]
            add("sdtg", "read + FK", layout, n_ch, med, best, cpu)
            ratios.append(f"{layout}: read + FK = {med / both['loadtxt'][0]:.2f}x np.loadtxt of the same numbers "
                          f"(median wall; {cpu / both['loadtxt'][2]:.2f}x median CPU)")
            if layout == "root-only positions":
                add("pybvh 0.9.0", "read_bvh_file", layout, n_ch, *timed(lambda: quiet_pybvh_read(path), runs)[:3])
                b = quiet_pybvh_read(path)
                add("pybvh 0.9.0", "frames_to_node_positions", layout, n_ch,
                    *timed(lambda: pybvh.frames_to_node_positions(b), runs)[:3])
                med, best, cpu, theirs = timed(lambda: quiet_pybvh_read(path).joint_positions(), runs)
                add("pybvh 0.9.0", "read + FK", layout, n_ch, med, best, cpu)
                agreement = float(np.abs(ours - theirs).max())
            out = Path(tmp) / "written.bvh"
            add("sdtg", "write_bvh", layout, n_ch, *timed(lambda: write_bvh(m, out), max(1, runs // 2))[:3])

    df = pd.DataFrame(rows)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    meta = (f"{'; '.join(ratios)}; target <= {TARGET_RATIO}x. "
            f"{n_frames} frames x {len(JOINTS)} joints at {FPS} fps, {size_mb:.1f} MB per file; "
            f"max |sdtg - pybvh| joint position on the shared file: {agreement:.2e} cm; "
            f"python {platform.python_version()}, numpy {np.__version__}, "
            f"{platform.machine()}, {os.cpu_count()} CPUs visible, 1 BLAS thread, "
            f"load average {load:.1f} at the end of the run")
    return df, meta


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10_000)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None,
                    help="results CSV (default benchmarks/results/bvh.csv, bvh_quick.csv with --quick)")
    ap.add_argument("--quick", action="store_true", help="2,000 frames, 3 runs, hierarchies up to 4,000 joints")
    args = ap.parse_args(argv)
    if args.quick:
        args.frames, args.runs = min(args.frames, 2000), min(args.runs, 3)
    if args.out is None:
        args.out = RESULTS.with_name("bvh_quick.csv") if args.quick else RESULTS
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.threads)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

    df, meta = run(args.frames, args.runs)
    import pandas as pd

    with pd.option_context("display.float_format", "{:.3f}".format, "display.width", 200):
        print(df.to_string(index=False))
    print(meta)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out, index=False, float_format="%.4f")
    args.out.with_suffix(".meta.txt").write_text(meta + "\n")
    print(f"wrote {args.out}")

    counts = (1000, 4000) if args.quick else (1000, 4000, 16000)
    joints = run_hierarchies(counts, args.runs)
    with pd.option_context("display.float_format", "{:.4f}".format, "display.width", 200):
        print(joints.to_string(index=False))
    out = args.out.with_name(args.out.stem + "_joints.csv")
    joints.to_csv(out, index=False, float_format="%.4f")
    out.with_suffix(".meta.txt").write_text(
        f"read_bvh and world_positions of generated hierarchies ({', '.join(map(str, counts))} joints, 2 frames); "
        f"flat CPU ms per 1000 joints = linear; python {platform.python_version()}, 1 BLAS thread\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
