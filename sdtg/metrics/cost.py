"""What a computation costs the process: its peak resident memory.

Linux keeps a process's peak resident set size (``VmHWM`` in ``/proc/self/status``) and lets
the process reset it (writing ``5`` to ``/proc/self/clear_refs``), so the peak of one step
(a fit, a synthesis) can be read apart from what the process held before.  Elsewhere only the
lifetime peak exists (``getrusage``'s ``ru_maxrss``).

Examples
--------
>>> from sdtg.metrics.cost import peak_rss_mb, reset_peak_rss
>>> reset_peak_rss()                       # doctest: +SKIP
True
>>> model.fit(X, theta)                    # doctest: +SKIP
>>> peak_rss_mb()                          # doctest: +SKIP
412.3
"""
from __future__ import annotations

import re
from pathlib import Path

_STATUS = Path("/proc/self/status")
_CLEAR_REFS = Path("/proc/self/clear_refs")
_VMHWM = re.compile(r"VmHWM:\s+(\d+)\s+kB")


def reset_peak_rss() -> bool:
    """Reset this process's peak-RSS mark (``VmHWM``) to its current resident size.

    Returns
    -------
    bool
        True if reset; False where the kernel does not allow it (not Linux, or
        ``/proc/self/clear_refs`` not writable): :func:`peak_rss_mb` then reports the
        process's lifetime peak.
    """
    try:
        _CLEAR_REFS.write_text("5")
        return True
    except OSError:
        return False


def peak_rss_mb() -> float:
    """Peak resident memory of this process, in MiB (1024**2 bytes).

    Returns
    -------
    float
        ``VmHWM`` since the last :func:`reset_peak_rss` (Linux), else the lifetime peak
        ``ru_maxrss`` (read as KiB, as Linux reports it).
    """
    try:
        m = _VMHWM.search(_STATUS.read_text())
        if m:
            return int(m.group(1)) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
