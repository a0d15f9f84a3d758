"""Copying one file's bytes from a source into an open file, within bounds, hashing as it goes.

Bounds, each checked while the bytes arrive (never after a whole download):

- size: at most ``limit`` bytes; a larger ``Content-Length`` is refused before the body is
  read, and a body that passes the limit is cut off at once;
- time: the whole transfer ends by ``deadline`` (``time.monotonic()``); each read returns
  after one network read (``read1``), so a server that trickles bytes is stopped within one
  ``stall_timeout`` of the deadline;
- stall: no byte for ``stall_timeout`` seconds (the socket timeout) ends it;
- rate: from ``stall_timeout`` seconds into a transfer on, the bytes must have arrived at
  ``min_rate`` bytes/s on average, so a server that trickles (a byte every few seconds, never a
  stall) is stopped within seconds, not at the deadline.

A body shorter than its ``Content-Length`` (or a broken chunked body) is :class:`Truncated`.
HTTP goes through :mod:`urllib.request` (the proxies of the environment apply); redirects are
followed to http(s) URLs only, and the ``Authorization`` header is never sent after one.
"""
from __future__ import annotations

import hashlib
import http.client
import os
import socket
import time
import urllib.error
import urllib.request
from pathlib import Path

#: Bytes per read.
CHUNK = 1 << 16


class TransferError(Exception):
    """A transfer failed; the message is a phrase about the URL (no credentials)."""

    #: Whether trying again may help (a network error), or not (a refusal).
    transient = False


class Unreachable(TransferError):
    transient = True


class ServerError(TransferError):
    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.transient = status >= 500


class Stalled(TransferError):
    transient = True


class Truncated(TransferError):
    transient = True


class TooLarge(TransferError):
    pass


class TimeLimit(TransferError):
    pass


class TooSlow(TransferError):
    """Bytes arrive, but slower than the floor: a trickle is refused, not waited for."""


class WriteFailed(TransferError):
    """The local temporary file could not be written (a full disk): not the source's fault."""


class _HttpOnlyRedirects(urllib.request.HTTPRedirectHandler):
    """Follow redirects to http(s) URLs only (urllib's default also allows ftp://)."""

    def redirect_request(self, req, fp, code, msg, headers, newurl):
        from urllib.parse import urlsplit

        if urlsplit(newurl).scheme.lower() not in ("http", "https"):
            raise urllib.error.HTTPError(newurl, code, "redirect to a non-http(s) URL refused", headers, fp)
        return super().redirect_request(req, fp, code, msg, headers, newurl)


def _reason(error: BaseException) -> str:
    """A short reason from a socket-level error."""
    e = getattr(error, "reason", error)
    if isinstance(e, OSError) and e.errno is not None:
        return f"[Errno {e.errno}] {e.strerror}"
    if isinstance(e, (socket.timeout, TimeoutError)):
        return "timed out"
    return str(e) or type(e).__name__


def _copy(read, out, sha, limit: int, deadline: float, what: str, min_rate: float = 0.0,
          grace: float = float("inf")) -> int:
    """Read chunks with ``read()`` into ``out`` until EOF; the number of bytes."""
    n = 0
    t0 = time.monotonic()
    while True:
        now = time.monotonic()
        if now > deadline:
            raise TimeLimit(f"{what} was still arriving at the time limit ({n} bytes so far)")
        if now - t0 > grace and n < min_rate * (now - t0):
            raise TooSlow(f"{what} arrived at {n / (now - t0):.0f} bytes/s, below the {min_rate:g} bytes/s "
                          f"floor ({n} bytes in {now - t0:.0f} s)")
        chunk = read()
        if not chunk:
            return n
        n += len(chunk)
        if n > limit:
            raise TooLarge(f"{what} is larger than {limit} bytes: cut off, not stored")
        sha.update(chunk)
        try:
            out.write(chunk)
        except OSError as e:
            raise WriteFailed(f"cannot write the download of {what} ({e.strerror})") from None


def from_http(url: str, authorization: str | None, out, *, limit: int, deadline: float,
              stall_timeout: float, min_rate: float = 0.0) -> tuple[int, str]:
    """Download ``url`` into binary file ``out``; ``(bytes, sha256 hex)``. Raises TransferError."""
    request = urllib.request.Request(url, headers={"User-Agent": "sdtg.datasets",
                                                   "Accept-Encoding": "identity"})
    if authorization:
        request.add_unredirected_header("Authorization", authorization)
    opener = urllib.request.build_opener(_HttpOnlyRedirects())
    remaining = deadline - time.monotonic()
    if remaining <= 0:
        raise TimeLimit(f"{url} not requested: the time limit had passed")
    try:
        response = opener.open(request, timeout=min(stall_timeout, remaining))
    except urllib.error.HTTPError as e:
        e.close()
        raise ServerError(e.code, f"the server answered HTTP {e.code} for {url}") from None
    except (socket.timeout, TimeoutError):
        raise Unreachable(f"{_host(url)} is unreachable (timed out)") from None
    except (urllib.error.URLError, OSError, http.client.HTTPException) as e:
        raise Unreachable(f"{_host(url)} is unreachable ({_reason(e)})") from None
    sha = hashlib.sha256()
    with response:
        declared = response.headers.get("Content-Length")
        declared = int(declared) if declared and declared.strip().isdigit() else None
        if declared is not None and declared > limit:
            raise TooLarge(f"{url} announces {declared} bytes, more than the {limit} allowed: refused "
                           "before reading it, not stored")
        try:
            n = _copy(lambda: response.read1(CHUNK), out, sha, limit, deadline, url, min_rate, stall_timeout)
        except http.client.IncompleteRead as e:
            got = len(e.partial)
            raise Truncated(f"{url} was truncated: the connection closed mid-body"
                            + (f" after {got} bytes" if got else "")) from None
        except (socket.timeout, TimeoutError):
            if time.monotonic() >= deadline:
                raise TimeLimit(f"{url} was still arriving at the time limit") from None
            raise Stalled(f"{url} stalled: no data for {stall_timeout:g} s") from None
        except (OSError, http.client.HTTPException) as e:
            raise Truncated(f"{url} was truncated: the connection broke mid-body ({_reason(e)})") from None
    if declared is not None and n < declared:
        raise Truncated(f"{url} was truncated: the connection closed after {n} of {declared} bytes")
    return n, sha.hexdigest()


def from_file(path: Path, out, *, limit: int, deadline: float) -> tuple[int, str]:
    """Copy local file ``path`` into binary file ``out``; ``(bytes, sha256 hex)``."""
    sha = hashlib.sha256()
    try:
        f = open(path, "rb")
    except OSError as e:
        raise Unreachable(f"{path} cannot be read ({e.strerror})") from None
    with f:
        size = os.fstat(f.fileno()).st_size
        if size > limit:
            raise TooLarge(f"{path} has {size} bytes, more than the {limit} allowed: not stored")
        try:
            return _copy(lambda: f.read(CHUNK), out, sha, limit, deadline, str(path)), sha.hexdigest()
        except OSError as e:
            raise Unreachable(f"{path} cannot be read ({e.strerror})") from None


def _host(url: str) -> str:
    from urllib.parse import urlsplit

    return urlsplit(url).netloc or url
