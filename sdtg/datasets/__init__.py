"""Public motion-capture data sets by name: registered, fetched, verified, cached.

>>> from sdtg.datasets import fetch
>>> folder = fetch("bandai_dataset1_walk")        # doctest: +SKIP  (downloads 8.6 MB once)

The registry is data, not code: one TOML file per data set (base URL pinned to a commit,
``sha256  path`` lines, licence), packaged in ``sdtg/datasets/registry/`` and extendable with
``$SDTG_DATASETS``. Files are cached in ``$SDTG_DATA_DIR`` (default: the platform's user cache
dir) as ``<root>/<name>/<file>``, verified by checksum on every use, and fetched again when
missing or corrupted, never written outside ``<root>/<name>/``. ``$SDTG_DATA_MIRROR`` replaces
the base URL (another http(s) URL, a ``file://`` URL or a local folder). Command line:
``python -m sdtg.datasets list | fetch NAME [--dest DIR] [--base-url URL]`` (or ``sdtg-data``).
"""
from sdtg.datasets.errors import DatasetError
from sdtg.datasets.fetch import (
    DATA_DIR_ENV,
    LICENSE_FILE,
    MIRROR_ENV,
    data_dir,
    fetch,
    file_limit,
    locate,
    problems,
)
from sdtg.datasets.sources import public_url
from sdtg.datasets.catalog import (
    PACKAGED_REGISTRY,
    REGISTRY_ENV,
    DatasetSpec,
    License,
    get_spec,
    read_checksums,
    read_spec,
    registry,
)

__all__ = [
    "DatasetError", "DatasetSpec", "License",
    "fetch", "locate", "problems", "data_dir", "file_limit", "public_url",
    "registry", "get_spec", "read_spec", "read_checksums",
    "DATA_DIR_ENV", "MIRROR_ENV", "REGISTRY_ENV", "LICENSE_FILE", "PACKAGED_REGISTRY",
]
