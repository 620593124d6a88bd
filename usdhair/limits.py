"""Bounds on what a run may allocate, checked before the allocation.

Every grid and dense block a stage builds is sized from the region that matters (the hair's
bounds plus a margin) and its memory estimated first; above the limit the run stops with an
:class:`~usdhair.errors.InputError` (exit 2) that says which grid, how big and what to change,
instead of being killed by the kernel after minutes.
"""

from __future__ import annotations

import logging
import os

from .errors import InputError

log = logging.getLogger(__name__)

MIB = 1024.0 * 1024.0


def available_mib() -> float:
    """Memory the system can give (MemAvailable), MiB; 8 GiB when it cannot be read."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    if hasattr(os, "sysconf"):
        try:
            return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / MIB
        except (ValueError, OSError):
            pass
    return 8192.0


class MemoryBudget:
    """The most one run may allocate at once.

    Parameters
    ----------
    limit_mib : MiB (``--memory-limit``); default: the memory available now.
    """

    def __init__(self, limit_mib: float | None = None) -> None:
        if limit_mib is not None and not limit_mib > 0:
            raise InputError(f"--memory-limit {limit_mib}: must be a positive number of MiB")
        self.limit_mib = float(limit_mib) if limit_mib is not None else available_mib()
        self.largest: tuple[str, float] = ("", 0.0)

    def check(self, what: str, nbytes: float, hint: str) -> None:
        """Raise :class:`InputError` when ``nbytes`` exceeds the limit; else remember it."""
        mib = nbytes / MIB
        if mib > self.largest[1]:
            self.largest = (what, mib)
        if mib > self.limit_mib:
            raise InputError(f"{what} would need {_size(mib)}, more than the {self.limit_mib:.0f} MiB "
                             f"allowed (--memory-limit MIB, default the memory available); {hint}")
        log.debug("%s: %.1f MiB", what, mib)


def _size(mib: float) -> str:
    """A memory size in words: GiB from 1 GiB up, MiB below."""
    return f"{mib / 1024.0:.1f} GiB" if mib >= 1024.0 else f"{mib:.1f} MiB"
