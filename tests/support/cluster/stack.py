"""PostgreSQL + ``mlflow server`` + a Ray head in one folder, recorded in ``stack.json``.

:func:`up` starts the three in order (and stops what it started if one fails);
:func:`down` stops them by the PIDs recorded in ``stack.json``, Ray first, PostgreSQL last.
:func:`driver_env` is the environment a sweep's driver needs (``RAY_ADDRESS``,
``RAY_AUTH_TOKEN_PATH``, ``SDTG_TRACKING_URI``).  The command line is
``python -m support.cluster up|down|env`` (see ``README "Scaling out"``).
"""
from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from support.cluster import netns as netns_mod
from support.cluster.mlflow_server import start_mlflow_server
from support.cluster.postgres import start_postgres
from support.cluster.procs import Service, stop, with_support_path, write_json
from support.cluster.ray_head import TOKEN_ENV, start_ray_head

STACK_FILE = "stack.json"
#: Variable that ``conf/tracking/server.yaml`` reads for ``tracking.uri``.
TRACKING_ENV = "SDTG_TRACKING_URI"


@dataclass
class Stack:
    """The started services of one folder (``root``), in start order."""

    root: str
    netns: str | None = None
    owns_netns: bool = False
    services: list[Service] = field(default_factory=list)

    def get(self, name: str) -> Service:
        for service in self.services:
            if service.name == name:
                return service
        raise KeyError(f"stack {self.root}: no service {name!r} (has {[s.name for s in self.services]})")

    @property
    def tracking_uri(self) -> str:
        return self.get("mlflow").info["uri"]

    @property
    def ray_address(self) -> str:
        return self.get("ray").info["address"]

    def save(self) -> None:
        write_json(Path(self.root) / STACK_FILE, {"root": self.root, "netns": self.netns,
                                                  "owns_netns": self.owns_netns,
                                                  "services": [s.to_json() for s in self.services]})

    @classmethod
    def load(cls, root: Path) -> "Stack":
        path = Path(root) / STACK_FILE
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: no such file; expected the stack.json that "
                                    "`python -m support.cluster up` writes") from None
        return cls(data["root"], data.get("netns"), bool(data.get("owns_netns")),
                   [Service.from_json(s) for s in data["services"]])


def up(root: Path, *, netns: str | None = None, create_netns: bool = False, num_cpus: int = 2,
       project_root: Path | None = None, durable: bool = True, python: str = sys.executable) -> Stack:
    """Start PostgreSQL, the MLflow server and a Ray head under ``root`` (a new or empty folder).

    Layout: ``root/postgres`` (cluster), ``root/artifacts`` (the server's artifact
    destination), ``root/ray`` (Ray's session folder), ``root/*.log``, ``root/stack.json``.

    Parameters
    ----------
    netns : str, optional
        Run all three in this network namespace; with ``create_netns`` it is created here
        (loopback only) and deleted by :func:`down`.
    num_cpus : int
        CPUs the Ray head offers.
    project_root : Path, optional
        Working directory of the Ray head and so of its workers (default: this project).
    durable : bool
        False: a throw-away PostgreSQL without fsync (see :func:`start_postgres`).
    """
    root = Path(root).resolve()
    root.mkdir(parents=True, exist_ok=True)
    if any(root.iterdir()):
        raise FileExistsError(f"stack folder {root}: not empty; expected a new or empty folder")
    root.chmod(0o711)          # the postgres OS user must reach root/postgres
    if project_root is None:
        project_root = Path(__file__).resolve().parents[3]     # tests/support/cluster/stack.py -> root
    stack = Stack(str(root), netns)
    try:
        if netns and create_netns:
            netns_mod.create(netns)
            stack.owns_netns = True
        stack.save()
        stack.services.append(start_postgres(root / "postgres", netns=netns, durable=durable))
        stack.save()
        pg = stack.get("postgres").info
        stack.services.append(start_mlflow_server(pg["uri"], root / "artifacts", root / "mlflow.log",
                                                  netns=netns, env={"PGPASSFILE": pg["pgpass"]}, python=python))
        stack.save()
        stack.services.append(start_ray_head(root / "ray", root / "ray.log", num_cpus=num_cpus,
                                             netns=netns, cwd=project_root, python=python))
        stack.save()
    except BaseException:
        down(stack)
        raise
    return stack


def down(stack: Stack | Path, timeout: float = 30.0) -> list[str]:
    """Stop the stack's services by their recorded PIDs (reverse start order); names stopped."""
    if not isinstance(stack, Stack):
        stack = Stack.load(stack)
    stopped = [s.name for s in reversed(stack.services) if stop(s, timeout)]
    if stack.owns_netns and stack.netns:
        netns_mod.delete(stack.netns)
    return stopped


def driver_env(stack: Stack, base: dict | None = None) -> dict:
    """Environment for ``python -m experiments.run -m hydra/launcher=ray tracking=server ...``."""
    env = with_support_path(os.environ if base is None else base)
    env.update({"RAY_ADDRESS": stack.ray_address, TOKEN_ENV: stack.get("ray").info["token_path"],
                TRACKING_ENV: stack.tracking_uri})
    return env
