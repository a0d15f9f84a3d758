"""Credentials out of everything the project writes: tags, params, config files, logs.

A tracking URI may carry a user and password (``http://user:password@host:5000``).  MLflow
needs it to connect, but nothing that is stored or printed keeps the secret:
:func:`redact` replaces it by ``***`` (the user name stays, so the reader still sees which
account), and :func:`install_log_redaction` does the same for every log record of the
process, Hydra's own included (its launchers log each job's overrides).
"""
from __future__ import annotations

import logging
import re
from pathlib import Path

# scheme://user:password@  or  scheme://token@  (a bare user part may be a token: hidden too)
# Hydra escapes ':' as '\:' when it logs overrides: the separators may carry a backslash.
_CREDENTIALS = re.compile(r"(?P<scheme>\b[A-Za-z][A-Za-z0-9+.\-]*\\?://)(?P<user>[^/@\s:'\"\\]+)"
                          r"(?P<password>\\?:[^/\s'\"]*)?@")

MASK = "***"


def _mask(m: re.Match) -> str:
    if m.group("password") is not None:
        colon = "\\:" if m.group("password").startswith("\\") else ":"
        return f"{m.group('scheme')}{m.group('user')}{colon}{MASK}@"
    return f"{m.group('scheme')}{MASK}@"


def redact(text) -> str:
    """``text`` with the password (or the bare token) of every ``scheme://...@`` replaced by ``***``."""
    return _CREDENTIALS.sub(_mask, str(text))


def has_credentials(text) -> bool:
    """True if ``text`` holds a URL with credentials."""
    return _CREDENTIALS.search(str(text)) is not None


def redact_file(path: Path) -> bool:
    """Rewrite a text file with its credentials redacted; True if it changed."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        return False
    clean = redact(text)
    if clean == text:
        return False
    path.write_text(clean)
    return True


_installed = False


def install_log_redaction() -> None:
    """Redact every log record of this process when it is created (idempotent).

    A record factory, not a handler filter: Hydra reconfigures handlers at each job, while the
    factory sees every record of every logger whatever handlers exist.
    """
    global _installed
    if _installed:
        return
    previous = logging.getLogRecordFactory()

    def factory(*args, **kwargs):
        record = previous(*args, **kwargs)
        try:
            message = record.getMessage()
        except Exception:        # a malformed record: leave it to logging's own error report
            return record
        if has_credentials(message):
            record.msg, record.args = redact(message), ()
        return record

    logging.setLogRecordFactory(factory)
    _installed = True


class RedactingStream:
    """A text stream that redacts credentials from everything written to it (see
    :func:`install_stream_redaction`); every other attribute is the wrapped stream's."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        return self._stream.write(redact(text) if has_credentials(text) else text)

    def writelines(self, lines):
        for line in lines:
            self.write(line)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def install_stream_redaction() -> None:
    """Wrap ``sys.stdout`` and ``sys.stderr`` in :class:`RedactingStream` (idempotent).

    MLflow prints "View run ... at: <tracking URI>/#/..." straight to ``sys.stdout`` when a run
    ends on a server, credentials included; Hydra's log handlers bind the streams when they
    are configured, after this runs.
    """
    import sys

    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, RedactingStream):
            setattr(sys, name, RedactingStream(stream))
