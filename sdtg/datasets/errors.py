"""The one exception of :mod:`sdtg.datasets`."""
from __future__ import annotations


class DatasetError(RuntimeError):
    """A data set cannot be registered, found, downloaded or verified.

    The message is one line naming the data set, file or URL and what to do.
    """
