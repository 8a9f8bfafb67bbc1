"""Compiled object files, kept by what they are made from, so an FMU is compiled only once.

An FMU's binary is made of the model's C sources, which do not change from one catenary
design to the next, and a small generated variable table (fmu_variables.c/.h, which holds the
instantiation token and so differs per design).  Without this cache every new design, FMI
version or sweep case recompiled the whole kernel (≈ 12 s of CPU per platform, most of it the
sweeps in regular_sweep.c); with it only the files that see the table are compiled again.

The key is the one ccache's preprocessor mode uses: the compiler's identity (its ``--version``
and the file it runs), the flags that reach code generation, and the **preprocessed** source
(``-E -P``: every header it includes, every macro expanded).  So a changed header, a changed
``-D`` or another compiler can never hit an old object, and the FMI 2 and FMI 3 builds of a
kernel file, whose preprocessed text is the same, share one object.  ``-I`` and ``-D`` flags
are left out of the key because their whole effect is in the preprocessed text (and ``-I``
names temporary folders).

The objects live in ``<cache>/objects`` (``CATENARY_COSIM_CACHE``, numerics.defaults); a file
is written whole (a temporary file renamed into place) under a lock, so concurrent builders
compile an object once, with its size and SHA-256 beside it (``<key>.o.sha256``, written
after it: numerics.files.write_checked).  A hit is verified against it: a damaged object is
reported on stderr and compiled again, never linked.  When the cache cannot be written the object is just compiled.  The
cache keeps the MAX_OBJECTS objects used last (an edited source leaves its old objects
behind; they are pruned once there are too many).
"""
from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from numerics.defaults import cache_folder
from numerics.files import CHECKSUM_SUFFIX, read_cached, write_checked

__all__ = ["compile_object", "compile_command", "object_key", "prune", "MAX_OBJECTS"]

# The preprocessor-only flags: their effect is all in the preprocessed text.
_PREPROCESSOR_FLAGS = ("-I", "-D", "-U")

# At most this many objects are kept, the least recently used going first: 160 kB each on
# average in the cache the whole test suite leaves (173 objects, 28 MB, sanitizer builds with
# debug information the largest), so ≈ 160 MB at the most.
MAX_OBJECTS = 1000


@functools.lru_cache(maxsize=None)
def _compiler_identity(tool: tuple[str, ...]) -> str:
    """What says which compiler ``tool`` is: its ``--version`` and the file it runs."""
    exe = shutil.which(tool[0]) or tool[0]
    try:
        st = os.stat(exe)
        stamp = f"{os.path.realpath(exe)} {st.st_size} {st.st_mtime_ns}"
    except OSError:
        stamp = exe
    if len(tool) > 2 and tool[1] == "-m":   # a compiler from a Python package (python -m ziglang cc)
        try:
            from importlib.metadata import version as package_version
            stamp += f" {tool[2]} {package_version(tool[2])}"
        except Exception:                   # not an installed distribution: the rest must tell
            pass
    try:   # in a scratch folder: zig cc -target ...-macos --version writes an empty a.o into its cwd
        with tempfile.TemporaryDirectory(prefix="cc_version_") as scratch:
            out = subprocess.run([*tool, "--version"], capture_output=True, text=True, timeout=60, cwd=scratch)
        version = out.stdout + out.stderr
    except (OSError, subprocess.SubprocessError):
        version = "?"
    return f"{stamp}\n{version}"


def _codegen_flags(flags: Sequence[str]) -> list[str]:
    out, skip = [], False
    for f in flags:
        if skip:
            skip = False
        elif f in _PREPROCESSOR_FLAGS:
            skip = True                     # "-I dir": the next argument is the folder
        elif not f.startswith(_PREPROCESSOR_FLAGS):
            out.append(f)
    return out


def object_key(tool: Sequence[str], flags: Sequence[str], source: str, cwd: Path) -> str | None:
    """The cache key of compiling ``source`` with ``tool flags``, or None when the source does
    not preprocess (the compile itself then reports why)."""
    try:
        pre = subprocess.run([*tool, *flags, "-E", "-P", source], capture_output=True, cwd=cwd, timeout=300)
    except (OSError, subprocess.SubprocessError):
        return None
    if pre.returncode != 0:
        return None
    h = hashlib.sha256()
    for part in (_compiler_identity(tuple(tool)), "\0".join(tool), "\0".join(_codegen_flags(flags))):
        h.update(part.encode())
        h.update(b"\0\0")
    h.update(pre.stdout)
    return h.hexdigest()[:32]


class _Lock:
    """An exclusive lock on a file (POSIX); no lock where fcntl does not exist."""

    def __init__(self, path: Path):
        self.path, self.fd = path, None

    def __enter__(self):
        try:
            import fcntl
            self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            fcntl.flock(self.fd, fcntl.LOCK_EX)
        except (ImportError, OSError):
            self.fd = None
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            os.close(self.fd)               # closing releases the lock


def compile_command(tool: Sequence[str], flags: Sequence[str], source: str, obj: Path) -> list[str]:
    """The compiler command that makes ``obj`` from ``source``."""
    return [*tool, *flags, "-c", "-o", str(obj), source]


def compile_object(tool: Sequence[str], flags: Sequence[str], source: str, obj: Path, cwd: Path, what: str,
                   run: Callable[[list[str], Path, str], None], cache_root=None) -> bool:
    """Make ``obj`` from ``source``: copied from the cache when an identical compile was done
    before, otherwise compiled by ``run(command, cwd, what)`` (which raises on a compiler error)
    and stored.  Returns whether it came from the cache."""
    command = compile_command(tool, flags, source, obj)
    key = object_key(tool, flags, source, cwd)
    if key is None:
        run(command, cwd, what)
        return False
    store = cache_folder(cache_root) / "objects"
    cached = store / f"{key}.o"
    try:
        store.mkdir(parents=True, exist_ok=True)
    except OSError:
        run(command, cwd, what)
        return False
    with _Lock(store / f"{key}.lock"):
        data = read_cached(cached, "compiled object")   # None: not there (or pruned just now), damaged
        if data is not None:
            Path(obj).write_bytes(data)
            try:
                os.utime(cached)            # its last use, for the pruning
            except OSError:
                pass
            return True
        run(command, cwd, what)
        try:
            write_checked(cached, Path(obj).read_bytes())
        except OSError:
            return False                    # a cache that cannot be written: the object is built all the same
    prune(store)
    return False


def prune(store: Path, most: int = MAX_OBJECTS) -> int:
    """Keep the ``most`` objects used last (a hit renews an object's time): with more, the
    oldest go until three quarters of ``most`` are left.  Returns how many were removed."""
    try:
        entries = [(e.stat().st_mtime, e.path) for e in os.scandir(store) if e.name.endswith(".o")]
    except OSError:
        return 0
    if len(entries) <= most:
        return 0
    entries.sort()
    removed = 0
    for _, path in entries[:len(entries) - (3 * most) // 4]:
        for f in (path, path + CHECKSUM_SUFFIX, path[:-2] + ".lock"):
            try:
                os.unlink(f)
            except OSError:
                pass
        removed += 1
    return removed
