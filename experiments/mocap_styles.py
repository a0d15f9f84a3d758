"""Measured style values of every take in a BVH folder (the table in docs/experiments.md).

``python -m experiments.mocap_styles [folder]`` prints a Markdown table: per take, its frames and
every measure of :func:`sdtg.motion.styles.measure_styles` (lengths shown in cm), then which two
takes ``data=bvh`` selects by default (the anchor ``normal_001`` and the take farthest from it
in right-hand height) and the training pairs of ``data.select=pair`` with the default minimum
span.  Default folder: the shared Bandai walks.
"""
from __future__ import annotations

import sys
from pathlib import Path

from experiments.paths import mocap_dir

#: (column header, measure key, factor): lengths in cm for readability.
COLUMNS = (
    ("speed (m/s)", "speed", 1.0),
    ("hand height R (cm)", "hand_height_right", 100.0),
    ("hand height L (cm)", "hand_height_left", 100.0),
    ("stride (m)", "stride_length", 1.0),
    ("arm swing R (cm)", "arm_swing_right", 100.0),
    ("arm swing L (cm)", "arm_swing_left", 100.0),
    ("cadence (steps/min)", "cadence", 1.0),
)


def style_table(folder: Path):
    """DataFrame, one row per ``*.bvh`` of ``folder``: frames, fps and every style measure."""
    import pandas as pd

    from experiments.data import _read_measured

    rows = []
    for path in sorted(Path(folder).glob("*.bvh")):
        motion, measures = _read_measured(path)
        rows.append({"file": path.name, "frames": motion.n_frames, "fps": round(motion.fps, 2), **measures})
    return pd.DataFrame(rows)


def markdown(df) -> str:
    """The table as GitHub Markdown (no extra dependency)."""
    head = ["take", "frames"] + [c for c, _, _ in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---:" if i else "---" for i in range(len(head))) + "|"]
    for _, r in df.iterrows():
        cells = [f"`{r['file']}`", str(int(r["frames"]))]
        cells += [f"{r[key] * factor:.1f}" if factor != 1.0 or key == "cadence" else f"{r[key]:.2f}"
                  for _, key, factor in COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> None:
    from omegaconf import OmegaConf

    from experiments.data import load_bvh
    from experiments.paths import CONF_DIR

    argv = sys.argv[1:] if argv is None else argv
    folder = Path(argv[0]) if argv else Path(mocap_dir()) / "bandai_dataset1_walk"
    df = style_table(folder)
    print(markdown(df))
    cfg = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "data" / "bvh.yaml"))
    cfg["folder"] = str(folder)
    try:
        data = load_bvh(cfg)
    except ValueError as e:
        print(f"\n(default data=bvh selection not available here: {e})")
        return
    pair = ", ".join(f"`{t.name}` ({cfg['style_measure']} {t.measured * 100:.1f} cm, theta {t.theta[0]:g})"
                     for t in data.train)
    print(f"\nDefault `data=bvh` pair (select={cfg['select']}, anchor {cfg['anchor']}): {pair}")
    print_pairs(cfg)


def print_pairs(cfg: dict) -> None:
    """The training pairs of ``data.select=pair`` on ``cfg``'s folder, one Markdown list item each."""
    from experiments.data import load_bvh
    from experiments.errors import ConfigError
    from experiments.selection import measure_unit

    try:
        first = load_bvh({**cfg, "select": "pair", "pair": 0})
    except ConfigError as e:
        print(f"\n(no training pairs here: {e})")
        return
    unit = measure_unit(cfg["style_measure"])
    print(f"\nTraining pairs (`data.select=pair`, measured {cfg['style_measure']}, "
          f"`data.min_pair_span` = {cfg['min_pair_span']} {unit}):\n")
    for k in range(len(first.pairs)):
        data = first if k == 0 else load_bvh({**cfg, "select": "pair", "pair": k})
        within = [data.short_names[t.name] for t in data.heldout if t.heldout_kind == "within_style"]
        print(f"- {k}: `{data.pair_label}`, span {data.pair.span * 100:.1f} cm; within-style held out: "
              + ", ".join(f"`{n}`" for n in within))


if __name__ == "__main__":
    main()
