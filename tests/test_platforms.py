"""The FMUs' binaries for other platforms (fmu_builder/platforms.py), run where they run.

* x86_64 Windows: the DLL is loaded by a Windows build of the C test drivers
  (fmu_src/tests/catenary_fmu_driver.c, pantograph_driver.c, zig -target x86_64-windows-gnu)
  under Wine;
* aarch64 Linux: the .so is loaded by an aarch64 build of the same drivers under qemu-user
  (qemu-aarch64 -L /usr/aarch64-linux-gnu, Debian's libc6-arm64-cross);
* both run the drivers' full programme (every check in them must pass), and the main passage
  of each — the catenary FMU: a moving force over the whole EN 50318 reference catenary
  (scenarios/en50318_300.toml: 10 spans, 600 m, 0.25 m elements, 4869 DOFs; 0 -> 600 m at
  83.3 m/s, 7203 steps of 1 ms); the pantograph: 1000 steps under a moving wire — is written
  by DRIVER_TRACE and must equal the
  x86_64 Linux run of the same driver bit for bit (every platform executes the same IEEE-754
  operations in the same order: no FMA contraction, see fmu_builder.platforms, and no libm function
  with a platform-dependent result);
* macOS (x86_64, arm64) and the Windows DLL are also checked structurally with lief: file
  type and architecture, every FMI function of the version exported, nothing imported but
  the C runtime (libSystem; the UCRT / msvcrt and kernel32);
* a source-only FMU (platforms=[]) is compiled by fmpy.build.build_platform_binary and gives
  the same passage bit for bit.

The tools come from scripts/install_platform_tools.sh (apt: wine64, qemu-user,
libc6-arm64-cross) and the ``platforms`` extra (pip: ziglang, lief), which the test command
(scripts/test) runs; a missing tool is a failure that says which and how to install it.  Every process started here has a
timeout, and the Wine server is stopped at the end (wineserver -k).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from catenary_model.discretise import discretise
from fmu_builder.resource import system_text
from fmu_builder.build import FMU_SRC, BuildError, build_fmu, fmi_include_dir
from fmu_helpers import resource_model_spec
from fmu_builder.platforms import ALL, PLATFORMS, resolve_platforms, zig_available, zig_command
from fmu_builder.catenary_fmu import RESOURCE
from simulation.case import solver_options
from scenarios.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
INSTALL = "run scripts/install_platform_tools.sh"
TIMEOUT = 300                      # [s] any one process
AARCH64_SYSROOT = Path("/usr/aarch64-linux-gnu")
DRIVER_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off"]

def needs_zig(f):
    """The test fails (never skips) without the cross compiler: the test command installs it."""
    import functools

    @functools.wraps(f)
    def wrapper(*a, **k):
        if not zig_available():
            pytest.fail("ziglang not installed: pip install -e '.[platforms]' (scripts/test does)")
        return f(*a, **k)
    return wrapper


def _which(*names: str) -> str | None:
    for name in names:
        path = shutil.which(name) or (name if os.path.isabs(name) and os.access(name, os.X_OK) else None)
        if path:
            return path
    return None


WINE = _which("wine64", "/usr/lib/wine/wine64", "wine")
WINESERVER = _which("wineserver", "/usr/lib/wine/wineserver64", "/usr/lib/wine/wineserver")
QEMU = _which("qemu-aarch64", "qemu-aarch64-static")


def fmi_functions(version: int) -> list[str]:
    """Every function the standard header declares for export (FMI2_Export / FMI3_Export)."""
    header = (fmi_include_dir() / f"fmi{version}Functions.h").read_text()
    names = re.findall(rf"FMI{version}_Export\s+\w+TYPE\s+(fmi{version}\w+)\s*;", header)
    assert len(names) > 40, names
    return names


# --------------------------------------------------------------------------- builds

@pytest.fixture(scope="module")
def system():
    """The EN 50318 reference catenary as the scenario defines it (no reduction)."""
    return discretise(load_scenario(ROOT / "scenarios" / "en50318_300.toml").catenary)


@pytest.fixture(scope="module")
def section(system):
    """[m] the contact wire's length, passed to the driver: its force runs over all of it."""
    return float(system.wire_x[-1])


def catenary_steps(section: float) -> int:
    return int(section / (83.3 * 1e-3)) + 1   # as catenary_fmu_driver.c computes it


@pytest.fixture(scope="module")
def resource_text(system):
    c = load_scenario(ROOT / "scenarios" / "en50318_300.toml")
    return system_text(system, solver_options(c)).encode("ascii")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, resource_text):
    """catenary and pantograph (FMI 2, 3) with binaries for every platform."""
    if not zig_available():
        pytest.fail("ziglang not installed: pip install -e '.[platforms]' (scripts/test does)")
    out = tmp_path_factory.mktemp("platform_fmus")
    with ThreadPoolExecutor(max_workers=2) as pool:      # two compilers at a time
        jobs = {(model, version): pool.submit(build_fmu, model, out, version, platforms="all",
                                              resources={RESOURCE: resource_text} if model == "catenary" else None)
                for model in ("catenary", "pantograph") for version in (2, 3)}
        return {key: job.result() for key, job in jobs.items()}


@pytest.fixture(scope="module")
def unzipped(fmus, tmp_path_factory):
    root = tmp_path_factory.mktemp("platform_unzipped")
    out = {}
    for (model, version), fmu in fmus.items():
        d = root / f"{model}{version}"
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(d)
        out[model, version] = d
    return out


# --------------------------------------------------------------------------- builder

def test_platform_names():
    assert [p.tuple for p in resolve_platforms("all")] == list(ALL)
    assert [p.tuple for p in resolve_platforms(None)] == ["x86_64-linux"]
    assert [p.tuple for p in resolve_platforms("host,win64, aarch64-linux")] == \
        ["x86_64-linux", "x86_64-windows", "aarch64-linux"]
    assert resolve_platforms([]) == []
    assert {p.folder(2) for p in PLATFORMS.values()} == {"linux64", "aarch64-linux", "win64", "darwin64"}
    assert {p.folder(3) for p in PLATFORMS.values()} == set(ALL)
    with pytest.raises(BuildError, match="unknown platform 'sparc-solaris'"):
        resolve_platforms(["sparc-solaris"])


def test_layout(fmus):
    names = {key: set(zipfile.ZipFile(f).namelist()) for key, f in fmus.items()}
    for model, version in fmus:
        binaries = {n for n in names[model, version] if n.startswith("binaries/")}
        if version == 2:
            want = {f"binaries/linux64/{model}.so", f"binaries/aarch64-linux/{model}.so",
                    f"binaries/win64/{model}.dll", f"binaries/darwin64/{model}.dylib"}
        else:
            want = {f"binaries/{p.tuple}/{model}{p.suffix}" for p in PLATFORMS.values()}
        assert binaries == want, binaries


def test_checkers_accept_multi_platform_fmus(fmus):
    """fmpy's validator and fmutool -check find nothing in the five-platform FMUs."""
    from fmpy.validation import validate_fmu
    from fmu_helpers import assert_fmutool_compliant
    for fmu in fmus.values():
        assert validate_fmu(str(fmu)) == [], fmu
        assert_fmutool_compliant(fmu)


@needs_zig
def test_failed_platform_build_writes_no_fmu(tmp_path):
    """A platform that does not build names itself and the compiler output; no FMU."""
    with pytest.raises(BuildError) as info:
        build_fmu("pantograph", tmp_path, 2, platforms="host,x86_64-windows", extra_cflags=("-DFMI_VERSION=9",))
    message = str(info.value)
    assert "x86_64-linux" in message and "compilation failed" in message and "FMI_VERSION" in message
    assert not list(tmp_path.glob("*.fmu"))
    with pytest.raises(BuildError, match="sanitizer build is for the host only"):
        build_fmu("pantograph", tmp_path, 2, platforms="all", sanitize=True)
    assert not list(tmp_path.glob("*.fmu"))


@needs_zig
def test_cross_compile_error_names_platform(tmp_path, monkeypatch):
    """Only the cross build fails (a flag only clang rejects): the message names it."""
    import fmu_builder.platforms as fp
    monkeypatch.setattr(fp, "CROSS_FLAGS", fp.CROSS_FLAGS + ("-Wno-such-warning-flag-here",))
    with pytest.raises(BuildError) as info:
        build_fmu("pantograph", tmp_path, 3, platforms=["x86_64-linux", "aarch64-darwin"])
    message = str(info.value)
    assert "aarch64-darwin" in message and "-target aarch64-macos" in message and "such-warning" in message
    assert not list(tmp_path.glob("*.fmu"))


# --------------------------------------------------------------------------- structure (lief)

def _lief():
    try:
        import lief
    except ImportError:
        pytest.fail("lief not installed: pip install -e '.[platforms]' (scripts/test does)")
    return lief


KEYS = [("catenary", 2), ("catenary", 3), ("pantograph", 2), ("pantograph", 3)]
WINDOWS_RUNTIME = re.compile(r"^(api-ms-win-crt-[a-z0-9-]+\.dll|ucrtbase\.dll|msvcrt\.dll|kernel32\.dll)$", re.I)


@pytest.mark.parametrize("key", KEYS, ids=lambda k: f"{k[0]}-fmi{k[1]}")
def test_macos_binaries(unzipped, key):
    lief = _lief()
    model, version = key
    root = unzipped[key]
    functions = fmi_functions(version)
    if version == 2:
        fat = lief.MachO.parse(str(root / "binaries" / "darwin64" / f"{model}.dylib"))
        slices = {b.header.cpu_type.name: b for b in fat}
        assert set(slices) == {"X86_64", "ARM64"}, "darwin64 must be universal (x86_64 + arm64)"
    else:
        slices = {}
        for tuple_, cpu in (("x86_64-darwin", "X86_64"), ("aarch64-darwin", "ARM64")):
            fat = lief.MachO.parse(str(root / "binaries" / tuple_ / f"{model}.dylib"))
            assert fat.size == 1
            slices[cpu] = fat.at(0)
            assert slices[cpu].header.cpu_type.name == cpu
    for cpu, binary in slices.items():
        assert binary.header.file_type.name == "DYLIB", cpu
        exported = {s.name.lstrip("_") for s in binary.exported_symbols}
        missing = sorted(set(functions) - exported)
        assert not missing, (cpu, missing)
        libraries = [lib.name for lib in binary.libraries]
        assert libraries[0] == f"@rpath/{model}.dylib", libraries   # LC_ID_DYLIB
        assert libraries[1:] == ["/usr/lib/libSystem.B.dylib"], (cpu, libraries)
        # two-level namespace: every undefined symbol names its library by ordinal, and the
        # only dependent library (ordinal 1) is libSystem
        undefined = [s for s in binary.symbols if s.category.name == "UNDEFINED"]
        assert undefined
        for symbol in undefined:
            assert symbol.library_ordinal == 1, (cpu, symbol.name, symbol.library_ordinal)


@pytest.mark.parametrize("key", KEYS, ids=lambda k: f"{k[0]}-fmi{k[1]}")
def test_windows_dll(unzipped, key):
    lief = _lief()
    model, version = key
    folder = "win64" if version == 2 else "x86_64-windows"
    pe = lief.PE.parse(str(unzipped[key] / "binaries" / folder / f"{model}.dll"))
    assert pe.header.machine.name == "AMD64"
    assert pe.header.has_characteristic(lief.PE.Header.CHARACTERISTICS.DLL)
    exported = {e.name for e in pe.get_export().entries}
    missing = sorted(set(fmi_functions(version)) - exported)
    assert not missing, missing
    assert exported <= set(fmi_functions(version)), sorted(exported - set(fmi_functions(version)))
    imports = [i.name for i in pe.imports]
    assert all(WINDOWS_RUNTIME.match(name) for name in imports), imports


@pytest.mark.parametrize("key", KEYS, ids=lambda k: f"{k[0]}-fmi{k[1]}")
def test_aarch64_linux_so(unzipped, key):
    lief = _lief()
    model, version = key
    elf = lief.ELF.parse(str(unzipped[key] / "binaries" / "aarch64-linux" / f"{model}.so"))
    assert elf.header.machine_type.name == "AARCH64"
    exported = {s.name for s in elf.exported_symbols}
    assert set(fmi_functions(version)) <= exported
    assert set(elf.libraries) <= {"libc.so.6", "libm.so.6"}, elf.libraries


# --------------------------------------------------------------------------- running them

def _compile_driver(source: str, version: int, sources: Path, out: Path, target: str | None) -> Path:
    src = str(FMU_SRC / "tests" / source)
    common = [*DRIVER_FLAGS, f"-DFMI_VERSION={version}", f"-I{sources}", f"-I{fmi_include_dir()}", src, "-o", str(out)]
    if target is None:
        # libm loaded into the host process, as in any real importer (Python, a tool): fmpy's
        # CMake build of a source FMU ignores buildDescription.xml's <Library name="m"/>
        cmd = [shutil.which("cc") or "cc", *common, "-ldl", "-Wl,--no-as-needed", "-lm"]
    elif "windows" in target:
        cmd = [*zig_command(), "-target", target, *common]
    else:
        cmd = [*zig_command(), "-target", target, *common, "-ldl", "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT, cwd=out.parent)
    assert result.returncode == 0, " ".join(cmd) + "\n" + result.stdout + result.stderr
    return out


def _windows_path(path: Path) -> str:
    return "Z:" + str(path).replace("/", "\\")


def _windows_uri(path: Path) -> str:
    return "file:///Z:" + path.as_posix().replace(" ", "%20")


@pytest.fixture(scope="module")
def wine_prefix(tmp_path_factory):
    """A Wine prefix of our own; the Wine server is stopped when the module is done."""
    if WINE is None:
        pytest.fail(f"wine64 not installed: {INSTALL}")
    prefix = tmp_path_factory.mktemp("wineprefix")
    env = {**os.environ, "WINEPREFIX": str(prefix), "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}
    yield env
    if WINESERVER:
        subprocess.run([WINESERVER, "-k"], env=env, capture_output=True, timeout=60)
    else:
        subprocess.run([WINE, "wineboot", "--kill"], env=env, capture_output=True, timeout=60)


class Runs:
    """One driver, run natively (reference) and on another platform; traces compared."""

    def __init__(self, driver_source: str, model: str, version: int, root: Path, work: Path):
        self.source, self.model, self.version, self.root, self.work = driver_source, model, version, root, work
        work.mkdir(parents=True, exist_ok=True)

    def driver(self, target: str | None) -> Path:
        suffix = {None: "native", "x86_64-windows-gnu": "win.exe", "aarch64-linux-gnu.2.17": "arm64"}[target]
        return _compile_driver(self.source, self.version, self.root / "sources", self.work / f"driver_{suffix}", target)

    def run(self, command: list[str], trace_env: str, env: dict | None = None) -> str:
        result = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT,
                                env={**(env or os.environ), "DRIVER_TRACE": trace_env}, cwd=self.work)
        output = result.stdout + result.stderr
        assert result.returncode == 0, f"{' '.join(command)}\n{output[-4000:]}"
        assert "DRIVER OK" in result.stdout, output[-4000:]
        return output


def _catenary_args(root: Path, work: Path, resource_text: bytes, uri, section: float) -> list[str]:
    truncated = work / "truncated" / "resources"
    truncated.mkdir(parents=True, exist_ok=True)
    (truncated / RESOURCE).write_bytes(resource_text[: len(resource_text) // 2])
    empty = work / "empty" / "resources"
    empty.mkdir(parents=True, exist_ok=True)
    return [uri(root / "resources"), uri(truncated), uri(empty), repr(section)]


def _assert_same_trace(reference: Path, other: Path, n_columns: int, steps: int, what: str):
    a, b = reference.read_bytes(), other.read_bytes()
    assert len(a) == 8 * n_columns * steps, (what, len(a))
    if a != b:
        import numpy as np
        x = np.frombuffer(a, "<f8").reshape(steps, n_columns)
        y = np.frombuffer(b[: len(a)], "<f8").reshape(-1, n_columns)
        rel = np.max(np.abs(x - y) / np.maximum(np.abs(x), 1e-300)) if x.shape == y.shape else float("nan")
        pytest.fail(f"{what}: the trace differs from x86_64 Linux (max relative difference {rel:.3g})")


@pytest.fixture(scope="module")
def native_traces(unzipped, tmp_path_factory, resource_text, section):
    """The reference: the drivers natively on the linux64 / x86_64-linux binaries."""
    work = tmp_path_factory.mktemp("native")
    traces = {}
    cat = Runs("catenary_fmu_driver.c", "catenary", 2, unzipped["catenary", 2], work / "catenary")
    args = _catenary_args(cat.root, cat.work, resource_text, lambda p: p.as_uri(), section)
    trace = cat.work / "trace.bin"
    cat.run([str(cat.driver(None)), str(cat.root / "binaries" / "linux64" / "catenary.so"), *args], str(trace))
    traces["catenary", 2] = trace
    for version in (2, 3):
        pan = Runs("pantograph_driver.c", "pantograph", version, unzipped["pantograph", version],
                   work / f"pantograph{version}")
        folder = "linux64" if version == 2 else "x86_64-linux"
        trace = pan.work / "trace.bin"
        pan.run([str(pan.driver(None)), str(pan.root / "binaries" / folder / "pantograph.so"), ""], str(trace))
        traces["pantograph", version] = trace
    return traces


CATENARY_COLUMNS = 9
PANTOGRAPH_COLUMNS, PANTOGRAPH_STEPS = 5, 1000


def test_windows_under_wine(unzipped, native_traces, wine_prefix, tmp_path, resource_text, section):
    cat = Runs("catenary_fmu_driver.c", "catenary", 2, unzipped["catenary", 2], tmp_path / "catenary")
    args = _catenary_args(cat.root, cat.work, resource_text, _windows_uri, section)
    trace = cat.work / "trace.bin"
    output = cat.run([WINE, str(cat.driver("x86_64-windows-gnu")),
                      _windows_path(cat.root / "binaries" / "win64" / "catenary.dll"), *args],
                     _windows_path(trace), env=wine_prefix)
    assert "DRIVER OK (FMI 2" in output
    _assert_same_trace(native_traces["catenary", 2], trace, CATENARY_COLUMNS, catenary_steps(section),
                       "catenary win64")
    for version in (2, 3):
        pan = Runs("pantograph_driver.c", "pantograph", version, unzipped["pantograph", version],
                   tmp_path / f"pantograph{version}")
        folder = "win64" if version == 2 else "x86_64-windows"
        trace = pan.work / "trace.bin"
        pan.run([WINE, str(pan.driver("x86_64-windows-gnu")),
                 _windows_path(pan.root / "binaries" / folder / "pantograph.dll"), ""],
                _windows_path(trace), env=wine_prefix)
        _assert_same_trace(native_traces["pantograph", version], trace, PANTOGRAPH_COLUMNS, PANTOGRAPH_STEPS,
                           f"pantograph FMI {version} {folder}")


def test_aarch64_linux_under_qemu(unzipped, native_traces, tmp_path, resource_text, section):
    if QEMU is None:
        pytest.fail(f"qemu-user not installed: {INSTALL}")
    if not (AARCH64_SYSROOT / "lib" / "ld-linux-aarch64.so.1").exists():
        pytest.fail(f"no aarch64 C library in {AARCH64_SYSROOT} (libc6-arm64-cross): {INSTALL}")
    qemu = [QEMU, "-L", str(AARCH64_SYSROOT)]
    cat = Runs("catenary_fmu_driver.c", "catenary", 2, unzipped["catenary", 2], tmp_path / "catenary")
    args = _catenary_args(cat.root, cat.work, resource_text, lambda p: p.as_uri(), section)
    trace = cat.work / "trace.bin"
    cat.run([*qemu, str(cat.driver("aarch64-linux-gnu.2.17")),
             str(cat.root / "binaries" / "aarch64-linux" / "catenary.so"), *args], str(trace))
    _assert_same_trace(native_traces["catenary", 2], trace, CATENARY_COLUMNS, catenary_steps(section),
                       "catenary aarch64")
    for version in (2, 3):
        pan = Runs("pantograph_driver.c", "pantograph", version, unzipped["pantograph", version],
                   tmp_path / f"pantograph{version}")
        trace = pan.work / "trace.bin"
        pan.run([*qemu, str(pan.driver("aarch64-linux-gnu.2.17")),
                 str(pan.root / "binaries" / "aarch64-linux" / "pantograph.so"), ""], str(trace))
        _assert_same_trace(native_traces["pantograph", version], trace, PANTOGRAPH_COLUMNS, PANTOGRAPH_STEPS,
                           f"pantograph FMI {version} aarch64")


# --------------------------------------------------------------------------- source FMU

@pytest.mark.parametrize("model,version", [("catenary", 2), ("pantograph", 3)])
def test_source_fmu_built_by_fmpy(model, version, native_traces, tmp_path, resource_text, section):
    """An FMU with sources only, compiled by fmpy's own platform build (CMake + the host
    compiler), runs the driver's passage with the same bits as our own binary."""
    if shutil.which("cmake") is None:
        pytest.fail("cmake not available: scripts/install_tools.sh installs it")
    from fmpy.build import build_platform_binary
    resources = {RESOURCE: resource_text} if model == "catenary" else None
    fmu = build_fmu(model, tmp_path, version, resources=resources, platforms=[])
    root = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as zf:
        assert not [n for n in zf.namelist() if n.startswith("binaries/")]
        zf.extractall(root)
    build_dir = tmp_path / "cmake"
    build_dir.mkdir()
    build_platform_binary(root, build_dir=build_dir)
    folder = "linux64" if version == 2 else "x86_64-linux"
    binary = root / "binaries" / folder / f"{model}.so"
    assert binary.is_file()
    source = "catenary_fmu_driver.c" if model == "catenary" else "pantograph_driver.c"
    runs = Runs(source, model, version, root, tmp_path / "run")
    trace = runs.work / "trace.bin"
    args = (_catenary_args(root, runs.work, resource_text, lambda p: p.as_uri(), section) if model == "catenary"
            else [""])
    runs.run([str(runs.driver(None)), str(binary), *args], str(trace))
    columns, steps = ((CATENARY_COLUMNS, catenary_steps(section)) if model == "catenary"
                      else (PANTOGRAPH_COLUMNS, PANTOGRAPH_STEPS))
    _assert_same_trace(native_traces[model, version], trace, columns, steps, f"{model} FMI {version} fmpy build")


# --------------------------------------------------------------------------- command line

@needs_zig
def test_cli_build_fmus_platforms(tmp_path, capsys):
    """catenary-cosim build-fmus --platforms: a list (here without the host) and a bad name."""
    from scenarios.cli import main
    assert main(["build-fmus", "--fmi", "3", "--out", str(tmp_path), "--platforms", "x86_64-windows"]) == 0
    for model in ("catenary", "pantograph"):
        names = [n for n in zipfile.ZipFile(tmp_path / f"{model}.fmu").namelist() if n.startswith("binaries/")]
        assert names == [f"binaries/x86_64-windows/{model}.dll"], names
    # a bad name is bad input: refused before any work, exit code 2, one line
    assert main(["build-fmus", "--fmi", "2", "--out", str(tmp_path / "bad"), "--platforms", "win64,sparc"]) == 2
    err = capsys.readouterr().err
    assert "option --platforms" in err and "unknown platform 'sparc'" in err
    assert not (tmp_path / "bad").exists() or not list((tmp_path / "bad").glob("*.fmu"))


# --------------------------------------------------------------------------- resource paths

NON_ASCII = "Łódź é-ü"          # a space, Polish and Latin-1 letters: outside any ANSI code page's reach


@needs_zig
def test_windows_resource_paths_with_non_ascii_characters(wine_prefix, tmp_path):
    """The Windows DLL under Wine reads its resource from a folder named "Łódź é-ü": FMI 2
    with the URI percent-encoding the UTF-8 bytes (``file:///Z:/…/%C5%81%C3%B3d%C5%BA%20…``)
    and with the drive colon percent-encoded too (``file:///Z%3A/…``), FMI 3 with the UTF-8
    ``resourcePath``.  (The FMU opened it with the narrow fopen, which reads the ANSI code
    page: every form failed; ``Z%3A`` was not recognised as a drive.)  The same driver on
    x86_64 Linux, with the same folder, is the control."""
    from urllib.parse import quote
    table = b"1.25 2.5 -3\n"
    folder = tmp_path / NON_ASCII / "resources"
    folder.mkdir(parents=True)
    (folder / "table.txt").write_bytes(table)
    windows_dir = "Z:" + str(folder).replace("/", "\\")
    cases = {2: {"percent-encoded UTF-8": "file:///Z:" + quote(folder.as_posix()),
                 "percent-encoded drive colon": "file:///Z%3A" + quote(folder.as_posix())},
             3: {"UTF-8 resourcePath": windows_dir + "\\"}}
    native = {2: folder.as_uri(), 3: str(folder) + "/"}
    for version, forms in cases.items():
        out = tmp_path / f"fmi{version}"
        fmu = build_fmu(resource_model_spec(), out, version, resources={"table.txt": table},
                        platforms=["x86_64-windows", "x86_64-linux"])
        root = out / "unzipped"
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(root)
        work = out / "work"
        work.mkdir()
        runs = Runs("resource_path_driver.c", "resource_model", version, root, work)
        env = {**wine_prefix, "DRIVER_VERBOSE": "1"}
        windows = "win64" if version == 2 else "x86_64-windows"
        linux = "linux64" if version == 2 else "x86_64-linux"
        for name, location in [*forms.items(), ("native control", native[version])]:
            where = work / f"location_{len(list(work.iterdir()))}.txt"
            where.write_text(location, encoding="utf-8")
            if name == "native control":
                output = runs.run([str(runs.driver(None)), str(root / "binaries" / linux / "resource_model.so"),
                                   str(where)], "")
            else:
                output = runs.run([WINE, str(runs.driver("x86_64-windows-gnu")),
                                   _windows_path(root / "binaries" / windows / "resource_model.dll"),
                                   _windows_path(where)], "", env=env)
            assert "value_1 = 1.25\n" in output, (version, name, location, output[-2000:])
