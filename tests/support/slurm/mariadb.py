"""A private MariaDB server for ``slurmdbd``: its own data folder, 127.0.0.1 only.

``slurmdbd`` stores accounting only in MySQL/MariaDB.  The server runs as the ``mysql`` user
that Debian's ``mariadb-server`` creates (``mariadbd --user=mysql`` drops root itself, so the
PID started is the server's); the database's root is reached only over the Unix socket by
the OS root (``unix_socket`` authentication), and ``slurmdbd`` logs in as its own user with a
generated password over TCP.
"""
from __future__ import annotations

import pwd
import secrets
import shutil
import subprocess
from pathlib import Path

from support.cluster.procs import Service, spawn, stop, wait_until

DB_USER = "slurm"
DB_NAME = "slurm_acct_db"


def _sql(socket_path: Path, statement: str) -> subprocess.CompletedProcess:
    return subprocess.run(["mariadb", "--no-defaults", "-S", str(socket_path), "-u", "root", "-e", statement],
                          capture_output=True, text=True, timeout=30)


def start_mariadb(folder: Path, port: int, password_file: Path, log: Path, *, os_user: str = "mysql",
                  timeout: float = 120.0) -> Service:
    """Initialise ``folder/data`` if needed, start the server on 127.0.0.1:``port``, create the
    accounting database and its user (password read from, or first written to, ``password_file``).

    Returns
    -------
    Service
        ``info`` has ``port``, ``socket``, ``user``, ``database``.
    """
    for tool in ("mariadb-install-db", "mariadbd", "mariadb"):
        if shutil.which(tool) is None:
            raise FileNotFoundError(f"{tool} not found (Debian: apt-get install mariadb-server)")
    entry = pwd.getpwnam(os_user)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    shutil.chown(folder, entry.pw_uid, entry.pw_gid)
    data, sock = folder / "data", folder / "mysqld.sock"
    if not (data / "mysql").is_dir():
        init = subprocess.run(["mariadb-install-db", "--no-defaults", f"--user={os_user}", f"--datadir={data}",
                               "--auth-root-authentication-method=socket", "--skip-test-db"],
                              capture_output=True, text=True, timeout=300)
        if init.returncode != 0:
            raise RuntimeError(f"mariadb-install-db in {data} failed:\n{init.stdout[-2000:]}{init.stderr[-2000:]}")
    if not password_file.exists():
        password_file.touch(mode=0o600)
        password_file.write_text(secrets.token_hex(16) + "\n")
    password = password_file.read_text().strip()
    service, _ = spawn("mariadb", ["mariadbd", "--no-defaults", f"--user={os_user}", f"--datadir={data}",
                                   f"--socket={sock}", f"--pid-file={folder / 'mysqld.pid'}",
                                   "--bind-address=127.0.0.1", f"--port={port}", "--skip-name-resolve",
                                   # what slurmdbd asks for (it warns otherwise), and a test
                                   # database's speed over durability
                                   "--innodb-lock-wait-timeout=900", "--innodb-flush-log-at-trx-commit=2"],
                       log, info={"port": port, "socket": str(sock), "user": DB_USER, "database": DB_NAME})
    try:
        wait_until(lambda: _sql(sock, "SELECT 1").returncode == 0, service, timeout, "accepting connections")
        made = _sql(sock, f"CREATE DATABASE IF NOT EXISTS {DB_NAME}; "
                          f"CREATE USER IF NOT EXISTS '{DB_USER}'@'127.0.0.1' IDENTIFIED BY '{password}'; "
                          f"GRANT ALL ON {DB_NAME}.* TO '{DB_USER}'@'127.0.0.1';")
        if made.returncode != 0:
            raise RuntimeError(f"creating database {DB_NAME} and user {DB_USER} failed: {made.stderr.strip()}")
    except BaseException:
        stop(service)
        raise
    return service
