"""The ``data`` config group turned into training and held-out takes with style values.

Two kinds:

- ``walker``: the procedural walker (:func:`sdtg.motion.walker.generate_walk`), one walk per
  entry of ``data.train`` / ``data.heldout``; theta is the walk's values of ``data.style_keys``,
  exactly known.
- ``bvh``: a folder of BVH files with one style value per file, given (``data.styles``) or
  measured by a named measure of :data:`sdtg.motion.styles.STYLE_MEASURES`
  (``data.style_measure``), optionally rescaled so the training values span 0..1.  Which
  takes train is decided by measured value (``data.select``), not by file label: the anchor and
  the take farthest from it, the lowest and highest, every take (``data.n_train_takes`` of them
  spread over the measured range: the training-size axis), or one of the training pairs a
  deterministic rule draws (``select=pair``, :func:`experiments.selection.training_pairs`).  The folder
  is ``data.folder``, or the folder of a registered data set (``data.dataset``, fetched on first
  use by :func:`sdtg.datasets.fetch` and verified on every use, offline once cached).  Lengths
  are in ``data.unit`` (a name or metres per file unit), else guessed per file from the skeleton
  (:func:`sdtg.motion.skeleton.guess_unit`).

Held-out takes are of two kinds (:attr:`Take.heldout_kind`): ``within_style``, another take of
a style that trains (generalisation within a style), and ``other_style``, a take of a style that
does not (extrapolation); the pipeline logs their metrics apart.

Every inconsistency raises :class:`~experiments.errors.ConfigError` naming the key.
"""
from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from experiments.data_label import data_label, short_take_names
from experiments.errors import ConfigError
from experiments.selection import describe_pairs, measure_unit, spread_order, training_pairs
from experiments.style_messages import style_gap_message

log = logging.getLogger(__name__)

DATA_KINDS = ("walker", "bvh")
SELECT_MODES = ("all", "extremes", "farthest", "pair")
#: :attr:`Take.heldout_kind` values, also the suffixes of the held-out metrics (``heldout_loglik_per_frame/within_style``).
HELDOUT_KINDS = ("within_style", "other_style")
SCALE_MODES = ("unit", "raw")


@dataclass
class Take:
    """One motion with its style.

    Attributes
    ----------
    name : str
        File name, or ``walker[<i>]`` / ``walker-heldout[<i>]``.
    motion : sdtg.motion.Motion
    theta : ndarray, shape (P,)
        The style vector the model sees.
    measured : float
        ``style_measure`` of the motion itself (measure units, e.g. metres).
    label : str or None
        Style label read from the file name (bvh) or None.
    measures : ndarray (P,) or None
        With several style measures (``data.style_measure`` a list): the value of each (measure
        units; ``measured`` is the first); None for one.
    knobs : dict or None
        The walker's full knob set (walker only), for the exact-truth comparison.
    path : str or None
        The file read (bvh, absolute); None for the walker.  Tracking records it as the take's
        source (:mod:`experiments.dataset_inputs`).
    heldout_kind : str or None
        Held-out takes: ``within_style`` (its style trains: another take of a training label,
        or a walk at a training walk's theta) or ``other_style`` (its style does not); None for
        training takes and for held-out takes without a style label.
    """

    name: str
    motion: object
    theta: np.ndarray
    measured: float
    label: str | None = None
    measures: np.ndarray | None = None
    knobs: dict | None = None
    path: str | None = None
    heldout_kind: str | None = None


@dataclass
class Dataset:
    """Training and held-out takes plus what is needed to read their style values.

    Attributes
    ----------
    kind : str
    train, heldout : list of Take
    style_keys : list of str
        Names of the theta dimensions.
    style_measure : str
        The measure compared against the linear-interpolation target.
    scale : tuple (lo, hi) or None
        bvh with ``scale=unit``: theta = (measured - lo) / (hi - lo).
    walker : dict or None
        Walker settings (``base_style``, ``n_frames``, ``fps``) for generating the truth at a theta.
    label : str
        What the data set is called (:func:`experiments.data_label.data_label`): ``walker``, the
        registered data set's name or the folder's name.
    pair : experiments.selection.TrainingPair or None
        The training pair of ``data.select=pair``.
    pairs : list of experiments.selection.TrainingPair
        Every training pair the rule drew (``data.select=pair``; ``pair`` is ``pairs[data.pair]``).
    short_names : dict
        Take name -> short name (the folder's shared prefix and the extension removed).
    """

    kind: str
    train: list
    heldout: list
    style_keys: list
    style_measure: str
    scale: tuple | None = None
    walker: dict | None = None
    skipped: list = field(default_factory=list)   #: takes dropped as shorter than data.min_frames
    label: str = ""
    pair: object = None
    pairs: list = field(default_factory=list)
    short_names: dict = field(default_factory=dict)
    registry: str | None = None   #: ``data.dataset`` when the files are a registered data set's

    @property
    def n_styles(self) -> int:
        return len(self.style_keys)

    def _pair_takes(self) -> list | None:
        """The two training takes, lower theta first, when the training set of BVH takes is a pair
        (``select=pair``: in the pair's own order, lower measured value first, even when given
        ``data.styles`` order their theta the other way)."""
        if self.kind != "bvh" or len(self.train) != 2:
            return None
        if self.pair is not None:
            by_name = {t.name: t for t in self.train}
            return [by_name[self.pair.low], by_name[self.pair.high]]
        return sorted(self.train, key=lambda t: float(np.atleast_1d(t.theta)[0]))

    @property
    def pair_label(self) -> str | None:
        """``normal_001+musical_002``: the training pair's short take names (theta 0 first), or None
        unless two BVH takes train (``select=pair``, ``farthest``, ``extremes`` or two files)."""
        takes = self._pair_takes()
        if takes is None:
            return None
        return "+".join(self.short_names.get(t.name, t.name) for t in takes)

    @property
    def pair_span(self) -> float | None:
        """The pair's measured values' difference (measure units, second take of :attr:`pair_label` minus the first), or None."""
        takes = self._pair_takes()
        return None if takes is None else float(takes[1].measured - takes[0].measured)

    def heldout_of_kind(self, kind: str) -> list[int]:
        """Indices into :attr:`heldout` of the takes of one :data:`HELDOUT_KINDS` kind."""
        return [i for i, t in enumerate(self.heldout) if t.heldout_kind == kind]

    def run_params(self) -> dict:
        """Flat run params of what the data turned out to be (for tracking).

        ``data.train.<i>.name`` / ``.label`` / ``.theta`` / ``.measured`` for every training take
        and ``data.heldout.<i>.name`` / ``.theta`` / ``.kind`` for every held-out one (``theta`` a
        number for one style dimension, else comma-separated; ``kind`` when known),
        ``data.n_train`` / ``data.n_heldout`` and ``data.n_heldout.<kind>`` per held-out kind,
        ``data.label`` (always), ``data.pair_label`` and ``data.pair_span`` (measure units) when two
        BVH takes train (:attr:`pair_label`), and ``data.metres_per_unit`` (per take, ``data.train.<i>.metres_per_unit``,
        when the takes differ). Values are str, int or float. None of the keys is a config key.
        """
        from sdtg.motion.motion import metres_per_unit

        def theta(t):
            v = np.atleast_1d(t.theta).astype(float)
            return float(v[0]) if v.size == 1 else ",".join(f"{x:.6g}" for x in v)

        out: dict = {"data.n_train": len(self.train), "data.n_heldout": len(self.heldout),
                     "data.label": self.label or self.kind}
        for kind in HELDOUT_KINDS:
            out[f"data.n_heldout.{kind}"] = len(self.heldout_of_kind(kind))
        if self.pair_label is not None:
            out["data.pair_label"] = self.pair_label
            if np.isfinite(self.pair_span):
                out["data.pair_span"] = self.pair_span
        for section, takes in (("train", self.train), ("heldout", self.heldout)):
            for i, t in enumerate(takes):
                key = f"data.{section}.{i}"
                out[f"{key}.name"] = t.name
                out[f"{key}.theta"] = theta(t)
                if t.heldout_kind is not None:
                    out[f"{key}.kind"] = t.heldout_kind
                if section == "train":
                    if t.label is not None:
                        out[f"{key}.label"] = t.label
                    if np.isfinite(t.measured):
                        out[f"{key}.measured"] = float(t.measured)
        scales = [metres_per_unit(t.motion.unit) for t in self.train + self.heldout if t.motion is not None]
        if scales and max(scales) == min(scales):
            out["data.metres_per_unit"] = scales[0]
        else:
            for i, t in enumerate(self.train):
                if t.motion is not None:
                    out[f"data.train.{i}.metres_per_unit"] = metres_per_unit(t.motion.unit)
        return out

    def walker_truth(self, theta) -> object:
        """The noise-free walker at ``theta`` (walker data only): the exact interpolation truth."""
        from sdtg.motion.walker import generate_walk

        w = self.walker
        style = {**w["base_style"], **dict(zip(self.style_keys, map(float, np.atleast_1d(theta))))}
        return generate_walk(style, n_frames=w["n_frames"], fps=w["fps"], seed=0, noise=0.0)


# -- measuring ----------------------------------------------------------------------------------

_BVH_CACHE: dict = {}
_PARSED: dict = {}


def _parsed(path: Path):
    """The Motion of a BVH file as read (numbers as in the file), cached per path and modification
    time: :func:`check_bvh_files` reads every file before Hydra starts, and the run reuses it."""
    from sdtg.motion.bvh import read_bvh

    key = (str(path), path.stat().st_mtime_ns)
    if key not in _PARSED:
        _PARSED[key] = read_bvh(path)
    return _PARSED[key]


def _read_measured(path: Path, unit=None):
    """(Motion, measures dict) of a BVH file in ``unit`` (None: guessed from its skeleton),
    cached per path, modification time and unit."""
    from sdtg.motion.skeleton import guess_unit
    from sdtg.motion.styles import measure_styles

    key = (str(path), path.stat().st_mtime_ns, unit)
    if key not in _BVH_CACHE:
        motion = _parsed(path)                     # numbers as in the file; the unit only labels them
        motion = dataclasses.replace(motion, unit=guess_unit(motion) if unit is None else unit)
        _BVH_CACHE[key] = (motion, measure_styles(motion))
    return _BVH_CACHE[key]


def _unit(cfg: Mapping):
    """``data.unit``: None (guess per file), a unit name or a positive number of metres per unit."""
    from sdtg.motion.motion import UNIT_TO_METRES, metres_per_unit

    unit = cfg.get("unit")
    if unit is None:
        return None
    try:
        metres_per_unit(unit)
    except ValueError:
        raise ConfigError("data.unit", unit, f"expected null (guess from the skeleton), one of "
                                             f"{', '.join(UNIT_TO_METRES)} or metres per file unit (a "
                                             "positive number, e.g. 0.0564)") from None
    return unit if isinstance(unit, str) else float(unit)


def style_measure_names() -> list[str]:
    from sdtg.motion.styles import STYLE_MEASURES

    return sorted(STYLE_MEASURES)


def _check_measure(key: str, name) -> str:
    names = style_measure_names()
    if name not in names:
        raise ConfigError(key, name, f"not a style measure; allowed: {', '.join(names)}")
    return str(name)


def _shown(names, n: int = 4) -> str:
    """A list of names for a one-line message: the first ``n``, then how many more."""
    names = list(names)
    more = f", ... ({len(names)} in all)" if len(names) > n else ""
    return ", ".join(map(str, names[:n])) + more


def _number(key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ConfigError(key, value, "expected a finite number")
    return float(value)


# -- walker -------------------------------------------------------------------------------------

def _walker_style(key: str, entry, base: dict) -> dict:
    from sdtg.motion.walker import WalkStyle

    if not isinstance(entry, Mapping):
        raise ConfigError(key, entry, "expected a mapping of walker knobs, e.g. {arm_raise: 0.5}")
    style = {**base, **dict(entry)}
    for knob, value in style.items():
        if knob not in WalkStyle.knobs():
            raise ConfigError(f"{key}.{knob}", value, f"unknown walker knob; allowed: {', '.join(WalkStyle.knobs())}")
        lo, hi = WalkStyle.RANGES[knob]
        v = _number(f"{key}.{knob}", value)
        if not lo <= v <= hi:
            raise ConfigError(f"{key}.{knob}", value, f"outside the knob's range [{lo}, {hi}]")
        style[knob] = v
    return style


def load_walker(cfg: Mapping, measure: bool = True) -> Dataset:
    """Training/held-out walks of a ``data=walker`` config (``measure=False``: validate only)."""
    from sdtg.motion.styles import STYLE_MEASURES
    from sdtg.motion.walker import WalkStyle, generate_walk

    keys = list(cfg["style_keys"])
    if not keys:
        raise ConfigError("data.style_keys", keys, "at least one walker knob forms theta")
    for k in keys:
        if k not in WalkStyle.knobs():
            raise ConfigError("data.style_keys", k, f"unknown walker knob; allowed: {', '.join(WalkStyle.knobs())}")
    base = dict(cfg.get("base_style") or {})
    base = _walker_style("data.base_style", base, {}) if base else {}
    n_frames, fps, noise, seed = cfg["n_frames"], cfg["fps"], cfg["noise"], cfg["seed"]
    if isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < 2:
        raise ConfigError("data.n_frames", n_frames, "expected an integer >= 2")
    if _number("data.fps", fps) <= 0:
        raise ConfigError("data.fps", fps, "expected a positive frame rate")
    if _number("data.noise", noise) < 0:
        raise ConfigError("data.noise", noise, "expected a non-negative number of degrees")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ConfigError("data.seed", seed, "expected an integer")
    measure_name = _check_measure("data.style_measure", cfg["style_measure"])
    train_cfg = list(cfg["train"] or [])
    if not train_cfg:
        raise ConfigError("data.train", train_cfg, "at least one training walk")

    def takes(entries, section, seed0):
        out = []
        for i, entry in enumerate(entries):
            style = _walker_style(f"data.{section}[{i}]", entry, base)
            theta = np.array([style.get(k, getattr(WalkStyle(), k)) for k in keys], dtype=float)
            motion, value = None, float("nan")
            if measure:
                motion = generate_walk(style, n_frames=int(n_frames), fps=float(fps), seed=seed0 + i,
                                       noise=float(noise))
                value = float(STYLE_MEASURES[measure_name](motion))
            knobs = WalkStyle.coerce(style).as_dict()
            out.append(Take(f"walker-{section}[{i}]", motion, theta, value, knobs=knobs))
        return out

    train = takes(train_cfg, "train", seed)
    heldout = takes(list(cfg.get("heldout") or []), "heldout", seed + 100)
    trained = [t.theta for t in train]
    for t in heldout:   # a walk at a training walk's theta differs only by its noise: the same style
        same = any(np.array_equal(t.theta, th) for th in trained)
        t.heldout_kind = "within_style" if same else "other_style"
    return Dataset("walker", train, heldout, keys, measure_name,
                   walker={"base_style": base, "n_frames": int(n_frames), "fps": float(fps)},
                   label=data_label("walker"))


# -- bvh ----------------------------------------------------------------------------------------

def _label(pattern: re.Pattern, name: str) -> str | None:
    m = pattern.match(name)
    if m is None:
        return None
    return m.groupdict().get("label", m.group(0))


def _labels(names: list[str], pattern: re.Pattern, shown) -> dict:
    """Each file's style label (:func:`experiments.take_labels.take_labels`): ``pattern`` matches all
    of them unless some names follow it and others do not (a pattern matching none was already
    replaced, :func:`_label_pattern`); those get the fallback label, said once in a warning."""
    from experiments.take_labels import take_labels

    labels, fallback = take_labels(names, pattern)
    if fallback:
        log.warning("data.label_pattern = %s matches %d of %d file names (not %s); their style labels are read "
                    "from the names instead (%s); set data.label_pattern to a regular expression with a "
                    "(?P<label>...) group to choose", shown, len(names) - len(fallback), len(names), _shown(fallback, 2),
                    _shown([f"{n} -> {labels[n]}" for n in fallback], 2))
    return labels


#: Labels when ``data.label_pattern`` matches none of the folder's files: the file name without its
#: take number and extension (``elderly_03.bvh``, ``elderly-3.bvh`` and ``elderly.bvh`` -> ``elderly``).
FALLBACK_LABEL_PATTERN = r"^(?P<label>.+?)(?:[_\- ]?\d+)?\.bvh$"


def _label_pattern(cfg: Mapping, files: Sequence[str]) -> re.Pattern:
    """``data.label_pattern`` compiled; when it matches none of ``files`` (a folder named otherwise
    than the default's Bandai files), :data:`FALLBACK_LABEL_PATTERN`, with a warning naming the key."""
    import logging

    try:
        pattern = re.compile(str(cfg["label_pattern"]))
    except re.error as e:
        raise ConfigError("data.label_pattern", cfg["label_pattern"],
                          f"not a regular expression ({e}); on the command line quote it whole, e.g. "
                          "'data.label_pattern=\"^(?P<label>[a-z]+)_\\d+\\.bvh$\"'") from None
    if files and not any(pattern.match(f) for f in files):
        logging.getLogger("experiments.data").warning(
            "data.label_pattern = %s matches none of the %d files (e.g. %s): style labels are read as the file "
            "name without its take number (%s); set data.label_pattern to a regular expression with a "
            "(?P<label>...) group to read them otherwise", pattern.pattern, len(files), files[0],
            _shown(sorted({_label(re.compile(FALLBACK_LABEL_PATTERN), f) for f in files})))
        pattern = re.compile(FALLBACK_LABEL_PATTERN)
    return pattern


def _dataset_folder(name) -> Path:
    """The verified folder of registered data set ``name``: a copy already in the data cache or
    the shared mocap (:func:`experiments.paths.dataset_search_roots`), else fetched now."""
    from experiments.paths import dataset_search_roots
    from sdtg.datasets import DatasetError, fetch

    if not isinstance(name, str) or not name:
        raise ConfigError("data.dataset", name, "expected the name of a registered data set "
                                                "(python -m sdtg.datasets list)")
    try:
        return fetch(name, search=dataset_search_roots())
    except DatasetError as e:
        raise ConfigError("data.dataset", name, f"{e}; or set data.folder to a folder of .bvh files") from None


def _bvh_files(cfg: Mapping) -> tuple[Path, list[str]]:
    if cfg.get("folder") is None and cfg.get("dataset") is not None:
        folder = _dataset_folder(cfg["dataset"])
    elif cfg.get("folder") is None:
        raise ConfigError("data.folder", None, "expected a folder of .bvh files, or data.dataset naming a "
                                               "registered data set (python -m sdtg.datasets list)")
    else:
        from experiments.paths import data_folder

        folder = data_folder(cfg["folder"])
    if not folder.is_dir():          # a registered data set's folder went missing
        raise ConfigError("data.dataset", str(folder), "its folder does not exist; expected a folder of .bvh files")
    present = sorted(p.name for p in folder.glob("*.bvh"))
    files = cfg.get("files")
    if files is None:
        if not present:
            raise ConfigError("data.folder", str(folder), "holds no .bvh files; expected at least one")
        return folder, present
    if isinstance(files, str) or not isinstance(files, Sequence) or not files:
        raise ConfigError("data.files", files, "expected a non-empty list of file names, or null for every .bvh")
    for f in files:
        if f not in present:
            raise ConfigError("data.files", f, f"no such .bvh file in {folder}; files there: {_shown(present) or 'none'}")
    if len(set(files)) != len(files):
        raise ConfigError("data.files", list(files), "lists a file twice")
    return folder, [str(f) for f in files]


def check_bvh_files(cfg: Mapping) -> None:
    """Read every BVH file a ``data=bvh`` config names, before anything heavier than the reader
    loads (a single run calls this before Hydra composes, :func:`experiments.validate.check_data_before_run`).

    A missing folder or file raises :class:`ConfigError` naming the key; a file that cannot be
    read (truncated, malformed) raises :class:`~sdtg.motion.BVHError` naming the file and line.
    The parsed files stay cached for the run (:func:`_parsed`).  Takes that only a registered
    data set provides (``data.folder`` null) are left to the run, which may have to fetch them.
    """
    if cfg.get("kind") != "bvh" or cfg.get("folder") is None:
        return
    folder, files = _bvh_files(cfg)
    heldout = cfg.get("heldout_files") or []
    if isinstance(heldout, str) or not isinstance(heldout, Sequence):
        return                                     # load_bvh names the key
    for name in [*files, *(str(f) for f in heldout if (folder / str(f)).is_file())]:
        _parsed(folder / name)


def _given_styles(cfg: Mapping, files: list[str], heldout: Sequence[str] = ()) -> dict | None:
    """Given style values: one per training file; a mapping also gives the held-out files'."""
    styles = cfg.get("styles")
    if styles is None:
        return None
    if isinstance(styles, Mapping):
        unknown = sorted(set(styles) - set(files) - set(heldout))
        if unknown:
            raise ConfigError("data.styles", unknown[0],
                              f"names a file that is not among the data files ({_shown(files)})")
        missing = [f for f in files if f not in styles]
        if missing:
            raise ConfigError("data.styles", dict(styles),
                              f"has no value for {missing[0]}; expected one value per file")
        missing = [f for f in heldout if f not in styles]
        if missing:
            raise ConfigError("data.styles", dict(styles),
                              f"has no value for the held-out file {missing[0]}; with given styles every "
                              "data.heldout_files entry needs one")
        return {f: _number(f"data.styles.{f}", styles[f]) for f in [*files, *heldout]}
    if isinstance(styles, str) or not isinstance(styles, Sequence):
        raise ConfigError("data.styles", styles, "expected null (measure), a list (one value per file) or a mapping")
    if heldout:
        raise ConfigError("data.styles", list(styles), "a list gives the training files' values only; with "
                                                      "data.heldout_files give a mapping {file: value}")
    if len(styles) != len(files):
        raise ConfigError("data.styles", list(styles),
                          f"has {len(styles)} values for {len(files)} files ({_shown(files)}); "
                          "expected one value per file")
    return {f: _number(f"data.styles[{i}]", v) for i, (f, v) in enumerate(zip(files, styles))}


def load_bvh(cfg: Mapping, measure: bool = True) -> Dataset:
    """Training/held-out takes of a ``data=bvh`` config.

    The files are always read (their lengths and measured values decide the selection), so
    ``measure`` is accepted for symmetry with :func:`load_walker` only.
    """
    folder, files = _bvh_files(cfg)
    measure_name = _check_measure("data.style_measure", cfg["style_measure"])
    for key, allowed in (("scale", SCALE_MODES), ("select", SELECT_MODES)):
        if cfg[key] not in allowed:
            raise ConfigError(f"data.{key}", cfg[key], f"allowed: {', '.join(allowed)}")
    pattern = _label_pattern(cfg, files)
    unit = _unit(cfg)
    heldout_names = cfg.get("heldout_files") or []
    if isinstance(heldout_names, str) or not isinstance(heldout_names, Sequence):
        raise ConfigError("data.heldout_files", heldout_names, "expected a list of file names")
    heldout_names = [str(f) for f in heldout_names]
    for f in heldout_names:
        if not (folder / f).is_file():
            raise ConfigError("data.heldout_files", f, f"no such file in {folder}")
        if cfg.get("files") is not None and f in files:
            raise ConfigError("data.heldout_files", f, "is also in data.files; a take either trains or is held out")
    # held-out takes never train: with files null they leave the training candidates
    files = [f for f in files if f not in heldout_names]
    if not files:
        raise ConfigError("data.heldout_files", heldout_names, "leaves no file to train on")
    given = _given_styles(cfg, files, heldout_names)
    min_frames = cfg["min_frames"]

    def take(name: str) -> Take:
        motion, measures = _read_measured(folder / name, unit)
        value = float(measures[measure_name])
        theta = given[name] if given and name in given else value
        return Take(name, motion, np.array([theta]), value, labels[name], path=str((folder / name).resolve()))

    labels = _labels(files + heldout_names, pattern, cfg["label_pattern"])

    pool = [take(f) for f in files]
    explicit = cfg.get("files") is not None
    short = [t for t in pool if t.motion.n_frames < min_frames]
    if short and explicit:
        t = short[0]
        raise ConfigError("data.files", t.name,
                          f"has {t.motion.n_frames} frames, fewer than data.min_frames = {min_frames}")
    pool = [t for t in pool if t.motion.n_frames >= min_frames]

    holdout = cfg.get("holdout")
    heldout = [take(f) for f in heldout_names]
    if holdout is not None:
        labels = sorted({t.label for t in pool if t.label is not None})
        if str(holdout) not in labels:
            raise ConfigError("data.holdout", holdout,
                              f"no take has this style label; labels (from data.label_pattern = {pattern.pattern}): "
                              f"{', '.join(labels) or 'none'}; set data.holdout to one of them, or data.label_pattern")
        heldout = [t for t in pool if t.label == str(holdout)] + heldout
        pool = [t for t in pool if t.label != str(holdout)]

    if cfg.get("heldout_takes") is not None:
        pool, heldout = _one_take_per_style(cfg["heldout_takes"], pool, heldout)
    select = cfg["select"]
    pair, pairs = None, []
    if select == "pair":
        if holdout is not None:
            raise ConfigError("data.holdout", holdout, "select=pair chooses its held-out takes itself (the other "
                                                       "take of each training style, and the other styles); "
                                                       "expected null")
        pool, heldout, pair, pairs = _pair_takes(cfg, pool, heldout, measure_name,
                                                 short_take_names(_folder_names(folder)))
    elif select == "extremes" and len(pool) > 2:
        values = np.array([t.theta[0] for t in pool])
        pool = [pool[int(np.argmin(values))], pool[int(np.argmax(values))]]
    elif select == "farthest":
        anchor = _anchor(cfg.get("anchor"), pool, folder)
        names = [t.name for t in pool]
        a = pool[names.index(anchor)]
        others = [t for t in pool if t is not a]
        if not others:
            raise ConfigError("data.files", files, "select=farthest needs the anchor and at least one other take")
        far = max(others, key=lambda t: abs(t.theta[0] - a.theta[0]))
        pool = [a, far]
    if not pool:
        raise ConfigError("data.files", files, "no training take left after data.min_frames and data.holdout")
    n_take = _n_train_takes(cfg, select, len(pool))

    scale = None
    if given is None and cfg["scale"] == "unit":
        # with data.n_train_takes the scale is that of every candidate, so that a take's theta is
        # the same at every training size (and a single take has a range to sit in)
        values = np.array([t.theta[0] for t in pool])
        lo, hi = float(values.min()), float(values.max())
        if hi - lo < float(cfg["min_style_gap"]):
            raise ConfigError("data.files", _shown([t.name for t in pool], 3),
                              style_gap_message(measure_name, hi - lo, cfg["min_style_gap"]))
        scale = (lo, hi)
        for t in pool + heldout:
            t.theta = (t.theta - lo) / (hi - lo)
    if n_take is not None:
        order = spread_order([t.measured for t in pool], [t.name for t in pool])
        pool = [pool[i] for i in sorted(order[:n_take])]
    _mark_heldout_kinds(pool, heldout)
    registry = str(cfg["dataset"]) if cfg.get("folder") is None and cfg.get("dataset") is not None else None
    return Dataset("bvh", pool, heldout, [measure_name], measure_name, scale=scale,
                   skipped=[t.name for t in short], label=data_label("bvh", cfg.get("dataset"), cfg.get("folder")),
                   pair=pair, pairs=pairs, short_names=short_take_names(_folder_names(folder)), registry=registry)


def _folder_names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.glob("*.bvh"))


def _mark_heldout_kinds(train: list, heldout: list) -> None:
    """Each held-out take's kind: ``within_style`` when a training take has its style label,
    ``other_style`` when none has, None when the take has no label."""
    trained = {t.label for t in train if t.label is not None}
    for t in heldout:
        if t.label is not None:
            t.heldout_kind = "within_style" if t.label in trained else "other_style"


def _count(key: str, value, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ConfigError(key, value, f"expected an integer >= {lo}")
    return int(value)


def _n_train_takes(cfg: Mapping, select: str, n_candidates: int) -> int | None:
    """``data.n_train_takes``: None (every candidate) or K in 1..n_candidates, with ``select=all`` only."""
    k = cfg.get("n_train_takes")
    if k is None:
        return None
    k = _count("data.n_train_takes", k, 1)
    if select != "all":
        raise ConfigError("data.n_train_takes", k, f"takes the first K of the candidates spread over the measured "
                                                   f"range; expected data.select=all (got {select}) or null")
    if k > n_candidates:
        raise ConfigError("data.n_train_takes", k, f"only {n_candidates} candidate takes (of at least "
                                                   f"data.min_frames = {cfg['min_frames']} frames); expected "
                                                   f"1..{n_candidates} or null (all)")
    return k


def candidate_pairs(cfg: Mapping, pool: list, measure: str):
    """The training pairs of ``select=pair`` among ``pool`` (takes of at least ``data.min_frames``).

    A take is a candidate when its style label has at least two takes in ``pool`` (the other
    becomes the within-style held-out take); the pairs are
    :func:`experiments.selection.training_pairs` of the candidates' measured values with
    ``data.min_pair_span``.
    """
    unlabelled = [t.name for t in pool if t.label is None]
    if unlabelled:
        raise ConfigError("data.label_pattern", cfg["label_pattern"],
                          f"gives no style label for {_shown(unlabelled)}; select=pair pairs takes of two "
                          "different styles, so every take needs one")
    span = _number("data.min_pair_span", cfg.get("min_pair_span"))
    if span < 0:
        raise ConfigError("data.min_pair_span", span, f"expected a non-negative span ({measure_unit(measure)})")
    counts: dict = {}
    for t in pool:
        counts[t.label] = counts.get(t.label, 0) + 1
    cands = [t for t in pool if counts[t.label] >= 2]
    return training_pairs([t.name for t in cands], [t.label for t in cands], [t.measured for t in cands], span)


def _pair_takes(cfg: Mapping, pool: list, heldout: list, measure: str, short: dict):
    """``select=pair``: the pair's two takes train; the other takes of their styles are held out
    within style, the takes of every other style (or ``data.other_style_heldout`` of them, spread
    over the measured range) are held out as other styles."""
    pairs = candidate_pairs(cfg, pool, measure)
    unit = measure_unit(measure)
    factor, shown_unit = (100.0, "cm") if unit == "m" else (1.0, unit)     # metres are listed in cm
    if not pairs:
        widest = candidate_pairs({**cfg, "min_pair_span": 0.0}, pool, measure)
        most = f"; the widest span is {widest[0].span:.3g} {unit}" if widest else ""
        raise ConfigError("data.min_pair_span", cfg.get("min_pair_span"),
                          f"no two takes of different styles (each style with a second take for the within-style "
                          f"held-out) differ by this much ({unit}) in measured {measure}{most}")
    index = cfg.get("pair")
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < len(pairs):
        listed = describe_pairs(pairs, short, measure, factor, shown_unit)
        raise ConfigError("data.pair", index,
                          f"expected an index 0..{len(pairs) - 1} of the {len(pairs)} training pairs drawn by measured "
                          f"{measure} with data.min_pair_span = {cfg.get('min_pair_span')} {unit}: {listed}")
    pair = pairs[int(index)]
    by_name = {t.name: t for t in pool}
    train = [by_name[pair.low], by_name[pair.high]]
    within = [t for t in pool if t.label in pair.styles and all(t is not x for x in train)]
    others = [t for t in pool if t.label not in pair.styles]
    k = cfg.get("other_style_heldout")
    if k is not None:
        k = _count("data.other_style_heldout", k, 0)
        order = spread_order([t.measured for t in others], [t.name for t in others])
        others = [others[i] for i in sorted(order[:k])]
    return train, within + others + heldout, pair, pairs


#: ``data.heldout_takes`` rules.
HELDOUT_TAKE_RULES = ("one_per_style",)


def _one_take_per_style(rule, pool: list, heldout: list) -> tuple[list, list]:
    """``data.heldout_takes=one_per_style``: of every style label with two or more candidate takes, the
    take whose name sorts last leaves training and is held out (another take of a style that trains),
    so every style still trains and each held-out take can be placed on the axis."""
    if rule not in HELDOUT_TAKE_RULES:
        raise ConfigError("data.heldout_takes", rule, f"expected null or one of {', '.join(HELDOUT_TAKE_RULES)}")
    by_label: dict = {}
    for t in pool:
        by_label.setdefault(t.label, []).append(t)
    out = [max(takes, key=lambda t: t.name) for takes in by_label.values() if len(takes) >= 2]
    if not out:
        raise ConfigError("data.heldout_takes", rule, "no style label has two candidate takes (labels from "
                                                      "data.label_pattern); expected a folder with several takes per style")
    return [t for t in pool if all(t is not o for o in out)], heldout + sorted(out, key=lambda t: t.name)


def _anchor(anchor, pool: list, folder: Path) -> str:
    """The anchor take of ``select=farthest``: ``data.anchor`` when it is a training candidate;
    null, or a file this folder does not have (the default names a Bandai take), falls back to the
    candidate of lowest style value, with a warning naming the key.  A file of the folder that
    is not a candidate (held out, too short) is an error."""
    import logging

    names = [t.name for t in pool]
    if anchor in names:
        return str(anchor)
    if anchor is not None and (folder / str(anchor)).is_file():
        raise ConfigError("data.anchor", anchor, f"is held out or shorter than data.min_frames; expected one of the "
                                                 f"training candidates for select=farthest ({_shown(names)})")
    if not pool:
        raise ConfigError("data.files", names, "no training take left after data.min_frames and data.holdout")
    lowest = min(pool, key=lambda t: t.theta[0]).name
    if anchor is not None:
        logging.getLogger("experiments.data").warning(
            "data.anchor = %s is not in %s: select=farthest anchors at %s, the take of lowest style value; set "
            "data.anchor to one of %s to choose", anchor, folder, lowest, _shown(names))
    return lowest


def load_dataset(cfg: Mapping, measure: bool = True) -> Dataset:
    """The :class:`Dataset` of a resolved ``data`` config (a plain dict or DictConfig)."""
    kind = cfg.get("kind")
    if kind == "walker":
        return load_walker(cfg, measure=measure)
    if kind == "bvh":
        from experiments.style_dimensions import with_style_dimensions

        return with_style_dimensions(cfg, lambda c: load_bvh(c, measure=measure))
    raise ConfigError("data.kind", kind, f"allowed: {', '.join(DATA_KINDS)}")
