"""The experiment presets of ``conf/experiment/`` as ``--help`` lists them: name, one line, and
how many jobs a sweep preset launches.

A preset's one line is its ``# Summary:`` comment (every preset in ``conf/experiment/`` has one;
a preset without it shows its first comment line).  The job count is the product of the lengths
of its ``hydra.sweeper.params`` lists, for presets that set ``hydra.mode: MULTIRUN``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from experiments.paths import CONF_DIR

#: The comment that holds a preset's one-line description.
SUMMARY_PREFIX = "# Summary:"


@dataclass(frozen=True)
class Preset:
    """One file of ``conf/experiment/``."""

    name: str
    summary: str
    sweep: bool               #: the preset sets ``hydra.mode: MULTIRUN``
    jobs: int | None          #: jobs of the sweep (None: a single run, or a count not read from plain lists)


def _summary(text: str) -> str:
    comments = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("#")]
    for line in comments:
        if line.startswith(SUMMARY_PREFIX):
            return line[len(SUMMARY_PREFIX):].strip()
    first = [ln.lstrip("#").strip() for ln in comments if not ln.startswith("# @package")]
    return next((ln for ln in first if ln), "(no description)")


def _sweep(path: Path) -> tuple[bool, int | None]:
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    hydra = cfg.get("hydra") or {}
    if hydra.get("mode") != "MULTIRUN":
        return False, None
    sizes = []
    for key, value in ((hydra.get("sweeper") or {}).get("params") or {}).items():
        text = str(value)
        if any(c in text for c in "()[]{}"):      # lists as values, range(...), choice(...): Hydra's parser
            n = _parsed_size(key, text)
            if n is None:
                return True, None
            sizes.append(n)
        else:
            sizes.append(len(text.split(",")))
    return True, math.prod(sizes)


def _parsed_size(key: str, text: str) -> int | None:
    """How many values Hydra's override grammar reads from ``key=text`` (None if it is not a finite sweep)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        (override,) = OverridesParser.create().parse_overrides([f"{key}={' '.join(text.split())}"])
        return len(list(override.sweep_iterator())) if override.is_sweep_override() else 1
    except Exception:       # noqa: BLE001 -- glob(...) or an unparsable value: not counted
        return None


def experiment_presets(conf_dir: Path = CONF_DIR) -> list[Preset]:
    """Every preset of ``<conf_dir>/experiment/``, sorted by name."""
    return [Preset(p.stem, _summary(p.read_text(encoding="utf-8")), *_sweep(p))
            for p in sorted((conf_dir / "experiment").glob("*.yaml"))]


def presets_help(conf_dir: Path = CONF_DIR) -> str:
    """The presets as ``--help`` lists them: ``name  kind  summary``, one line each."""
    presets = experiment_presets(conf_dir)
    kinds = {p.name: ("one run" if not p.sweep else f"sweep, {p.jobs} jobs" if p.jobs else "sweep") for p in presets}
    width = max((len(p.name) for p in presets), default=0)
    kind_width = max((len(k) for k in kinds.values()), default=0)
    return "\n".join(f"  {p.name:<{width}}  {kinds[p.name]:<{kind_width}}  {p.summary}" for p in presets)
