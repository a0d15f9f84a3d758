"""A private network namespace with nothing but its own loopback, for a one-machine trial cluster.

``ray start --node-ip-address=127.0.0.1`` replaces a loopback address by the machine's
routable one (Ray wants its nodes reachable from other hosts).  In a namespace whose only
interface is ``lo`` there is no route out, Ray falls back to 127.0.0.1, and every byte the
trial cluster sends stays on that loopback.  Needs root (``ip netns``, from iproute2).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess

_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,32}$")


def exec_prefix(netns: str | None) -> list[str]:
    """``["ip", "netns", "exec", netns]``, or ``[]`` for the current namespace."""
    if netns is None:
        return []
    return ["ip", "netns", "exec", netns]


def netns_available() -> str | None:
    """None if this process can create network namespaces, else the reason it cannot."""
    if shutil.which("ip") is None:
        return "the `ip` command (Debian package iproute2) is not installed"
    if os.geteuid() != 0:
        return "creating a network namespace needs root"
    return None


def create(name: str) -> str:
    """Create namespace ``name`` with its loopback up and no other interface; returns the name."""
    if not _NAME.match(name):
        raise ValueError(f"netns name {name!r}: expected 1-32 characters of letters, digits, '_.-'")
    reason = netns_available()
    if reason:
        raise RuntimeError(f"cannot create network namespace {name!r}: {reason}")
    _ip("netns", "add", name)
    try:
        _ip("-n", name, "link", "set", "lo", "up")
    except RuntimeError:
        delete(name)
        raise
    return name


def delete(name: str) -> None:
    """Delete namespace ``name`` if it exists (its processes must be stopped first)."""
    done = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    if any(line.split()[0] == name for line in done.stdout.splitlines() if line.strip()):
        _ip("netns", "del", name)


def _ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"`ip {' '.join(args)}` failed: {done.stderr.strip()}")
