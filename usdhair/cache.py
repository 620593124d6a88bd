"""A cache of what a run builds from inputs that rarely change between runs: the head's
distance field (an artist iterates on the sculpt, not on the head, and the field of a
bust at 1 mm took 0.5-1.2 s of a 3-6 s run on the zoo's heads; read back, 20 ms).

Files are named by a digest of everything they are built from (the exact input arrays,
the parameters, the library version), so a file is either the right one or not found;
what is read back is the same bits as what would be built, and a run's outputs do not
depend on the cache. The directory is ``$USDHAIR_CACHE`` when set (``off``, ``0`` or
``none``: no cache), else ``$XDG_CACHE_HOME/usdhair``, else ``~/.cache/usdhair``. Files are
written whole under a temporary name and renamed into place (runs in parallel may write
the same one), and each kind keeps its :data:`MAX_FILES` newest. A cache that cannot be
read or written is passed over (logged), never an error.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

log = logging.getLogger(__name__)

#: the environment variable naming the cache directory
ENV = "USDHAIR_CACHE"
#: files kept per kind, the newest (a bust's distance field is 7-25 MB)
MAX_FILES = 16
_OFF = {"off", "0", "none", "false", "no"}


def directory() -> Path | None:
    """The cache directory (not created here), or None when the cache is off."""
    value = os.environ.get(ENV)
    if value is not None:
        if value.strip().lower() in _OFF or not value.strip():
            return None
        return Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "usdhair"


def digest(*parts: bytes | str | np.ndarray) -> str:
    """A hex digest of ``parts`` (each length-prefixed, so that no two lists of parts
    collide by concatenation). An array is hashed by its bytes in C order, read in place
    (not copied: the exact closest-point memo keys arrays of a million points)."""
    h = hashlib.blake2b(digest_size=20)
    for part in parts:
        if isinstance(part, str):
            b = memoryview(part.encode("utf-8"))
        elif isinstance(part, np.ndarray):
            b = memoryview(np.ascontiguousarray(part)).cast("B")
        else:
            b = memoryview(part).cast("B")
        h.update(b.nbytes.to_bytes(8, "little"))
        h.update(b)
    return h.hexdigest()


def path_for(kind: str, key: str, suffix: str) -> Path | None:
    """Where the file of ``kind`` for ``key`` lives, or None when the cache is off."""
    d = directory()
    return None if d is None else d / f"{kind}-{key}{suffix}"


def touch(path: Path) -> None:
    """Mark a cache file as just used (the pruning keeps the newest)."""
    try:
        os.utime(path)
    except OSError:
        pass


def store(path: Path, write: Callable[[Path], None]) -> bool:
    """Write a cache file through ``write(temporary_path)`` and rename it to ``path``; then
    keep the kind's :data:`MAX_FILES` newest. Returns whether the file is in place."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        os.close(fd)
        tmp = Path(name)
        write(tmp)
        os.replace(tmp, path)
        tmp = None
    except Exception as exc:  # a cache is never an error
        log.debug("not cached: %s (%s)", path, exc)
        return False
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
    _prune(path)
    return True


def _prune(path: Path) -> None:
    kind = path.name.split("-", 1)[0]
    try:
        files = sorted(path.parent.glob(f"{kind}-*{path.suffix}"), key=lambda p: p.stat().st_mtime, reverse=True)
        for old in files[MAX_FILES:]:
            old.unlink(missing_ok=True)
    except OSError as exc:
        log.debug("cache not pruned: %s (%s)", path.parent, exc)
