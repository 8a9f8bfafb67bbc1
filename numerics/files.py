"""Files written whole or not at all.

Every result, cache entry and package the project writes goes through these: the data goes to
a temporary file in the destination's folder, is flushed to disk, and is renamed over the
destination, so a reader, a crash or an interrupt sees the old file or the whole new one,
never a part.
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write", "atomic_path"]

# A temporary file is made private (0600); the file it becomes gets the mode a plain open()
# would have given it (0666 less the umask), read once here: os.umask can only be read by
# setting it.
_UMASK = os.umask(0o022)
os.umask(_UMASK)
_MODE = 0o666 & ~_UMASK


def _set_mode(fh) -> None:
    if hasattr(os, "fchmod"):               # POSIX (and Windows from Python 3.13)
        os.fchmod(fh.fileno(), _MODE)


def atomic_write(path, data: str | bytes | None = None, writer: Callable | None = None) -> Path:
    """Write ``data`` (text or bytes), or what ``writer(open_file)`` writes (text, newline=""),
    to ``path`` whole or not at all; its folder is made if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb" if isinstance(data, bytes) else "w", newline="" if writer else None) as fh:
            if writer is not None:
                writer(fh)
            else:
                fh.write(data)
            fh.flush()
            _set_mode(fh)
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def atomic_path(path, fill: Callable[[Path], object]) -> Path:
    """Like atomic_write, for a writer that takes a path: ``fill(temporary path)`` writes the
    file (e.g. a copy or a zip), which then replaces ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        fill(Path(tmp))
        with open(tmp, "rb+") as fh:
            _set_mode(fh)
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
