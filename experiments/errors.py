"""The one error a user sees for a bad configuration: key, value, what is allowed."""
from __future__ import annotations


class ConfigError(ValueError):
    """A configuration value that cannot work, found before any work starts.

    ``str(error)`` is one line: ``<key> = <value>: <what is allowed>``.

    Parameters
    ----------
    key : str
        Dotted config key (``"hmm.n_states"``) or group (``"structure"``).
    value : object
        The offending value.
    allowed : str
        What would have been accepted.
    """

    def __init__(self, key: str, value, allowed: str):
        self.key = key
        self.value = value
        self.allowed = allowed
        shown = value if isinstance(value, str) else repr(value)
        super().__init__(f"{key} = {shown}: {allowed}")
