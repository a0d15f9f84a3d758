"""The takes a run learned from, and was judged on, as MLflow dataset inputs.

Every training take and every held-out take of an :class:`experiments.data.Dataset` becomes one
MLflow dataset (:mod:`mlflow.data`) logged as an input of the run, with the context tag
``mlflow.data.context`` = :data:`TRAINING` or :data:`HELD_OUT`; the UI lists them in the runs
table's Dataset column and on the run page.  What each one says:

- ``name``: the take's name (the BVH file name, or ``walker-train[0]``);
- ``digest``: the first :data:`DIGEST_CHARS` hex digits of a SHA-256: of the file's bytes (a
  registered data set's file: the registry's checksum, which the fetch verified), or of the
  walker's generated rotations and translations (float64 bytes);
- ``source``: where the numbers came from: the file (``local``, its absolute path), the registry's
  URL of the file (``http``, for a registered data set), or the walker's generator and knobs
  (``code``);
- ``profile`` (JSON): the full SHA-256, frames and frame rate, the style value theta, the label,
  a held-out take's kind (``within_style`` / ``other_style``) and the registered data set's name.

MLflow stores a digest of at most 36 characters; the full SHA-256 is in the profile.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

#: The input tag MLflow reads for a dataset's role (``mlflow.utils.mlflow_tags.MLFLOW_DATASET_CONTEXT``).
CONTEXT_TAG = "mlflow.data.context"
TRAINING = "training"
HELD_OUT = "held-out"
#: Hex digits of the SHA-256 kept as MLflow's digest (its column holds 36 characters).
DIGEST_CHARS = 32
#: The walker's generator, named in the source of a walker take.
WALKER_GENERATOR = "sdtg.motion.walker.generate_walk"


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of the bytes of the file ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def motion_sha256(motion) -> str:
    """SHA-256 (hex) of a motion's rotations then translations as C-ordered float64 bytes."""
    h = hashlib.sha256()
    for array in (motion.rotations, motion.translations):
        h.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
    return h.hexdigest()


def _registry_files(name: str | None) -> tuple[dict, object]:
    """``(files, spec)`` of registered data set ``name`` (``({}, None)`` when there is none)."""
    if name is None:
        return {}, None
    from sdtg.datasets.catalog import get_spec

    spec = get_spec(name)
    return spec.files, spec


def _theta(take):
    v = np.atleast_1d(take.theta).astype(float)
    return float(v[0]) if v.size == 1 else [float(x) for x in v]


def take_dataset_fields(take, registry: str | None = None) -> dict:
    """The fields of one take's :class:`mlflow.entities.Dataset` as plain JSON values (see the module
    docstring): ``name``, ``digest``, ``source_type``, ``source``, ``profile``.  No MLflow import:
    the tracking process (:mod:`experiments.tracking_sidecar`) builds the entity from them.

    Parameters
    ----------
    take : experiments.data.Take
        A file take has ``path``; a walker take has its generated ``motion`` and ``knobs``.
    registry : str or None
        The registered data set the file belongs to (``Dataset.registry``).

    Raises
    ------
    ValueError
        A take with neither a file nor a generated motion: nothing to fingerprint.
    """
    profile: dict = {"theta": _theta(take)}
    motion = take.motion
    if motion is not None:
        profile["frames"] = int(motion.n_frames)
        profile["fps"] = round(1.0 / float(motion.frame_time), 6)
    if take.label is not None:
        profile["label"] = take.label
    if getattr(take, "heldout_kind", None) is not None:     # within_style / other_style (held-out takes)
        profile["heldout_kind"] = take.heldout_kind
    files, spec = _registry_files(registry)
    if take.path is not None and take.name in files:
        sha = files[take.name][1]                    # verified against the file by the fetch
        # mlflow.data.http_dataset_source.HTTPDatasetSource(url): type "http", to_json() {"url": url}
        source_type, source = "http", json.dumps({"url": spec.url(take.name)})
        profile["registry"] = registry
    elif take.path is not None:
        sha = file_sha256(take.path)
        source_type, source = "local", json.dumps({"uri": str(take.path)})   # LocalArtifactDatasetSource's form
    elif motion is not None:
        sha = motion_sha256(motion)
        # mlflow.data.code_dataset_source.CodeDatasetSource(tags): type "code", to_json() {"tags": tags}
        tags = {"generator": WALKER_GENERATOR, "knobs": json.dumps(take.knobs or {}, sort_keys=True)}
        source_type, source = "code", json.dumps({"tags": tags})
    else:
        raise ValueError(f"take {take.name!r}: neither a file path nor a generated motion; expected one to "
                         "fingerprint the take")
    profile["sha256"] = sha
    return {"name": take.name, "digest": sha[:DIGEST_CHARS], "source_type": source_type, "source": source,
            "profile": json.dumps(profile, sort_keys=True)}


def take_dataset(take, registry: str | None = None):
    """The :class:`mlflow.entities.Dataset` of one :class:`experiments.data.Take`
    (:func:`take_dataset_fields`)."""
    from mlflow.entities import Dataset

    return Dataset(**take_dataset_fields(take, registry))


def dataset_input_fields(dataset) -> list[dict]:
    """:func:`dataset_inputs` as plain JSON values: ``{"dataset": fields, "context": ...}`` per take,
    the training takes (context :data:`TRAINING`) then the held-out ones (:data:`HELD_OUT`)."""
    return [{"dataset": take_dataset_fields(t, dataset.registry), "context": context}
            for context, takes in ((TRAINING, dataset.train), (HELD_OUT, dataset.heldout)) for t in takes]


def inputs_from_fields(fields: list[dict]) -> list:
    """The :class:`mlflow.entities.DatasetInput` list of :func:`dataset_input_fields`' answer."""
    from mlflow.entities import Dataset, DatasetInput, InputTag

    return [DatasetInput(Dataset(**f["dataset"]), tags=[InputTag(CONTEXT_TAG, f["context"])]) for f in fields]


def dataset_inputs(dataset) -> list:
    """The :class:`mlflow.entities.DatasetInput` list of a :class:`experiments.data.Dataset`:
    its training takes (context :data:`TRAINING`), then its held-out takes (:data:`HELD_OUT`)."""
    return inputs_from_fields(dataset_input_fields(dataset))
