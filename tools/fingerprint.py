"""Fingerprint a fixed set of tracked runs, so a refactor can be proven to change no number.

Runs a fixed set of sweeps through the framework (``python -m experiments.run -m ...``) into a
fresh tracking store, then hashes, per run, every fitted array (``model.npz``, the training
features), every artifact JSON (synthesis record, state contacts, outcome; timing fields
dropped), every synthesised BVH and every logged metric except the ones that time or size the
machine (``*seconds*``, ``peak_memory_mb``).  Two manifests of the same code on the same machine
are identical; a refactor that moves code must leave the manifest unchanged.

    python tools/fingerprint.py run --out /tmp/before.json            # walker + 3 shared pairs
    python tools/fingerprint.py run --out /tmp/w.json --quick         # walker only
    python tools/fingerprint.py compare /tmp/before.json /tmp/after.json
    python tools/fingerprint.py compare --common /tmp/before.json /tmp/w.json   # quick against full

The set: the walker (``experiment=paper``) with every structure, and three shared Bandai pairs
(``data=bvh data.select=all``, two held-out takes) with full, diag, tree, dtg and pca10; each
with keypose and with mlpg + planted feet.  Needs the shared mocap for the pairs
(``$SDTG_MOCAP_DIR`` or ``../shared/data/mocap``).
"""
from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

WALKER_STRUCTURES = "full,diag,tree,dtg,pca5,pca10,pca20,pca40"
REAL_STRUCTURES = "full,diag,tree,dtg,pca10"
PAIRS = [("normal_001", "musical_002"), ("tired_001", "happy_002"), ("sad_001", "proud_002")]
HELDOUT = ["chimpira_002", "childish_002"]
METHODS = {"keypose": ["synthesis.method=keypose"],
           "mlpg+planted": ["synthesis.method=mlpg", "synthesis.planted_feet=true"]}
#: metrics that measure the machine, not the model
MACHINE_METRICS = ("seconds", "peak_memory")
#: JSON keys that hash a container (npz zip entries carry timestamps): the arrays are hashed instead
CONTAINER_KEYS = ("sha256", "npz_sha256")


def _take(name: str) -> str:
    return f"dataset-1_walk_{name}.bvh"


def sweeps(quick: bool) -> list[list[str]]:
    """The override lists of every sweep in the set."""
    out = []
    for method in METHODS.values():
        out.append(["experiment=paper", f"structure={WALKER_STRUCTURES}", *method])
        if quick:
            continue
        for a, b in PAIRS:
            out.append(["experiment=paper", "data=bvh", "data.select=all",
                        f"data.files=[{_take(a)},{_take(b)}]",
                        f"data.heldout_files=[{','.join(_take(h) for h in HELDOUT)}]",
                        f"structure={REAL_STRUCTURES}", *method])
    return out


def _strip_timing(obj):
    if isinstance(obj, dict):
        return {k: _strip_timing(v) for k, v in obj.items()
                if k not in CONTAINER_KEYS and not any(m in k for m in MACHINE_METRICS)}
    if isinstance(obj, list):
        return [_strip_timing(v) for v in obj]
    return obj


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:20]


def _npz_digests(data: bytes) -> dict:
    out = {}
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        for key in sorted(z.files):
            a = np.ascontiguousarray(z[key])
            out[key] = _digest(f"{a.dtype.str}{a.shape}".encode() + a.tobytes())
    return out


def artifact_digests(folder: Path) -> dict:
    """Digest of every number-bearing artifact under ``folder`` (relative path -> digest)."""
    out = {}
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        if path.is_dir() or path.suffix in (".png", ".gif", ".txt", ".yaml", ".html", ".md"):
            continue
        data = path.read_bytes()
        if path.suffix == ".npz":
            for key, d in _npz_digests(data).items():
                out[f"{rel}:{key}"] = d
        elif path.suffix == ".json":
            out[rel] = _digest(json.dumps(_strip_timing(json.loads(data)), sort_keys=True).encode())
        else:
            out[rel] = _digest(data)
    return out


def collect(store: Path) -> dict:
    """Every job run of the store: metrics (timing dropped) and artifact digests, keyed by its overrides."""
    import mlflow
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{store / 'mlflow.db'}")
    runs = {}
    for exp in client.search_experiments():
        for r in client.search_runs([exp.experiment_id], max_results=10_000):
            if r.data.tags.get("sdtg.role") != "job":
                continue
            overrides = r.data.tags.get("sdtg.overrides", r.info.run_name).split(" ")
            key = " ".join(o for o in overrides if not o.startswith(("tracking.", "artifacts.")))
            local = Path(mlflow.artifacts.download_artifacts(run_id=r.info.run_id, tracking_uri=client._tracking_client.tracking_uri,
                                                             dst_path=tempfile.mkdtemp()))
            runs[key] = {
                "status": r.info.status,
                "outcome": r.data.tags.get("sdtg.outcome", ""),
                "metrics": {k: repr(v) for k, v in sorted(r.data.metrics.items())
                            if not any(m in k for m in MACHINE_METRICS)},
                "artifacts": artifact_digests(local),
            }
    return dict(sorted(runs.items()))


def run(out: Path, quick: bool, jobs: int) -> None:
    store = Path(tempfile.mkdtemp(prefix="sdtg-fingerprint-"))
    env = dict(os.environ)
    for overrides in sweeps(quick):
        cmd = [sys.executable, "-m", "experiments.run", "-m", *overrides,
               f"tracking.uri=sqlite:///{store / 'mlflow.db'}", f"tracking.artifact_location={store / 'artifacts'}",
               "tracking.experiment=fingerprint", "artifacts.plots=false",
               "hydra/launcher=joblib", f"hydra.launcher.n_jobs={jobs}",
               f"hydra.sweep.dir={store / 'multirun'}/${{now:%H-%M-%S-%f}}"]
        print("+", " ".join(overrides), flush=True)
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        if proc.returncode not in (0, 1):      # 1: a sweep with a failed fit (full) still completes
            sys.stderr.write(proc.stderr[-4000:])
            raise SystemExit(f"sweep failed (exit {proc.returncode}): {' '.join(overrides)}")
    manifest = collect(store)
    out.write_text(json.dumps(manifest, indent=1, sort_keys=True))
    print(f"{len(manifest)} runs fingerprinted -> {out} (store {store})")


def compare(a: Path, b: Path, common: bool = False) -> int:
    ma, mb = json.loads(a.read_text()), json.loads(b.read_text())
    diffs = 0
    keys = set(ma) & set(mb) if common else set(ma) | set(mb)
    if common and not keys:
        print("no run in common")
        return 1
    for key in sorted(keys):
        if key not in ma or key not in mb:
            print(f"only in {'b' if key not in ma else 'a'}: {key}")
            diffs += 1
            continue
        ra, rb = ma[key], mb[key]
        for field in ("status", "outcome"):
            if ra[field] != rb[field]:
                print(f"{key}: {field} {ra[field]} -> {rb[field]}")
                diffs += 1
        for part in ("metrics", "artifacts"):
            for name in sorted(set(ra[part]) | set(rb[part])):
                va, vb = ra[part].get(name), rb[part].get(name)
                if va != vb:
                    print(f"{key}: {part} {name}: {va} -> {vb}")
                    diffs += 1
    n = len(keys)
    print(f"{n} runs compared, {diffs} differences")
    return 1 if diffs else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--quick", action="store_true", help="walker only")
    r.add_argument("--jobs", type=int, default=2)
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    c.add_argument("--common", action="store_true",
                   help="compare only the runs both manifests hold (a --quick one against a full one)")
    args = p.parse_args(argv)
    if args.cmd == "run":
        run(args.out, args.quick, args.jobs)
        return 0
    return compare(args.a, args.b, args.common)


if __name__ == "__main__":
    raise SystemExit(main())
