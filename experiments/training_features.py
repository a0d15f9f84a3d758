"""The artifact ``features/train.npz``: the encoded training sequences a run fitted its model to.

Written by :func:`experiments.pipeline.run` (with ``artifacts.model=true``, whatever the fit's
outcome: what made a fit singular is worth keeping), read back by the report
(:func:`read_features`).  Plain arrays, nothing pickled.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from experiments.data import Dataset

#: Artifact path of the encoded training features (:func:`write_features`, :func:`read_features`).
FEATURES_ARTIFACT = "features/train.npz"


@dataclass
class TrainingFeatures:
    """The encoded training sequences a run fitted its model to (artifact :data:`FEATURES_ARTIFACT`).

    Attributes
    ----------
    X : ndarray (T, D)
        Every training sequence's pose vectors, concatenated in training order.
    lengths : ndarray (K,) of int
        Frames per sequence (sums to T).
    theta : ndarray (K, P)
        Each sequence's style vector, as the model saw it.
    names : ndarray (K,) of str
        Take names (``walker[0]``, file names).
    labels : ndarray (K,) of str
        Style labels read from the file names (``""`` where there is none, e.g. the walker).
    style_keys : ndarray (P,) of str
        Names of the style dimensions.
    """

    X: np.ndarray
    lengths: np.ndarray
    theta: np.ndarray
    names: np.ndarray
    labels: np.ndarray
    style_keys: np.ndarray

    def sequences(self) -> list[np.ndarray]:
        """The sequences as the list :meth:`sdtg.model.StyleHMM.fit` was given."""
        return np.split(self.X, np.cumsum(self.lengths)[:-1])


def write_features(path: Path, X, data: Dataset) -> Path:
    """Save the encoded training sequences ``X`` of ``data.train`` as an npz (no pickled objects).

    Arrays: ``X`` (T, D) float64, ``lengths`` (K,), ``theta`` (K, P), ``names``, ``labels`` (K,)
    and ``style_keys`` (P,) as unicode strings (see :class:`TrainingFeatures`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, X=np.concatenate(X, axis=0).astype(np.float64),
                        lengths=np.array([len(x) for x in X], dtype=np.int64),
                        theta=np.stack([t.theta for t in data.train]).astype(np.float64),
                        names=np.array([t.name for t in data.train], dtype=str),
                        labels=np.array([t.label or "" for t in data.train], dtype=str),
                        style_keys=np.array(list(data.style_keys), dtype=str))
    return path


def read_features(path) -> TrainingFeatures:
    """Load a :func:`write_features` file (``allow_pickle=False``).

    Raises
    ------
    ValueError
        An array is missing or the shapes disagree (file named in the message).
    """
    with np.load(Path(path), allow_pickle=False) as z:
        missing = [k for k in ("X", "lengths", "theta", "names", "labels", "style_keys") if k not in z.files]
        if missing:
            raise ValueError(f"{path}: training-features file lacks array(s) {missing}; found {z.files}")
        f = TrainingFeatures(z["X"], z["lengths"].astype(int), z["theta"], z["names"], z["labels"],
                             z["style_keys"])
    K = len(f.lengths)
    if f.X.ndim != 2 or int(f.lengths.sum()) != len(f.X) or f.theta.shape[0] != K or len(f.names) != K:
        raise ValueError(f"{path}: inconsistent training features: X {f.X.shape}, lengths sum "
                         f"{int(f.lengths.sum())} over {K} sequences, theta {f.theta.shape}, {len(f.names)} names")
    return f
