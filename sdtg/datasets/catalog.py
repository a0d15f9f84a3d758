"""The registry of public motion data sets: TOML data files, not code.

A data set is one ``<name>.toml`` (see ``registry/bandai_dataset1_walk.toml``): a base URL pinned
to a commit, the licence and attribution, and its files as ``sha256  path`` lines (a
``checksums`` file beside the TOML, or an inline ``[files]`` table ``path = "sha256"``). Paths are
relative to the base URL; locally a file is stored under its path below the paths' common folder
(for the Bandai takes: the file name), so every data set is a flat folder ``<root>/<name>/``.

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

#: Folder of the packaged registry files.
PACKAGED_REGISTRY = Path(__file__).resolve().parent / "registry"
#: Environment variable: extra registry files or folders, ``os.pathsep``-separated.
REGISTRY_ENV = "SDTG_DATASETS"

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


def _local_names(paths: list[str], source: Path) -> dict[str, str]:
    """Local name of every path: its part below the paths' common folder."""
    for p in paths:
        if p.startswith("/") or ".." in p.split("/"):
            raise DatasetError(f"{source}: file path {p!r} must be relative and stay below the base URL")
    common = posixpath.dirname(paths[0]) if len(paths) == 1 else posixpath.commonpath(paths)
    cut = len(common) + 1 if common else 0
    return {p[cut:]: p for p in paths}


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
    if not re.match(r"^(https?|ftp|file)://", base_url):
        raise DatasetError(f"{path}: base_url {base_url!r} must be an http(s)://, ftp:// or file:// URL")
    checksums = {}
    if "checksums" in doc:
        checksums.update(read_checksums(path.parent / need("checksums")))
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
    lic = doc.get("license")
    if not isinstance(lic, dict) or not lic.get("name"):
        raise DatasetError(f"{path}: a [license] table with at least 'name' is required (shown on every fetch)")
    unknown = set(lic) - {"name", "url", "attribution", "citation", "terms"}
    if unknown:
        raise DatasetError(f"{path}: unknown [license] keys {sorted(unknown)}; allowed: name, url, attribution, citation, terms")
    aliases = doc.get("aliases", [])
    if not isinstance(aliases, list) or not all(isinstance(a, str) and _NAME.match(a) for a in aliases):
        raise DatasetError(f"{path}: aliases must be a list of names; got {aliases!r}")
    return DatasetSpec(
        name=name, base_url=_with_slash(base_url),
        files={n: (p, checksums[p]) for n, p in sorted(local.items())},
        license=License(**{k: str(v) for k, v in lic.items()}),
        aliases=tuple(aliases), title=str(doc.get("title", "")), description=str(doc.get("description", "")),
        homepage=str(doc.get("homepage", "")), unit=doc.get("unit"), source=path)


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
