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

__all__ = ["atomic_write", "atomic_path", "write_checked", "read_checked", "read_cached", "file_checksum",
           "DamagedFile"]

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


# --- files whose content is checked when read back (the caches' derived data) -------------
CHECKSUM_SUFFIX = ".sha256"


class DamagedFile(ValueError):
    """A file read back does not match the checksum written with it (``reason`` says how)."""

    def __init__(self, path, reason: str):
        self.path, self.reason = Path(path), reason
        super().__init__(f"{path}: {reason}")


def file_checksum(data: bytes) -> str:
    """``"<size> <SHA-256 hex>"`` of ``data``: the line a checksum file holds."""
    import hashlib
    return f"{len(data)} {hashlib.sha256(data).hexdigest()}"


def write_checked(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` and its checksum to ``path + ".sha256"``, each whole or not at
    all (atomic_write), the checksum last: a reader that finds the checksum finds the whole data."""
    path = Path(path)
    atomic_write(path, bytes(data))
    atomic_write(path.with_name(path.name + CHECKSUM_SUFFIX), file_checksum(data) + "\n")
    return path


def read_checked(path) -> bytes | None:
    """The content of a file written by ``write_checked``, verified against its checksum.  None when
    there is no checksum (never written whole by write_checked: nothing to trust, and nothing to
    report); ``DamagedFile`` when the content is missing or does not match it."""
    path = Path(path)
    try:
        expected = path.with_name(path.name + CHECKSUM_SUFFIX).read_text(encoding="ascii", errors="replace").strip()
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as e:
        raise DamagedFile(path, f"its checksum cannot be read ({e.strerror})") from None
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DamagedFile(path, "missing (its checksum is there)") from None
    except OSError as e:
        raise DamagedFile(path, f"cannot be read ({e.strerror})") from None
    if file_checksum(data) != expected:
        size = expected.split(" ", 1)[0]
        why = (f"{len(data)} bytes where {size} were written" if size != str(len(data))
               else "its SHA-256 differs from the one written with it")
        raise DamagedFile(path, why)
    return data


def read_cached(path, what: str) -> bytes | None:
    """A cache entry written by ``write_checked``: its verified content, or None when it is to be
    built (absent, without its checksum, or damaged — a damaged one is said in one line on stderr,
    ``numerics.defaults.report_damaged``, and never used)."""
    try:
        return read_checked(path)
    except DamagedFile as e:
        from .defaults import report_damaged
        report_damaged(what, path, e.reason)
    except OSError:
        pass                      # a checksum that cannot be read is DamagedFile; anything else: build it
    return None

