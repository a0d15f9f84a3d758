"""The three ways a StyleHMM takes sequences, turned into one list (hmmlearn's convention and ours).

Every method that reads motion (``fit``, ``score``, ``score_samples``, ``predict``,
``predict_proba``, ``decode``, ``estimate_style``) accepts

- one (T, D) array: one sequence;
- a list (or tuple) of (T_k, D) arrays: K sequences;
- one (T, D) array with ``lengths`` (K,) summing to T: K sequences concatenated, as hmmlearn.

and, for K sequences, one style per sequence: an array (K, P), or (K,) when P = 1.  The
functions here only split and check shapes; the model checks values against itself.
"""
from __future__ import annotations

import numbers

import numpy as np


def split_lengths(X, lengths, name: str = "X") -> list[np.ndarray]:
    """The sequences of one concatenated (T, D) array cut at ``lengths`` (hmmlearn's convention).

    Parameters
    ----------
    X : array (T, D)
    lengths : array-like of int (K,)
        Length of each sequence, each >= 1, summing to T.
    name : str
        How ``X`` is named in error messages.

    Returns
    -------
    list of ndarray (T_k, D)
        Views of ``X``, in order.

    Raises
    ------
    ValueError
        If ``X`` is not 2-D or ``lengths`` are not positive integers summing to T.
    """
    X = np.asarray(X)
    if X.ndim != 2:
        raise ValueError(f"{name} must be one (T, D) array when lengths are given; got shape {X.shape}")
    raw = np.asarray(lengths)
    if raw.ndim != 1 or raw.size == 0:
        raise ValueError(f"lengths must be a non-empty 1-D sequence of integers; got shape {raw.shape}")
    if not all(isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_)) for v in raw.tolist()):
        raise ValueError(f"lengths must be integers; got {raw.tolist()[:8]}")
    lengths = raw.astype(np.int64)
    if (lengths < 1).any():
        k = int(np.argmax(lengths < 1))
        raise ValueError(f"lengths[{k}] = {int(lengths[k])}; every sequence needs at least 1 frame")
    if int(lengths.sum()) != len(X):
        raise ValueError(f"lengths sum to {int(lengths.sum())}; {name} has {len(X)} frames (they must "
                         f"be equal)")
    cuts = np.cumsum(lengths)[:-1]
    return np.split(X, cuts)


def as_sequence_list(X, lengths=None, name: str = "X"):
    """One array, a list of arrays, or one array with ``lengths``, as (list of arrays, single).

    Returns
    -------
    sequences : list
        The sequences as given (not yet converted or checked).
    single : bool
        True when ``X`` was one array without ``lengths`` (results are not per-sequence lists).
    """
    if isinstance(X, (list, tuple)):
        if lengths is not None:
            raise ValueError(f"lengths cut one concatenated array; {name} is already a list of "
                             f"{len(X)} sequences (pass one or the other)")
        if len(X) == 0:
            raise ValueError(f"{name} is an empty list; expected at least one (T, D) sequence")
        return list(X), False
    if lengths is None:
        return [X], True
    return split_lengths(X, lengths, name), False


def styles_per_sequence(style, n_sequences: int, n_style: int) -> list:
    """One style row per sequence, (K, P) or (K,) for P = 1; ``[None] * K`` for a style-free model.

    Raises
    ------
    ValueError
        If ``style`` does not hold exactly K * P values.
    """
    if n_style == 0:
        if style is not None and np.size(style) != 0:
            raise ValueError(f"the model has no style dimensions (P = 0); got style {np.shape(style)} "
                             f"for {n_sequences} sequences (pass None)")
        return [None] * n_sequences
    if style is None:
        raise ValueError(f"style is required: the model has {n_style} style dimension(s); pass one "
                         f"per sequence, shape ({n_sequences}, {n_style})")
    rows = np.asarray(style, dtype=float)
    if rows.size != n_sequences * n_style:
        raise ValueError(f"style must have shape ({n_sequences}, {n_style}) for {n_sequences} "
                         f"sequences; got {np.shape(style)}")
    return list(rows.reshape(n_sequences, n_style))


def training_sequences(sequences, styles, lengths=None):
    """Checked training data: (list of float (T_k, D) arrays, styles (K, P)).

    Parameters
    ----------
    sequences : list of array (T_k, D), one (T, D) array, or a stack (K, T, D)
        With ``lengths``: one (T, D) array cut into K sequences.
    styles : array (K,) or (K, P)
    lengths : array-like of int (K,), optional

    Raises
    ------
    ValueError
        Naming the sequence, frame and dimension at fault.
    """
    if lengths is not None:
        sequences = split_lengths(sequences, lengths, "sequences")
    elif isinstance(sequences, np.ndarray):
        # one (T, D) sequence, or a stack (K, T, D) of equal-length ones
        sequences = [sequences] if sequences.ndim == 2 else list(sequences)
    if not isinstance(sequences, (list, tuple)) or len(sequences) == 0:
        raise ValueError("sequences must be a non-empty list of (T_k, D) arrays; got "
                         f"{type(sequences).__name__}")
    seqs = []
    for k, X in enumerate(sequences):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ValueError(f"sequences[{k}] must be a 2-D (T, D) array; got shape {X.shape}")
        if X.shape[0] < 2:
            raise ValueError(f"sequences[{k}] has {X.shape[0]} frame(s); EM needs at least 2 "
                             f"per sequence")
        if seqs and X.shape[1] != seqs[0].shape[1]:
            raise ValueError(f"sequences[{k}] has {X.shape[1]} columns; sequences[0] has "
                             f"{seqs[0].shape[1]} (all sequences must have the same width D)")
        if X.shape[1] < 1:
            raise ValueError(f"sequences[{k}] has no feature columns")
        bad = ~np.isfinite(X)
        if bad.any():
            t, d = np.argwhere(bad)[0]
            raise ValueError(f"sequences[{k}] contains NaN or inf ({int(bad.sum())} entries; "
                             f"first at frame {t}, dimension {d})")
        seqs.append(X)
    K = len(seqs)
    if styles is None:
        raise ValueError("styles must be given: one style value (or vector) per sequence")
    S = np.asarray(styles, dtype=float)
    if S.ndim == 0:
        S = S.reshape(1, 1)
    elif S.ndim == 1:
        S = S[:, None]  # one scalar style per sequence
    if S.ndim != 2 or S.shape[0] != K:
        raise ValueError(f"styles must have one row per sequence: expected shape ({K},) or "
                         f"({K}, P); got {np.shape(styles)}")
    if not np.isfinite(S).all():
        raise ValueError("styles contains NaN or inf")
    return seqs, S
