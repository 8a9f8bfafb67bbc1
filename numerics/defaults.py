"""Every enumeration and every default value of the product, stated once.

The scenario loader (its schema), the solvers, the FMU variable tables and the command line
import these; nothing else spells them.  Order matters where an FMU parameter is an index
into a tuple (``dropper_law``, ``algorithm``).
"""
from __future__ import annotations

import os
from pathlib import Path

# --- enumerations -----------------------------------------------------------------------
DROPPER_LAWS = ("continuous", "paper")     # FMU parameter dropper_law = index
MOVING_LOAD = "moving-load"    # [catenary] local_deflection beside true / false (catenary_model.moving_contact)
ALGORITHMS = ("MK", "MI")                  # FMU parameter algorithm = index
FILTERS = ("butter4-zero-phase", "butter2-zero-phase", "butter4-causal", "fft-brickwall", "none")
COUPLINGS = ("jacobi", "gauss-seidel", "iterative", "compliance")
MODES = ("cosim", "monolithic")
FMI_VERSIONS = (2, 3)

# --- defaults ---------------------------------------------------------------------------
KAPPA = 0.01                   # residual compressive stiffness of a slack dropper / k [paper]
DROPPER_LAW = "continuous"
ALGORITHM = "MK"
ELEMENT_LENGTH = 0.25          # [catenary] element_length [m] when a scenario gives part of its discretisation
TIME_STEP = 1e-3               # Newmark step h [s] (paper: 1 ms)
BETA = 0.25                    # average acceleration: unconditionally stable, no numerical damping
GAMMA = 0.5
TOLERANCE = 1e-9               # MI: largest displacement change between iterations [m]
MAX_ITERATIONS = 50            # dropper iterations per step before the step fails

COUPLING = "compliance"          # exact (the monolithic step at H = h) at about the cost of gauss-seidel
COMMUNICATION_STEP = 1e-3      # [s]
FMI_VERSION = 2
COUPLING_TOLERANCE = 1e-6      # iterative and compliance coupling: |F_out − F| [N]
MAX_COUPLING_ITERATIONS = 20

CUTOFF_HZ = 20.0               # EN 50318 low-pass
FILTER = "butter4-zero-phase"


# --- where the product keeps what it builds once (FMUs, statics checks, filter designs) ---
CACHE_ENV = "CATENARY_COSIM_CACHE"


# Kernel file systems: a folder there is no place for files (writes fail, or mean something else).
_KERNEL_FILE_SYSTEMS = ("/proc", "/sys")


class CacheFolderError(ValueError):
    """The cache folder cannot be used; the message is the one line the command line prints."""


def cache_folder(cache_root=None) -> Path:
    """The cache (``CATENARY_COSIM_CACHE``, default ``~/.cache/catenary-cosim``).  The variable set
    to the empty string is refused (it would put the cache in the current folder)."""
    if cache_root:
        return Path(cache_root)
    raw = os.environ.get(CACHE_ENV)
    if raw is None:
        return Path.home() / ".cache" / "catenary-cosim"
    if raw == "":
        raise CacheFolderError(_refusal(raw, "a folder path (unset it for the default ~/.cache/catenary-cosim; "
                                             "the empty string would put the cache in the current folder)"))
    return Path(raw)


def _refusal(value: str, allowed: str, default: bool = False) -> str:
    where = (f"cache folder (the default: {CACHE_ENV} is not set)" if default
             else f"environment variable {CACHE_ENV}")
    return f"{where} = {value!r} is not allowed: {allowed}"


def check_cache_folder(cache_root=None) -> Path:
    """The cache folder, checked before any work (the commands that build or run call this
    first): made if needed and written to once (a probe file, removed), so that a file, a
    folder under a file, a kernel file system (/proc, /sys), a read-only or an unwritable
    place, or the empty string ends with CacheFolderError (one line) instead of a traceback
    after the work.  Returns the folder."""
    import tempfile
    default = not cache_root and CACHE_ENV not in os.environ
    folder = cache_folder(cache_root)
    value = str(folder)

    def refuse(why: str):
        raise CacheFolderError(_refusal(value, f"a folder the cache can be written to ({why})", default))
    real = os.path.realpath(folder)
    for kernel in _KERNEL_FILE_SYSTEMS:
        if real == kernel or real.startswith(kernel + os.sep):
            refuse(f"{real} is in {kernel}, a kernel file system")
    absolute = Path(os.path.abspath(folder))
    for p in (absolute, *absolute.parents):
        if p.exists() and not p.is_dir():
            refuse("it is a file" if p == absolute else f"it is under {p}, a file")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        refuse(f"it cannot be made: {e.strerror or e}")
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-check-", dir=folder)
        try:
            os.write(fd, b"x")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as e:
        refuse(f"it cannot be written: {e.strerror or e}")
    return folder


def report_damaged(what: str, path, reason: str) -> None:
    """One line on stderr when a cache entry fails its check and is rebuilt: the run goes on
    with the rebuilt entry, never with the damaged one."""
    import sys
    print(f"catenary-cosim: the cached {what} {path} is damaged ({reason}): rebuilding it", file=sys.stderr, flush=True)
