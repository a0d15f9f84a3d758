"""Long-running services started in their own process group and stopped by that PID only.

A :class:`Service` remembers its PID, its process group (the PID itself: every service is
started with ``start_new_session=True``) and the kernel's start time of that PID, so a later
:func:`stop` never signals a recycled PID or a process this module did not start.  Nothing
here ever looks processes up by name.
"""
from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from support.cluster.netns import exec_prefix

logger = logging.getLogger(__name__)


class ServiceError(RuntimeError):
    """A service did not start (its log's tail is in the message) or could not be stopped."""


@dataclass
class Service:
    """One started service.

    Attributes
    ----------
    name : str
        ``postgres``, ``mlflow`` or ``ray``.
    pid : int
        PID of the service's main process; also its process group id.
    start_ticks : int
        Field 22 of ``/proc/<pid>/stat`` when it started (tells a recycled PID apart).
    log : str
        File holding the service's stdout and stderr.
    stop_signal : int
        First signal :func:`stop` sends to the group (PostgreSQL: SIGINT, its fast shutdown).
    info : dict
        Addresses and the like (``uri``, ``port``, ...), for :mod:`support.cluster.stack`.
    """

    name: str
    pid: int
    start_ticks: int
    log: str
    stop_signal: int = int(signal.SIGTERM)
    info: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: Mapping) -> "Service":
        return cls(**dict(data))

    def alive(self) -> bool:
        """True while the recorded process runs (a zombie or a recycled PID counts as gone)."""
        stat = _proc_stat(self.pid)
        return stat is not None and stat[0] != "Z" and stat[1] == self.start_ticks

    def ours(self) -> bool:
        """True while the recorded PID is still the process that was started (running or zombie)."""
        stat = _proc_stat(self.pid)
        return stat is not None and stat[1] == self.start_ticks

    def log_tail(self, n_lines: int = 25) -> str:
        try:
            lines = Path(self.log).read_text(errors="replace").splitlines()
        except OSError:
            return "(no log)"
        return "\n".join(lines[-n_lines:])


def _proc_stat(pid: int) -> tuple[str, int] | None:
    """``(state, start_ticks)`` of ``pid`` from ``/proc``, or None when there is no such process."""
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = raw[raw.rindex(")") + 2:].split()   # the command name may hold spaces and ')'
    return fields[0], int(fields[19])


def spawn(name: str, argv: Sequence[str], log: Path, *, env: Mapping[str, str] | None = None,
          cwd: Path | None = None, netns: str | None = None, stop_signal: int = signal.SIGTERM,
          info: Mapping | None = None) -> tuple[Service, subprocess.Popen]:
    """Start ``argv`` in a new session (own process group), output appended to ``log``.

    Parameters
    ----------
    netns : str or None
        Run it inside this network namespace (``ip netns exec`` replaces itself with the
        command, so the PID is the service's own).
    """
    argv = [*exec_prefix(netns), *map(str, argv)]
    log = Path(log)
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "ab") as out:
        proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=None if env is None else dict(env), cwd=cwd, start_new_session=True)
    stat = _proc_stat(proc.pid)
    service = Service(name, proc.pid, stat[1] if stat else -1, str(log), int(stop_signal), dict(info or {}))
    return service, proc


def stop(service: Service, timeout: float = 30.0) -> bool:
    """Stop a service's process group: its stop signal, then SIGKILL after ``timeout`` seconds.

    Returns True if it was running.  Signals go to the group whose id is the recorded PID, and
    only while that PID is still the process that was started (same kernel start time; a
    zombie leader still holds its PID, so its group is still the service's own).
    """
    if not service.ours():
        return False
    t0 = time.monotonic()
    was_running = service.alive()
    if was_running:
        try:
            os.killpg(service.pid, service.stop_signal)
        except ProcessLookupError:
            return False
        if not _wait_gone(service, timeout):
            try:
                os.killpg(service.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            logger.warning("%s (pid %d) still running %.0f s after signal %d: SIGKILL", service.name,
                        service.pid, timeout, service.stop_signal)
            if not _wait_gone(service, 10.0):
                raise ServiceError(f"{service.name} (pid {service.pid}) survived SIGKILL")
    _kill_rest_of_group(service.pid)
    _reap(service.pid)
    logger.info("stopped %s (pid %d) in %.1f s", service.name, service.pid, time.monotonic() - t0)
    return was_running


def _wait_gone(service: Service, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not service.alive():           # exited: a zombie until reaped, keeping its PID
            return True
        time.sleep(0.1)
    return not service.alive()


def _reap(pid: int) -> None:
    """Collect the exit status if the service is our child (else it lingers as a zombie)."""
    try:
        os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        pass


def _kill_rest_of_group(pgid: int) -> None:
    """SIGKILL what is left of the group once its leader has exited (helpers it orphaned).

    Called while the leader is a zombie not yet reaped (so its PID, the group id, cannot have
    been handed out again): the group is still the service's own.
    """
    try:
        os.killpg(pgid, 0)
    except (ProcessLookupError, PermissionError):
        return
    time.sleep(1.0)                    # let children finish their own orderly exit first
    try:
        os.killpg(pgid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def wait_until(check: Callable[[], bool], service: Service, timeout: float, what: str) -> None:
    """Poll ``check`` until it is true; raise :class:`ServiceError` with the log tail if the
    service exits first or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            if check():
                return
        except Exception:            # not ready yet: connection refused, empty log, ...
            pass
        if not service.alive():
            raise ServiceError(f"{service.name} exited before {what}; log {service.log}:\n"
                               f"{service.log_tail()}")
        if time.monotonic() >= deadline:
            raise ServiceError(f"{service.name} not {what} after {timeout:.0f} s; log {service.log}:\n"
                               f"{service.log_tail()}")
        time.sleep(0.25)


def log_contains(service: Service, text: str) -> bool:
    try:
        return text in Path(service.log).read_text(errors="replace")
    except OSError:
        return False


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on right now on ``host`` (in this network namespace)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


_HTTP_GET = ("import sys, urllib.request\n"
             "with urllib.request.urlopen(sys.argv[1], timeout=5) as r:\n"
             "    sys.stdout.write(r.read().decode())\n")


def http_get(url: str, netns: str | None = None, python: str = "python3") -> str:
    """Body of ``GET url``, fetched from inside ``netns`` when given (loopback is per namespace)."""
    if netns is None:
        with urllib.request.urlopen(url, timeout=5) as response:
            return response.read().decode()
    done = subprocess.run([*exec_prefix(netns), python, "-c", _HTTP_GET, url],
                          capture_output=True, text=True, timeout=30)
    if done.returncode != 0:
        raise urllib.error.URLError(done.stderr.strip().splitlines()[-1] if done.stderr.strip() else url)
    return done.stdout


def write_json(path: Path, data) -> None:
    """Write ``data`` to ``path`` atomically, readable by its owner only."""
    tmp = Path(f"{path}.tmp")
    tmp.touch(mode=0o600)
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True))
    tmp.replace(path)


#: The folder that holds the ``support`` package (``tests/``).
SUPPORT_ROOT = Path(__file__).resolve().parents[2]


def with_support_path(env: Mapping[str, str]) -> dict:
    """``env`` with ``tests/`` first on ``PYTHONPATH``: processes started for a test (the Ray
    head and its workers, a sweep's driver) can import ``support`` (fault injection callbacks)."""
    env = dict(env)
    parts = [str(SUPPORT_ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(parts))
    return env
