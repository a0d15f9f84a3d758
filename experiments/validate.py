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
import re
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


def _override_values(ov) -> list[str] | None:
    """The values a parsed override sets (each value of a discrete sweep), or None for a deletion
    or a range/interval sweep, which name no single value to check."""
    if ov.is_delete():
        return None
    if ov.is_sweep_override():
        return list(ov.sweep_string_iterator()) if ov.is_discrete_sweep() else None
    return [ov.get_value_element_as_str()]


#: A group choice Hydra's grammar reads as the same plain string (no quotes, sweeps or interpolation).
_PLAIN_VALUE = re.compile(r"[A-Za-z0-9_.\-]+")


def check_group_overrides(argv: Sequence[str]) -> None:
    """Refuse ``group=option`` command-line overrides that name no file of ``conf/<group>/``.

    Handles plain values and comma sweeps (``structure=full,bogus``); other sweep syntax
    and non-group keys are left to Hydra and :func:`validate_config`.
    """
    groups = set(config_groups())
    # ``~group`` (deletion, no value) is Hydra's to handle
    args = [a for a in _override_args(argv) if "=" in a and a.split("=", 1)[0].lstrip("+~") in groups]
    # ``group=name`` needs no grammar (and no Hydra import): only other forms are parsed
    pairs = [a.split("=", 1) for a in args]
    is_plain = [key in groups and _PLAIN_VALUE.fullmatch(value) is not None for key, value in pairs]
    choices = [(key, [value]) for (key, value), p in zip(pairs, is_plain) if p]
    parsed = [a for a, p in zip(args, is_plain) if not p]
    if parsed:
        from hydra.core.override_parser.overrides_parser import OverridesParser

        try:
            overrides = OverridesParser.create().parse_overrides(parsed)
        except Exception:      # Hydra reports malformed overrides itself, with their position
            return
        choices += [(ov.key_or_group, _override_values(ov)) for ov in overrides]
    for group, values in choices:
        if values is None:
            continue
        allowed = group_options(group)
        for v in values:
            if v in ("null", "None"):     # Hydra cannot compose a group set to null (a ValueError deep inside)
                raise ConfigError(group, v, f"a config group cannot be set to null; leave {group} out for the "
                                  f"default or remove it with ~{group}; options: {', '.join(allowed)}")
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
    _choice("structure.block", s.get("block"), ("dim", "joint"))
    _real("structure.regularization", s.get("regularization"))
    _real("structure.variance_floor", s.get("variance_floor"))
    _check_shrinkage(s)
    if s.get("name") == "pca":
        k = s.get("n_components")
        if isinstance(k, bool) or not isinstance(k, numbers.Real) or not (
                (isinstance(k, numbers.Integral) and k >= 1) or (0 < k < 1)):
            raise ConfigError("structure.n_components", k,
                              "expected an integer k >= 1 or an explained-variance fraction in (0, 1)")
        if not isinstance(s.get("standardize", False), bool):
            raise ConfigError("structure.standardize", s.get("standardize"),
                              "expected true (the subspace of the z-scored features) or false (the paper's PCA)")


def _check_shrinkage(s: Mapping) -> None:
    """``structure.shrinkage``: pseudo-frames >= 0 of the covariance prior, or ``auto`` (chosen on
    held-back training frames from ``structure.shrinkage_grid``, ``structure.validation_fraction``)."""
    shrinkage = s.get("shrinkage", 0.0)
    if shrinkage != "auto":
        if isinstance(shrinkage, str):
            raise ConfigError("structure.shrinkage", shrinkage, "expected auto or a number of pseudo-frames >= 0")
        _real("structure.shrinkage", shrinkage)
        return
    grid = s.get("shrinkage_grid")
    if isinstance(grid, (str, bytes)) or not isinstance(grid, Sequence) or not grid:
        raise ConfigError("structure.shrinkage_grid", grid, "expected a non-empty list of pseudo-frame counts >= 0")
    for i, k in enumerate(grid):
        _real(f"structure.shrinkage_grid[{i}]", k)
    f = s.get("validation_fraction")
    _real("structure.validation_fraction", f, strict=True)
    if not f < 1:
        raise ConfigError("structure.validation_fraction", f, "expected a fraction in (0, 1) of each training take")


def _check_hmm(h: Mapping) -> None:
    _int("hmm.n_states", h.get("n_states"), 1)
    _int("hmm.n_mix", h.get("n_mix"), 1)
    _int("hmm.n_iter", h.get("n_iter"), 0)
    _real("hmm.tol", h.get("tol"))
    _int("hmm.seed", h.get("seed"), 0)


def _check_model_choices(h: Mapping) -> None:
    """``hmm.init`` and ``hmm.covariance_tying`` against :mod:`sdtg.choices` (no numpy needed)."""
    from sdtg.choices import COVARIANCE_TYINGS, INIT_METHODS

    _choice("hmm.init", h.get("init"), INIT_METHODS)
    _choice("hmm.covariance_tying", h.get("covariance_tying", "none"), COVARIANCE_TYINGS)


def _check_library_choices(cfg: Mapping) -> None:
    """The values checked against the library's own tables (imports numpy and scipy, so last)."""
    from sdtg.structure import STRUCTURES

    _choice("structure.name", cfg["structure"].get("name"), sorted(STRUCTURES))


def _check_features(f: Mapping) -> None:
    joints = f.get("joints")
    if not (joints in ("paper19", None) or (isinstance(joints, Sequence) and not isinstance(joints, str)
                                            and joints and all(isinstance(j, str) for j in joints))):
        raise ConfigError("features.joints", joints, "expected paper19, null (all joints) or a list of joint names")
    _choice("features.root", f.get("root"), ("global", "heading"))
    _choice("features.chart", f.get("chart", "mean"), ("mean", "absolute"))
    if f.get("fps") is not None:
        _real("features.fps", f.get("fps"), 0.0, strict=True)
    _real("features.heading_smoothing", f.get("heading_smoothing", 0.0), 0.0)
    for key in ("drop_near_constant", "drop_dependent"):
        if f.get(key) is not None:
            _real(f"features.{key}", f.get(key))


def _check_synthesis(sy: Mapping, n_style: int) -> None:
    """The theta grid against the data's number of style dimensions (known once the data is loaded)."""
    for i, t in enumerate(sy["thetas"]):
        values = t if isinstance(t, Sequence) and not isinstance(t, str) else [t]
        if len(values) != n_style:
            raise ConfigError(f"synthesis.thetas[{i}]", t,
                              f"expected {n_style} value(s), one per style dimension of the data")
    from experiments.calibrated_requests import parse_targets

    parse_targets(sy.get("targets"), n_style)
    from experiments.calibrated_requests import parse_joint_calibration

    parse_joint_calibration(sy.get("joint_calibration"))
    from experiments.style_path_run import parse_style_path

    parse_style_path(sy.get("style_path"), n_style)
    grid = sy.get("calibration_thetas")
    if grid is not None:
        if isinstance(grid, str) or not isinstance(grid, Sequence) or len(grid) < 2:
            raise ConfigError("synthesis.calibration_thetas", grid, "expected null or a list of two or more style values")
        for i, t in enumerate(grid):
            values = list(t) if isinstance(t, Sequence) and not isinstance(t, str) else [t]
            if len(values) != n_style:
                raise ConfigError(f"synthesis.calibration_thetas[{i}]", t, f"expected {n_style} value(s) (P = {n_style})")
            for v in values:
                _real(f"synthesis.calibration_thetas[{i}]", v, lo=float("-inf"))


def _check_synthesis_values(sy: Mapping) -> None:
    """Every synthesis value that does not depend on the data."""
    grid = sy.get("thetas")
    if isinstance(grid, str) or not isinstance(grid, Sequence) or not grid:
        raise ConfigError("synthesis.thetas", grid, "expected a non-empty list of style values")
    for i, t in enumerate(grid):
        for v in (t if isinstance(t, Sequence) and not isinstance(t, str) else [t]):
            _real(f"synthesis.thetas[{i}]", v, lo=float("-inf"))
    _int("synthesis.n_cycles", sy.get("n_cycles"), 1)
    _choice("synthesis.cycle", sy.get("cycle", "probable"), ("mean", "probable", "jump"))
    _choice("synthesis.durations", sy.get("durations", "expected"), ("expected", "training", "by_style"))
    method = _choice("synthesis.method", sy.get("method", "keypose"), ("keypose", "mlpg"))
    _choice("synthesis.mixture", sy.get("mixture"),
            ("dominant", "weighted") if method == "keypose" else ("dominant", "em"))
    _real("synthesis.max_state_frames", sy.get("max_state_frames"), 1.0)
    _choice("synthesis.foot_lock", sy.get("foot_lock", False), (True, False))
    planted = _choice("synthesis.planted_feet", sy.get("planted_feet", False), (True, False))
    if planted and method == "keypose" and sy.get("style_path") is not None:
        raise ConfigError("synthesis.planted_feet", True, "expected synthesis.method=mlpg with synthesis.style_path: "
                          "the keypose method's planted feet are pinned on a synthesis at one style only")
    # keypose with planted feet: the pins' fade and anchor (sdtg.synthesis.keypose_planting)
    _choice("synthesis.keypose_planted_blend", sy.get("keypose_planted_blend", "swing"), ("swing", "fade"))
    _int("synthesis.keypose_planted_blend_frames", sy.get("keypose_planted_blend_frames", 4), 0)
    _choice("synthesis.keypose_planted_anchor", sy.get("keypose_planted_anchor", "landing"), ("landing", "mean"))
    _real("synthesis.planted_sigma_m_s", sy.get("planted_sigma_m_s", 0.02), 0.0, strict=True)
    _int("synthesis.planted_phase_bins", sy.get("planted_phase_bins", 3), 1)
    _choice("synthesis.planted_by_style", sy.get("planted_by_style", False), (True, False))
    # on by default for the ML trajectory; the keypose method ignores them (and mlpg the phase key poses)
    _choice("synthesis.accelerations", sy.get("accelerations", False), (True, False))
    _int("synthesis.accelerations_phase_bins", sy.get("accelerations_phase_bins", 3), 1)
    _choice("synthesis.floor", sy.get("floor", False), (True, False))
    _int("synthesis.keypose_phase_bins", sy.get("keypose_phase_bins", 0), 0)
    _choice("synthesis.keypose_tangents", sy.get("keypose_tangents", "velocity"), ("velocity", "limited", "spline"))
    _int("synthesis.mean_phase_bins", sy.get("mean_phase_bins", 0), 0)
    _choice("synthesis.mean_phase_interpolate", sy.get("mean_phase_interpolate", False), (True, False))
    _choice("synthesis.mean_phase_passes", sy.get("mean_phase_passes", False), (True, False))
    _choice("synthesis.mean_phase_context", sy.get("mean_phase_context", False), (True, False))
    _choice("synthesis.keypose_phase_context", sy.get("keypose_phase_context", False), (True, False))
    _real("synthesis.keypose_min_key_frames", sy.get("keypose_min_key_frames", 0), 0.0)
    _real("synthesis.min_part_frames", sy.get("min_part_frames", 0), 0.0)
    for own in ("mean_phase_min_part_frames", "accelerations_min_part_frames"):
        if sy.get(own) is not None:
            _real(f"synthesis.{own}", sy.get(own), 0.0)
    _choice("synthesis.heading_hold", sy.get("heading_hold", False), (True, False))   # a global root ignores it


def _check_metrics(m: Mapping) -> None:
    for key in ("contact_height_cm", "skate_speed_m_s", "contact_speed_m_s"):    # null: calibrated per run
        if m.get(key) is not None:
            _real(f"metrics.{key}", m.get(key), 0.0, strict=True)
    if m.get("dtw_band") is not None:
        _real("metrics.dtw_band", m.get("dtw_band"), 0.5)
    # experiments.heldout_styles.STYLE_ESTIMATORS (checked here without importing numpy)
    _choice("metrics.style_estimator", m.get("style_estimator", "likelihood"), ("likelihood", "between_takes"))
    _real("metrics.between_takes_shrinkage", m.get("between_takes_shrinkage", 0.2), 0.0)
    if float(m.get("between_takes_shrinkage", 0.2)) > 1.0:
        raise ConfigError("metrics.between_takes_shrinkage", m.get("between_takes_shrinkage"),
                          "expected a number in [0, 1] (the identity's weight in the take deviations' correlation)")
    # sdtg.model.between_takes.RESIDUALS (checked here without importing numpy)
    _choice("metrics.between_takes_residuals", m.get("between_takes_residuals", "in_sample"),
            ("in_sample", "leave_one_out"))
    # experiments.heldout_styles.DIRECTIONS
    _choice("metrics.between_takes_directions", m.get("between_takes_directions", "all"), ("all", "measures"))
    # experiments.heldout_styles.READINGS: the curvature-aware reading needs the measures' directions
    _choice("metrics.between_takes_reading", m.get("between_takes_reading", "linear"), ("linear", "quadratic"))
    if m.get("between_takes_reading", "linear") == "quadratic" and m.get("between_takes_directions", "all") != "measures":
        raise ConfigError("metrics.between_takes_reading", "quadratic",
                          "metrics.between_takes_directions=measures with it (the second-order reading is of the style "
                          f"measures through the encoder; got metrics.between_takes_directions="
                          f"{m.get('between_takes_directions', 'all')})")


def _check_style_measure(m: Mapping) -> None:
    from experiments.data import style_measure_names

    value = m.get("style_measure")
    for name in (value if isinstance(value, list) else [value]):     # a list: one measure per style dimension
        _choice("metrics.style_measure", name, style_measure_names())


def _check_tracking(t: Mapping) -> None:
    from experiments.redact import redact, register_secrets

    uri = t.get("uri")
    if not isinstance(uri, str) or not uri.strip():
        raise ConfigError("tracking.uri", uri, "expected a tracking URI (sqlite:////abs/path/mlflow.db, http://host:port)")
    register_secrets(uri)          # masked in every sink from now on, whatever form it takes there
    scheme = re.match(r"^\s*([A-Za-z][A-Za-z0-9+.\-]*):", uri)
    if scheme is None or scheme.group(1).lower() == "file" or len(scheme.group(1)) == 1:
        # a file:// URI or a plain path (a drive letter is not a scheme) is MLflow's file store,
        # which MLflow 3 refuses with a traceback once the run has started
        raise ConfigError("tracking.uri", redact(uri),
                          "a file:// or plain-path tracking store (MLflow's file store) is not supported; use "
                          "sqlite:////abs/path/mlflow.db (one SQLite file) or an http:// tracking server "
                          "(tracking=server tracking.uri=http://host:5000)")
    if uri.startswith("sqlite:") and not uri.startswith("sqlite:////"):
        raise ConfigError("tracking.uri", redact(uri),
                          "a SQLite store must be an absolute path (sqlite:////abs/path/mlflow.db) so every "
                          "job and the dashboard open the same file")
    exp = t.get("experiment")
    if not isinstance(exp, str) or not exp.strip():
        raise ConfigError("tracking.experiment", exp, "expected a non-empty experiment name")
    from experiments.tracking_process import PROCESS_MODES

    _choice("tracking.process", t.get("process", "auto"), PROCESS_MODES)


def validate_config(cfg: Mapping, check_data: bool = True):
    """Check every value of a resolved config (plain containers); returns the loaded Dataset.

    Raises
    ------
    ConfigError
        For the first bad value, naming its key.
    """
    check_plain_values(cfg)
    # checks above need no import beyond the standard library: a bad value answers at once
    _check_library_choices(cfg)
    _check_style_measure(cfg["metrics"])
    from experiments.data import load_dataset

    dataset = load_dataset(cfg["data"], measure=check_data)
    _check_synthesis(cfg["synthesis"], dataset.n_styles)
    return dataset


def check_plain_values(cfg: Mapping) -> None:
    """The checks of :func:`validate_config` that need no import beyond the standard library."""
    for group in ("data", "features", "structure", "hmm", "synthesis", "metrics", "tracking"):
        if not isinstance(cfg.get(group), Mapping):
            raise ConfigError(group, cfg.get(group), f"missing config group; options: {', '.join(group_options(group))}")
    _check_structure(cfg["structure"])
    _check_hmm(cfg["hmm"])
    _check_model_choices(cfg["hmm"])
    _check_features(cfg["features"])
    _check_synthesis_values(cfg["synthesis"])
    _check_metrics(cfg["metrics"])
    _check_tracking(cfg["tracking"])
    if not isinstance(cfg.get("force"), bool):
        raise ConfigError("force", cfg.get("force"), "expected true or false")
    _check_on_error(cfg["data"])


# -- data.on_error: a corrupt BVH file stops the run with one line, or is left out ------------------------

#: ``data.on_error`` values: ``raise`` (the default: one line, exit 2) or ``skip`` (leave the file out).
ON_ERROR = ("raise", "skip")


def _check_on_error(data: Mapping) -> None:
    _choice("data.on_error", data.get("on_error", "raise"), ON_ERROR)


def _without_file(data: dict, name: str) -> None:
    """Drop one file from a ``bvh`` data config (its ``files`` list, and its given style if any)."""
    from pathlib import Path

    files = data.get("files")
    if files is None:
        files = sorted(p.name for p in Path(str(data["folder"])).glob("*.bvh"))
    styles = data.get("styles")
    if isinstance(styles, Sequence) and not isinstance(styles, str) and len(styles) == len(files):
        data["styles"] = {f: v for f, v in zip(files, styles) if f != name}
    elif isinstance(styles, Mapping):
        data["styles"] = {f: v for f, v in styles.items() if f != name}
    data["files"] = [f for f in files if f != name]


def load_validated(cfg: dict, check_data: bool = True):
    """:func:`validate_config`, applying ``data.on_error``; returns ``(dataset, skipped)``.

    With ``data.on_error=skip`` a BVH file that cannot be read is logged, left out of
    ``cfg["data"]["files"]`` (so the run's params and config hash name the files it used) and
    the data loaded again; ``skipped`` lists ``"<file>: <reason>"``.  Otherwise the
    :class:`~sdtg.motion.BVHError` propagates (a single run prints it as one line:
    :func:`exit_data_error`).
    """
    import logging
    from pathlib import Path

    log = logging.getLogger("experiments.data")
    skipped = []
    while True:
        try:
            return validate_config(cfg, check_data=check_data), skipped
        except ConfigError:
            raise
        except ValueError as e:
            from sdtg.motion.bvh import BVHError

            data = cfg["data"]
            if not isinstance(e, BVHError) or data.get("on_error", "raise") != "skip" or data.get("kind") != "bvh":
                raise
            name = Path(e.path).name
            if any(s.startswith(name + ":") for s in skipped):
                raise          # the file is still read: not one that data.files controls
            log.warning("data.on_error=skip: skipped %s (%s)", name, e)
            skipped.append(f"{name}: {e}")
            _without_file(data, name)


def exit_data_error(error: Exception) -> None:
    """Print ``data error: <file>:<line>: <found>; expected <what>`` on stderr and exit with status 2."""
    from experiments.redact import redact

    print(redact(f"data error: {error} (data.on_error=skip leaves such files out)"), file=sys.stderr, flush=True)
    raise SystemExit(CONFIG_ERROR_EXIT)


# -- unknown keys on the command line -----------------------------------------------------------------------

def _known_keys(tree, prefix: str = "") -> set[str]:
    keys = set()
    for k, v in tree.items():
        name = f"{prefix}{k}"
        keys.add(name)
        if isinstance(v, Mapping):
            keys |= _known_keys(v, name + ".")
    return keys


def check_override_keys(argv: Sequence[str]) -> dict | None:
    """Refuse ``key=value`` overrides whose key the composed configuration does not have.

    Hydra answers ``hmm.n_state=4`` with "To append to your config use +hmm.n_state=4", which
    would add a key nothing reads.  This composes the configuration with the command line's
    group choices (each value of a swept group in turn) and, for a key in none of them, raises
    a :class:`ConfigError` naming the closest known keys.  ``+key`` (add), ``~key`` (delete),
    ``++key`` and ``hydra.*`` are left to Hydra.  The compositions come from
    :func:`experiments.config_cache.composed` (kept on disk by the bytes of ``conf/``).

    Returns the composed (unresolved) configuration when the group choices name exactly one,
    for :func:`check_values_before_run`; None when nothing was composed or several were.
    """
    import difflib

    args = [a for a in _override_args(argv) if "=" in a and not a.startswith(("+", "~"))]
    groups = set(config_groups())
    keyed = [a for a in args if a.split("=", 1)[0] not in groups and not a.startswith("hydra")
             and "/" not in a.split("=", 1)[0]]
    if not keyed:
        return None
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from experiments.config_cache import composed

    try:
        parsed = OverridesParser.create().parse_overrides(
            [a for a in _override_args(argv) if a.split("=", 1)[0].lstrip("+~") in groups])
    except Exception:      # malformed: Hydra reports it with its position
        return None
    choices = [[]]
    for ov in parsed:
        values = _override_values(ov)
        if values is None:
            continue
        choices = [c + [f"{ov.key_or_group}={v}"] for c in choices for v in values]
    known, trees = set(), []
    for group_args in choices[:16]:
        try:
            trees.append(composed(group_args))
        except Exception:   # a bad group value: check_group_overrides or Hydra says so
            return None
        known |= _known_keys(trees[-1])
    for a in keyed:
        key = a.split("=", 1)[0]
        if key in known:
            continue
        near = difflib.get_close_matches(key, sorted(known), n=1, cutoff=0.6)
        hint = f"did you mean {' or '.join(near)}?" if near else "no such key"
        parent = key.rsplit(".", 1)[0] if "." in key else ""
        siblings = sorted(k.rsplit(".", 1)[-1] for k in known if parent and k.startswith(parent + ".")
                          and k.count(".") == key.count("."))
        more = f" (keys of {parent}: {', '.join(siblings)})" if siblings else ""
        raise ConfigError(key, a.split("=", 1)[1], f"unknown config key; {hint}{more}; "
                          f"+{key}=... adds a new key, which nothing reads")
    return trees[0] if len(choices) == 1 else None


def check_values_before_run(argv: Sequence[str], tree: Mapping) -> None:
    """Refuse a single run's bad value before Hydra composes it (twice) and starts the job.

    ``tree`` is the composition of the command line's group choices
    (:func:`check_override_keys`); each plain ``key=value`` override is applied to it the way
    Hydra applies it (``OmegaConf.update(cfg, key, value, merge=True)``, in order), the result
    resolved, and the checks of :func:`check_plain_values` run on it -- the same checks, on the
    same values, that the job would run first.  Anything else on the command line (an option
    such as ``-m`` or ``--cfg``, a sweep, ``+``/``~`` overrides) leaves the decision to Hydra and
    the job, as does a configuration that does not resolve here.

    Raises
    ------
    ConfigError
        For the first bad value, naming its key.
    """
    if any(a.startswith("-") for a in argv):
        return
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    groups = set(config_groups())
    try:
        parsed = OverridesParser.create().parse_overrides(list(argv))
    except Exception:
        return
    cfg = OmegaConf.create(dict(tree))
    try:
        for ov in parsed:
            key = ov.key_or_group
            if key in groups or key.startswith("hydra") or "/" in key:
                continue         # group choices are composed in tree; hydra.* sets no job value
            if ov.is_sweep_override() or ov.is_delete() or ov.is_add() or ov.is_force_add() \
                    or ov.package is not None:
                return
            OmegaConf.update(cfg, key, ov.value(), merge=True)
        resolved = OmegaConf.to_container(cfg, resolve=True)
    except Exception:            # Hydra and the job will say what is wrong, as before
        return
    check_plain_values(resolved)
    check_data_before_run(resolved["data"])


def check_data_before_run(data: Mapping) -> None:
    """A single run's data checked before Hydra starts and the library loads: the folder and
    files of ``data=bvh`` exist and every file reads (:func:`experiments.data.check_bvh_files`;
    the parsed files are reused by the run, which goes on in this process).

    With ``data.on_error=skip`` only the folder and file names are checked: the run leaves an
    unreadable file out.

    Raises
    ------
    ConfigError
        A missing folder or file, naming its key.
    sdtg.motion.BVHError
        A file that cannot be read, naming the file and line.
    """
    if data.get("kind") != "bvh" or data.get("folder") is None:
        return
    from experiments.paths import data_folder

    data_folder(data["folder"])          # before numpy: the commonest mistake answers at once
    from experiments.data import _bvh_files, check_bvh_files

    if data.get("on_error", "raise") == "skip":
        _bvh_files(data)
    else:
        check_bvh_files(data)


def exit_config_error(error: ConfigError) -> None:
    """Print ``config error: <key> = <value>: <allowed>`` on stderr and exit with status 2."""
    from experiments.redact import redact

    print(redact(f"config error: {error}"), file=sys.stderr, flush=True)
    raise SystemExit(CONFIG_ERROR_EXIT)
