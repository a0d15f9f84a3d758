"""Style labels of BVH takes read from their file names, with a fallback for unfamiliar folders.

``data.label_pattern`` (a regular expression with a ``label`` group) reads the label of a file
name such as ``dataset-1_walk_happy_002.bvh``.  A folder whose names the pattern does not match
(another data set's prefix, a renamed copy) still gets labels: the name without the prefix every
unmatched name shares (cut at a separator), without the extension and without a trailing take
number (``walk-b_happy_002.bvh`` among ``walk-b_*`` -> ``happy``).  Labels are never the basis of
which takes train (that is the measured style); they name styles for held-out kinds and pairs.
"""
from __future__ import annotations

import os
import re

#: A trailing take number: ``_002``, ``-2``, `` 12``.
TAKE_NUMBER = re.compile(r"[_\- ]*\d+$")
#: Characters at which a shared prefix may be cut.
SEPARATORS = "_- ."


def fallback_label(name: str, prefix: str = "") -> str:
    """``name`` without ``prefix``, the extension and a trailing take number (the stem if nothing is left)."""
    stem = os.path.splitext(name)[0]
    rest = stem[len(prefix):] if prefix and stem.startswith(prefix) else stem
    label = TAKE_NUMBER.sub("", rest).strip(SEPARATORS)
    return label or TAKE_NUMBER.sub("", stem).strip(SEPARATORS) or stem


def _rest(name: str, prefix: str) -> str:
    """What is left of ``name`` after ``prefix``, the extension and a trailing take number."""
    stem = os.path.splitext(name)[0]
    return TAKE_NUMBER.sub("", stem[len(prefix):]).strip(SEPARATORS)


def shared_prefix(names) -> str:
    """The prefix all stems share, cut after its last separator (so no label loses its first letters)."""
    stems = [os.path.splitext(n)[0] for n in names]
    if len(stems) < 2:
        return ""
    prefix = os.path.commonprefix(stems)
    cut = max(prefix.rfind(c) for c in SEPARATORS)
    return prefix[:cut + 1] if cut >= 0 else ""


def take_labels(names, pattern: re.Pattern) -> tuple[dict, list]:
    """Every name's style label: the pattern's ``label`` group (or whole match), else :func:`fallback_label`.

    Returns
    -------
    labels : dict
        Name -> label.
    fallback : list of str
        The names whose label came from the fallback (for a warning).
    """
    labels, unmatched = {}, []
    for name in names:
        m = pattern.match(name)
        if m is None:
            unmatched.append(name)
        else:
            labels[name] = m.groupdict().get("label", m.group(0))
    prefix = shared_prefix(unmatched)
    # names of one style share their label too: cut the prefix back to an earlier separator until
    # every name keeps a label of its own after it (lab-B_loose_01, lab-B_loose_02 -> loose)
    while prefix and any(not _rest(n, prefix) for n in unmatched):
        prefix = prefix[:max(prefix[:-1].rfind(c) for c in SEPARATORS) + 1]
    for name in unmatched:
        labels[name] = fallback_label(name, prefix)
    return labels, unmatched
