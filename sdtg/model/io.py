"""Saving and loading a StyleHMM as npz (arrays) + json (metadata), never pickle.

``save_model(model, "dir/walk")`` writes ``dir/walk.npz`` and ``dir/walk.json``.  The json
holds a format tag, the sdtg version, hyper-parameters, structure name and options, shapes,
the fit history and counters, the list of array names, the SHA-256 of the npz, and a SHA-256
of the json's own canonical content (which includes the npz digest, so it covers both
files).  Each component's precision and log-determinant are stored as well and restored
verbatim: a loaded model scores *identically* (bit for bit) to the saved one.

A model file cannot lie.  Loading checks, in this order, and raises
:class:`ModelFileError` (a ``ValueError``) naming the file and the field:

1. the npz's SHA-256 (a truncated, corrupted or swapped npz), then that it parses;
2. the contents, whatever the digests say (a file can be written by hand with matching
   digests): array shapes agree with the json's ``shapes`` and ``hyperparameters``;
   ``startprob``, every ``transmat`` row and every ``weights`` row are finite,
   non-negative and sum to 1; ``means`` are finite; every clique/separator covariance is
   finite, symmetric and positive definite; every stored precision is finite, symmetric,
   positive definite and equals (to round-off) the inverse rebuilt from the blocks, and
   its stored log-determinant likewise;
3. the json's own SHA-256 (any other edit of the json, e.g. the fit counters).
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np

import sdtg
from sdtg.exceptions import SingularCovarianceError
from sdtg.structure import STRUCTURES, StructuredGaussian, make_covariance

FORMAT_TAG = "sdtg.StyleHMM"
#: 2: the json carries ``sha256`` over its own canonical content (version 1 had only the
#: npz digest and is refused: its json could have been edited undetectably).
FORMAT_VERSION = 2

#: Probabilities must sum to 1 within this (absolute) tolerance.
PROBABILITY_TOLERANCE = 1e-8
#: A stored precision / log-determinant must match the one rebuilt from its blocks to this
#: relative tolerance (round-off of the inversion; a tampered array is off by O(1)).
REBUILD_TOLERANCE = 1e-6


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

_SAVED_HYPERPARAMETERS = ("n_states", "n_mix", "structure", "n_iter", "tol", "init",
                          "structure_options", "ridge", "monotone_tolerance", "verbose", "covariance_tying")


def model_paths(path) -> tuple[Path, Path]:
    """(npz, json) paths for ``path`` given with or without a ``.npz``/``.json`` suffix."""
    p = Path(path)
    if p.suffix in (".npz", ".json"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".npz"), p.with_name(p.name + ".json")


def _jsonable(x):
    """Plain-JSON version of ``x``: numpy scalars/arrays to Python, NaN/inf to None."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    return x


def _meta_digest(meta: dict) -> str:
    """SHA-256 of the json's canonical content without its own ``sha256`` entry.

    The content includes ``npz_sha256``, so this digest covers both files.  Canonical:
    sorted keys, no whitespace -- a json re-indented by hand still verifies, an edited
    value does not.
    """
    body = {k: v for k, v in meta.items() if k != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def save_model(model, path):
    """Write ``model`` (a fitted StyleHMM) to ``<path>.npz`` + ``<path>.json``.

    Returns
    -------
    (npz_path, json_path) : tuple of Path
    """
    model._check_fitted()
    npz_path, json_path = model_paths(path)
    N, M = model.weights_.shape
    arrays = {"startprob": model.startprob_, "transmat": model.transmat_,
              "weights": model.weights_, "means": model.means_}
    structures = []
    for j in range(N):
        row = []
        for m in range(M):
            g = model.covariances_[j][m]
            row.append(g.structure)
            for key, value in g.to_arrays().items():
                arrays[f"cov_{j}_{m}__{key}"] = np.asarray(value)
            arrays[f"cov_{j}_{m}__precision"] = g.precision_
            arrays[f"cov_{j}_{m}__logdet"] = np.array(g.logdet_)
        structures.append(row)
    learner = getattr(model, "learner_", None)
    if learner is not None and hasattr(learner, "state_arrays"):
        for key, value in learner.state_arrays().items():
            arrays[f"learner__{key}"] = np.asarray(value)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    payload = buf.getvalue()

    hyper = {k: getattr(model, k) for k in _SAVED_HYPERPARAMETERS}
    rs = model.random_state
    hyper["random_state"] = int(rs) if isinstance(rs, (int, np.integer)) else None
    meta = {
        "format": FORMAT_TAG, "format_version": FORMAT_VERSION, "sdtg_version": sdtg.__version__,
        "hyperparameters": hyper,
        "groups": None if model.groups is None else [np.asarray(g).tolist() for g in model.groups],
        "shapes": {"n_states": N, "n_mix": M, "n_features": model.n_features_in_,
                   "n_style": model.n_style_},
        "covariance_structures": structures,
        "fitted": {"converged": model.converged_, "n_iter": model.n_iter_,
                   "ridge_uses": model.ridge_uses_, "n_empty_reseeds": model.n_empty_reseeds_,
                   "floor_uses": model.floor_uses_,
                   "covariance_keeps": getattr(model, "n_covariance_keeps_", 0),
                   "learner_fits": getattr(getattr(model, "learner_", None), "n_fits_", 0),
                   "style_scale": getattr(model, "_style_scale", None),
                   "style_min": getattr(model, "style_min_", None),
                   "style_max": getattr(model, "style_max_", None)},
        "history": model.history_,
        "arrays": sorted(arrays),
        "npz_sha256": hashlib.sha256(payload).hexdigest(),
    }
    meta = _jsonable(meta)
    meta["sha256"] = _meta_digest(meta)
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    npz_path.write_bytes(payload)
    json_path.write_text(json.dumps(meta, indent=1, allow_nan=False))
    return npz_path, json_path


def _read_meta(json_path: Path) -> dict:
    try:
        meta = json.loads(json_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ModelFileError(json_path, "",
                             f"not a valid JSON model description ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_TAG:
        tag = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise ModelFileError(json_path, "format", f"not an sdtg StyleHMM file (format tag {tag!r}, "
                             f"expected {FORMAT_TAG!r})")
    version = meta.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise ModelFileError(json_path, "format_version", f"format_version {version!r} is not "
                             f"supported (this sdtg reads versions <= {FORMAT_VERSION})")
    if version < 2:
        raise ModelFileError(json_path, "format_version", f"format_version {version} has no checksum "
                             f"of the json itself, so edits to it cannot be detected; load it with "
                             f"the sdtg that wrote it and save it again")
    for key in ("hyperparameters", "shapes", "arrays", "npz_sha256", "sha256", "covariance_structures"):
        if key not in meta:
            raise ModelFileError(json_path, key, f"missing entry {key!r}")
    return meta


def _read_arrays(npz_path: Path, meta: dict, json_path: Path) -> dict:
    payload = npz_path.read_bytes()
    digest = hashlib.sha256(payload).hexdigest()
    if digest != meta["npz_sha256"]:
        raise ModelFileError(npz_path, "",
                             f"contents do not match {json_path.name} (SHA-256 {digest[:12]}... "
                             f"!= recorded npz_sha256 {str(meta['npz_sha256'])[:12]}...): the file "
                             f"is corrupted, truncated or from another save")
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as e:
        raise ModelFileError(npz_path, "",
                             f"cannot be read as a numpy npz archive ({e})") from None
    missing = sorted(set(meta["arrays"]) - set(arrays))
    if missing:
        raise ModelFileError(npz_path, missing[0], f"missing arrays {missing[:5]}")
    return arrays


def _check_probabilities(p: np.ndarray, name: str, npz_path: Path) -> None:
    """Finite, non-negative, and (along the last axis) summing to 1."""
    if not np.isfinite(p).all():
        raise ModelFileError(npz_path, name, f"array {name!r} contains NaN or inf")
    if (p < 0).any():
        idx = tuple(int(i) for i in np.argwhere(p < 0)[0])
        raise ModelFileError(npz_path, name, f"array {name!r} has a negative probability "
                             f"{p[idx]:.6g} at {idx}")
    sums = p.sum(axis=-1)
    off = np.abs(sums - 1.0) > PROBABILITY_TOLERANCE
    if off.any():
        row = tuple(int(i) for i in np.argwhere(np.atleast_1d(off))[0]) if p.ndim > 1 else ()
        where = f"row {row[0] if len(row) == 1 else row} " if row else ""
        raise ModelFileError(npz_path, name, f"array {name!r} {where}sums to "
                             f"{float(np.atleast_1d(sums)[np.atleast_1d(off)][0]):.12g}, expected 1")


def _check_symmetric_pd(A: np.ndarray, field: str, what: str, npz_path: Path) -> None:
    """Finite, symmetric (to round-off) and positive definite (a Cholesky factor exists)."""
    if not np.isfinite(A).all():
        raise ModelFileError(npz_path, field, f"{what} contains NaN or inf")
    scale = float(np.abs(A).max()) if A.size else 0.0
    if not np.allclose(A, A.T, rtol=0.0, atol=1e-10 * max(scale, np.finfo(float).tiny)):
        raise ModelFileError(npz_path, field, f"{what} is not symmetric")
    try:
        np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        wmin = float(np.linalg.eigvalsh(0.5 * (A + A.T))[0])
        raise ModelFileError(npz_path, field, f"{what} is not positive definite (smallest "
                             f"eigenvalue {wmin:.6g})") from None


def _rebuild_covariance(structure: str, part: dict, prefix: str, D: int, where: str,
                        npz_path: Path) -> StructuredGaussian:
    """One component's StructuredGaussian from its arrays, every part validated."""
    for key in ("clique_values", "sep_values"):
        if key in part and not np.isfinite(part[key]).all():
            raise ModelFileError(npz_path, prefix + key, f"{where}: array {prefix + key!r} contains "
                                 f"NaN or inf")
    try:
        g = StructuredGaussian.from_arrays(structure, part)
    except SingularCovarianceError as e:
        raise ModelFileError(npz_path, prefix + "clique_values",
                             f"{where}: a covariance block is not positive definite ({e})") from None
    except (KeyError, IndexError, ValueError, TypeError) as e:
        raise ModelFileError(npz_path, prefix + "*", f"{where}: covariance cannot be rebuilt "
                             f"({type(e).__name__}: {e})") from None
    if g.dim != D or part["precision"].shape != (D, D):
        raise ModelFileError(npz_path, prefix + "precision", f"{where}: covariance has dimension "
                             f"{g.dim} (precision {part['precision'].shape}), expected {D}")
    for kind, blocks, covs in (("clique", g.cliques, g.clique_covs),
                               ("separator", g.separators, g.separator_covs)):
        for i, c in enumerate(covs):
            scale = float(np.abs(c).max())
            if not np.allclose(c, c.T, rtol=0.0, atol=1e-10 * max(scale, np.finfo(float).tiny)):
                key = prefix + ("clique_values" if kind == "clique" else "sep_values")
                raise ModelFileError(npz_path, key, f"{where}: {kind} {i} covariance is not symmetric")
    if g.basis is not None and not np.allclose(g.basis.T @ g.basis, np.eye(D), atol=1e-8):
        raise ModelFileError(npz_path, prefix + "basis", f"{where}: basis is not orthonormal")
    K = np.asarray(part["precision"], dtype=float)
    _check_symmetric_pd(K, prefix + "precision", f"{where}: precision", npz_path)
    scale = float(np.abs(g.precision_).max())
    if not np.allclose(K, g.precision_, rtol=0.0, atol=REBUILD_TOLERANCE * scale):
        raise ModelFileError(npz_path, prefix + "precision", f"{where}: stored precision differs from "
                             f"the inverse of its covariance blocks (max |difference| "
                             f"{float(np.abs(K - g.precision_).max()):.6g})")
    logdet = np.asarray(part["logdet"], dtype=float)
    if logdet.shape != () or not np.isfinite(logdet) or \
            abs(float(logdet) - g.logdet_) > REBUILD_TOLERANCE * (1.0 + abs(g.logdet_)):
        raise ModelFileError(npz_path, prefix + "logdet", f"{where}: stored log-determinant "
                             f"{logdet!r} differs from that of its covariance blocks ({g.logdet_:.12g})")
    # Restore the stored inverse verbatim so scores are bit-identical after loading.
    g.precision_ = K.copy()
    g.logdet_ = float(logdet)
    return g


def _count(fitted: dict, key: str, json_path: Path) -> int:
    value = fitted.get(key, 0)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ModelFileError(json_path, f"fitted.{key}", f"must be an int >= 0; got {value!r}")
    return value


def load_model(path, cls):
    """Read a StyleHMM written by :func:`save_model`, validating everything it reads.

    Parameters
    ----------
    path : str or Path
        ``<path>.npz`` and ``<path>.json`` (either suffix may be given).
    cls : type
        The model class to build (:class:`sdtg.model.StyleHMM` or a subclass); this module
        does not import it, so that ``sdtg.model.hmm`` can import this one.

    Raises
    ------
    FileNotFoundError
        If the npz or json file does not exist.
    ModelFileError
        (a ``ValueError``) naming the file and the field, if it is not a StyleHMM file, is
        corrupted, truncated or edited, or its contents are inconsistent (see the module
        docstring for the checks).
    """
    npz_path, json_path = model_paths(path)
    for p in (json_path, npz_path):
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such model file")
    meta = _read_meta(json_path)
    arrays = _read_arrays(npz_path, meta, json_path)
    shapes = meta["shapes"]
    try:
        N, M, D, P = (int(shapes[k]) for k in ("n_states", "n_mix", "n_features", "n_style"))
    except (KeyError, TypeError, ValueError) as e:
        raise ModelFileError(json_path, "shapes", f"bad 'shapes' entry {shapes!r} ({e})") from None
    if min(N, M, D) < 1 or P < 0:
        raise ModelFileError(json_path, "shapes", f"shapes {shapes!r} must be >= 1 (n_style >= 0)")
    hyper = dict(meta["hyperparameters"])
    for key, value in (("n_states", N), ("n_mix", M)):
        if hyper.get(key) != value:
            raise ModelFileError(json_path, f"hyperparameters.{key}",
                                 f"hyperparameters.{key} = {hyper.get(key)!r} disagrees with "
                                 f"shapes.{key} = {value} (and the arrays)")
    expected = {"startprob": (N,), "transmat": (N, N), "weights": (N, M), "means": (N, M, D, P + 1)}
    for key, shape in expected.items():
        if key not in arrays or arrays[key].shape != shape:
            got = arrays[key].shape if key in arrays else "absent"
            raise ModelFileError(npz_path, key, f"array {key!r} has shape {got}, expected {shape} "
                                 f"from {json_path.name} shapes {shapes}")
        if arrays[key].dtype.kind != "f":
            raise ModelFileError(npz_path, key, f"array {key!r} has dtype {arrays[key].dtype}, "
                                 f"expected float")
    for key in ("startprob", "transmat", "weights"):
        _check_probabilities(arrays[key], key, npz_path)
    if not np.isfinite(arrays["means"]).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arrays["means"]))[0])
        raise ModelFileError(npz_path, "means", f"array 'means' contains NaN or inf (first at {idx})")
    if hyper.get("structure") not in STRUCTURES:
        raise ModelFileError(json_path, "hyperparameters.structure",
                             f"unknown structure {hyper.get('structure')!r}")
    structures = meta["covariance_structures"]
    if not (isinstance(structures, list) and len(structures) == N
            and all(isinstance(r, list) and len(r) == M for r in structures)):
        raise ModelFileError(json_path, "covariance_structures", f"expected {N} lists of {M} "
                             f"structure names")
    groups = meta.get("groups")
    try:
        model = cls(groups=None if groups is None else [np.asarray(g, dtype=int) for g in groups],
                    **hyper)
    except TypeError as e:
        raise ModelFileError(json_path, "hyperparameters",
                             f"hyper-parameters not accepted by {cls.__name__} ({e})") from None
    covs = []
    for j in range(N):
        row = []
        for m in range(M):
            prefix = f"cov_{j}_{m}__"
            part = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
            row.append(_rebuild_covariance(structures[j][m], part, prefix, D,
                                           f"covariance of state {j}, component {m}", npz_path))
        covs.append(row)
    fitted = meta.get("fitted", {})
    if not isinstance(fitted, dict):
        raise ModelFileError(json_path, "fitted", f"expected an object; got {type(fitted).__name__}")
    counts = {key: _count(fitted, key, json_path)
              for key in ("n_iter", "ridge_uses", "n_empty_reseeds", "floor_uses", "covariance_keeps",
                          "learner_fits")}
    learner_state = {k[len("learner__"):]: v for k, v in arrays.items() if k.startswith("learner__")}
    try:
        learner = make_covariance(hyper["structure"], groups=model.groups,
                                  **(hyper.get("structure_options") or {}))
        if learner_state:
            learner.load_state_arrays(learner_state)
    except (TypeError, ValueError) as e:
        raise ModelFileError(json_path, "hyperparameters.structure_options",
                             f"structure {hyper['structure']!r} with options "
                             f"{hyper.get('structure_options')!r} cannot be rebuilt ({e})") from None
    # Last: every other edit of the json (counters, history, options) shows here.
    digest = _meta_digest(meta)
    if digest != meta["sha256"]:
        raise ModelFileError(json_path, "sha256", f"contents were changed after saving (SHA-256 "
                             f"{digest[:12]}... != recorded {str(meta['sha256'])[:12]}...)")

    model.startprob_, model.transmat_ = arrays["startprob"], arrays["transmat"]
    model.weights_, model.means_, model.covariances_ = arrays["weights"], arrays["means"], covs
    model.n_features_in_, model.n_style_ = D, P
    model.converged_ = bool(fitted.get("converged", False))
    model.n_iter_ = counts["n_iter"]
    model.ridge_uses_ = counts["ridge_uses"]
    model.n_empty_reseeds_ = counts["n_empty_reseeds"]
    model.floor_uses_ = counts["floor_uses"]
    model.n_covariance_keeps_ = counts["covariance_keeps"]
    if fitted.get("style_scale") is not None:
        model._style_scale = np.asarray(fitted["style_scale"], dtype=float)
    for key in ("style_min", "style_max"):
        if fitted.get(key) is not None:
            setattr(model, key + "_", np.asarray(fitted[key], dtype=float))
    model.history_ = [{k: (np.nan if v is None else v) for k, v in rec.items()}
                      for rec in meta.get("history", [])]
    model.failure_ = None
    # The learner's counters continue where the fit left them.
    learner.restore_counts(model.floor_uses_, counts["learner_fits"])
    model.learner_ = learner
    return model
