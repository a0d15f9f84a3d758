"""Saving and loading a StyleHMM as npz (arrays) + json (metadata), never pickle.

``model.save("dir/walk")`` (:func:`save_model`) writes ``dir/walk.npz`` and ``dir/walk.json``;
``sdtg.model.load_model("dir/walk")`` (:func:`load_model`) reads them back.  The json holds a
format tag, the sdtg version, hyper-parameters, structure name and options, shapes, the fit
history and counters, the list of array names, the SHA-256 of the npz, and a SHA-256 of the
json's own canonical content (which includes the npz digest, so it covers both files).  Each
component's precision and log-determinant are stored as well and restored verbatim: a loaded
model scores *identically* (bit for bit) to the saved one.

What the digests prove.  They are plain SHA-256, not signatures: they prove *integrity* (the
two files are the ones one save wrote together, not truncated, corrupted, swapped or edited by
hand since) and nothing about *origin*.  Anyone who can write a model file can write matching
digests.  So a file from elsewhere (a download, an artifact store, a colleague) is checked for
its content whatever its digests say, and loading one costs no more than its own size.

A model file cannot lie.  Loading checks, in this order, and raises :class:`ModelFileError`
(a ``ValueError``) naming the file, the field, what was found and what was expected:

1. the json, before anything else is read (:mod:`sdtg.model.file_schema`): at most
   ``MAX_JSON_BYTES`` and ``MAX_JSON_CONTAINERS`` before it is parsed; then every field's type
   and hard bounds (N, M, D, P, counters, history records, style ranges, vertex groups,
   hyper-parameters, which the model class checks as its constructor arguments), their
   agreement with each other, and that ``arrays`` lists exactly the members the shapes call for;
2. the npz's size bound and its SHA-256, then its zip directory (:mod:`sdtg.model.npz_reader`):
   exactly the listed members, each stored uncompressed and not overlapping another; each
   member's npy header must give the dtype and shape the json predicts (and a declared size of
   header + data) before its data are read, so no member is allocated, decompressed or even
   read beyond what the json describes;
3. the contents, whatever the digests say: ``startprob``, every ``transmat`` row and every
   ``weights`` row are finite, non-negative and sum to 1; ``means`` are finite; every
   junction tree is consistent and every stored precision and log-determinant agree with its
   blocks *and with each other* (:mod:`sdtg.model.covariance_file`);
4. the json's own SHA-256 (any other edit of the json, e.g. the fit counters).
"""
from __future__ import annotations

import hashlib
import io
import json
import math
from pathlib import Path

import numpy as np

import sdtg
from sdtg.model.covariance_file import read_covariance
from sdtg.model.file_schema import (FORMAT_TAG, FORMAT_VERSION, OPTIONAL_HYPERPARAMETERS, ModelFileError,
                                    describe, meta_digest, predicted_members, read_meta)
from sdtg.model.hmm import ALL_PARAMETERS, StyleHMM
from sdtg.model.npz_reader import NpzArchive, read_payload
from sdtg.model.parameters import PROBABILITY_TOLERANCE
from sdtg.structure import make_covariance

__all__ = ["load_model", "save_model", "model_paths", "ModelFileError", "FORMAT_TAG", "FORMAT_VERSION"]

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


def save_model(model, path):
    """Write ``model`` (a fitted StyleHMM) to ``<path>.npz`` + ``<path>.json`` (:meth:`StyleHMM.save`).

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
    # Written only when not the default, so that the files of default fits stay as they were.
    for key in OPTIONAL_HYPERPARAMETERS:
        value = getattr(model, key, ALL_PARAMETERS)
        if value != ALL_PARAMETERS:
            hyper[key] = value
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
    meta["sha256"] = meta_digest(meta)
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    npz_path.write_bytes(payload)
    json_path.write_text(json.dumps(meta, indent=1, allow_nan=False))
    return npz_path, json_path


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


def load_model(path) -> StyleHMM:
    """Read a StyleHMM written by :meth:`StyleHMM.save`, validating everything it reads.

    The one public loader (also ``sdtg.model.load_model``).  A function rather than a
    classmethod because what a file holds is known only once it is read and checked: the json's
    format tag says which model it is, and the checks -- which treat every file as untrusted,
    its digests proving integrity and not origin -- belong with the format, not with a class
    a subclass could override.  Saving is an act of a fitted model, hence :meth:`StyleHMM.save`.

    Parameters
    ----------
    path : str or Path
        ``<path>.npz`` and ``<path>.json`` (either suffix may be given).

    Returns
    -------
    StyleHMM
        Scores, decodes and synthesises bit for bit as the model that was saved.

    Raises
    ------
    FileNotFoundError
        If the npz or json file does not exist.
    ModelFileError
        (a ``ValueError``) naming the file and the field, if it is not a StyleHMM file, is
        larger or more deeply built than a model file can be, corrupted, truncated or edited,
        or its contents are inconsistent (see the module docstring for the checks and their
        order).  A crafted file is refused before anything its json does not describe is
        allocated: in well under a second and 100 MB for files of a few MB.
    """
    npz_path, json_path = model_paths(path)
    for p in (json_path, npz_path):
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such model file")
    meta = read_meta(json_path)
    desc = describe(meta, json_path)
    predicted_members(desc, json_path)
    N, M, D, P = desc.N, desc.M, desc.D, desc.P
    try:
        model = StyleHMM(groups=None if desc.groups is None else [np.asarray(g, dtype=int)
                                                                    for g in desc.groups],
                         **desc.hyperparameters)
        model._validate_hyperparameters()
        learner = make_covariance(model.structure, groups=model.groups, **(model.structure_options or {}))
    except (TypeError, ValueError) as e:
        raise ModelFileError(json_path, "hyperparameters", f"not accepted by StyleHMM "
                             f"({type(e).__name__}: {e})") from None

    payload = read_payload(npz_path, desc.npz_sha256, json_path.name)
    origin = f"from {json_path.name} shapes {meta['shapes']}"
    with NpzArchive(payload, npz_path, desc.arrays, origin) as archive:
        arrays = {key: archive.read(key, shape, "f") for key, shape in
                  (("startprob", (N,)), ("transmat", (N, N)), ("weights", (N, M)),
                   ("means", (N, M, D, P + 1)))}
        for key in ("startprob", "transmat", "weights"):
            _check_probabilities(arrays[key], key, npz_path)
        if not np.isfinite(arrays["means"]).all():
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arrays["means"]))[0])
            raise ModelFileError(npz_path, "means", f"array 'means' contains NaN or inf (first at {idx})")
        covs = [[read_covariance(archive, j, m, desc.structures[j][m], D) for m in range(M)]
                for j in range(N)]
        learner_state = {}
        if "learner__basis" in archive:
            learner_state = {key: archive.read(f"learner__{key}", shape, kind) for key, shape, kind in
                             (("center", (D,), "f"), ("basis", (D, D), "f"),
                              ("explained_variance", (D,), "f"), ("n_components", (), "i"))}
            if "learner__scale" in archive:          # standardised PCA only
                learner_state["scale"] = archive.read("learner__scale", (D,), "f")
    del payload
    try:
        if learner_state:
            learner.load_state_arrays(learner_state)
    except (TypeError, ValueError) as e:
        raise ModelFileError(npz_path, "learner__basis", f"the PCA learner's state cannot be "
                             f"restored ({e})") from None
    # Last: every other edit of the json (counters, history, options) shows here.
    digest = meta_digest(meta)
    if digest != meta["sha256"]:
        raise ModelFileError(json_path, "sha256", f"contents were changed after saving (SHA-256 "
                             f"{digest[:12]}... != recorded {str(meta['sha256'])[:12]}...)")

    fitted = desc.fitted
    model.startprob_, model.transmat_ = arrays["startprob"], arrays["transmat"]
    model.weights_, model.means_, model.covariances_ = arrays["weights"], arrays["means"], covs
    model.n_features_in_, model.n_style_ = D, P
    model.converged_ = bool(fitted.get("converged", False))
    model.n_iter_ = fitted.get("n_iter", 0)
    model.ridge_uses_ = fitted.get("ridge_uses", 0)
    model.n_empty_reseeds_ = fitted.get("n_empty_reseeds", 0)
    model.floor_uses_ = fitted.get("floor_uses", 0)
    model.n_covariance_keeps_ = fitted.get("covariance_keeps", 0)
    if fitted.get("style_scale") is not None:
        model._style_scale = np.asarray(fitted["style_scale"], dtype=float)
    for key in ("style_min", "style_max"):
        if fitted.get(key) is not None:
            setattr(model, key + "_", np.asarray(fitted[key], dtype=float))
    model.history_ = [{k: (np.nan if v is None else v) for k, v in rec.items()} for rec in desc.history]
    model.failure_ = None
    # The learner's counters continue where the fit left them.
    learner.restore_counts(model.floor_uses_, fitted.get("learner_fits", 0))
    model.learner_ = learner
    return model
