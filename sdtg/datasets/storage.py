"""Writing inside one data folder only: temporary files, atomic commits, the lock.

Everything a fetch writes goes through :class:`DataFolder`, which holds the folder open as a
directory descriptor and works relative to it (``openat`` and friends, POSIX):

- a temporary file is created with ``O_CREAT | O_EXCL | O_NOFOLLOW`` under a random name with
  the prefix :data:`TEMP_PREFIX`, which this module owns: nothing planted in the folder (a
  symbolic link to elsewhere, a file of the same name) is followed or overwritten, and a
  killed fetch's leftovers are recognisable, so cleanup deletes those and nothing else;
- a verified file lands by ``rename`` into its local name; every folder on the way is entered
  with ``O_NOFOLLOW``, so a symbolic link in the data folder cannot send a write elsewhere, and
  the landed file's resolved path is checked to be inside the folder;
- the lock file is opened with ``O_NOFOLLOW`` and must be a regular file.

Files are created with mode ``0o666`` less the umask (``0644`` under the usual ``022``), like
any file the user writes, not ``0600`` as :func:`tempfile.mkstemp` would leave them.
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import stat
import time
from pathlib import Path

from sdtg.datasets.errors import DatasetError

#: Written beside the files of a fetched data set.
LICENSE_FILE = "LICENSE.txt"
#: The lock file of a data folder (``fcntl.flock``).
LOCK_FILE = ".lock"
#: Prefix of this module's temporary files; registry files may not start with it.
TEMP_PREFIX = ".sdtg-part-"
#: Local names a registry file may not use: this module's own files.
RESERVED_NAMES = frozenset({LICENSE_FILE, LOCK_FILE})

_TEMP_NAME = re.compile(re.escape(TEMP_PREFIX) + r"[0-9a-f]{16}\Z")
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_DIRECTORY = getattr(os, "O_DIRECTORY", 0)


def is_reserved(local: str) -> bool:
    """True if local name ``local`` would collide with a file this module writes itself."""
    first = local.split("/", 1)[0]
    return local in RESERVED_NAMES or first.startswith(TEMP_PREFIX)


class DataFolder:
    """One data folder, opened for writing inside it only (see the module docstring).

    Parameters
    ----------
    path : path
        Created (with its parents) if missing. A data folder that is itself a symbolic link is
        used where it points (the user chose it); links *inside* it are never followed.
    """

    def __init__(self, path):
        if not _NOFOLLOW or os.open not in os.supports_dir_fd:
            raise DatasetError("sdtg.datasets writes data folders on POSIX systems only "
                               "(it needs O_NOFOLLOW and directory descriptors)")
        self.path = Path(path)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self.fd = os.open(self.path, os.O_RDONLY | _DIRECTORY | _CLOEXEC)
        except OSError as e:
            raise DatasetError(f"cannot create {self.path} ({e.strerror}); set $SDTG_DATA_DIR or --dest "
                               "to a writable folder") from None
        self.real = os.path.realpath(self.path)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> "DataFolder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the lock -----------------------------------------------------------------------------------

    @contextlib.contextmanager
    def locked(self, deadline: float):
        """Hold ``fcntl.flock`` on :data:`LOCK_FILE` (exclusive), waiting until ``deadline``
        (``time.monotonic()``) at most."""
        import fcntl

        try:
            fd = os.open(LOCK_FILE, os.O_RDONLY | os.O_CREAT | _NOFOLLOW | _CLOEXEC, 0o666, dir_fd=self.fd)
        except OSError as e:
            what = "is a symbolic link" if e.errno == errno.ELOOP else f"cannot be opened ({e.strerror})"
            raise DatasetError(f"{self.path / LOCK_FILE} {what}: refusing to use it as the lock "
                               "(remove it and fetch again)") from None
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise DatasetError(f"{self.path / LOCK_FILE} is not a regular file: refusing to use it "
                                   "as the lock (remove it and fetch again)")
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() >= deadline:
                        raise DatasetError(f"another process holds {self.path / LOCK_FILE} (it is fetching "
                                           "the same data set) past this fetch's time limit; try again "
                                           "later") from None
                    time.sleep(0.05)
            try:
                yield
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    # -- temporary files ----------------------------------------------------------------------------

    def temp_file(self):
        """A new temporary file in the folder: ``(name, binary file object)``."""
        for _ in range(100):
            name = TEMP_PREFIX + secrets.token_hex(8)
            try:
                fd = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, 0o666,
                             dir_fd=self.fd)
            except FileExistsError:
                continue
            return name, os.fdopen(fd, "wb")
        raise DatasetError(f"cannot create a temporary file in {self.path}")    # pragma: no cover

    def discard(self, name: str) -> None:
        """Delete this module's temporary file ``name`` (if it is one)."""
        if _TEMP_NAME.match(name):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(name, dir_fd=self.fd)

    def remove_stale_temps(self) -> list[str]:
        """Delete a killed fetch's temporary files (this module's prefix only); their names."""
        gone = []
        for name in os.listdir(self.fd):
            if _TEMP_NAME.match(name):
                self.discard(name)
                gone.append(name)
        return gone

    # -- landing a file -----------------------------------------------------------------------------

    def _parent_fd(self, parts: list[str]) -> int:
        """Descriptor of the folder ``parts`` below this one, made if missing, never through a link."""
        fd = os.dup(self.fd)
        try:
            for i, part in enumerate(parts):
                with contextlib.suppress(FileExistsError):
                    os.mkdir(part, 0o777, dir_fd=fd)
                try:
                    sub = os.open(part, os.O_RDONLY | _DIRECTORY | _NOFOLLOW | _CLOEXEC, dir_fd=fd)
                except OSError:
                    where = self.path.joinpath(*parts[:i + 1])
                    raise DatasetError(f"{where} is a symbolic link or not a folder: refusing to write "
                                       "through it (remove it and fetch again)") from None
                os.close(fd)
                fd = sub
            return fd
        except BaseException:
            os.close(fd)
            raise

    def commit(self, temp: str, local: str) -> Path:
        """Move temporary file ``temp`` to local name ``local`` (a relative ``/``-path); its path.

        The rename replaces whatever is at ``local`` (a symbolic link included: the link, not
        its target). Raises DatasetError if the landed file resolves outside the folder.
        """
        *parents, leaf = local.split("/")
        parent = self._parent_fd(parents)
        try:
            try:
                os.replace(temp, leaf, src_dir_fd=self.fd, dst_dir_fd=parent)
            except OSError as e:
                self.discard(temp)
                raise DatasetError(f"cannot store {self.path / local} ({e.strerror})") from None
            target = self.path / local
            real = os.path.realpath(target)
            if os.path.commonpath([real, self.real]) != self.real:        # pragma: no cover (guarded above)
                os.unlink(leaf, dir_fd=parent)
                raise DatasetError(f"{target} resolves to {real}, outside {self.real}: refused")
            return target
        finally:
            os.close(parent)

    def write_text(self, local: str, text: str) -> Path:
        """Write ``text`` (UTF-8) to local name ``local`` by a temporary file and a rename."""
        name, f = self.temp_file()
        try:
            with f:
                f.write(text.encode("utf-8"))
        except BaseException:
            self.discard(name)
            raise
        return self.commit(name, local)
