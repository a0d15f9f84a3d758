"""``munged`` with a key and a socket of its own, so the cluster shares nothing with a system munge."""
from __future__ import annotations

import os
import shutil
import subprocess

from support.cluster.procs import Service, spawn, stop, wait_until
from support.slurm.conf import Layout


def _credential_round_trip(socket_path) -> bool:
    """True if a credential encoded through ``socket_path`` decodes again (munged answers)."""
    made = subprocess.run(["munge", "-n", "-S", str(socket_path)], capture_output=True, timeout=10)
    if made.returncode != 0:
        return False
    read = subprocess.run(["unmunge", "-S", str(socket_path)], input=made.stdout, capture_output=True, timeout=10)
    return read.returncode == 0


def start_munge(layout: Layout, timeout: float = 30.0) -> Service:
    """Create the key (1 KiB of ``os.urandom``, mode 0400) if missing, start ``munged -F`` and
    wait until a credential makes the round trip through its socket."""
    if shutil.which("munged") is None:
        raise FileNotFoundError("munged not found (Debian: apt-get install munge)")
    layout.secrets.mkdir(parents=True, exist_ok=True, mode=0o700)
    if not layout.munge_key.exists():
        fd = os.open(layout.munge_key, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o400)
        with os.fdopen(fd, "wb") as out:
            out.write(os.urandom(1024))
    sock_dir = layout.munge_socket.parent
    sock_dir.mkdir(parents=True, exist_ok=True)
    sock_dir.chmod(0o755)        # munged refuses a socket whose folders not everyone may traverse
    service, _ = spawn("munged", ["munged", "--foreground", f"--key-file={layout.munge_key}",
                                  f"--socket={layout.munge_socket}", f"--pid-file={sock_dir / 'munged.pid'}",
                                  f"--seed-file={layout.secrets / 'munged.seed'}",
                                  f"--log-file={layout.log / 'munged.log'}"],
                       layout.log / "munged.out", info={"socket": str(layout.munge_socket)})
    try:
        wait_until(lambda: _credential_round_trip(layout.munge_socket), service, timeout, "answering on its socket")
    except BaseException:
        stop(service)
        raise
    return service
