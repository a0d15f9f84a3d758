"""Short names of what a run was trained on: the data set's label and the takes' short names.

Standard library only: the label is also the default MLflow experiment of a run
(``tracking.experiment: ${sdtg.data_label:...}``, resolved while Hydra composes, before numpy
or the library is imported), so that walker and real-data runs never share an experiment.

- :func:`data_label`: ``walker`` for the procedural walker; for BVH data the registered data
  set's name (``data.dataset``, e.g. ``bandai_dataset1_walk``) or, for a folder, the folder's
  name -- the shared Bandai folder is named after its registered data set, so ``data=bvh`` and
  ``data=bandai1`` (the same takes) share one experiment.
- :func:`short_take_names`: file names without the prefix and extension every name in the
  folder shares (``dataset-1_walk_normal_001.bvh`` -> ``normal_001``), for ``data.pair_label``.
"""
from __future__ import annotations

import os
from pathlib import PurePath

#: Characters a shared file-name prefix is cut back to, so a prefix never ends mid-word
#: (``dataset-1_walk_a`` of ``..._active`` and ``..._angry`` becomes ``dataset-1_walk_``).
_SEPARATORS = "_-. "


def data_label(kind, dataset=None, folder=None) -> str:
    """The label of a data set (``data.label``; the default MLflow experiment name).

    Parameters
    ----------
    kind : str
        ``data.kind``: ``walker`` or ``bvh``.
    dataset : str or None
        ``data.dataset``, a registered data set's name (used when ``folder`` is None, as the loader does).
    folder : str or None
        ``data.folder``.

    Returns
    -------
    str
        ``walker``; the folder's name; else the registered name; ``bvh`` when neither is set
        (the loader then refuses the config, naming the key).
    """
    if kind != "bvh":
        return str(kind)
    if folder not in (None, "", "null"):
        name = PurePath(os.path.expanduser(str(folder)).rstrip("/\\")).name
        if name:
            return name
    if dataset not in (None, "", "null"):
        return str(dataset)
    return "bvh"


def short_take_names(names) -> dict[str, str]:
    """``{name: short name}``: each name without the prefix all share and without its extension.

    The prefix is cut back to its last separator (``_``, ``-``, ``.``, space), and never takes a
    whole name: names with nothing in common keep their stems.

    Examples
    --------
    >>> short_take_names(["dataset-1_walk_normal_001.bvh", "dataset-1_walk_musical_002.bvh"])
    {'dataset-1_walk_normal_001.bvh': 'normal_001', 'dataset-1_walk_musical_002.bvh': 'musical_002'}
    """
    names = list(names)
    stems = [str(PurePath(n).stem) if str(n).lower().endswith(".bvh") else str(n) for n in names]
    prefix = os.path.commonprefix(stems) if len(stems) > 1 else ""
    cut = max((prefix.rfind(c) for c in _SEPARATORS), default=-1)
    prefix = prefix[: cut + 1] if cut >= 0 else ""
    if any(len(s) <= len(prefix) for s in stems):
        prefix = ""
    return {n: s[len(prefix):] for n, s in zip(names, stems)}
