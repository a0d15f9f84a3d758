"""``python -m experiments.long_walks_table``: issue 21's long-walk figures of tracked runs, before/after.

    python -m experiments.long_walks_table --tracking-uri sqlite:////abs/long.db --experiment long_walks
    python -m experiments.long_walks_table ... --docs docs/long_walks.md    # replace the table there

Reads every finished job (or single) run of the experiment (the preset ``experiment=long_walks``), its synthesised
BVH at every theta of the grid (artifact ``synth/theta_<theta>.bvh``) and its training takes as the
model saw them (the run's files, encoded and decoded with its feature settings), and measures, per
(run, theta), the four defects the long look shows (issue 21):

* ``heading_change_deg_per_10m``: the turn of the root's floor path averaged over one gait cycle
  (a 1 s moving mean, which removes the sway toward each stance foot), unwrapped, first to last
  frame, per 10 m of that path;
* ``ankle_accel_peak_ratio`` / ``ankle_accel_p95_ratio``: largest and 95th-percentile ``|d2y/dt2|``
  of the ankles (second differences at the encoder's rate, pooled over feet), synthesis / captures;
* ``floor_penetration_share`` / ``floor_penetration_depth_cm``: frames with an ankle more than 1 cm
  below the captures' floor (each ankle's 5th percentile), and the deepest;
* ``swing_clearance_ratio``: per foot, the median peak height above the captures' floor of its
  swings (runs out of contact between two contacts, :func:`sdtg.motion.contact.foot_contacts`; the
  whole clip's peak for a foot that never completes one), synthesis / captures, the lower foot.

These are this module's own measurements from the tracked artifacts, made because
``sdtg.metrics.gait`` (which logs the same names per run) had not reached main when the study ran;
once it has, ``python -m experiments.gait_table`` reads the logged figures instead.

The table gives, per synthesis (method, side terms) and N, over 3 pairs x seeds x 5 thetas: the
median, the worst value, and the share of (run, theta) within issue 21's bound.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from functools import lru_cache
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np

#: Moving-mean window of the root path (s): one gait cycle of the shared takes (0.8-1.9 s).
PATH_WINDOW_S = 1.0
#: An ankle this far (m) below the captures' floor penetrates it (issue 21).
PENETRATION_M = 0.01
#: Percentile of each ankle's captured heights taken as its floor.
FLOOR_PERCENTILE = 5.0
#: (column, figure, worst is the max, issue 21's bound as (comparison, value)).
SHOWN = (
    ("heading deg/10 m", "heading_change_deg_per_10m", True, ("<=", 10.0)),
    ("ankle accel peak / captures'", "ankle_accel_peak_ratio", True, ("<=", 1.5)),
    ("ankle accel p95 / captures'", "ankle_accel_p95_ratio", True, ("<=", 1.2)),
    ("frames 1 cm under the floor", "floor_penetration_share", True, ("<=", 0.02)),
    ("deepest cm", "floor_penetration_depth_cm", True, None),
    ("swing clearance / captures'", "swing_clearance_ratio", False, (">=", 0.6)),
)
DOCS_START, DOCS_END = "<!-- long-walks-table:start -->", "<!-- long-walks-table:end -->"


# -- measures ----------------------------------------------------------------------------------

def _ankles(motion) -> list[str]:
    from sdtg.motion.presets import role_map

    roles = role_map(motion.joint_names)
    return [roles["l_foot"], roles["r_foot"]]


def _heights_m(motion) -> np.ndarray:
    from sdtg.motion.motion import metres_per_unit

    idx = [motion.joint_names.index(n) for n in _ankles(motion)]
    return motion.world_positions()[:, idx, 1] * metres_per_unit(motion.unit)


def heading_change_deg_per_10m(motion, window_s: float = PATH_WINDOW_S) -> float:
    """|turn| of the cycle-averaged root floor path per 10 m of it (NaN for a root that does not move)."""
    from sdtg.motion.motion import metres_per_unit

    xz = motion.world_positions()[:, 0][:, [0, 2]] * metres_per_unit(motion.unit)
    w = int(np.clip(round(window_s * motion.fps), 1, max(len(xz) - 1, 1)))
    c = np.cumsum(np.vstack([np.zeros((1, 2)), xz]), axis=0)
    step = np.diff((c[w:] - c[:-w]) / w, axis=0)
    moving = np.linalg.norm(step, axis=1) * motion.fps > 0.05         # slower: no heading to speak of
    if moving.sum() < 2:
        return math.nan
    heading = np.unwrap(np.arctan2(step[moving, 0], step[moving, 1]))
    length = float(np.linalg.norm(step[moving], axis=1).sum())
    return 10.0 * abs(float(np.degrees(heading[-1] - heading[0]))) / length


def ankle_acceleration(heights: np.ndarray, fps: float) -> tuple[float, float]:
    """(peak, 95th percentile) of |second difference| x fps^2 of (T, F) heights in m, pooled over feet."""
    a = np.abs(np.diff(heights, 2, axis=0)) * fps ** 2
    return float(a.max()), float(np.percentile(a, 95))


def floor_penetration(heights: np.ndarray, floor: np.ndarray) -> tuple[float, float]:
    """(share of frames with an ankle more than 1 cm under its floor, deepest cm)."""
    below = floor[None, :] - heights
    return float((below > PENETRATION_M).any(axis=1).mean()), float(max(below.max(), 0.0) * 100.0)


def swing_clearance(motion, heights: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """(F,) per foot: the median peak height above ``floor`` of its complete swings, m."""
    from sdtg.motion.contact import foot_contacts

    feet = _ankles(motion)
    contact = foot_contacts(motion, feet=feet, use_toes=False)
    out = []
    for k, f in enumerate(feet):
        c = np.asarray(contact[f], dtype=bool)
        edges = np.flatnonzero(np.diff(c.astype(int)))        # last frame before each change
        peaks = [heights[s + 1:e + 1, k].max() for s, e in zip(edges[:-1], edges[1:]) if c[s] and not c[s + 1]]
        out.append((np.median(peaks) if peaks else heights[:, k].max()) - floor[k])
    return np.asarray(out)


# -- the captures as the run's model saw them -------------------------------------------------

@lru_cache(maxsize=16)
def _captures(folder: str, files: tuple, features: tuple):
    """(decoded takes, ankle floor (F,) m, accel peak, accel p95, clearance (F,) m) of a run's takes."""
    from sdtg.motion.bvh import read_bvh
    from sdtg.motion.features import PoseEncoder

    f = dict(features)
    takes = [read_bvh(Path(folder) / name) for name in files]
    enc = PoseEncoder(joints=f["joints"], root=f["root"], fps=float(f["fps"]), chart=f.get("chart", "mean"),
                      heading_smoothing=float(f.get("heading_smoothing", 0.0))).fit(takes)
    decoded = [enc.inverse_transform(enc.transform(m), **enc.initial_state(m)) for m in takes]
    heights = [_heights_m(m) for m in decoded]
    floor = np.percentile(np.concatenate(heights), FLOOR_PERCENTILE, axis=0)
    acc = [ankle_acceleration(h, m.fps) for h, m in zip(heights, decoded)]
    # pooled p95 over the takes' frames; the peak is the largest of any take
    a = np.concatenate([np.abs(np.diff(h, 2, axis=0)) * m.fps ** 2 for h, m in zip(heights, decoded)])
    clearance = np.mean([swing_clearance(m, h, floor) for m, h in zip(decoded, heights)], axis=0)
    return decoded, floor, max(p for p, _ in acc), float(np.percentile(a, 95)), clearance


def measure(motion, floor, accel_peak, accel_p95, clearance) -> dict:
    """Every figure of :data:`SHOWN` for one synthesised motion against its captures'."""
    h = _heights_m(motion)
    peak, p95 = ankle_acceleration(h, motion.fps)
    share, depth = floor_penetration(h, floor)
    return {"heading_change_deg_per_10m": heading_change_deg_per_10m(motion),
            "ankle_accel_peak_ratio": peak / accel_peak, "ankle_accel_p95_ratio": p95 / accel_p95,
            "floor_penetration_share": share, "floor_penetration_depth_cm": depth,
            "swing_clearance_ratio": float(np.min(swing_clearance(motion, h, floor) / clearance))}


# -- tracked runs -------------------------------------------------------------------------------

def _short(name: str) -> str:
    m = re.match(r"^dataset-1_walk_(.+)\.bvh$", str(name))
    return m.group(1) if m else str(name)


def synthesis_label(p: dict) -> str:
    """How a run synthesised: method, planted feet, and the side terms it used."""
    method = p.get("synthesis.method", "keypose")
    if method == "keypose":
        bins = int(p.get("synthesis.keypose_phase_bins", "0") or 0)
        return "keypose" + (f" + {bins} key poses per state" if bins else " (state means)")
    label = "mlpg" + (" + planted" if p.get("synthesis.planted_feet") == "True" else "")
    terms = [t for t in ("accelerations", "floor") if p.get(f"synthesis.{t}") == "True"]
    return label + (" + " + " + ".join(terms) if terms else " (no side terms)")


def _artifact_dir(uri: str) -> Path:
    parsed = urlparse(uri)
    return Path(unquote(parsed.path)) if parsed.scheme in ("", "file") else Path(uri)


def collect(uri: str, experiment: str):
    """One row per (finished job run, theta): the run's configuration and every figure."""
    import pandas as pd

    from experiments.tracking import TAG_ROLE, Store
    from sdtg.motion.bvh import read_bvh

    rows = []
    for run in Store(uri, experiment).search("attributes.status = 'FINISHED'"):
        if run.data.tags.get(TAG_ROLE) not in ("job", "single"):     # a sweep's parent synthesises nothing
            continue
        p = run.data.params
        files = tuple(json.loads(p["data.files"]))
        features = tuple(sorted((k.split(".", 1)[1], v) for k, v in p.items() if k.startswith("features.")))
        _, floor, peak, p95, clearance = _captures(p["data.folder"], files, features)
        base = {"run_id": run.info.run_id, "pair": " / ".join(_short(f) for f in files),
                "synthesis": synthesis_label(p), "N": int(p["hmm.n_states"]), "seed": int(p["hmm.seed"])}
        for bvh in sorted((_artifact_dir(run.info.artifact_uri) / "synth").glob("theta_*.bvh")):
            theta = float(bvh.stem.split("_", 1)[1])
            rows.append({**base, "theta": theta, **measure(read_bvh(bvh), floor, peak, p95, clearance)})
    return pd.DataFrame(rows)


def _fmt(v: float) -> str:
    if not np.isfinite(v):
        return "-"
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def table(df) -> str:
    """Markdown: per synthesis and N, median [worst] of each figure and the share within its bound."""
    head = ["synthesis", "N", "runs"] + [c for c, *_ in SHOWN]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (label, n), g in df.groupby(["synthesis", "N"], sort=True):
        cells = [label, str(n), str(g["run_id"].nunique())]
        for _, key, worst_max, bound in SHOWN:
            v = g[key].to_numpy(dtype=float)
            worst = np.nanmax(v) if worst_max else np.nanmin(v)
            cell = f"{_fmt(np.nanmedian(v))} [{_fmt(worst)}]"
            if bound is not None:
                ok = v <= bound[1] if bound[0] == "<=" else v >= bound[1]
                cell += f" {100.0 * np.mean(ok):.0f}%"
            cells.append(cell)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.long_walks_table", description=__doc__.splitlines()[0])
    ap.add_argument("--tracking-uri", required=True)
    ap.add_argument("--experiment", default="long_walks")
    ap.add_argument("--docs", type=Path, help=f"replace the block between {DOCS_START} and {DOCS_END} in this file")
    args = ap.parse_args(argv)
    df = collect(args.tracking_uri, args.experiment)
    if df.empty:
        print(f"no finished job runs with synthesised BVH in experiment {args.experiment!r} at {args.tracking_uri}",
              file=sys.stderr)
        return 1
    text = table(df)
    print(text)
    if args.docs is not None:
        doc = args.docs.read_text()
        if DOCS_START not in doc or DOCS_END not in doc:
            print(f"{args.docs}: no {DOCS_START} ... {DOCS_END} block to replace", file=sys.stderr)
            return 1
        start, end = doc.index(DOCS_START) + len(DOCS_START), doc.index(DOCS_END)
        args.docs.write_text(doc[:start] + "\n" + text + "\n" + doc[end:])
    return 0


if __name__ == "__main__":
    sys.exit(main())
