"""The one-node cluster: munged, MariaDB, slurmdbd, slurmctld and slurmd, recorded in ``cluster.json``.

:func:`up` is idempotent: a cluster whose recorded daemons all run and whose controller
answers is left as it is; anything else recorded there is stopped and the folder started
afresh (a new munge key, a new accounting database: nothing of a half-dead cluster is
trusted).  :func:`down` cancels the cluster's jobs, then stops the daemons by their recorded
PIDs, slurmd first, munged last.  :func:`check` is the readiness check (``sinfo``, ``srun
hostname``).

Clients find the cluster through ``SLURM_CONF`` (:meth:`Cluster.env`); when the machine has no
``/etc/slurm/slurm.conf`` of its own, :func:`up` also links it there, so ``sinfo`` in any
shell answers as on a login node (and :func:`down` removes the link).
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from support.cluster.procs import Service, free_port, log_contains, spawn, stop, wait_until, write_json
from support.slurm.conf import GENERATED_MARKER, PARTITION, Layout, Ports, probe_node, slurm_conf, slurmdbd_conf
from support.slurm.mariadb import DB_NAME, DB_USER, start_mariadb
from support.slurm.munge import start_munge

#: Environment variable naming the cluster's folder (default :data:`DEFAULT_ROOT`).
ROOT_ENV = "SDTG_SLURM_ROOT"
DEFAULT_ROOT = Path("/var/tmp/sdtg-slurm")
#: Where Slurm's clients look without ``SLURM_CONF``.
SYSTEM_CONF = Path("/etc/slurm/slurm.conf")
#: Programs the cluster needs, and the Debian package of each.
PROGRAMS = {"munged": "munge", "mariadbd": "mariadb-server", "slurmdbd": "slurmdbd", "slurmctld": "slurmctld",
            "slurmd": "slurmd", "sbatch": "slurm-client", "sacct": "slurm-client"}
#: Start order (and, reversed, stop order).
ORDER = ("munged", "mariadb", "slurmdbd", "slurmctld", "slurmd")


def default_root() -> Path:
    return Path(os.environ.get(ROOT_ENV) or DEFAULT_ROOT)


def unavailable() -> str | None:
    """Why a cluster cannot be started on this machine (None if it can)."""
    missing = sorted({pkg for prog, pkg in PROGRAMS.items() if shutil.which(prog) is None})
    if missing:
        return f"Slurm programs missing (Debian: apt-get install {' '.join(missing)}; .ci/setup.d/60-slurm.sh)"
    if os.geteuid() != 0:
        return "the one-node Slurm cluster runs its daemons as root"
    return None


@dataclass
class Cluster:
    """A started cluster: its folder, its node, its partition and its daemons (start order)."""

    root: str
    node: dict
    partition: str = PARTITION
    linked_system_conf: bool = False
    services: list[Service] = field(default_factory=list)

    @property
    def layout(self) -> Layout:
        return Layout(Path(self.root))

    @property
    def slurm_conf(self) -> Path:
        return self.layout.slurm_conf

    def env(self, base: dict | None = None) -> dict:
        """``base`` (default: this process's environment) with ``SLURM_CONF`` pointing at the cluster."""
        env = dict(os.environ if base is None else base)
        env["SLURM_CONF"] = str(self.slurm_conf)
        return env

    def get(self, name: str) -> Service:
        for service in self.services:
            if service.name == name:
                return service
        raise KeyError(f"cluster {self.root}: no daemon {name!r} (has {[s.name for s in self.services]})")

    def save(self) -> None:
        write_json(self.layout.record, {"root": self.root, "node": self.node, "partition": self.partition,
                                        "linked_system_conf": self.linked_system_conf,
                                        "services": [s.to_json() for s in self.services]})

    @classmethod
    def load(cls, root: Path) -> "Cluster":
        path = Layout(Path(root)).record
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: no such file; expected the cluster.json that "
                                    "`python -m support.slurm up` writes") from None
        return cls(data["root"], data["node"], data.get("partition", PARTITION), bool(data.get("linked_system_conf")),
                   [Service.from_json(s) for s in data["services"]])


def _client(cluster: Cluster, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(list(args), capture_output=True, text=True, timeout=timeout, env=cluster.env())


def controller_up(cluster: Cluster) -> bool:
    """True if ``scontrol ping`` finds the controller UP."""
    try:
        done = _client(cluster, "scontrol", "ping", timeout=15)
    except subprocess.TimeoutExpired:
        return False
    return done.returncode == 0 and "is UP" in done.stdout


def node_state(cluster: Cluster) -> str:
    """The node's state as ``sinfo`` prints it (``idle``, ``mixed``, ``down*``, ...), '' if unknown."""
    try:
        done = _client(cluster, "sinfo", "-h", "-N", "-n", cluster.node["name"], "-o", "%T", timeout=15)
    except subprocess.TimeoutExpired:
        return ""
    return done.stdout.strip() if done.returncode == 0 else ""


def running(root: Path | None = None) -> Cluster | None:
    """The cluster recorded in ``root`` if every daemon runs and the controller answers, else None."""
    try:
        cluster = Cluster.load(root or default_root())
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return None
    names = [s.name for s in cluster.services]
    if names != list(ORDER) or not all(s.alive() for s in cluster.services) or not controller_up(cluster):
        return None
    return cluster


def up(root: Path | None = None, *, cpus: int = 2, link_system_conf: bool = True,
       timeout: float = 120.0) -> tuple[Cluster, bool]:
    """Start the cluster in ``root`` unless it already runs there; returns ``(cluster, started)``.

    Parameters
    ----------
    cpus : int
        CPUs the node offers (at most what ``slurmd -C`` finds).
    link_system_conf : bool
        Link ``/etc/slurm/slurm.conf`` to the generated file when that path is free.
    """
    reason = unavailable()
    if reason:
        raise RuntimeError(f"cannot start a Slurm cluster: {reason}")
    root = Path(root or default_root()).resolve()
    existing = running(root)
    if existing is not None:
        return existing, False
    if Layout(root).record.exists():
        down(root)                       # whatever is left of an earlier cluster there
    if root.exists():
        shutil.rmtree(root)
    layout = Layout(root)
    root.mkdir(parents=True)
    root.chmod(0o755)                    # munged and the mysql user must traverse it
    for folder in (layout.conf_dir, layout.state, layout.spool, layout.log, layout.run):
        folder.mkdir()
    layout.secrets.mkdir(mode=0o700)
    node = probe_node(cpus)
    ports = Ports(*(free_port() for _ in range(4)))
    cluster = Cluster(str(root), {"name": node.name, "cpus": node.cpus, "real_memory_mb": node.real_memory_mb})
    env = cluster.env()
    try:
        cluster.save()
        cluster.services.append(start_munge(layout, timeout=timeout))
        cluster.save()
        db = start_mariadb(layout.mysql, ports.mysql, layout.secrets / "db_password", layout.log / "mariadb.out",
                           timeout=timeout)
        cluster.services.append(db)
        cluster.save()
        layout.slurm_conf.write_text(slurm_conf(layout, node, ports))
        layout.slurmdbd_conf.touch(mode=0o600)
        layout.slurmdbd_conf.write_text(slurmdbd_conf(layout, ports, DB_USER,
                                                      (layout.secrets / "db_password").read_text().strip(), DB_NAME))
        dbd, _ = spawn("slurmdbd", ["slurmdbd", "-D"], layout.log / "slurmdbd.out", env=env,
                       info={"port": ports.slurmdbd})
        cluster.services.append(dbd)
        cluster.save()
        wait_until(lambda: log_contains(dbd, "slurmdbd version") and log_contains(dbd, "started"), dbd, timeout,
                   "started")
        # -i: a fresh state folder has no state files to recover (not an error worth stopping for)
        ctld, _ = spawn("slurmctld", ["slurmctld", "-D", "-i"], layout.log / "slurmctld.out", env=env,
                        info={"port": ports.slurmctld})
        cluster.services.append(ctld)
        cluster.save()
        wait_until(lambda: controller_up(cluster), ctld, timeout, "answering `scontrol ping`")
        slurmd, _ = spawn("slurmd", ["slurmd", "-D", "-N", node.name], layout.log / "slurmd.out", env=env,
                          info={"port": ports.slurmd})
        cluster.services.append(slurmd)
        cluster.save()
        wait_until(lambda: node_state(cluster) in ("idle", "mixed", "allocated"), slurmd, timeout,
                   f"registered (node {node.name} idle in sinfo)")
        if link_system_conf:
            cluster.linked_system_conf = _link_system_conf(layout.slurm_conf)
            cluster.save()
    except BaseException:
        down(cluster)
        raise
    return cluster, True


def _link_system_conf(target: Path) -> bool:
    """Point ``/etc/slurm/slurm.conf`` at ``target`` if it is free or a link of an earlier cluster."""
    if SYSTEM_CONF.is_symlink():
        if not _is_ours(SYSTEM_CONF):
            return False
        SYSTEM_CONF.unlink()
    elif SYSTEM_CONF.exists() or not SYSTEM_CONF.parent.is_dir():
        return False                      # a real cluster's configuration: never touched
    SYSTEM_CONF.symlink_to(target)
    return True


def _is_ours(link: Path) -> bool:
    """True if ``link`` points at a ``slurm.conf`` this module generated (or at one since removed)."""
    target = Path(os.readlink(link))
    if not target.exists():
        return target.parts[-2:] == ("conf", "slurm.conf")
    try:
        return target.read_text().startswith(GENERATED_MARKER)
    except OSError:
        return False


def check(cluster: Cluster, timeout: float = 120.0) -> dict:
    """The readiness check: ``sinfo`` lists the partition with the node up, and ``srun hostname``
    runs a job step on it and prints the node's hostname.

    Returns
    -------
    dict
        ``sinfo`` (its output) and ``srun_hostname``.

    Raises
    ------
    RuntimeError
        Naming the command, what it printed and what was expected.
    """
    sinfo = _client(cluster, "sinfo", "-h", "-o", "%P %a %D %T %N", timeout=30)
    expected = f"{cluster.partition}* up 1 idle {cluster.node['name']}"
    if sinfo.returncode != 0 or sinfo.stdout.split() != expected.split():
        raise RuntimeError(f"`sinfo` printed {sinfo.stdout.strip()!r} {sinfo.stderr.strip()!r}; expected {expected!r}")
    srun = _client(cluster, "srun", "--partition", cluster.partition, "-N1", "-n1", "-t", "1", "hostname",
                   timeout=timeout)
    host = socket.gethostname()
    if srun.returncode != 0 or srun.stdout.strip() != host:
        raise RuntimeError(f"`srun hostname` (exit {srun.returncode}) printed {srun.stdout.strip()!r} "
                           f"{srun.stderr.strip()[-1000:]!r}; expected {host!r}")
    return {"sinfo": sinfo.stdout.strip(), "srun_hostname": srun.stdout.strip()}


def cancel_all_jobs(cluster: Cluster, timeout: float = 60.0) -> list[str]:
    """``scancel`` every job of the cluster (all of them are ours: it is private) and wait until
    none is left in ``squeue``; returns the job ids cancelled."""
    listed = _client(cluster, "squeue", "-h", "-o", "%i", timeout=30)
    ids = listed.stdout.split() if listed.returncode == 0 else []
    if ids:
        _client(cluster, "scancel", *ids, timeout=30)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            left = _client(cluster, "squeue", "-h", "-o", "%i", timeout=30)
            if left.returncode != 0 or not left.stdout.split():
                break
            time.sleep(0.5)
    return ids


def down(cluster: Cluster | Path | None = None, timeout: float = 30.0) -> list[str]:
    """Cancel the cluster's jobs, stop its daemons by their recorded PIDs (reverse start order)
    and remove the ``/etc/slurm/slurm.conf`` link it made; returns the names stopped."""
    if not isinstance(cluster, Cluster):
        cluster = Cluster.load(cluster or default_root())
    names = [s.name for s in cluster.services]
    if "slurmctld" in names and "slurmd" in names and controller_up(cluster):
        cancel_all_jobs(cluster)
    stopped = [s.name for s in reversed(cluster.services) if stop(s, timeout)]
    if cluster.linked_system_conf and SYSTEM_CONF.is_symlink() and \
            Path(os.readlink(SYSTEM_CONF)) == cluster.slurm_conf:
        SYSTEM_CONF.unlink()
    cluster.services = [s for s in cluster.services if s.alive()]
    cluster.linked_system_conf = False
    if Path(cluster.root).is_dir():
        cluster.save()
    return stopped
