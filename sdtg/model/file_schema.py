"""The json half of a model file: read within bounds, every field checked, the npz predicted from it.

A model's json says what its npz must hold: the shapes (N, M, D, P) fix every array's shape
but the junction trees' (whose clique and separator counts are bounded by D), and ``arrays``
names every member.  So the json is checked completely -- types, hard bounds, agreement of
its fields with each other -- before a byte of the npz is read, and :func:`predicted_members`
turns it into the list of members and shapes the npz reader holds the archive to.

Hard bounds (:data:`MAX_JSON_BYTES`, :data:`MAX_JSON_CONTAINERS`, :data:`MAX_STATES`, ...) are
far above any model this project fits and keep what a crafted json can make the loader
allocate small: a json is at most a few MB of text and a few MB of parsed objects.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

FORMAT_TAG = "sdtg.StyleHMM"
#: 2: the json carries ``sha256`` over its own canonical content (version 1 had only the
#: npz digest and is refused: its json could have been edited undetectably).
FORMAT_VERSION = 2

#: Largest json accepted (a fit of 64 states x 8 components with 5000 iterations of history
#: is under 1 MB).
MAX_JSON_BYTES = 4 * 2 ** 20
#: Most lists + objects a json may hold (a history record, a vertex group, the array list:
#: tens of thousands at most); bounds the memory of parsing before any field is read.
MAX_JSON_CONTAINERS = 100_000
MAX_STATES = 1024
MAX_MIX = 256
MAX_COMPONENTS = 4096
MAX_FEATURES = 10_000
MAX_STYLE = 64
MAX_NAME_LENGTH = 64

TOP_LEVEL_KEYS = {"format", "format_version", "sdtg_version", "hyperparameters", "groups", "shapes",
                  "covariance_structures", "fitted", "history", "arrays", "npz_sha256", "sha256"}
REQUIRED_KEYS = ("hyperparameters", "shapes", "arrays", "npz_sha256", "sha256", "covariance_structures")
SHAPE_KEYS = ("n_states", "n_mix", "n_features", "n_style")
#: json type of each saved hyper-parameter ("number?" admits None: a non-finite value saved as null).
HYPERPARAMETER_TYPES = {"n_states": "int", "n_mix": "int", "structure": "str", "n_iter": "int",
                        "tol": "number?", "init": "str", "structure_options": "options",
                        "ridge": "number", "monotone_tolerance": "number", "verbose": "bool",
                        "covariance_tying": "str", "random_state": "seed", "params": "str",
                        "init_params": "str"}
OPTIONAL_HYPERPARAMETERS = ("params", "init_params")
FITTED_COUNTS = ("n_iter", "ridge_uses", "n_empty_reseeds", "floor_uses", "covariance_keeps",
                 "learner_fits")
FITTED_STYLE_RANGES = ("style_scale", "style_min", "style_max")
HISTORY_COUNTS = ("iter", "ridge_uses", "empty_reseeds", "covariance_keeps", "floor_uses")
HISTORY_NUMBERS = ("log_likelihood", "seconds", "delta", "log_prior")
#: Members of one component's covariance (``cov_<j>_<m>__<key>``); ``basis`` only in a subspace.
COVARIANCE_KEYS = ("dim", "clique_sizes", "clique_index", "clique_values", "sep_sizes", "sep_index",
                   "sep_values", "max_condition", "precision", "logdet")
PCA_LEARNER_KEYS = ("center", "basis", "explained_variance", "n_components")
#: Of a PCA learner's state, only with ``standardize`` (the features' scale).
PCA_LEARNER_OPTIONAL_KEYS = ("scale",)
_HEX64 = re.compile(r"[0-9a-f]{64}")


class ModelFileError(ValueError):
    """A model file that is malformed, inconsistent or edited after it was saved.

    Attributes
    ----------
    path : pathlib.Path
        The file at fault (the npz or the json).
    field : str
        The json entry or npz array at fault (e.g. ``"shapes.n_states"``, ``"means"``,
        ``"cov_0_1__precision"``); ``""`` when the whole file is (unreadable, wrong digest).
    """

    def __init__(self, path, field, problem):
        self.path, self.field = Path(path), str(field)
        if self.field and self.field not in problem:
            problem = f"{self.field}: {problem}"
        super().__init__(f"{path}: {problem}")


def shown(value, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters (a crafted value can be megabytes long)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


def is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def meta_digest(meta: dict) -> str:
    """SHA-256 of the json's canonical content without its own ``sha256`` entry.

    The content includes ``npz_sha256``, so this digest covers both files.  Canonical:
    sorted keys, no whitespace -- a json re-indented by hand still verifies, an edited
    value does not.
    """
    body = {k: v for k, v in meta.items() if k != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _refuse_constant(name):
    raise ValueError(f"the literal {name} (save_model writes no NaN or infinity)")


def read_bounded(path: Path, max_bytes: int, limit_name: str, what: str) -> bytes:
    """The file's bytes, refused before reading when larger than ``max_bytes`` (the message names
    ``limit_name``; ``what`` is its subject, e.g. "a model description is"), and refused if the
    file changed size while being read."""
    size = path.stat().st_size
    if size > max_bytes:
        raise ModelFileError(path, "", f"is {size} bytes; {what} at most {max_bytes} bytes ({limit_name})")
    with open(path, "rb") as f:
        # (read(n) allocates n bytes up front: ask for what stat reported, plus one to see growth)
        raw = f.read(size + 1)
    if len(raw) != size:
        raise ModelFileError(path, "", f"changed size while being read ({size} bytes by stat, {len(raw)} read)")
    return raw


def read_meta(json_path: Path) -> dict:
    """The parsed json, refused before parsing when larger or more deeply built than a model's."""
    raw = read_bounded(json_path, MAX_JSON_BYTES, "MAX_JSON_BYTES", "a model description is")
    containers = raw.count(b"[") + raw.count(b"{")
    if containers > MAX_JSON_CONTAINERS:
        raise ModelFileError(json_path, "", f"has {containers} '[' or '{{' characters; a model "
                             f"description has at most {MAX_JSON_CONTAINERS} lists and objects")
    try:
        meta = json.loads(raw.decode("utf-8"), parse_constant=_refuse_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise ModelFileError(json_path, "", f"not a valid JSON model description ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_TAG:
        tag = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise ModelFileError(json_path, "format", f"not an sdtg StyleHMM file (format tag {shown(tag)}, "
                             f"expected {FORMAT_TAG!r})")
    version = meta.get("format_version")
    if not is_int(version) or version > FORMAT_VERSION:
        raise ModelFileError(json_path, "format_version", f"format_version {shown(version)} is not "
                             f"supported (this sdtg reads versions <= {FORMAT_VERSION})")
    if version < 2:
        raise ModelFileError(json_path, "format_version", f"format_version {version} has no checksum "
                             f"of the json itself, so edits to it cannot be detected; load it with "
                             f"the sdtg that wrote it and save it again")
    for key in REQUIRED_KEYS:
        if key not in meta:
            raise ModelFileError(json_path, key, f"missing entry {key!r}")
    unknown = sorted(set(meta) - TOP_LEVEL_KEYS)
    if unknown:
        raise ModelFileError(json_path, unknown[0], f"entry {unknown[0]!r} is not part of format "
                             f"version {FORMAT_VERSION}; expected only {sorted(TOP_LEVEL_KEYS)}")
    return meta


@dataclass
class ModelDescription:
    """What a checked json says the model is and its npz holds."""

    N: int
    M: int
    D: int
    P: int
    hyperparameters: dict       # constructor arguments (tol None restored as -inf)
    groups: list | None         # vertex groups, lists of int
    structures: list            # N lists of M structure names
    fitted: dict
    history: list
    arrays: list                # member names, as listed
    npz_sha256: str


def _fail(json_path, key, found, expected):
    raise ModelFileError(json_path, key, f"expected {expected}; found {shown(found)}")


def _count(json_path, key, value, low, high):
    if not is_int(value) or not low <= value <= high:
        _fail(json_path, key, value, f"an integer in [{low}, {high}]")
    return value


def describe(meta: dict, json_path: Path) -> ModelDescription:
    """Every field of ``meta`` checked (type, bounds, agreement with the others).

    Raises
    ------
    ModelFileError
        Naming the json, the key, what was found and what was expected.
    """
    shapes = meta["shapes"]
    if not isinstance(shapes, dict) or set(shapes) != set(SHAPE_KEYS):
        _fail(json_path, "shapes", shapes, f"an object with exactly {list(SHAPE_KEYS)}")
    N = _count(json_path, "shapes.n_states", shapes["n_states"], 1, MAX_STATES)
    M = _count(json_path, "shapes.n_mix", shapes["n_mix"], 1, MAX_MIX)
    D = _count(json_path, "shapes.n_features", shapes["n_features"], 1, MAX_FEATURES)
    P = _count(json_path, "shapes.n_style", shapes["n_style"], 0, MAX_STYLE)
    if N * M > MAX_COMPONENTS:
        _fail(json_path, "shapes", shapes, f"at most {MAX_COMPONENTS} components n_states * n_mix")
    hyper = _hyperparameters(meta["hyperparameters"], json_path, N, M)
    structures = meta["covariance_structures"]
    if not (isinstance(structures, list) and len(structures) == N
            and all(isinstance(r, list) and len(r) == M for r in structures)):
        raise ModelFileError(json_path, "covariance_structures", f"expected {N} lists of {M} "
                             f"structure names; found {shown(structures)}")
    for j, row in enumerate(structures):
        for m, name in enumerate(row):
            if not isinstance(name, str) or not 0 < len(name) <= MAX_NAME_LENGTH:
                _fail(json_path, f"covariance_structures[{j}][{m}]", name,
                      f"a structure name (a string of 1 to {MAX_NAME_LENGTH} characters)")
    arrays = meta["arrays"]
    if not isinstance(arrays, list) or not all(isinstance(a, str) for a in arrays) \
            or len(set(arrays)) != len(arrays):
        _fail(json_path, "arrays", arrays, "a list of distinct array names")
    for key in ("npz_sha256", "sha256"):
        if not isinstance(meta[key], str) or not _HEX64.fullmatch(meta[key]):
            _fail(json_path, key, meta[key], "a SHA-256 digest (64 lowercase hex digits)")
    version = meta.get("sdtg_version", "")
    if not isinstance(version, str) or len(version) > MAX_NAME_LENGTH:
        _fail(json_path, "sdtg_version", version, f"a version string of at most {MAX_NAME_LENGTH} characters")
    return ModelDescription(N, M, D, P, hyper, _groups(meta.get("groups"), json_path, D), structures,
                            _fitted(meta.get("fitted", {}), json_path, P),
                            _history(meta.get("history", []), json_path), arrays, meta["npz_sha256"])


def _hyperparameters(hyper, json_path, N, M) -> dict:
    if not isinstance(hyper, dict):
        _fail(json_path, "hyperparameters", hyper, "an object of constructor arguments")
    missing = sorted(set(HYPERPARAMETER_TYPES) - set(OPTIONAL_HYPERPARAMETERS) - set(hyper))
    unknown = sorted(set(hyper) - set(HYPERPARAMETER_TYPES))
    if missing or unknown:
        raise ModelFileError(json_path, "hyperparameters", f"expected the keys "
                             f"{sorted(HYPERPARAMETER_TYPES)}; missing {missing}, unknown {shown(unknown)}")
    out = {}
    for key, value in hyper.items():
        kind, name = HYPERPARAMETER_TYPES[key], f"hyperparameters.{key}"
        ok = {"int": is_int(value), "str": isinstance(value, str) and len(value) <= MAX_NAME_LENGTH,
              "bool": isinstance(value, bool), "number": is_number(value),
              "number?": value is None or is_number(value),
              "seed": value is None or (is_int(value) and value >= 0),
              "options": value is None or (isinstance(value, dict) and all(
                  isinstance(k, str) and (is_number(v) or isinstance(v, bool)) for k, v in value.items()))}[kind]
        if not ok:
            expected = {"int": "an integer", "str": f"a string of at most {MAX_NAME_LENGTH} characters",
                        "bool": "true or false", "number": "a number", "number?": "a number or null",
                        "seed": "an integer >= 0 or null",
                        "options": "null or an object of numbers and booleans"}[kind]
            _fail(json_path, name, value, expected)
        out[key] = value
    for key, value in (("n_states", N), ("n_mix", M)):
        if hyper[key] != value:
            raise ModelFileError(json_path, f"hyperparameters.{key}",
                                 f"hyperparameters.{key} = {shown(hyper[key])} disagrees with "
                                 f"shapes.{key} = {value} (and the arrays)")
    if out["tol"] is None:
        out["tol"] = -math.inf   # the one non-finite tol a model accepts, saved as null
    return out


def _groups(groups, json_path, D):
    if groups is None:
        return None
    if not isinstance(groups, list) or not all(isinstance(g, list) and g and all(is_int(v) for v in g)
                                               for g in groups):
        _fail(json_path, "groups", groups, "null or a list of non-empty lists of integers")
    flat = sorted(v for g in groups for v in g)
    if flat != list(range(D)):
        _fail(json_path, "groups", groups, f"vertex groups that partition the {D} feature "
              f"dimensions exactly once")
    return groups


def _fitted(fitted, json_path, P) -> dict:
    allowed = set(FITTED_COUNTS) | set(FITTED_STYLE_RANGES) | {"converged"}
    if not isinstance(fitted, dict):
        _fail(json_path, "fitted", fitted, "an object of fit counters and style ranges")
    unknown = sorted(set(fitted) - allowed)
    if unknown:
        _fail(json_path, f"fitted.{unknown[0]}", fitted[unknown[0]], f"no such entry (known: "
              f"{sorted(allowed)})")
    if not isinstance(fitted.get("converged", False), bool):
        _fail(json_path, "fitted.converged", fitted["converged"], "true or false")
    for key in FITTED_COUNTS:
        value = fitted.get(key, 0)
        if not is_int(value) or value < 0:
            _fail(json_path, f"fitted.{key}", value, "an integer >= 0")
    for key in FITTED_STYLE_RANGES:
        value = fitted.get(key)
        if value is not None and not (isinstance(value, list) and len(value) == P
                                      and all(is_number(v) and math.isfinite(v) for v in value)):
            _fail(json_path, f"fitted.{key}", value, f"null or a list of {P} finite numbers (one per "
                  f"style dimension)")
    return fitted


def _history(history, json_path) -> list:
    if not isinstance(history, list):
        _fail(json_path, "history", history, "a list of per-iteration records")
    known = set(HISTORY_COUNTS) | set(HISTORY_NUMBERS)
    for i, rec in enumerate(history):
        if not isinstance(rec, dict):
            _fail(json_path, f"history[{i}]", rec, "an object (one EM iteration's record)")
        for key, value in rec.items():
            if key not in known:
                _fail(json_path, f"history[{i}].{key}", value, f"no such entry (known: {sorted(known)})")
            if key in HISTORY_COUNTS and not (is_int(value) and value >= 0):
                _fail(json_path, f"history[{i}].{key}", value, "an integer >= 0")
            if key in HISTORY_NUMBERS and not (value is None or is_number(value)):
                _fail(json_path, f"history[{i}].{key}", value, "a number or null")
    return history


def predicted_members(desc: ModelDescription, json_path: Path) -> None:
    """Check that ``arrays`` lists exactly the members the shapes and structures call for.

    Every component has the :data:`COVARIANCE_KEYS` members, plus ``basis`` when it lives in a
    subspace (PCA); a PCA learner's state is all of :data:`PCA_LEARNER_KEYS` or none.
    """
    listed = set(desc.arrays)
    required = {"startprob", "transmat", "weights", "means"}
    optional = set()
    for j in range(desc.N):
        for m in range(desc.M):
            required |= {f"cov_{j}_{m}__{k}" for k in COVARIANCE_KEYS}
            optional.add(f"cov_{j}_{m}__basis")
    learner = {f"learner__{k}" for k in PCA_LEARNER_KEYS}
    if desc.hyperparameters["structure"] == "pca" and listed & learner:
        required |= learner
        optional |= {f"learner__{k}" for k in PCA_LEARNER_OPTIONAL_KEYS}
    missing = sorted(required - listed)
    if missing:
        raise ModelFileError(json_path, "arrays", f"the shapes {desc.N} states x {desc.M} components "
                             f"need arrays that are not listed: {missing[:5]}"
                             + (f" and {len(missing) - 5} more" if len(missing) > 5 else ""))
    extra = sorted(listed - required - optional)
    if extra:
        raise ModelFileError(json_path, "arrays", f"lists array {shown(extra[0])}, which a "
                             f"{desc.hyperparameters['structure']!r} model of {desc.N} states x "
                             f"{desc.M} components does not have"
                             + (f" (and {len(extra) - 1} more)" if len(extra) > 1 else ""))


__all__ = ["FORMAT_TAG", "FORMAT_VERSION", "ModelFileError", "ModelDescription", "read_meta",
           "describe", "predicted_members", "meta_digest"]
