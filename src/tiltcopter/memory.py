"""Memory estimates before big allocations: a request that cannot fit is refused with its numbers."""

from __future__ import annotations

import os

from .errors import ResourceError

__all__ = ["available_memory", "check_memory"]

_UNCHECKED = 64 * 2**20    # bytes


def available_memory() -> int:
    """Bytes this process may still allocate: ``MemAvailable`` (Linux), else the physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def check_memory(needed: float, what: str, hint: str) -> None:
    """Refuse (``ResourceError``, with both numbers) a request whose estimate ``needed`` (bytes)
    passes 80 % of the memory available, before allocating it.  Below 64 MiB nothing is read
    (``/proc/meminfo`` costs a one-vehicle run's set-up tens of microseconds)."""
    if needed < _UNCHECKED:
        return
    have = available_memory()
    if needed > 0.8 * have:
        raise ResourceError(f"{what} needs about {needed / 2**30:.3g} GiB; this machine has {have / 2**30:.3g} GiB "
                            f"available; {hint}")
