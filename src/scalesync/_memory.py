"""How much memory a piece of work needs, and refusing what cannot fit.

A run that cannot fit is refused before it allocates anything, with the estimate and what
the machine has, instead of allocating gigabytes and dying with a raw ``MemoryError`` (or
being killed by the operating system, or by a Dask nanny, which takes its worker with it).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
from collections.abc import Iterator

from ._errors import MemoryLimitError

__all__ = ["available_bytes", "fits", "format_bytes", "memory_cap", "require_memory"]

_CAP: contextvars.ContextVar[float | None] = contextvars.ContextVar("memory_cap", default=None)

#: Work is refused when its estimate exceeds this fraction of the memory available.
USABLE_FRACTION = 0.8


def available_bytes() -> int | None:
    """Memory available to a new allocation on this machine (``MemAvailable``), or None."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return None


def format_bytes(n: float) -> str:
    """``n`` bytes in binary units, three significant digits."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    raise AssertionError  # pragma: no cover


@contextlib.contextmanager
def memory_cap(limit: float | None) -> Iterator[None]:
    """Within this block, :func:`require_memory` counts at most ``limit`` bytes as
    available (a Dask worker's memory limit: past it the worker is restarted)."""
    token = _CAP.set(limit)
    try:
        yield
    finally:
        _CAP.reset(token)


def _usable() -> float | None:
    """The bytes that can be had: what is available, capped by :func:`memory_cap`
    (None: unknown)."""
    have: float | None = available_bytes()
    limit = _CAP.get()
    if limit is not None:
        have = limit if have is None else min(have, limit)
    return have


def fits(needed: float) -> bool:
    """Whether ``needed`` bytes can be had (see :func:`require_memory`)."""
    have = _usable()
    return have is None or needed <= USABLE_FRACTION * have


def require_memory(needed: float, *, what: str, fix: str) -> None:
    """Raise :class:`MemoryLimitError` when ``needed`` bytes exceed what can be had:
    :data:`USABLE_FRACTION` of the memory available, capped by :func:`memory_cap`."""
    if fits(needed):
        return
    have = _usable()
    assert have is not None  # fits() holds when it is unknown
    raise MemoryLimitError(
        f"{what} needs about {format_bytes(needed)} of memory and this machine has "
        f"{format_bytes(have)} available: {fix}",
        needed=int(needed),
        available=int(have),
    )
