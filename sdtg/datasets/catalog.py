"""The registry of public motion data sets: TOML data files, not code.

A data set is one ``<name>.toml`` (see ``registry/bandai_dataset1_walk.toml``): a base URL pinned
to a commit, the licence and attribution, and its files as ``sha256  path`` lines (a
``checksums`` file beside the TOML, or an inline ``[files]`` table ``path = "sha256"``). Paths are
relative to the base URL; locally a file is stored under its path below the paths' common folder
(for the Bandai takes: the file name), so every data set is a flat folder ``<root>/<name>/``.
A path is refused, never rewritten, unless it is plain: relative, ``/``-separated, with no
empty, ``.`` or ``..`` part, no backslash and no control character; so a local name can only
be a file below the data set's folder (:mod:`sdtg.datasets.storage` checks that again when it
writes). Optional size bounds: ``sizes`` names a file of ``bytes  path`` lines (a download is
cut off once it passes a file's size), and ``max_file_bytes`` bounds every file without one
(default :data:`DEFAULT_MAX_FILE_BYTES`).

The packaged registry is ``sdtg/datasets/registry/``. Users add their own data sets (or replace a
packaged one of the same name) with TOML files or folders of them named in ``$SDTG_DATASETS``
(``os.pathsep``-separated) or passed as ``extra``.
"""
from __future__ import annotations

import os
import posixpath
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from sdtg.datasets.errors import DatasetError
from sdtg.datasets.storage import RESERVED_NAMES, TEMP_PREFIX, is_reserved

#: Folder of the packaged registry files.
PACKAGED_REGISTRY = Path(__file__).resolve().parent / "registry"
#: Environment variable: extra registry files or folders, ``os.pathsep``-separated.
REGISTRY_ENV = "SDTG_DATASETS"

#: Largest file accepted when the registry gives no size for it (``max_file_bytes`` overrides).
DEFAULT_MAX_FILE_BYTES = 64 * 2**20

_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class License:
    """Licence and attribution of a data set (printed on fetch, stored beside the files)."""

    name: str
    url: str = ""
    attribution: str = ""
    citation: str = ""
    terms: str = ""

    def text(self) -> str:
        """Multi-line summary for ``LICENSE.txt`` and the console."""
        lines = [f"License: {self.name}" + (f" ({self.url})" if self.url else "")]
        for label, value in (("Attribution", self.attribution), ("Cite", self.citation), ("Terms", self.terms)):
            if value:
                lines.append(f"{label}: {value}")
        return "\n".join(lines)


@dataclass(frozen=True)
class DatasetSpec:
    """One registered data set.

    Attributes
    ----------
    name : str
        Also the folder name under a data root.
    base_url : str
        Ends with ``/``; a file's URL is ``base_url + path``.
    files : dict
        Local file name -> ``(path under base_url, sha256)``.
    license : License
    sizes : dict
        Local file name -> its size in bytes, for the files the registry gives one (``sizes``).
    max_file_bytes : int
        Bound on a file without a size.
    aliases, title, description, homepage, unit :
        Descriptive; ``unit`` (a name or metres per unit) is the files' length unit when known.
    source : Path
        The TOML file it was read from.
    """

    name: str
    base_url: str
    files: dict
    license: License
    aliases: tuple = ()
    title: str = ""
    description: str = ""
    homepage: str = ""
    unit: str | float | None = None
    source: Path | None = field(default=None, compare=False)
    sizes: dict = field(default_factory=dict)
    max_file_bytes: int = DEFAULT_MAX_FILE_BYTES

    def url(self, local: str, base_url: str | None = None) -> str:
        """URL of local file ``local``, under ``base_url`` (default the registry's)."""
        return _with_slash(base_url or self.base_url) + self.files[local][0]


def _with_slash(url: str) -> str:
    return url if url.endswith("/") else url + "/"


def read_checksums(path: Path) -> dict[str, str]:
    """``{path: sha256}`` from ``sha256  path`` lines (``#`` comments and blank lines skipped)."""
    out = {}
    for i, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split(None, 1)
        if len(parts) != 2 or not _SHA256.match(parts[0].lower()):
            raise DatasetError(f"{path}:{i}: expected 'sha256  path' (64 hex digits, spaces, a path); got {line!r}")
        digest, name = parts[0].lower(), parts[1].strip().lstrip("*")   # '*' marks binary mode in sha256sum
        if name in out:
            raise DatasetError(f"{path}:{i}: {name} is listed twice")
        out[name] = digest
    return out


def _path_parts(p: str, source: Path) -> list[str]:
    """The ``/``-separated parts of registry path ``p``; DatasetError unless it is plain."""
    bad = None
    if not p:
        bad = "is empty"
    elif p.startswith("/"):
        bad = "is absolute"
    elif "\\" in p:
        bad = "has a backslash"
    elif any(ord(c) < 32 or ord(c) == 127 for c in p):
        bad = "has a control character"
    elif any(part in ("", ".", "..") for part in p.split("/")):
        bad = "has an empty, '.' or '..' part"
    elif re.match(r"^[A-Za-z]:", p):
        bad = "starts with a drive letter"
    if bad:
        raise DatasetError(f"{source}: file path {p!r} {bad}; expected a relative path of plain "
                           "'/'-separated names below the base URL (refused, not rewritten)")
    return p.split("/")


def _local_names(paths: list[str], source: Path) -> dict[str, str]:
    """Local name of every path: its part below the paths' common folder (compared part by
    part, never as a string prefix)."""
    split = [_path_parts(p, source) for p in paths]
    common = split[0][:-1]
    for parts in split[1:]:
        n = 0
        while n < min(len(common), len(parts) - 1) and common[n] == parts[n]:
            n += 1
        common = common[:n]
    local = {"/".join(parts[len(common):]): p for parts, p in zip(split, paths)}
    for name, p in local.items():
        if is_reserved(name):
            raise DatasetError(f"{source}: file path {p!r} would be stored as {name!r}, a name sdtg.datasets "
                               f"uses itself ({', '.join(sorted(RESERVED_NAMES))}, {TEMP_PREFIX}*); rename it")
    folders = {"/".join(name.split("/")[:i]) for name in local for i in range(1, name.count("/") + 1)}
    clash = sorted(folders & set(local))
    if clash:
        raise DatasetError(f"{source}: {clash[0]!r} is both a file and the folder of another file")
    return local


def read_sizes(path: Path) -> dict[str, int]:
    """``{path: bytes}`` from ``bytes  path`` lines (``#`` comments and blank lines skipped)."""
    out = {}
    for i, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split(None, 1)
        if len(parts) != 2 or not parts[0].isdigit():
            raise DatasetError(f"{path}:{i}: expected 'bytes  path' (a whole number, spaces, a path); got {line!r}")
        if parts[1] in out:
            raise DatasetError(f"{path}:{i}: {parts[1]} is listed twice")
        out[parts[1]] = int(parts[0])
    return out


def _beside(toml: Path, key: str, name: str) -> Path:
    """File ``name`` that key ``key`` of registry file ``toml`` names: beside it or below its folder."""
    _path_parts(name, toml)
    folder = toml.parent.resolve()
    target = (folder / name).resolve()
    if os.path.commonpath([target, folder]) != str(folder):
        raise DatasetError(f"{toml}: {key} = {name!r} resolves outside the registry file's folder; expected a "
                           "file beside it")
    return target


def _printable(path: Path, key: str, value) -> None:
    """Text shown on the console and written to LICENSE.txt: no control characters (terminal escapes)."""
    if isinstance(value, str) and any((ord(c) < 32 and c not in "\n\t") or 127 <= ord(c) < 160 for c in value):
        raise DatasetError(f"{path}: {key} has a control character; expected plain text")


def _check_base_url(base_url: str, path: Path) -> None:
    """A registry's base URL: http(s), no query or fragment (file paths are appended to it)."""
    from urllib.parse import urlsplit

    from sdtg.datasets.sources import public_url

    shown = public_url(base_url)
    if not re.match(r"^https?://", base_url, re.IGNORECASE):
        raise DatasetError(f"{path}: base_url {shown!r} must be an http:// or https:// URL (a local folder "
                           "or a file:// URL can be given as a mirror: --base-url or $SDTG_DATA_MIRROR)")
    try:
        parts = urlsplit(base_url)
        host = parts.hostname
        parts.port
    except ValueError:
        host = None
    if not host or parts.query or parts.fragment or "@" in parts.path:
        raise DatasetError(f"{path}: base_url {shown!r} must be http(s)://host[:port]/path/ with no query, "
                           "fragment or '@' after the host")


def read_spec(path) -> DatasetSpec:
    """The :class:`DatasetSpec` of one registry TOML file; a bad entry raises DatasetError."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise DatasetError(f"{path}: cannot read the registry file ({e})") from None

    def need(key, kind=str):
        v = doc.get(key)
        if not isinstance(v, kind) or not v:
            raise DatasetError(f"{path}: '{key}' must be a non-empty {kind.__name__}; got {v!r}")
        return v

    name, base_url = need("name"), need("base_url")
    if not _NAME.match(name):
        raise DatasetError(f"{path}: name {name!r} must be letters, digits, '_', '-' or '.' (it names a folder)")
    _check_base_url(base_url, path)
    checksums = {}
    if "checksums" in doc:
        checksums.update(read_checksums(_beside(path, "checksums", need("checksums"))))
    inline = doc.get("files", {})
    if not isinstance(inline, dict):
        raise DatasetError(f"{path}: [files] must be a table of path = \"sha256\"")
    for p, digest in inline.items():
        if not isinstance(digest, str) or not _SHA256.match(digest.lower()):
            raise DatasetError(f"{path}: files.{p} must be a sha256 (64 hex digits); got {digest!r}")
        checksums[p] = digest.lower()
    if not checksums:
        raise DatasetError(f"{path}: no files: give 'checksums = \"<file of sha256  path lines>\"' or a [files] table")
    local = _local_names(sorted(checksums), path)
    sizes = read_sizes(_beside(path, "sizes", need("sizes"))) if "sizes" in doc else {}
    unlisted = sorted(set(sizes) - set(checksums))
    if unlisted:
        raise DatasetError(f"{path}: sizes lists {unlisted[0]!r}, which has no checksum")
    max_bytes = doc.get("max_file_bytes", DEFAULT_MAX_FILE_BYTES)
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 1:
        raise DatasetError(f"{path}: max_file_bytes must be a whole number of bytes >= 1; got {max_bytes!r}")
    lic = doc.get("license")
    if not isinstance(lic, dict) or not lic.get("name"):
        raise DatasetError(f"{path}: a [license] table with at least 'name' is required (shown on every fetch)")
    unknown = set(lic) - {"name", "url", "attribution", "citation", "terms"}
    if unknown:
        raise DatasetError(f"{path}: unknown [license] keys {sorted(unknown)}; allowed: name, url, attribution, citation, terms")
    aliases = doc.get("aliases", [])
    if not isinstance(aliases, list) or not all(isinstance(a, str) and _NAME.match(a) for a in aliases):
        raise DatasetError(f"{path}: aliases must be a list of names; got {aliases!r}")
    for key in ("title", "description", "homepage"):
        _printable(path, key, doc.get(key, ""))
    for key, value in lic.items():
        _printable(path, f"license.{key}", value)
    return DatasetSpec(
        name=name, base_url=_with_slash(base_url),
        files={n: (p, checksums[p]) for n, p in sorted(local.items())},
        license=License(**{k: str(v) for k, v in lic.items()}),
        aliases=tuple(aliases), title=str(doc.get("title", "")), description=str(doc.get("description", "")),
        homepage=str(doc.get("homepage", "")), unit=doc.get("unit"), source=path,
        sizes={n: sizes[p] for n, p in local.items() if p in sizes}, max_file_bytes=max_bytes)


def _toml_files(entry: Path) -> list[Path]:
    if entry.is_dir():
        return sorted(entry.glob("*.toml"))
    if entry.is_file():
        return [entry]
    raise DatasetError(f"registry {entry} does not exist (from ${REGISTRY_ENV} or --registry); "
                       "expected a .toml file or a folder of them")


def registry(extra=()) -> dict[str, DatasetSpec]:
    """Every registered data set by name: the packaged ones, then ``$SDTG_DATASETS``, then ``extra``.

    A later entry with the same name replaces an earlier one (a user can re-pin a data set).
    """
    entries = [PACKAGED_REGISTRY]
    env = os.environ.get(REGISTRY_ENV, "")
    entries += [Path(p).expanduser() for p in env.split(os.pathsep) if p]
    entries += [Path(p).expanduser() for p in extra]
    specs: dict[str, DatasetSpec] = {}
    for entry in entries:
        for f in _toml_files(entry):
            spec = read_spec(f)
            specs[spec.name] = spec
    return specs


def get_spec(name: str, extra=()) -> DatasetSpec:
    """The data set called ``name`` (or one of its aliases)."""
    specs = registry(extra)
    if name in specs:
        return specs[name]
    for spec in specs.values():
        if name in spec.aliases:
            return spec
    shown = ", ".join(f"{s.name} ({', '.join(s.aliases)})" if s.aliases else s.name for s in specs.values())
    raise DatasetError(f"no data set named {name!r}; registered: {shown} "
                       f"(add one with a TOML file in ${REGISTRY_ENV}; see `python -m sdtg.datasets list`)")
