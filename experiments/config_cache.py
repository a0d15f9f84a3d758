"""A cache of composed configs: Hydra's composition of ``conf/``, kept on disk by content, for the
command line's quick answers.

Composing the configuration costs Hydra about 0.3 s of CPU (plus 0.5 s to import it), and a
``--help`` or a refused value used to pay that up to three times before answering.  What the
composition returns is a function of the files of ``conf/``, the group choices given and the
installed Hydra and OmegaConf, so it is stored under a key made of exactly those (the bytes of
every ``conf/**/*.yaml`` and of the modules that compose and print it, the arguments, the two
packages' installed files and a format number): any edit of a config file, of that code or an
upgrade makes a new key, never a stale answer.  The
cache lives in ``$SDTG_CACHE_DIR``, else ``$XDG_CACHE_HOME/sdtg``, else ``~/.cache/sdtg``
(folder ``cli/``); when it cannot be written the answers are composed every time, as before.

Only the quick answers use it (``--help`` and the checks of the command line before Hydra
runs), and the run mode (``hydra.mode``) a single run's command line composes to, which spares
Hydra the first of its two compositions (:func:`hydra_mode`); a job is always composed by Hydra
itself.
"""
from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from importlib.util import find_spec
from pathlib import Path

from experiments.paths import CONF_DIR

#: Bumped whenever what is stored changes shape.
FORMAT = 2
CACHE_ENV = "SDTG_CACHE_DIR"


def cache_dir() -> Path:
    """``$SDTG_CACHE_DIR``, else ``$XDG_CACHE_HOME/sdtg``, else ``~/.cache/sdtg``; then ``cli/``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser() / "cli"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "sdtg" / "cli"


def _package_stamp(name: str) -> str:
    """Where a package's ``__init__`` is, its size and time (an upgrade rewrites it); no import."""
    spec = find_spec(name)
    if spec is None or not spec.origin:
        return "absent"
    st = os.stat(spec.origin)
    return f"{spec.origin}:{st.st_size}:{st.st_mtime_ns}"


#: The code that decides what is composed and how it is shown (part of the key as well).
_CODE = [Path(__file__).with_name(n) for n in ("config_cache.py", "run.py", "validate.py", "paths.py",
                                                         "presets.py")]


def conf_fingerprint() -> str:
    """Hash of every ``conf/**/*.yaml`` (path and bytes), of the code that composes and shows
    it, of Hydra's and OmegaConf's installed files, of the Hydra plugins installed, and of FORMAT."""
    h = hashlib.sha256(f"format {FORMAT}\n".encode())
    for dist in ("hydra", "omegaconf"):
        h.update(f"{dist} {_package_stamp(dist)}\n".encode())
    # Hydra plugins (launchers, search paths) can add config sources: which are installed
    plugins = find_spec("hydra_plugins")
    for folder in sorted(plugins.submodule_search_locations or []) if plugins else []:
        if os.path.isdir(folder):     # an editable install adds a finder's placeholder, not a folder
            h.update(f"plugins {folder} {sorted(os.listdir(folder))}\n".encode())
    for path in [*_CODE, *sorted(CONF_DIR.rglob("*.yaml"))]:
        h.update(str(path).encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def cached(kind: str, args: Sequence[str], make: Callable[[], str]) -> str:
    """The text ``make()`` returns for ``args`` under the current ``conf/``, from the cache if stored.

    ``kind`` names what is stored (``"help"``, ``"composed"``); ``make`` is called (and its
    result stored) only when the cache has no entry for this key.
    """
    key = hashlib.sha256(json.dumps([kind, conf_fingerprint(), list(args)]).encode()).hexdigest()
    path = cache_dir() / f"{kind}-{key[:32]}.txt"
    try:
        return path.read_text(encoding="utf-8")
    except OSError:
        pass
    text = make()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)             # atomic: a reader never sees half a file
    except OSError:
        pass                              # a read-only home: compose every time
    return text


def compose_container(overrides: Sequence[str], with_hydra: bool = False) -> dict:
    """``OmegaConf.to_container(compose("config", overrides), resolve=False)``, through Hydra;
    with ``with_hydra`` the ``hydra`` node as well (``return_hydra_config``)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose(config_name="config", overrides=list(overrides), return_hydra_config=with_hydra)
    finally:
        GlobalHydra.instance().clear()
    return OmegaConf.to_container(cfg, resolve=False)


def _composed_entry(group_overrides: Sequence[str]) -> dict:
    """``{"config": <the configuration without hydra>, "hydra_mode": "RUN" | "MULTIRUN" | None}``."""
    def make() -> str:
        tree = compose_container(group_overrides, with_hydra=True)
        mode = tree.pop("hydra").get("mode")
        return json.dumps({"config": tree, "hydra_mode": None if mode is None else getattr(mode, "name", str(mode))})

    return json.loads(cached("composed", group_overrides, make))


def composed(group_overrides: Sequence[str]) -> dict:
    """The unresolved configuration (plain containers, no ``hydra`` node) for ``group=option``
    overrides, cached.

    Raises what Hydra raises for a choice it cannot compose (nothing is stored then).
    """
    return _composed_entry(group_overrides)["config"]


def hydra_mode(group_overrides: Sequence[str]) -> str | None:
    """``hydra.mode`` (``"RUN"``, ``"MULTIRUN"`` or None: not set) of the composition of
    ``group=option`` overrides, cached with :func:`composed`; what Hydra's ``get_mode`` composes
    the whole configuration to find out (the presets of sweeps set ``MULTIRUN``)."""
    return _composed_entry(group_overrides)["hydra_mode"]
