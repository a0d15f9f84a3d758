"""Fetching a registered data set: verified, bounded, confined to its folder, offline once cached.

Layout: a *data root* holds one folder per data set, ``<root>/<name>/<file>`` (the files'
local names, see :mod:`sdtg.datasets.catalog`), plus ``LICENSE.txt`` beside them. The cache
(``$SDTG_DATA_DIR``, else the platform's user cache dir, ``pooch.os_cache("sdtg")``) is such a
root, and so is any folder laid out the same way (the project's shared ``data/mocap``), so
:func:`locate` finds a data set wherever it already is.

A file whose SHA-256 matches the registry is used without a request. A missing or mismatching
one is copied from the source (:mod:`sdtg.datasets.sources`: the registry's http(s) base URL, or
a mirror: another URL, a ``file://`` URL or a local folder) into a temporary file of the data
folder, hashed as it arrives, and renamed over its local name only if its size and digest are
the registry's (:mod:`sdtg.datasets.storage`: nothing is written outside the folder or through
a link in it). Each file is requested once per attempt; a checksum mismatch is refused at once
(no second request), network errors are tried ``retries`` more times. Bounds
(:mod:`sdtg.datasets.transfer`): a file's size (the registry's ``sizes``, else
``max_file_bytes``), a stall timeout per read, a floor on the average rate (a trickle is stopped
within one stall timeout) and a time limit for the whole call, which also
bounds how long the lock (``fcntl.flock`` on ``<folder>/.lock``: two processes fetching the
same data set download each file once) is held or waited for. Errors are one line; no URL in
them, in the console or in ``LICENSE.txt`` carries credentials (:func:`~sdtg.datasets.sources.public_url`).
"""
from __future__ import annotations

import hashlib
import os
import sys
import time
from pathlib import Path

import pooch

from sdtg.datasets import transfer
from sdtg.datasets.catalog import DatasetSpec, get_spec
from sdtg.datasets.errors import DatasetError
from sdtg.datasets.sources import ACCEPTED, Source, parse_source
from sdtg.datasets.storage import LICENSE_FILE, DataFolder

#: Environment variable: the data root downloads go to (default ``pooch.os_cache("sdtg")``).
DATA_DIR_ENV = "SDTG_DATA_DIR"
#: Environment variable: a base URL or local folder that replaces every data set's registered
#: base URL (a mirror).
MIRROR_ENV = "SDTG_DATA_MIRROR"
#: Seconds without a byte before a server counts as stalled (or, connecting, unreachable).
STALL_TIMEOUT_S = 30.0
#: Bytes/s a download must average from ``STALL_TIMEOUT_S`` seconds on (a trickling server is
#: stopped then, not at the time limit).
MIN_RATE_BYTES_S = 1000.0
#: Seconds a whole :func:`fetch` call may take (waiting for the lock included).
TIME_LIMIT_S = 900.0
#: Bytes a response may pass a file's registered size by before it is cut off.
SIZE_MARGIN_BYTES = 4096

def data_dir() -> Path:
    """The data root of downloads: ``$SDTG_DATA_DIR``, else the platform's user cache dir."""
    env = os.environ.get(DATA_DIR_ENV)
    return Path(env).expanduser() if env else Path(pooch.os_cache("sdtg"))


def _spec(name_or_spec, extra=()) -> DatasetSpec:
    return name_or_spec if isinstance(name_or_spec, DatasetSpec) else get_spec(name_or_spec, extra)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def problems(spec: DatasetSpec, folder) -> dict[str, str]:
    """Files of ``spec`` that ``folder`` lacks or holds with another checksum: name -> what."""
    folder = Path(folder)
    out = {}
    for local, (_, digest) in spec.files.items():
        p = folder / local
        if not p.is_file():
            out[local] = "missing"
        elif _sha256(p) != digest:
            out[local] = "checksum mismatch"
    return out


def locate(name_or_spec, roots, extra=()) -> Path | None:
    """The first ``<root>/<name>`` of ``roots`` holding every file of the data set, verified.

    No network. Roots that do not exist are skipped.
    """
    spec = _spec(name_or_spec, extra)
    for root in roots:
        if root is None:
            continue
        folder = Path(root).expanduser() / spec.name
        if folder.is_dir() and not problems(spec, folder):
            return folder
    return None


def file_limit(spec: DatasetSpec, local: str) -> int:
    """Most bytes accepted for file ``local``: its registered size plus :data:`SIZE_MARGIN_BYTES`,
    else the data set's ``max_file_bytes``."""
    size = spec.sizes.get(local)
    return size + SIZE_MARGIN_BYTES if size is not None else spec.max_file_bytes


def _source(spec: DatasetSpec, base_url: str | None) -> Source:
    if base_url:
        return parse_source(base_url, "base_url (--base-url)")
    mirror = os.environ.get(MIRROR_ENV, "").strip()
    if mirror:
        return parse_source(mirror, f"${MIRROR_ENV}")
    return parse_source(spec.base_url, f"base_url of {spec.source}")


def _write_license(spec: DatasetSpec, folder: DataFolder, source: Source) -> None:
    text = "\n".join([
        f"{spec.title or spec.name}",
        f"Data set '{spec.name}' of sdtg.datasets, fetched from {source.shown}",
        *([f"Source: {spec.homepage}"] if spec.homepage else []),
        spec.license.text(), ""])
    folder.write_text(LICENSE_FILE, text)


def _say(quiet: bool, message: str) -> None:
    if not quiet:
        print(message, file=sys.stderr, flush=True)


class _Missing(Exception):
    """A folder source lacks a file (not a network error: no retry)."""

    def __init__(self, message: str, local: str, tried: list[str]):
        super().__init__(message)
        self.local, self.tried = local, tried


class _Refused(DatasetError):
    """A file whose size or checksum is not the registry's: refused, not stored, never retried."""

    def __init__(self, message: str, local: str, where: str, found: str):
        super().__init__(message)
        self.local, self.where, self.found = local, where, found


def _copy_one(spec: DatasetSpec, local: str, source: Source, out, deadline: float,
              stall_timeout: float, min_rate: float) -> tuple[str, int, str]:
    """Copy file ``local`` from ``source`` into ``out``: ``(where from, bytes, sha256)``."""
    path = spec.files[local][0]
    limit = file_limit(spec, local)
    if source.kind == "http":
        url = source.url(path)
        n, digest = transfer.from_http(url, source.authorization, out, limit=limit, deadline=deadline,
                                       stall_timeout=stall_timeout, min_rate=min_rate)
        return url, n, digest
    tried = source.candidates(path, local, spec.name)
    for candidate in tried:
        if candidate.is_file():
            n, digest = transfer.from_file(candidate, out, limit=limit, deadline=deadline)
            return str(candidate), n, digest
    shown = [str(p.relative_to(source.location)) for p in tried]
    raise _Missing(f"{local} is not in the mirror folder {source.location} (looked for {', '.join(shown)})",
                   local, shown)


def _download(spec: DatasetSpec, local: str, source: Source, folder: DataFolder, *, deadline: float,
              stall_timeout: float, min_rate: float, retries: int) -> int:
    """Fetch, check and store one file; its size. Raises ``transfer.TransferError``, ``_Missing``
    or ``_Refused`` (a size or checksum refusal, a DatasetError)."""
    expected_size = spec.sizes.get(local)
    digest = spec.files[local][1]
    for attempt in range(retries + 1):
        name, out = folder.temp_file()
        try:
            with out:
                where, n, got = _copy_one(spec, local, source, out, deadline, stall_timeout, min_rate)
        except transfer.TransferError as e:
            folder.discard(name)
            if e.transient and attempt < retries and time.monotonic() < deadline:
                time.sleep(min(0.5 * (attempt + 1), max(0.0, deadline - time.monotonic())))
                continue
            raise
        except BaseException:
            folder.discard(name)
            raise
        if expected_size is not None and n != expected_size:
            folder.discard(name)
            raise _Refused(f"{spec.name}: {where} has {n} bytes, the registry ({spec.source}) expects "
                           f"{expected_size}: refused, not stored (truncated, a wrong mirror, or the file "
                           "changed upstream)", local, where, f"{n} bytes, not {expected_size}")
        if got != digest:
            folder.discard(name)
            raise _Refused(f"{spec.name}: {where} has sha256 {got}, the registry ({spec.source}) expects "
                           f"{digest}: refused, not stored (a wrong mirror, or the file changed upstream)", local,
                           where, f"sha256 {got[:12]}..., not {digest[:12]}...")
        folder.commit(name, local)
        return n
    raise AssertionError("unreachable")      # pragma: no cover (the loop returns or raises)


def _hint(error: Exception, time_limit: float) -> str:
    """What to do about a failed transfer."""
    mirror = f"give a mirror (--base-url, ${MIRROR_ENV}: {ACCEPTED}) or a folder that holds the files"
    if isinstance(error, (transfer.TooLarge, transfer.WriteFailed)):
        return "refused, not stored"
    if isinstance(error, transfer.TimeLimit):
        return f"the whole fetch may take {time_limit:g} s (time_limit=, --time-limit); try again, or {mirror}"
    if isinstance(error, (transfer.Stalled, transfer.Truncated, transfer.TooSlow)):
        return f"try again, or {mirror}"
    return f"connect to the network, or {mirror}"


def _named(items: list[str], most: int = 6) -> str:
    return ", ".join(items[:most]) + (f" and {len(items) - most} more" if len(items) > most else "")


def _folder_report(spec: DatasetSpec, source: Source, unusable: list[Exception], n_todo: int, path: Path) -> str:
    """One line: which files a mirror folder lacks or holds with another size or checksum, what was stored,
    and what to do."""
    missing = [e for e in unusable if isinstance(e, _Missing)]
    wrong = [e for e in unusable if isinstance(e, _Refused)]
    parts = []
    if len(missing) == 1 and not wrong:
        parts.append(str(missing[0]))
    elif missing:
        first = missing[0]
        layouts = ", ".join(dict.fromkeys(t.replace(first.local, "<file>") for t in first.tried))
        parts.append(f"{len(missing)} {'file is' if len(missing) == 1 else 'files are'} not in the mirror folder "
                     f"{source.location} (looked for each as {layouts}): {_named([e.local for e in missing])}")
    if wrong:
        parts.append(f"{len(wrong)} {'file has' if len(wrong) == 1 else 'files have'} another size or checksum "
                     f"than the registry's ({spec.source}), refused, not stored: "
                     + _named([f"{e.where} ({e.found})" for e in wrong], 3))
    stored = n_todo - len(unusable)
    return (f"cannot fetch data set {spec.name}: {'; '.join(parts)}; {len(unusable)} of {len(spec.files)} files "
            f"not in {path}" + (f" (the other {stored} verified and stored)" if stored else "")
            + f"; put the registered files into {source.location} (flat, by file name, is enough), or leave the "
              f"mirror out (no --base-url or ${MIRROR_ENV}) to download them")


def fetch(name, dest=None, base_url: str | None = None, *, search=(), retries: int = 2, extra=(),
          quiet: bool = False, time_limit: float = TIME_LIMIT_S, stall_timeout: float = STALL_TIMEOUT_S,
          min_rate: float = MIN_RATE_BYTES_S) -> Path:
    """The folder holding every file of data set ``name``, verified; downloads what is missing.

    Parameters
    ----------
    name : str or DatasetSpec
        A registered name or alias (:func:`sdtg.datasets.registry`).
    dest : path, optional
        Data root to download into; default :func:`data_dir`. Files go to ``<dest>/<name>/``.
    base_url : str, optional
        Replaces the registered base URL (a mirror): an http(s) URL (paths under it stay the
        registry's), a ``file://`` URL or a local folder (the registry's layout, a data root,
        or a flat folder of the files). Default ``$SDTG_DATA_MIRROR``, else the registry's.
    search : sequence of paths
        Other data roots to use as they are if they already hold the verified data set
        (read only, e.g. a shared folder); checked after ``dest``.
    retries : int, default 2
        Further attempts per file after a network error (a checksum mismatch is never retried).
    extra : sequence of paths
        Extra registry files or folders.
    quiet : bool
        Do not print the licence and the download summary (stderr).
    time_limit : float
        Seconds the whole call may take, waiting for another process's lock included (a read
        in progress may overrun it by up to ``stall_timeout``).
    stall_timeout : float
        Seconds without a byte before a server counts as stalled.
    min_rate : float
        Bytes/s a download must average from ``stall_timeout`` seconds into it on (0: no floor).

    Returns
    -------
    Path
        ``<dest>/<name>`` or the folder found in ``search``.

    Raises
    ------
    DatasetError
        One line: the data set is unknown, the base URL is not supported, the server is
        unreachable, answers with an error, stalls, trickles, truncates a body or passes the time limit
        (naming the URL without credentials and how many files are missing), or a download has
        the wrong size or checksum (refused, nothing stored). From a mirror folder (offline), every
        file it lacks and every file it holds with another size or checksum are named at once,
        with the folder; the files that were right are stored.
    """
    spec = _spec(name, extra)
    root = Path(dest).expanduser() if dest is not None else data_dir()
    path = root / spec.name
    found = locate(spec, [root, *search])
    if found is not None:
        return found
    source = _source(spec, base_url)
    deadline = time.monotonic() + float(time_limit)
    with DataFolder(path) as folder, folder.locked(deadline):
        folder.remove_stale_temps()
        todo = problems(spec, path)             # again: another process may have fetched meanwhile
        if todo:
            size = 0
            t0 = time.perf_counter()
            _say(quiet, f"fetching {spec.name}: {len(todo)} of {len(spec.files)} files from {source.shown} "
                        f"into {path}")
            unusable: list[Exception] = []      # a mirror folder's missing and mismatching files, all named at once
            for i, local in enumerate(sorted(todo)):
                try:
                    size += _download(spec, local, source, folder, deadline=deadline,
                                      stall_timeout=stall_timeout, min_rate=min_rate, retries=retries)
                except (_Missing, _Refused) as e:
                    if source.kind != "folder":
                        raise       # a server's wrong file: refused at once, no further request
                    unusable.append(e)
                except transfer.TransferError as e:
                    raise DatasetError(f"cannot fetch data set {spec.name}: {e}; {len(todo) - i} of "
                                       f"{len(spec.files)} files not in {path}; {_hint(e, time_limit)}") from None
            if unusable:
                raise DatasetError(_folder_report(spec, source, unusable, len(todo), path))
            _say(quiet, f"fetched {spec.name}: {len(todo)} files, {size / 1e6:.1f} MB in "
                        f"{time.perf_counter() - t0:.1f} s")
            _say(quiet, spec.license.text())
        if not (path / LICENSE_FILE).is_file() or todo:
            _write_license(spec, folder, source)
    return path
