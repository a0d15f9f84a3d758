"""The library's compiled (numba) kernels: loading them ahead of the work that is timed, and the
seconds that loading took.

Every kernel has one explicit signature (:mod:`sdtg._jit`), so a kernel module compiles all its
kernels when it is imported -- or, on every later run, loads them from numba's on-disk cache
(``__pycache__`` beside the source, or ``$NUMBA_CACHE_DIR``).  On a fresh install that first
import is the compiler's: seconds of CPU, once.  This module says how long it took, so that a
caller can report it apart from the work it would otherwise hide in (a fit's first EM
iteration), and can pay for it before that work starts (:func:`load_kernels`).

Importing this module imports neither numba nor a kernel module.
"""
from __future__ import annotations

import importlib
import sys
import time

#: The kernel modules, in the order a fit first needs them (forward kinematics reads the data).
KERNEL_MODULES = ("sdtg.motion._fk_kernel", "sdtg.model._fb_kernels", "sdtg.structure._numba_kernels",
                  "sdtg.synthesis.mlpg._band_kernel")
#: The kernel modules every fit needs.
FIT_KERNEL_MODULES = KERNEL_MODULES[:3]
#: The kernel modules a synthesis method needs beyond them: the ML trajectory's banded assembly
#: (about a quarter of a fresh install's compile, which a keypose run need not pay).
SYNTHESIS_KERNEL_MODULES = {"mlpg": ("sdtg.synthesis.mlpg._band_kernel",)}


def kernels_for(synthesis_method: str | None = None) -> tuple[str, ...]:
    """The kernel modules a fit followed by ``synthesis_method`` (None: no synthesis) uses."""
    return FIT_KERNEL_MODULES + SYNTHESIS_KERNEL_MODULES.get(str(synthesis_method), ())

_seconds: dict[str, float] = {}
_taken: set[str] = set()     #: modules whose seconds :func:`take_kernel_seconds` has handed out


def record_import(module: str, started: float) -> None:
    """Called by a kernel module at the end of its import: ``started`` is ``time.perf_counter()``
    at its top, so the difference is the seconds its kernels took to compile or to load."""
    _seconds[module] = time.perf_counter() - started


def kernel_seconds() -> float:
    """Seconds this process has spent importing kernel modules so far (compiling their kernels
    or loading them from numba's cache), whoever imported them."""
    return float(sum(_seconds.values()))


def kernel_import_seconds() -> dict[str, float]:
    """The same, per kernel module imported so far."""
    return dict(_seconds)


def take_kernel_seconds() -> float:
    """Seconds of the kernel imports not taken by an earlier call: on the first call of a process
    all of them, later exactly 0.0 unless another kernel module was imported in between.

    A process that fits several times (a sweep's worker) reports the compiler's seconds once,
    with the fit that waited for them, instead of once per fit or not at all.
    """
    new = [m for m in _seconds if m not in _taken]
    _taken.update(new)
    return float(sum(_seconds[m] for m in new))


def load_kernels(modules=KERNEL_MODULES) -> float:
    """Import the kernel modules not imported yet; returns the seconds this call took (0.0 when
    every one was already loaded).

    Parameters
    ----------
    modules : sequence of str
        Kernel modules (default: all of :data:`KERNEL_MODULES`).
    """
    t0 = time.perf_counter()
    for name in modules:
        if name not in KERNEL_MODULES:
            raise ValueError(f"{name!r} is not a kernel module; expected one of {', '.join(KERNEL_MODULES)}")
        if name not in sys.modules:
            importlib.import_module(name)
    return time.perf_counter() - t0


__all__ = ["FIT_KERNEL_MODULES", "KERNEL_MODULES", "SYNTHESIS_KERNEL_MODULES", "kernel_import_seconds",
           "kernel_seconds", "kernels_for", "load_kernels", "record_import", "take_kernel_seconds"]
