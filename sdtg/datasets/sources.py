"""Where a data set's files come from: an http(s) server, or a local folder (a mirror).

A *source* is parsed from a base URL once, before anything is requested:

- ``http://`` / ``https://``: files are ``<base URL><registry path>``. Credentials in the URL
  (``http://user:password@host/``) are sent as an HTTP Basic ``Authorization`` header (never to
  another host after a redirect) and appear nowhere else: every message, the licence file and
  the console show :func:`public_url`, the URL without them.
- ``file://`` URLs and plain local paths: a folder that holds the files either in the
  registry's layout (``<folder>/<registry path>``), as a data root (``<folder>/<name>/<file>``)
  or flat (``<folder>/<file>``, how people keep data); the first that exists is used, and the
  registry's checksum decides whether it is the right file.

Anything else (``ftp://``, ``s3://`` ...) is refused in one line naming where the value came from.
A registry file's own ``base_url`` must be http(s) (:mod:`sdtg.datasets.catalog`): only the user
points a fetch at a local folder.
"""
from __future__ import annotations

import base64
import re
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote, unquote, urlsplit

from sdtg.datasets.errors import DatasetError

#: What a base URL may be, for messages.
ACCEPTED = "an http:// or https:// URL, a file:// URL or a local folder"

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.\-]*):")
# characters a registry path may carry into a URL unescaped (RFC 3986 pchar and '/'; '%' kept so an
# already-escaped path is not escaped twice)
_PATH_SAFE = "/!$&'()*+,;=:@-._~%"


def public_url(url: str) -> str:
    """``url`` without its user, password, query and fragment (what may be printed or stored).

    Conservative: everything up to the last ``@`` before the query counts as credentials (a
    password with an unescaped ``/`` included). Not a URL (a local path): returned as it is.
    """
    text = str(url)
    m = re.match(r"^([A-Za-z][A-Za-z0-9+.\-]*)://", text)
    if not m:
        return text
    rest = re.split(r"[?#]", text[m.end():], maxsplit=1)[0]
    hidden = "@" in rest
    rest = rest.rsplit("@", 1)[-1]
    return f"{m.group(1)}://{'***@' if hidden else ''}{rest}"


@dataclass(frozen=True)
class Source:
    """A parsed base URL (see the module docstring).

    Attributes
    ----------
    kind : str
        ``"http"`` or ``"folder"``.
    location : str
        http: the base URL without credentials, ending with ``/``; folder: its absolute path.
    authorization : str or None
        The ``Authorization`` header value for credentials in the URL (never shown).
    """

    kind: str
    location: str
    authorization: str | None = field(default=None, repr=False)

    @property
    def shown(self) -> str:
        """What messages and the licence file say the files came from."""
        return self.location

    def url(self, path: str) -> str:
        """URL of registry path ``path`` (http sources)."""
        return self.location + quote(path, safe=_PATH_SAFE)

    def candidates(self, path: str, local: str, name: str) -> list[Path]:
        """Files of a folder source that may hold registry path ``path`` (local name ``local``
        of data set ``name``), in the order tried."""
        root = Path(self.location)
        out = [root / path, root / name / local, root / local, root / Path(path).name]
        return list(dict.fromkeys(out))


def _basic(user: str, password: str) -> str:
    token = base64.b64encode(f"{unquote(user)}:{unquote(password)}".encode("utf-8")).decode("ascii")
    return f"Basic {token}"


def parse_source(value: str, origin: str) -> Source:
    """The :class:`Source` of base URL or folder ``value``; ``origin`` names where it came from
    (``$SDTG_DATA_MIRROR``, ``--base-url``, a registry file) in the one-line refusal."""
    text = str(value).strip()
    m = _SCHEME.match(text)
    scheme = m.group(1).lower() if m and text[m.end():m.end() + 2] == "//" else None
    if scheme is None:                                   # a plain local path
        return _folder(Path(text).expanduser(), origin, text)
    if scheme in ("http", "https"):
        parts = urlsplit(text)
        if parts.query or parts.fragment:
            raise DatasetError(f"{origin} = {public_url(text)}?...: a base URL cannot have a query or a "
                               "fragment (file paths are appended to it); expected " + ACCEPTED)
        if "@" in parts.path:
            raise DatasetError(f"{origin} = {public_url(text)}: '@' after the host; percent-encode '/' and "
                               "'@' in a user name or password (%2F, %40)")
        try:
            host, _ = parts.hostname, parts.port
        except ValueError:
            host = None
        if not host:
            raise DatasetError(f"{origin} = {public_url(text)}: no host name or a bad port; expected {ACCEPTED}")
        auth = None
        if parts.username is not None or parts.password is not None:
            auth = _basic(parts.username or "", parts.password or "")
        location = public_url(text).replace("***@", "", 1)
        return Source("http", location if location.endswith("/") else location + "/", auth)
    if scheme == "file":
        parts = urlsplit(text)
        if parts.netloc not in ("", "localhost"):
            raise DatasetError(f"{origin} = {public_url(text)}: a file:// URL must name a local folder "
                               "(file:///path or file://localhost/path); expected " + ACCEPTED)
        return _folder(Path(unquote(parts.path)), origin, public_url(text))
    raise DatasetError(f"{origin} = {public_url(text)}: {scheme}:// is not supported; expected {ACCEPTED}")


def _folder(path: Path, origin: str, shown: str) -> Source:
    if not path.is_dir():
        raise DatasetError(f"{origin} = {shown}: no such folder; expected {ACCEPTED}")
    return Source("folder", str(path.resolve()))
