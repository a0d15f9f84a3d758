"""Fetching a registered data set with pooch: verified, cached, offline once cached.

Layout: a *data root* holds one folder per data set, ``<root>/<name>/<file>`` (the files'
local names, see :mod:`sdtg.datasets.catalog`), plus ``LICENSE.txt`` beside them. The cache
(``$SDTG_DATA_DIR``, else the platform's user cache dir, ``pooch.os_cache("sdtg")``) is such a
root, and so is any folder laid out the same way (the project's shared ``data/mocap``), so
:func:`locate` finds a data set wherever it already is.

What pooch gives: a file whose SHA-256 matches the registry is used without a request; a missing
or mismatching one (a partial or corrupted download) is downloaded again into a temporary file in
the same folder, checked, then moved over the old name (an atomic rename on one file system), so
no reader ever sees a partial file and a download with the wrong checksum is never stored.
What it does not give, added here: a lock (``fcntl.flock`` on ``<folder>/.lock``, POSIX) so that
two processes fetching the same data set download each file once, one-line errors, and the
licence.
"""
from __future__ import annotations

import contextlib
import os
import re
import sys
import time
from pathlib import Path
from urllib.parse import urlsplit

import pooch

from sdtg.datasets.errors import DatasetError
from sdtg.datasets.catalog import DatasetSpec, get_spec

#: Environment variable: the data root downloads go to (default ``pooch.os_cache("sdtg")``).
DATA_DIR_ENV = "SDTG_DATA_DIR"
#: Environment variable: a base URL that replaces every data set's registered one (a mirror).
MIRROR_ENV = "SDTG_DATA_MIRROR"
#: Written beside the files of a fetched data set.
LICENSE_FILE = "LICENSE.txt"
#: Seconds before a silent server counts as unreachable.
TIMEOUT_S = 30


def data_dir() -> Path:
    """The data root of downloads: ``$SDTG_DATA_DIR``, else the platform's user cache dir."""
    env = os.environ.get(DATA_DIR_ENV)
    return Path(env).expanduser() if env else Path(pooch.os_cache("sdtg"))


def _spec(name_or_spec, extra=()) -> DatasetSpec:
    return name_or_spec if isinstance(name_or_spec, DatasetSpec) else get_spec(name_or_spec, extra)


def problems(spec: DatasetSpec, folder) -> dict[str, str]:
    """Files of ``spec`` that ``folder`` lacks or holds with another checksum: name -> what."""
    folder = Path(folder)
    out = {}
    for local, (_, digest) in spec.files.items():
        p = folder / local
        if not p.is_file():
            out[local] = "missing"
        elif pooch.file_hash(str(p)) != digest:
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


@contextlib.contextmanager
def _locked(folder: Path):
    """Exclusive lock on ``folder/.lock`` for the duration (POSIX; elsewhere none is needed for
    correctness, since every file lands by atomic rename, only to avoid double downloads)."""
    try:
        import fcntl
    except ImportError:        # Windows
        yield
        return
    with open(folder / ".lock", "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _reason(error: Exception) -> str:
    """A short reason from a requests exception (its message nests the whole retry chain)."""
    text = str(error)
    m = re.search(r"\[Errno -?\d+\][^'\")]*", text) or re.search(r"(Read timed out|timed out)", text)
    return m.group(0).strip() if m else type(error).__name__


def _downloader(url: str, progressbar: bool):
    if urlsplit(url).scheme in ("http", "https"):
        return pooch.HTTPDownloader(progressbar=progressbar, timeout=TIMEOUT_S)
    return pooch.choose_downloader(url, progressbar=progressbar)


def _write_license(spec: DatasetSpec, folder: Path, base_url: str) -> None:
    text = "\n".join([
        f"{spec.title or spec.name}",
        f"Data set '{spec.name}' of sdtg.datasets, fetched from {base_url}",
        *([f"Source: {spec.homepage}"] if spec.homepage else []),
        spec.license.text(), ""])
    tmp = folder / f".{LICENSE_FILE}.{os.getpid()}"
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, folder / LICENSE_FILE)


def _say(quiet: bool, message: str) -> None:
    if not quiet:
        print(message, file=sys.stderr, flush=True)


def fetch(name, dest=None, base_url: str | None = None, *, search=(), retries: int = 2,
          extra=(), progressbar: bool = False, quiet: bool = False) -> Path:
    """The folder holding every file of data set ``name``, verified; downloads what is missing.

    Parameters
    ----------
    name : str or DatasetSpec
        A registered name or alias (:func:`sdtg.datasets.registry`).
    dest : path, optional
        Data root to download into; default :func:`data_dir`. Files go to ``<dest>/<name>/``.
    base_url : str, optional
        Replaces the registered base URL (a mirror; paths under it stay the registry's).
        Default ``$SDTG_DATA_MIRROR``, else the registry's.
    search : sequence of paths
        Other data roots to use as they are if they already hold the verified data set
        (read only, e.g. a shared folder); checked after ``dest``.
    retries : int, default 2
        Further attempts per file after a network error or a checksum mismatch.
    extra : sequence of paths
        Extra registry files or folders.
    progressbar : bool
        pooch's progress bar (needs tqdm).
    quiet : bool
        Do not print the licence and the download summary (stderr).

    Returns
    -------
    Path
        ``<dest>/<name>`` or the folder found in ``search``.

    Raises
    ------
    DatasetError
        One line: the data set is unknown, the server is unreachable or answers with an error
        (naming the URL and how many files are missing), or a download does not match its
        registered checksum (refused, nothing stored).
    """
    spec = _spec(name, extra)
    root = Path(dest).expanduser() if dest is not None else data_dir()
    folder = root / spec.name
    found = locate(spec, [root, *search])
    if found is not None:
        return found
    base = base_url or os.environ.get(MIRROR_ENV) or spec.base_url
    base = base if base.endswith("/") else base + "/"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DatasetError(f"cannot create {folder} for data set {spec.name} ({e.strerror}); "
                           f"set ${DATA_DIR_ENV} or --dest to a writable folder") from None
    pooch.get_logger().setLevel("WARNING")        # our own one summary line instead of one per file
    pup = pooch.create(path=folder, base_url=base, retry_if_failed=retries,
                       registry={n: f"sha256:{d}" for n, (_, d) in spec.files.items()},
                       urls={n: spec.url(n, base) for n in spec.files})
    with _locked(folder):
        for stale in folder.glob("tmp*"):          # a killed download's temporary file (pooch's prefix)
            if stale.name not in spec.files and stale.is_file():
                stale.unlink(missing_ok=True)
        todo = problems(spec, folder)             # again: another process may have fetched meanwhile
        if todo:
            size = 0
            t0 = time.perf_counter()
            _say(quiet, f"fetching {spec.name}: {len(todo)} of {len(spec.files)} files from {base} into {folder}")
            for i, local in enumerate(sorted(todo)):
                url = pup.get_url(local)
                try:
                    pup.fetch(local, downloader=_downloader(url, progressbar))
                except ValueError as e:       # pooch: the downloaded file's hash differs
                    got = re.search(r"but got ([0-9a-f]{64})", str(e))
                    raise DatasetError(
                        f"{spec.name}: {url} has sha256 {got.group(1) if got else '?'}, the registry "
                        f"({spec.source}) expects {spec.files[local][1]}: refused, not stored "
                        "(a wrong mirror, or the file changed upstream)") from None
                except Exception as e:        # requests' ConnectionError, Timeout, HTTPError ...
                    status = getattr(getattr(e, "response", None), "status_code", None)
                    what = (f"the server answered HTTP {status} for {url}" if status else
                            f"{urlsplit(url).netloc or url} is unreachable ({_reason(e)})")
                    raise DatasetError(
                        f"cannot fetch data set {spec.name}: {what}; {len(todo) - i} of {len(spec.files)} "
                        f"files not in {folder}. Connect to the network, or give a mirror (--base-url, "
                        f"${MIRROR_ENV}) or a folder that holds the files") from None
                size += (folder / local).stat().st_size
            _say(quiet, f"fetched {spec.name}: {len(todo)} files, {size / 1e6:.1f} MB in "
                        f"{time.perf_counter() - t0:.1f} s")
            _say(quiet, spec.license.text())
        if not (folder / LICENSE_FILE).is_file() or todo:
            _write_license(spec, folder, base)
    return folder
