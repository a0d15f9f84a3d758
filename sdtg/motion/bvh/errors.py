"""The error a BVH file that cannot be read raises, and how it shows the line it names."""
from __future__ import annotations

import os


class BVHError(ValueError):
    """A BVH file that cannot be read.

    The message reads ``"<path>:<line>: <what was found>; expected <what>"``.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    line : int or None
        1-based line number of the problem (``None`` when no line applies).
    found : str
        What the reader found.
    expected : str
        What it expected there.

    Attributes
    ----------
    path : str
    line : int or None
    found : str
    expected : str
    """

    def __init__(self, path, line, found, expected):
        self.path = os.fspath(path)
        self.line = None if line is None else int(line)
        self.found = found
        self.expected = expected
        where = self.path if self.line is None else f"{self.path}:{self.line}"
        super().__init__(f"{where}: {found}; expected {expected}")

    def __reduce__(self):  # keep the attributes across pickling (multiprocessing)
        return type(self), (self.path, self.line, self.found, self.expected)


def quoted(text: str, limit: int = 60) -> str:
    """A line's content, quoted and shortened, for an error message."""
    text = " ".join(text.split())
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")
