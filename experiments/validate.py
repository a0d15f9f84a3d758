"""The whole configuration checked before any work: one line naming key, value, what is allowed.

Two entry points:

- :func:`check_group_overrides` looks at the command line before Hydra composes anything, so
  ``structure=bogus`` gets one line (``structure = bogus: unknown option; allowed: ...``)
  instead of Hydra's multi-line composition error;
- :func:`validate_config` checks a composed config, value by value, then the data it names
  (a missing folder, style labels that do not match the files, ...).

Both raise :class:`~experiments.errors.ConfigError`; :func:`exit_config_error` prints it as one
line on stderr and exits with status 2.
"""
from __future__ import annotations

import numbers
import sys
from collections.abc import Mapping, Sequence

from experiments.errors import ConfigError
from experiments.paths import CONF_DIR

#: Exit status of a run refused for its configuration.
CONFIG_ERROR_EXIT = 2

#: Hydra options that take a value in the next argument (their value is not an override).
_HYDRA_VALUE_FLAGS = {"-cn", "--config-name", "-cp", "--config-path", "-cd", "--config-dir",
                      "-c", "--cfg", "-p", "--package", "--experimental-rerun", "-sc",
                      "--shell-completion", "-i", "--info"}


def group_options(group: str) -> list[str]:
    """Options of a config group of ``conf/`` (file stems), sorted."""
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def config_groups() -> list[str]:
    """The config groups of ``conf/`` (its sub-folders)."""
    return sorted(p.name for p in CONF_DIR.iterdir() if p.is_dir() and p.name != "hydra")


def _override_args(argv: Sequence[str]) -> list[str]:
    args, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        if a.startswith("-"):
            skip = a in _HYDRA_VALUE_FLAGS and "=" not in a
            continue
        args.append(a)
    return args


def check_group_overrides(argv: Sequence[str]) -> None:
    """Refuse ``group=option`` command-line overrides that name no file of ``conf/<group>/``.

    Handles plain values and comma sweeps (``structure=full,bogus``); other sweep syntax
    and non-group keys are left to Hydra and :func:`validate_config`.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    groups = set(config_groups())
    args = [a for a in _override_args(argv) if a.split("=", 1)[0].lstrip("+~") in groups]
    if not args:
        return
    try:
        overrides = OverridesParser.create().parse_overrides(args)
    except Exception:      # Hydra reports malformed overrides itself, with their position
        return
    for ov in overrides:
        group = ov.key_or_group
        if ov.is_delete():
            continue
        if ov.is_sweep_override():
            if not ov.is_discrete_sweep():
                continue
            values = list(ov.sweep_string_iterator())
        else:
            values = [ov.get_value_element_as_str()]
        allowed = group_options(group)
        for v in values:
            if v in ("null", "None") and group == "experiment":
                continue
            if v not in allowed:
                raise ConfigError(group, v, f"unknown {group} option; allowed: {', '.join(allowed)}")


# -- value checks ---------------------------------------------------------------------------------------

def _int(key: str, v, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
        raise ConfigError(key, v, f"expected an integer >= {lo}")
    return int(v)


def _real(key: str, v, lo: float = 0.0, strict: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or v != v or v in (float("inf"), float("-inf")):
        raise ConfigError(key, v, "expected a finite number")
    if (v <= lo) if strict else (v < lo):
        raise ConfigError(key, v, f"expected a number {'>' if strict else '>='} {lo:g}")
    return float(v)


def _choice(key: str, v, allowed) -> str:
    if v not in allowed:
        raise ConfigError(key, v, f"allowed: {', '.join(map(str, allowed))}")
    return v


def _check_structure(s: Mapping) -> None:
    from sdtg.structure import STRUCTURES

    _choice("structure.name", s.get("name"), sorted(STRUCTURES))
    _choice("structure.block", s.get("block"), ("dim", "joint"))
    _real("structure.regularization", s.get("regularization"))
    _real("structure.variance_floor", s.get("variance_floor"))
    if s["name"] == "pca":
        k = s.get("n_components")
        if isinstance(k, bool) or not isinstance(k, numbers.Real) or not (
                (isinstance(k, numbers.Integral) and k >= 1) or (0 < k < 1)):
            raise ConfigError("structure.n_components", k,
                              "expected an integer k >= 1 or an explained-variance fraction in (0, 1)")


def _check_hmm(h: Mapping) -> None:
    from sdtg.model.hmm import COVARIANCE_TYINGS, INIT_METHODS

    _int("hmm.n_states", h.get("n_states"), 1)
    _int("hmm.n_mix", h.get("n_mix"), 1)
    _int("hmm.n_iter", h.get("n_iter"), 0)
    _real("hmm.tol", h.get("tol"))
    _choice("hmm.init", h.get("init"), INIT_METHODS)
    _choice("hmm.covariance_tying", h.get("covariance_tying", "none"), COVARIANCE_TYINGS)
    _int("hmm.seed", h.get("seed"), 0)


def _check_features(f: Mapping) -> None:
    joints = f.get("joints")
    if not (joints in ("paper19", None) or (isinstance(joints, Sequence) and not isinstance(joints, str)
                                            and joints and all(isinstance(j, str) for j in joints))):
        raise ConfigError("features.joints", joints, "expected paper19, null (all joints) or a list of joint names")
    _choice("features.root", f.get("root"), ("global", "heading"))
    _choice("features.chart", f.get("chart", "mean"), ("mean", "absolute"))
    if f.get("fps") is not None:
        _real("features.fps", f.get("fps"), 0.0, strict=True)


def _check_synthesis(sy: Mapping, n_style: int) -> None:
    grid = sy.get("thetas")
    if isinstance(grid, str) or not isinstance(grid, Sequence) or not grid:
        raise ConfigError("synthesis.thetas", grid, "expected a non-empty list of style values")
    for i, t in enumerate(grid):
        values = t if isinstance(t, Sequence) and not isinstance(t, str) else [t]
        if len(values) != n_style:
            raise ConfigError(f"synthesis.thetas[{i}]", t,
                              f"expected {n_style} value(s), one per style dimension of the data")
        for v in values:
            _real(f"synthesis.thetas[{i}]", v, lo=float("-inf"))
    _int("synthesis.n_cycles", sy.get("n_cycles"), 1)
    method = _choice("synthesis.method", sy.get("method", "keypose"), ("keypose", "mlpg"))
    _choice("synthesis.mixture", sy.get("mixture"),
            ("dominant", "weighted") if method == "keypose" else ("dominant", "em"))
    _real("synthesis.max_state_frames", sy.get("max_state_frames"), 1.0)
    _choice("synthesis.foot_lock", sy.get("foot_lock", False), (True, False))


def _check_metrics(m: Mapping) -> None:
    from experiments.data import style_measure_names

    _real("metrics.contact_height_cm", m.get("contact_height_cm"), 0.0, strict=True)
    _real("metrics.skate_speed_m_s", m.get("skate_speed_m_s"), 0.0, strict=True)
    _real("metrics.contact_speed_m_s", m.get("contact_speed_m_s", 1.5), 0.0, strict=True)
    if m.get("dtw_band") is not None:
        _real("metrics.dtw_band", m.get("dtw_band"), 0.5)
    _choice("metrics.style_measure", m.get("style_measure"), style_measure_names())


def _check_tracking(t: Mapping) -> None:
    uri = t.get("uri")
    if not isinstance(uri, str) or not uri.strip():
        raise ConfigError("tracking.uri", uri, "expected a tracking URI (sqlite:////abs/path/mlflow.db, http://host:port)")
    if uri.startswith("sqlite:") and not uri.startswith("sqlite:////"):
        raise ConfigError("tracking.uri", uri,
                          "a SQLite store must be an absolute path (sqlite:////abs/path/mlflow.db) so every "
                          "job and the dashboard open the same file")
    exp = t.get("experiment")
    if not isinstance(exp, str) or not exp.strip():
        raise ConfigError("tracking.experiment", exp, "expected a non-empty experiment name")


def validate_config(cfg: Mapping, check_data: bool = True):
    """Check every value of a resolved config (plain containers); returns the loaded Dataset.

    Raises
    ------
    ConfigError
        For the first bad value, naming its key.
    """
    from experiments.data import load_dataset

    for group in ("data", "features", "structure", "hmm", "synthesis", "metrics", "tracking"):
        if not isinstance(cfg.get(group), Mapping):
            raise ConfigError(group, cfg.get(group), f"missing config group; options: {', '.join(group_options(group))}")
    _check_structure(cfg["structure"])
    _check_hmm(cfg["hmm"])
    _check_features(cfg["features"])
    _check_metrics(cfg["metrics"])
    _check_tracking(cfg["tracking"])
    if not isinstance(cfg.get("force"), bool):
        raise ConfigError("force", cfg.get("force"), "expected true or false")
    dataset = load_dataset(cfg["data"], measure=check_data)
    _check_synthesis(cfg["synthesis"], dataset.n_styles)
    return dataset


def exit_config_error(error: ConfigError) -> None:
    """Print ``config error: <key> = <value>: <allowed>`` on stderr and exit with status 2."""
    print(f"config error: {error}", file=sys.stderr, flush=True)
    raise SystemExit(CONFIG_ERROR_EXIT)
