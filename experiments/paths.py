"""Where things are: the project root (beside ``conf/``), the shared mocap, OmegaConf resolvers.

Real data has one layout wherever it is: a *data root* holding ``<data set name>/<file>``. The
download cache of :mod:`sdtg.datasets` (``$SDTG_DATA_DIR``, else the user cache dir), the shared
folder (``$SDTG_MOCAP_DIR``, else ``<root>/../shared/data/mocap``) and anything
``python -m sdtg.datasets fetch NAME --dest DIR`` wrote are all data roots.

Nothing here hard-codes a machine path: the project root is the folder that holds this
package and ``conf/``, found from this file at runtime.
"""
from __future__ import annotations

import os
from pathlib import Path

from omegaconf import OmegaConf

#: The project root: the folder holding ``conf/`` and the ``experiments`` package.
PROJECT_ROOT = Path(__file__).resolve().parents[1]
#: The Hydra config tree.
CONF_DIR = PROJECT_ROOT / "conf"
#: Environment variable that points at the shared mocap folder (else ``<root>/../shared/data/mocap``).
MOCAP_ENV = "SDTG_MOCAP_DIR"


def project_root() -> str:
    """Absolute path of the project root, as a string (for ``${sdtg.root:}``)."""
    return str(PROJECT_ROOT)


def mocap_dir() -> str:
    """The shared mocap folder: ``$SDTG_MOCAP_DIR`` if set, else ``<root>/../shared/data/mocap``.

    The path is returned whether or not it exists; :mod:`experiments.validate` reports a
    missing folder with the config key that named it.
    """
    env = os.environ.get(MOCAP_ENV)
    path = Path(env) if env else PROJECT_ROOT.parent / "shared" / "data" / "mocap"
    return str(path.expanduser().resolve())


def dataset_search_roots() -> list[str]:
    """Data roots where a registered data set (``data.dataset``) is used as it is, when a verified
    copy is there, before anything is downloaded into the cache: the shared mocap folder
    (:func:`mocap_dir`), which is laid out like the cache (``<root>/<data set name>/<file>``).
    """
    return [mocap_dir()]


def register_resolvers() -> None:
    """Register ``${sdtg.root:}``, ``${sdtg.mocap:}`` and ``${sdtg.data_label:kind,dataset,folder}``
    (idempotent: safe in every worker).

    The paths are cached in the config that resolves them, so a job config that Hydra builds
    from the launching process's config (``load_sweep_config`` copies the cache) keeps the
    launching machine's paths -- its sweep directory is how the job finds its parent run.
    ``sdtg.data_label`` (:func:`experiments.data_label.data_label`, the default
    ``tracking.experiment``) depends on its arguments only.
    """
    from experiments.data_label import data_label

    OmegaConf.register_new_resolver("sdtg.root", project_root, replace=True, use_cache=True)
    OmegaConf.register_new_resolver("sdtg.mocap", mocap_dir, replace=True, use_cache=True)
    OmegaConf.register_new_resolver("sdtg.data_label", data_label, replace=True, use_cache=False)


def data_folder(value) -> Path:
    """``data.folder`` as an existing folder (stdlib only: a missing folder answers before numpy loads).

    Raises
    ------
    experiments.errors.ConfigError
        The folder does not exist.
    """
    from experiments.errors import ConfigError

    folder = Path(str(value)).expanduser()
    if not folder.is_dir():
        raise ConfigError("data.folder", str(folder),
                          "folder does not exist; expected a folder of .bvh files (set data.folder, "
                          "or $SDTG_MOCAP_DIR for the shared mocap)")
    return folder
