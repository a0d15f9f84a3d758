"""The error a report build raises when the store has nothing to report on (standard library only:
:mod:`reports.build` raises it before numpy, pandas or MLflow load)."""
from __future__ import annotations


class CollectError(LookupError):
    """The tracking store has nothing to report on (no experiment, no sweep, no runs).

    The message is redacted when the error is made (:func:`reports.redaction.redacted`): it often
    names the tracking store, and it is printed, logged and shown to whoever catches it.
    """

    def __init__(self, message):
        from reports.redaction import redacted     # here: a store that is fine never loads it

        super().__init__(redacted(message))
