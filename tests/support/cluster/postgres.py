"""A private PostgreSQL cluster for MLflow's backend store: its own data folder, loopback only.

``initdb`` refuses to run as root, so when this process is root the cluster belongs to the
``postgres`` system user that Debian's ``postgresql`` package creates, and the commands run
through ``setpriv`` (which ``exec``s, keeping the server's PID the one we started).  The
server listens on 127.0.0.1 and on a Unix socket in its folder; connections need the
password generated here (SCRAM), also from the same machine; clients read it from the
libpq password file ``<folder>/pgpass`` (``PGPASSFILE``).
"""
from __future__ import annotations

import glob
import os
import pwd
import secrets
import shutil
import signal
import subprocess
from pathlib import Path

from support.cluster.procs import Service, free_port, log_contains, spawn, stop, wait_until

#: Environment variable naming the folder of ``initdb``/``postgres`` (else PATH, then
#: ``/usr/lib/postgresql/<newest>/bin`` as Debian installs it).
BINDIR_ENV = "SDTG_PG_BINDIR"


def find_bindir() -> Path | None:
    """Folder holding ``initdb``, ``postgres`` and ``createdb``, or None if PostgreSQL is absent."""
    if os.environ.get(BINDIR_ENV):
        bindir = Path(os.environ[BINDIR_ENV])
        return bindir if (bindir / "initdb").is_file() else None
    on_path = shutil.which("initdb")
    if on_path:
        return Path(on_path).resolve().parent   # Debian images may link only some tools onto PATH
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"),
                   key=lambda p: int(Path(p).parts[-3]) if Path(p).parts[-3].isdigit() else 0)
    return Path(found[-1]).parent if found else None


def _as_user(os_user: str | None) -> list[str]:
    if os_user is None:
        return []
    entry = pwd.getpwnam(os_user)
    return ["setpriv", f"--reuid={entry.pw_uid}", f"--regid={entry.pw_gid}", "--init-groups", "--"]


def start_postgres(folder: Path, *, port: int | None = None, database: str = "mlflow",
                   user: str = "mlflow", netns: str | None = None, os_user: str | None = None,
                   durable: bool = True, timeout: float = 60.0) -> Service:
    """initdb a new cluster in ``folder`` (must not exist), start it, create ``database``.

    Parameters
    ----------
    folder : Path
        New folder for the cluster (data, socket, password file, log).  When running as root
        it is handed to ``os_user``, so every folder above it must be traversable by that user.
    port : int, optional
        TCP port on 127.0.0.1 (a free one by default).
    database, user : str
        Database to create and its owner (the cluster's superuser).
    netns : str, optional
        Network namespace to run the server in (:mod:`support.cluster.netns`).
    os_user : str, optional
        OS account that owns the cluster; default ``postgres`` when root, else yourself.
    durable : bool
        False turns off fsync and synchronous commits: several times faster table creation,
        and a crash may lose the database. For throw-away test clusters only.

    Returns
    -------
    Service
        ``info`` has ``uri`` (``postgresql+psycopg://user@127.0.0.1:port/database``, what
        ``mlflow server --backend-store-uri`` takes), ``pgpass`` (the libpq password file to
        give its clients as ``PGPASSFILE``), ``port``, ``socket_dir``, ``data_dir``.
    """
    bindir = find_bindir()
    if bindir is None:
        raise FileNotFoundError(f"PostgreSQL not found: no initdb on PATH, in ${BINDIR_ENV} or "
                                "/usr/lib/postgresql/*/bin (Debian: apt-get install postgresql)")
    folder = Path(folder).resolve()
    if folder.exists():
        raise FileExistsError(f"postgres folder {folder}: already exists; expected a new folder")
    if os_user is None and os.geteuid() == 0:
        os_user = "postgres"
    folder.mkdir(parents=True, mode=0o700)
    data, password_file = folder / "data", folder / "password"
    password = secrets.token_hex(16)
    password_file.write_text(password + "\n")
    password_file.chmod(0o600)
    if os_user is not None:
        entry = pwd.getpwnam(os_user)
        for path in (folder, password_file):
            os.chown(path, entry.pw_uid, entry.pw_gid)
    drop = _as_user(os_user)
    init = subprocess.run([*drop, str(bindir / "initdb"), "-D", str(data), "-U", user,
                           f"--pwfile={password_file}", "--auth=scram-sha-256", "-E", "UTF8",
                           "--no-locale", "--no-instructions"], capture_output=True, text=True)
    if init.returncode != 0:
        raise RuntimeError(f"initdb in {data} failed (as {os_user or 'yourself'}):\n{init.stderr or init.stdout}")
    port = port or free_port()
    # Clients find the password in a libpq password file (PGPASSFILE), never in the URI, so it
    # shows neither in `ps` nor in stack.json.
    pgpass = folder / "pgpass"
    pgpass.write_text(f"127.0.0.1:{port}:*:{user}:{password}\n{folder}:{port}:*:{user}:{password}\n")
    pgpass.chmod(0o600)
    uri = f"postgresql+psycopg://{user}@127.0.0.1:{port}/{database}"
    settings = ["listen_addresses=127.0.0.1", "logging_collector=off"]
    if not durable:
        settings += ["fsync=off", "synchronous_commit=off", "full_page_writes=off"]
    service, _ = spawn("postgres", [*drop, bindir / "postgres", "-D", data, "-p", port, "-k", folder,
                                    *[arg for s in settings for arg in ("-c", s)]],
                       folder / "postgres.log", netns=netns, stop_signal=signal.SIGINT,
                       info={"uri": uri, "port": port, "socket_dir": str(folder), "data_dir": str(data),
                             "pgpass": str(pgpass), "user": user, "database": database, "os_user": os_user})
    try:
        wait_until(lambda: log_contains(service, "database system is ready to accept connections"),
                   service, timeout, "ready")
        env = dict(os.environ, PGPASSFILE=str(pgpass))
        # Over the Unix socket: a file, reachable from any network namespace.
        made = subprocess.run([str(bindir / "createdb"), "-h", str(folder), "-p", str(port), "-U", user,
                               database], capture_output=True, text=True, env=env)
        if made.returncode != 0:
            raise RuntimeError(f"createdb {database} failed: {made.stderr.strip()}")
    except BaseException:
        stop(service)
        raise
    return service
