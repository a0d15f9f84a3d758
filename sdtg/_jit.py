"""Explicit numba signatures for the library's compiled kernels: each kernel compiles for one
type signature, once, when its module is imported (then loads from numba's on-disk cache).

Why explicit signatures: a kernel left to numba's lazy dispatch compiles a new specialisation
for every new combination of argument types it meets (a read-only array, a strided view, an
int32 index array...), and it compiles in the middle of whatever called it first -- inside a
fit, whose measured seconds then include the compiler.  With one signature per kernel, the
kernel module compiles (or loads from the cache) everything on import, a call with other
types is refused (``TypeError: No matching definition``) instead of compiling again, and
:func:`sdtg.compiled.warm_up` can pay for it before the work that is timed.

Inputs a kernel only reads are typed read-only: numba passes a writable array to a read-only
parameter (not the reverse), so one signature serves both.
"""
from __future__ import annotations

from numba import types

f8, i8, b1 = types.float64, types.int64, types.boolean


def array(dtype, ndim: int, readonly: bool = False) -> types.Array:
    """A C-contiguous numba array type (``readonly``: the kernel never writes it)."""
    return types.Array(dtype, ndim, "C", readonly=readonly)


def inp(dtype, ndim: int) -> types.Array:
    """A read-only C-contiguous input array."""
    return array(dtype, ndim, readonly=True)


def out(dtype, ndim: int) -> types.Array:
    """A C-contiguous array the kernel writes."""
    return array(dtype, ndim)
