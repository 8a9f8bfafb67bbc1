"""Helpers shared by the FMU tests: the external checker (fmutool) and sanitizer runs of an
ASan/UBSan FMU build from Python.

One policy for every tool: the test command (scripts/test) installs it, so a missing tool is a
failure that says how to install it, never a skip.  Tools the Python extras install (fmutool)
are looked up in the running interpreter's bin folder (the venv's), not on PATH: pytest run as
``.venv/bin/python -m pytest`` without the venv on PATH finds them too.  Import as
``from fmu_helpers import ...`` (pytest puts tests/ on sys.path: the directory has no
__init__.py).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SANITIZER_OK = "SANITIZED RUN OK"


def assert_fmutool_compliant(fmu: str | os.PathLike) -> str:
    """`fmutool -input X.fmu -check` (fmu-manipulation-toolbox) finds nothing.  The test
    command installs fmu-manipulation-toolbox, so a missing fmutool is a failure, not a skip.
    Returns its output."""
    exe = require("fmutool")
    result = subprocess.run([exe, "-input", str(fmu), "-check"], capture_output=True, text=True, timeout=120)
    output = result.stdout + result.stderr
    # fmutool exits with 7 when -check finds errors, and logs them at level ERROR.
    assert result.returncode == 0, output
    assert "ERROR" not in output, output
    assert "seems to be compliant with FMI-" in output, output
    assert "No semantic error" in output, output
    return output


def libasan_path() -> str | None:
    """The C compiler's libasan.so (to LD_PRELOAD into a Python host), or None."""
    try:
        out = subprocess.run(["cc", "-print-file-name=libasan.so"], capture_output=True, text=True,
                             timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return out if out and out != "libasan.so" and Path(out).exists() else None


def require_libasan() -> str:
    """libasan.so, or a failure with the install hint (gcc brings it: Debian's libgcc-12-dev)."""
    libasan = libasan_path()
    if libasan is None:
        pytest.fail("libasan (gcc's AddressSanitizer runtime) not found: install gcc "
                    "(apt-get install gcc; scripts/install_tools.sh does) — the test command installs it")
    return libasan


# fmpy hands FMI 2 FMUs `CDLL(find_library("c")).calloc/free` as the host allocator: a
# dlsym on libc's own handle, which bypasses the preloaded libasan's interposition, so the
# model's heap blocks would have no redzones and overflows in them would go unnoticed.  The
# preamble points fmpy at the process-wide (interposed) calloc/free before any FMU is loaded.
ASAN_HOST_ALLOCATOR = """
import ctypes as _ctypes, fmpy as _fmpy
_process = _ctypes.CDLL(None)
_fmpy.calloc, _fmpy.free = _process.calloc, _process.free
_fmpy.calloc.argtypes, _fmpy.calloc.restype = [_ctypes.c_size_t, _ctypes.c_size_t], _ctypes.c_void_p
_fmpy.free.argtypes, _fmpy.free.restype = [_ctypes.c_void_p], None
"""


def run_python_sanitized(script: str, timeout: float = 300, asan_host_allocator: bool = True) -> str:
    """Run `script` in a fresh Python with libasan preloaded (for FMUs built with
    sanitize=True) and require a clean exit, the marker line ``SANITIZED RUN OK`` printed by
    the script, and no AddressSanitizer / UBSan report.  Leak detection is off (the Python
    host itself is not leak-free).  With `asan_host_allocator` the script is preceded by
    ASAN_HOST_ALLOCATOR (FMI 2 host allocations checked by ASan too).  Fails if libasan is
    not available.  Returns the output."""
    if asan_host_allocator:
        script = ASAN_HOST_ALLOCATOR + script
    libasan = require_libasan()
    env = {"LD_PRELOAD": libasan, "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1", "PATH": "/usr/bin:/bin",
           "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env,
                            timeout=timeout)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-6000:]
    assert SANITIZER_OK in result.stdout, output[-6000:]
    assert "ERROR: AddressSanitizer" not in output and "runtime error" not in output, output[-6000:]
    return output


# How to get each tool the tests run (scripts/test does all of it).
INSTALL_HINTS = {
    "fmutool": 'pip install -e ".[interop]" (fmu-manipulation-toolbox)',
    "clang": "apt-get install clang (scripts/install_tools.sh)",
    "cmake": "apt-get install cmake (scripts/install_tools.sh)",
    "nm": "apt-get install binutils (scripts/install_tools.sh)",
    "cc": "apt-get install gcc (scripts/install_tools.sh)",
    "gcc": "apt-get install gcc (scripts/install_tools.sh)",
}


def find_tool(tool: str) -> str | None:
    """`tool` in the running interpreter's bin folder (the venv's console scripts), else on PATH."""
    local = Path(sys.executable).parent / tool
    if local.is_file() and os.access(local, os.X_OK):
        return str(local)
    return shutil.which(tool)


def require(tool: str) -> str:
    """The path of a tool the tests need.  One policy for every tool: the test command
    (scripts/test) installs it, so a missing one is a failure with the install hint, never a skip."""
    path = find_tool(tool)
    if path is None:
        hint = INSTALL_HINTS.get(tool, "the project's test command installs it (scripts/test)")
        pytest.fail(f"{tool} is not installed: {hint}")
    return path


def load_script(name: str, folder: str = "scripts"):
    """Import scripts/<name>.py (or another folder's) as a module, without adding the folder to
    sys.path: the scripts are programs, not a package, and a path entry would let their names
    shadow modules for every later test."""
    import importlib.util
    if name in sys.modules:
        return sys.modules[name]
    path = Path(__file__).resolve().parents[1] / folder / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module          # before running it: dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module
