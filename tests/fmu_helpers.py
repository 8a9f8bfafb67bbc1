"""The one module of helpers the test files share (no test file imports another): the tools
(fmutool, compilers, libasan) and sanitizer runs of an ASan/UBSan FMU build from Python; scripts/
loaded as modules without sys.path edits (load_script); waiting for a child process by
condition (wait_until_busy) instead of a fixed sleep; the first-use notice in stderr; the
repository's git status (stray files); the numbers docs/validation.md prints; the C catenary
kernel driver's sources and inputs; the monolithic-against-co-simulation assertions.

One policy for every tool: the test command (scripts/test) installs it, so a missing tool is a
failure that says how to install it, never a skip.  Tools the Python extras install (fmutool)
are looked up in the running interpreter's bin folder (the venv's), not on PATH: pytest run as
``.venv/bin/python -m pytest`` without the venv on PATH finds them too.  Import as
``from fmu_helpers import ...`` (pytest puts tests/ on sys.path: the directory has no
__init__.py).
"""
from __future__ import annotations

import os
import re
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


def without_first_use_notice(stderr: str) -> str:
    """stderr without the line a cold cache adds while the FMUs compile (fmu_builder/cache.py:
    ``catenary-cosim: ... (first use; ...)``).  The suite runs on a fresh cache (conftest.py), so
    whichever process is first to need a design's FMUs prints it; a test of the one error line
    looks past it."""
    return "\n".join(line for line in stderr.splitlines()
                     if not (line.startswith("catenary-cosim: ") and "(first use;" in line)) + ("\n" if stderr.endswith("\n") else "")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process `pid` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_until_busy(proc, cpu_s: float, timeout: float = 120.0) -> None:
    """Wait until the child `proc` (a Popen) has used `cpu_s` seconds of CPU — past its start-up
    and into its work, however loaded the machine — polling every 50 ms; fails if it exits first
    or does not get there within `timeout` seconds of wall time.  Instead of a fixed sleep, which
    on a busy machine may still fall into the start-up."""
    import time
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the process ended (exit code {proc.returncode}) before using {cpu_s} s of CPU")
        try:
            if cpu_seconds(proc.pid) >= cpu_s:
                return
        except (FileNotFoundError, ProcessLookupError):
            continue
        time.sleep(0.05)
    pytest.fail(f"the process did not use {cpu_s} s of CPU within {timeout} s")


# What git shows as ignored and may appear when the suite or a command runs: the caches the
# README documents (tests/conftest.py, tests/test_no_stray_files.py).
_CACHE_PARTS = ("__pycache__",)
_CACHE_TOPS = (".venv/", ".pytest_cache/", "build/", "catenary_cosim.egg-info/")


def git_status_entries(repo) -> set[str] | None:
    """The untracked and ignored entries of `git status --porcelain --ignored` ('XY path'), or
    None outside a git checkout."""
    try:
        proc = subprocess.run(["git", "status", "--porcelain", "--ignored"], cwd=repo, capture_output=True,
                              text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return None
    if proc.returncode != 0:
        return None
    return {line for line in proc.stdout.splitlines() if line[:2] in ("??", "!!")}


def is_cache_entry(entry: str) -> bool:
    """A `git status --porcelain` entry inside one of the documented caches."""
    path = entry[3:].strip('"')
    return path.startswith(_CACHE_TOPS) or any(part in _CACHE_PARTS for part in path.split("/"))


def documented_validation_values() -> dict[int, dict[str, float]]:
    """The 'ours' column of the first (continuous-law) validation block of docs/validation.md."""
    from evaluation.en50318 import QUANTITIES
    labels = dict((label, key) for key, label in QUANTITIES)
    text = (Path(__file__).resolve().parents[1] / "docs" / "validation.md").read_text()
    block = text[text.index("### Continuous dropper law"):text.index("### Paper dropper law")]
    out: dict[int, dict[str, float]] = {}
    speed = None
    for line in block.splitlines():
        m = re.match(r"EN 50318 validation at (\d+) km/h", line)
        if m:
            speed = int(m.group(1))
            out[speed] = {}
            continue
        for label, key in labels.items():
            if speed is not None and line.startswith(label):
                out[speed][key] = float(line[len(label):].split()[0])
    assert set(out) == {250, 300} and all(len(v) == len(QUANTITIES) for v in out.values()), out
    return out


# ---------------------------------------------------------------- the C catenary kernel's driver
# (tests/test_catenary_kernel.py, tests/test_exact_coupling.py): the kernel alone (model.c is
# the FMU adapter, built by fmu_builder.build), compiled with the product's warning flags.
_ROOT = Path(__file__).resolve().parents[1]
SRC = [_ROOT / "fmu_src/tests/catenary_kernel_driver.c"] + sorted(
    p for p in (_ROOT / "fmu_src/catenary").glob("*.c") if p.name != "model.c")
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden", "-fPIC", "-O2"]
GCC = shutil.which("gcc") or "gcc"       # missing: the build fails, and says so


def build_kernel_driver(driver: Path, exe: Path) -> Path:
    """``exe`` from the driver source ``driver`` and the kernel (SRC[1:]) with CFLAGS, each file
    compiled by the host compiler the FMU builder uses (``$CC``, else cc) through the object cache
    (fmu_builder/objects.py: the run's cache, conftest.py), so the kernel's objects are the
    catenary FMU builds' own, compiled once per run; a compile must print nothing (no warning).
    Linked with libm."""
    import shlex
    from concurrent.futures import ThreadPoolExecutor

    from fmu_builder.objects import compile_object
    tool = tuple(shlex.split(os.environ.get("CC", "cc")))
    work = Path(exe).parent

    def run(command, cwd, what):
        p = subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=600)
        assert p.returncode == 0 and not p.stderr, f"{what}: {' '.join(command)}\n{p.stdout}{p.stderr}"

    sources = [Path(driver), *SRC[1:]]
    objects = [work / f"{Path(exe).name}_{k:02d}_{src.stem}.o" for k, src in enumerate(sources)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        for job in [pool.submit(compile_object, tool, CFLAGS, str(src), obj, work, f"compiling {src.name}", run)
                    for src, obj in zip(sources, objects)]:
            job.result()
    run([*tool, *CFLAGS, "-o", str(exe), *map(str, objects), "-lm"], work, f"linking {Path(exe).name}")
    return Path(exe)


def design(n_spans: int = 3, **kw):
    """A 3-span (by default) catenary with dropper and clamp masses and a sprung steady arm."""
    from catenary_model.design import CatenaryDesign, Droppers, SteadyArm, Wire
    pos = tuple(4.5 + 6.375 * i for i in range(9))
    return CatenaryDesign(
        span_lengths=(60.0,) * n_spans, encumbrance=1.2,
        dropper_positions=(pos,) * n_spans, contact_presag=((0.0,) * 9,) * n_spans,
        messenger=Wire(1.07, 16000.0, 12e6), contact_wire=Wire(1.35, 20000.0),
        droppers=Droppers(mass=0.1, clamp_mass_messenger=0.1, clamp_mass_contact=0.1),
        steady_arm=SteadyArm(1.0, 2000.0), **kw)


def moving_history(t_end=0.4, dt=1e-3, times=None):
    """Two loads: a 'pantograph' at 300 km/h with an oscillating force (slackens droppers
    around it) and a second one moving back slowly."""
    import numpy as np
    ts = np.arange(0.0, t_end + 1e-12, dt) if times is None else np.asarray(times)
    rows = [(t, 120.0 + 60.0 * np.sin(2 * np.pi * 6.0 * t), 50.0 + 83.3 * t,
             90.0, 130.0 - 20.0 * t) for t in ts]
    return rows


def write_loads(path: Path, rows):
    path.write_text("".join(" ".join("%.17g" % v for v in r) + "\n" for r in rows))


# ---------------------------------------------------------------- monolithic against co-simulation
# (tests/test_exact_coupling.py, tests/test_moving_contact.py)
SUMMARY_FORCE_KEYS = ("mean_force_N", "std_force_N", "max_force_N", "min_force_N")


def assert_same_statistics(sc, mono, co, tol=1e-6):
    from simulation.summary import summarize
    ms, cs = summarize(sc, mono), summarize(sc, co)
    assert len(ms["pantographs"]) == len(cs["pantographs"])
    for pm, pc in zip(ms["pantographs"], cs["pantographs"]):
        for k in SUMMARY_FORCE_KEYS:
            assert abs(pc[k] - pm[k]) < tol, (pm["name"], k, pc[k], pm[k])
    assert abs(cs["max_uplift_at_support_mm"] - ms["max_uplift_at_support_mm"]) < tol


def assert_same_histories(mono, co, tol_F=1e-6, tol_z=1e-9):
    import numpy as np
    on = np.isfinite(mono.force)
    assert np.array_equal(on, np.isfinite(co.force))
    assert np.max(np.abs(co.force[on] - mono.force[on])) <= tol_F
    assert np.max(np.abs(co.z_wire[on] - mono.z_wire[on])) <= tol_z           # 1e-6 mm
    assert np.max(np.abs(co.uplift - mono.uplift)) <= tol_z


def short_former_default(sc, n_spans=3):
    """A short section on the former default discretisation (static local deflection, trapezoidal
    1 ms: the steps the exact-coupling tests are written for); the moving-load one:
    tests/test_moving_contact.py."""
    from dataclasses import replace
    from simulation.case import former_default
    cat = replace(sc.catenary, span_lengths=sc.catenary.span_lengths[:n_spans],
                  dropper_positions=sc.catenary.dropper_positions[:n_spans],
                  contact_presag=sc.catenary.contact_presag[:n_spans], element_length=0.5)
    return former_default(replace(sc, catenary=cat, evaluation=replace(sc.evaluation, window=(60.0, 120.0))))


def libcosim_run(ssp: Path, t_end: float, observe: dict[str, list[str]], before_step=None, H: float = 2e-3):
    """Run an SSP with libcosim's fixed-step algorithm at the step H [s], step by step; returns
    {(component, variable): values after steps 1..n} and the wall time (cosim.importers;
    tests/test_interop.py, tests/test_vehicle.py)."""
    from cosim.importers import libcosim_run as run
    return run(ssp, t_end, observe, before_step, H)


def short_sweep_base(folder: Path) -> Path:
    """paper_5span_300 shortened to 2 spans, window the middle 60 m, 0.2 s extra time
    (≈ 0.5 s per monolithic case): the base scenario of the sweep tests, written into ``folder``."""
    text = (Path(__file__).resolve().parents[1] / "scenarios" / "paper_5span_300.toml").read_text()
    for old, new in (("n_spans = 5 ", "n_spans = 2 "), ("window = [120.0, 240.0]", "window = [30.0, 90.0]"),
                     ("extra_time = 1.5 ", "extra_time = 0.2 "), ('name = "paper_5span_300"', 'name = "short2"')):
        assert old in text
        text = text.replace(old, new)
    p = Path(folder) / "short2.toml"
    p.write_text(text)
    return p


def small_line(base, sections: int = 3, **section):
    """The moving-window tests' line (tests/test_window_fmu.py, tests/test_stitched_line.py):
    ``sections`` sections (3: 540 m, two joins) of 3 spans of ``base``'s first span, 1 m
    elements, with the section's further ``section`` fields."""
    from dataclasses import replace

    from catenary_model.line import LineDesign
    c = base.catenary
    sec = replace(c, span_lengths=(c.span_lengths[0],) * 3, dropper_positions=(c.dropper_positions[0],) * 3,
                  contact_presag=(c.contact_presag[0],) * 3, element_length=1.0, **section)
    return LineDesign(sec, sections)


def line_scenario_raw(sections: int = 3, **catenary) -> dict:
    """en50318_300.toml as data for the line tests' scenario files: 2-span sections at 2 m
    elements, the former default step (trapezoidal, 1 ms; a line refuses the moving-load local
    deflection), ``sections`` sections, a 1-1-1 moving window, the window 120..240 m; the
    further ``catenary`` fields set (tables as dicts)."""
    import tomllib
    raw = tomllib.loads((_ROOT / "scenarios" / "en50318_300.toml").read_text())
    raw["catenary"].update({"local_deflection": True, "n_spans": 2, "element_length": 2.0, **catenary})
    raw["run"].update(time_step=1e-3, beta=0.25)
    raw["cosim"]["communication_step"] = 1e-3
    raw["evaluation"]["window"] = [120.0, 240.0]
    raw["line"] = {"sections": sections}
    raw["moving_window"] = {"spans_ahead": 1, "spans_behind": 1, "layer_spans": 1}
    return raw


def line_window_against_full(line, base, settings, t_end: float, x_max: float):
    """(window run, largest |ΔF| [N] of the raw force against the full line over x < x_max) of
    one pantograph from x = 0 (catenary_model.window.simulate_line)."""
    import numpy as np

    from catenary_model.window import simulate_line
    from simulation.case import pantograph_runs, solver_options
    win = simulate_line(line, pantograph_runs(base), solver_options(base), settings, t_end=t_end)
    full = simulate_line(line, pantograph_runs(base), solver_options(base), full=True, t_end=t_end)
    on = np.isfinite(full.force[0]) & (full.x[0] < x_max)
    return win, float(np.nanmax(np.abs(full.force[0][on] - win.force[0][on])))


def line_fmu_run(line, base, settings, folder: Path, fmi: int, t_end: float, separation: float = 0.0):
    """One pantograph from x = 0 through the line's window FMU (built into ``folder``), the
    compliance coupling at 1 ms: the RunResult."""
    from catenary_model.window import MovingWindow, resolve_settings
    from cosim.master import PantographSpec, run_cosim_fmus
    from fmu_builder.cache import build_line_fmus
    from simulation.case import solver_options
    from simulation.parameters import catenary_parameters, pantograph_parameters
    win = MovingWindow(line, resolve_settings(settings, line.section, base.run.speed), separation)
    cat, pan = build_line_fmus(win, solver_options(base), folder, fmi)
    p = base.pantographs[0]
    spec = PantographSpec(p.design.name, 0.0, base.run.speed, dict(pantograph_parameters(base, p), x0=0.0))
    return run_cosim_fmus(cat, pan, [spec], catenary_parameters(base), t_end, 1e-3, "compliance",
                          section=(0.0, line.length), support_x=line.support_positions_array[1:-1], line=True)


def resource_model_spec():
    """fmu_src/tests/resource_model (tests/test_fmi_layer.py, tests/test_platforms.py): outputs
    counted from a resource (like the catenary's supports), String/Integer/Boolean/tunable
    variables, a step that can be discarded."""
    from fmu_builder.build import FMU_SRC, ModelSpec, Variable

    def variables(resources):
        n = len(resources["table.txt"].split())
        table = [
            Variable("label", "String", "parameter", "fixed", "a name", start="none"),
            Variable("scale", "Integer", "parameter", "fixed", "integer factor", start=1),
            Variable("gain", "Real", "parameter", "tunable", "tunable factor", start=1.0),
            Variable("fail_step", "Boolean", "input", "discrete", "discard the next step", start=False),
            Variable("u", "Real", "input", "continuous", "offset", start=0.0, unit="m"),
        ]
        table += [Variable(f"value_{i + 1}", "Real", "output", "continuous", unit="m", group="value",
                           dependencies=("u",)) for i in range(n)]
        table += [Variable("label_out", "String", "output", "discrete", dependencies=()),
                  Variable("steps", "Integer", "output", "discrete", dependencies=())]
        return table

    return ModelSpec("resource_model", "test model of the FMI layer", variables,
                     source_dir=FMU_SRC / "tests" / "resource_model")
