"""Saving and loading a StyleHMM as npz (arrays) + json (metadata), never pickle.

``save_model(model, "dir/walk")`` writes ``dir/walk.npz`` and ``dir/walk.json``.  The json
holds a format tag, the sdtg version, hyper-parameters, structure name and options, shapes,
the fit history and counters, the list of array names, and the SHA-256 of the npz, so a
truncated, corrupted or mismatched npz is detected before it is parsed.  Each component's
precision and log-determinant are stored as well and restored verbatim: a loaded model
scores *identically* (bit for bit) to the saved one.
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
from sdtg.structure import STRUCTURES, StructuredGaussian, make_covariance

FORMAT_TAG = "sdtg.StyleHMM"
FORMAT_VERSION = 1

_SAVED_HYPERPARAMETERS = ("n_states", "n_mix", "structure", "n_iter", "tol", "init",
                          "structure_options", "ridge", "monotone_tolerance", "verbose")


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
                   "style_scale": getattr(model, "_style_scale", None),
                   "style_min": getattr(model, "style_min_", None),
                   "style_max": getattr(model, "style_max_", None)},
        "history": model.history_,
        "arrays": sorted(arrays),
        "npz_sha256": hashlib.sha256(payload).hexdigest(),
    }
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    npz_path.write_bytes(payload)
    json_path.write_text(json.dumps(_jsonable(meta), indent=1, allow_nan=False))
    return npz_path, json_path


def _read_meta(json_path: Path) -> dict:
    try:
        meta = json.loads(json_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{json_path}: not a valid JSON model description ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_TAG:
        tag = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise ValueError(f"{json_path}: not an sdtg StyleHMM file (format tag {tag!r}, expected "
                         f"{FORMAT_TAG!r})")
    version = meta.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise ValueError(f"{json_path}: format_version {version!r} is not supported (this sdtg "
                         f"reads versions <= {FORMAT_VERSION})")
    for key in ("hyperparameters", "shapes", "arrays", "npz_sha256", "covariance_structures"):
        if key not in meta:
            raise ValueError(f"{json_path}: missing entry {key!r}")
    return meta


def _read_arrays(npz_path: Path, meta: dict, json_path: Path) -> dict:
    payload = npz_path.read_bytes()
    digest = hashlib.sha256(payload).hexdigest()
    if digest != meta["npz_sha256"]:
        raise ValueError(f"{npz_path}: contents do not match {json_path.name} (SHA-256 {digest[:12]}... "
                         f"!= recorded {str(meta['npz_sha256'])[:12]}...): the file is corrupted, "
                         f"truncated or from another save")
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as e:
        raise ValueError(f"{npz_path}: cannot be read as a numpy npz archive ({e})") from None
    missing = sorted(set(meta["arrays"]) - set(arrays))
    if missing:
        raise ValueError(f"{npz_path}: missing arrays {missing[:5]}")
    return arrays


def load_model(path, cls=None):
    """Read a StyleHMM written by :func:`save_model`.

    Raises
    ------
    FileNotFoundError
        If the npz or json file does not exist.
    ValueError
        Naming the file, if it is not a StyleHMM file, is corrupted or truncated, or its
        arrays do not match its recorded shapes.
    """
    if cls is None:
        from sdtg.model.hmm import StyleHMM as cls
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
        raise ValueError(f"{json_path}: bad 'shapes' entry {shapes!r} ({e})") from None
    expected = {"startprob": (N,), "transmat": (N, N), "weights": (N, M), "means": (N, M, D, P + 1)}
    for key, shape in expected.items():
        if key not in arrays or arrays[key].shape != shape:
            got = arrays[key].shape if key in arrays else "absent"
            raise ValueError(f"{npz_path}: array {key!r} has shape {got}, expected {shape} "
                             f"from {json_path.name}")
    hyper = dict(meta["hyperparameters"])
    if hyper.get("structure") not in STRUCTURES:
        raise ValueError(f"{json_path}: unknown structure {hyper.get('structure')!r}")
    groups = meta.get("groups")
    try:
        model = cls(groups=None if groups is None else [np.asarray(g, dtype=int) for g in groups],
                    **hyper)
    except TypeError as e:
        raise ValueError(f"{json_path}: hyper-parameters not accepted by {cls.__name__} ({e})") from None
    structures = meta["covariance_structures"]
    covs = []
    for j in range(N):
        row = []
        for m in range(M):
            prefix = f"cov_{j}_{m}__"
            part = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
            try:
                g = StructuredGaussian.from_arrays(structures[j][m], part)
            except (KeyError, IndexError, ValueError, TypeError) as e:
                raise ValueError(f"{npz_path}: covariance of state {j}, component {m} cannot be "
                                 f"rebuilt ({type(e).__name__}: {e})") from None
            if g.dim != D or part["precision"].shape != (D, D):
                raise ValueError(f"{npz_path}: covariance of state {j}, component {m} has dimension "
                                 f"{g.dim}, expected {D}")
            # Restore the stored inverse verbatim so scores are bit-identical after loading.
            g.precision_ = np.array(part["precision"])
            g.logdet_ = float(part["logdet"])
            row.append(g)
        covs.append(row)
    model.startprob_, model.transmat_ = arrays["startprob"], arrays["transmat"]
    model.weights_, model.means_, model.covariances_ = arrays["weights"], arrays["means"], covs
    model.n_features_in_, model.n_style_ = D, P
    fitted = meta.get("fitted", {})
    model.converged_ = bool(fitted.get("converged", False))
    model.n_iter_ = int(fitted.get("n_iter", 0))
    model.ridge_uses_ = int(fitted.get("ridge_uses", 0))
    model.n_empty_reseeds_ = int(fitted.get("n_empty_reseeds", 0))
    model.floor_uses_ = int(fitted.get("floor_uses", 0))
    if fitted.get("style_scale") is not None:
        model._style_scale = np.asarray(fitted["style_scale"], dtype=float)
    for key in ("style_min", "style_max"):
        if fitted.get(key) is not None:
            setattr(model, key + "_", np.asarray(fitted[key], dtype=float))
    model.history_ = [{k: (np.nan if v is None else v) for k, v in rec.items()}
                      for rec in meta.get("history", [])]
    model.failure_ = None
    learner_state = {k[len("learner__"):]: v for k, v in arrays.items() if k.startswith("learner__")}
    try:
        model.learner_ = make_covariance(hyper["structure"], groups=model.groups,
                                         **(hyper.get("structure_options") or {}))
        if learner_state:
            model.learner_.load_state_arrays(learner_state)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{json_path}: structure {hyper['structure']!r} with options "
                         f"{hyper.get('structure_options')!r} cannot be rebuilt ({e})") from None
    return model
