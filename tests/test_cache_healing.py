"""A cache that heals (issue 25, items 4 and 5): every cached artefact is verified before use and
rebuilt when it does not match — never used, never a crash — and the cache folder is checked
before any work.

The damage cases run the main job (``run en50318_300``) as a real process on a copy of one cache
built once for the module (a cold build is 5–30 s here), each with its own
``CATENARY_COSIM_CACHE``, and hold its statistics equal, float for float, to the undamaged run's:
a healed cache is the same cache.  Each damaged entry is named in one line on stderr.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
RUN = [sys.executable, "-m", "scenarios", "run", "en50318_300", "--json"]
RUN_TIMEOUT = 300           # a damaged FMU build is relinked from the cached objects (≈ 2–10 s here)


def run_cli(cache, args=RUN, cwd=REPO, timeout=RUN_TIMEOUT, **kw):
    env = dict(os.environ)
    if cache is None:
        env.pop("CATENARY_COSIM_CACHE", None)
    else:
        env["CATENARY_COSIM_CACHE"] = str(cache)
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, **kw)


def statistics(proc) -> dict:
    """The run's summary without its wall time (the only field that may differ)."""
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    summary.pop("wall_time_s")
    return summary


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(cache folder, statistics of the undamaged run): one cold build for the module, then a warm
    run, whose statistics every healed run must reproduce.  The compiled objects (fmu_builder/
    objects.py) are the run's own (conftest.py): the main job in the run's cache first (built
    there once for the suite, or found), then its objects copied in — the cold build links the
    FMUs and computes everything else, without compiling the kernel a second time.  No test
    here damages an object in this cache (the object cache's own: a private folder)."""
    run_cache = os.environ.get("CATENARY_COSIM_CACHE")
    cache = tmp_path_factory.mktemp("built") / "cache"
    if run_cache:
        proc = run_cli(run_cache)
        assert proc.returncode == 0, proc.stderr
        (cache / "objects").mkdir(parents=True)
        for checksum in (Path(run_cache) / "objects").glob("*.o.sha256"):     # written after its object
            for f in (checksum.with_suffix(""), checksum):
                shutil.copy2(f, cache / "objects" / f.name)
    first = run_cli(cache)
    assert first.returncode == 0, first.stderr
    warm = run_cli(cache)
    assert "damaged" not in warm.stderr
    assert statistics(warm) == statistics(first)
    return cache, statistics(warm)


@pytest.fixture
def cache(built, tmp_path):
    """A private copy of the built cache."""
    return Path(shutil.copytree(built[0], tmp_path / "cache", symlinks=True))


def every(cache: Path, pattern: str) -> list[Path]:
    """The entries of the cache matching ``pattern``: one, or more when the code an entry's key
    holds (other work in this tree) changed between the fixture's runs — the damage goes to each,
    the run reads the current one."""
    found = sorted(cache.glob(pattern))
    assert found, pattern
    return found


def damage_lines(proc) -> list[str]:
    return [line for line in proc.stderr.splitlines() if "is damaged" in line]


def healed(cache: Path, built, what: str, expected_lines: int = 1, again: bool = False) -> subprocess.CompletedProcess:
    """The main job on the damaged cache: succeeds with the undamaged statistics, the damage named
    on stderr; ``again``: and the next run finds a sound cache (nothing more to report)."""
    proc = run_cli(cache)
    assert proc.returncode == 0, proc.stderr           # not a signal, not a traceback
    assert statistics(proc) == built[1]
    lines = damage_lines(proc)
    assert len(lines) == expected_lines and all(what in line and "rebuilding it" in line for line in lines), proc.stderr
    if again:
        second = run_cli(cache)
        assert statistics(second) == built[1] and not damage_lines(second), second.stderr
    return proc


def garble(path: Path) -> None:
    """The same size, other bytes in the middle (a flipped block, as a bad disk would leave)."""
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(b ^ 0x5A for b in data[mid:mid + 64])
    path.write_bytes(bytes(data))


# ------------------------------------------------------------------ the FMU, its binary, its resource

def test_garbled_catenary_binary_is_unzipped_again(cache, built):
    for so in every(cache, "fmi2-*/catenary.unzipped/binaries/*/catenary.*"):
        garble(so)
    proc = healed(cache, built, "unzipped FMU", again=True)
    assert "catenary.unzipped" in damage_lines(proc)[0] and "SHA-256" in damage_lines(proc)[0]


def test_half_truncated_catenary_binary_is_unzipped_again(cache, built):
    for so in every(cache, "fmi2-*/catenary.unzipped/binaries/*/catenary.*"):
        size = so.stat().st_size
        with open(so, "r+b") as fh:
            fh.truncate(size // 2)
    proc = healed(cache, built, "unzipped FMU")
    assert f"{size // 2} bytes where the manifest says {size}" in damage_lines(proc)[0]


def test_missing_catenary_binary_is_unzipped_again(cache, built):
    for so in every(cache, "fmi2-*/catenary.unzipped/binaries/*/catenary.*"):
        so.unlink()
    proc = healed(cache, built, "unzipped FMU")
    assert "is missing" in damage_lines(proc)[0]


def test_garbled_resource_is_unzipped_again(cache, built):
    for resource in every(cache, "fmi2-*/catenary.unzipped/resources/catenary_system.txt"):
        garble(resource)
    proc = healed(cache, built, "unzipped FMU")
    assert "resources/catenary_system.txt" in damage_lines(proc)[0]


def test_truncated_fmu_is_built_again(cache, built):
    for fmu in every(cache, "fmi2-*/catenary.fmu"):
        with open(fmu, "r+b") as fh:
            fh.truncate(fmu.stat().st_size // 2)
    proc = healed(cache, built, "FMU build", again=True)
    assert "catenary.fmu" in damage_lines(proc)[0]


def test_unfinished_build_is_not_trusted(cache, built):
    """A build folder without its manifest (the process building it was killed before the
    rename, or a copy of a cache taken half-way) is built again, never used."""
    for build in every(cache, "fmi2-*"):
        (build / "manifest.json").unlink()
    proc = healed(cache, built, "FMU build")
    assert "no manifest" in damage_lines(proc)[0]


# ------------------------------------------------------------------ derived data

def test_changed_filter_coefficient_is_designed_again(cache, built):
    """One coefficient of the cached Butterworth design changed (the file still valid JSON) moved
    the mean force from 116.4 to 188.7 N, with no message: now it is designed again."""
    for path in every(cache, "filters/*.json"):
        data = json.loads(path.read_text())
        data["sos"][0][0] *= 1.5
        path.write_text(json.dumps(data))
    healed(cache, built, "filter design")


def test_damaged_kernel_is_computed_again(tmp_path, monkeypatch, capfd):
    """A moving-load kernel that does not match its checksum is computed again, never put into a
    system (in-process; the computation, ≈ 2 s, stands in by counted taps: the cache is tested
    here, the kernel in tests/test_moving_contact.py)."""
    import numpy as np

    from catenary_model import moving_contact as mc
    calls = []

    def counted(*a, **k):
        calls.append(a)
        return np.linspace(1e-9, 2e-9, 500), 0.0
    monkeypatch.setattr(mc, "contact_kernel", counted)
    wire = mc.UniformWire(20000.0, 1.35, 0.1, 1e-4, 0.5)
    good = mc.cached_contact_kernel(wire, 80.0, 0.5, 2e-3, cache_root=tmp_path)
    (path,) = every(tmp_path, "contact_kernels/*.npy")
    data = bytearray(path.read_bytes())
    data[-8:] = np.float64(1e-3).tobytes()            # the last tap changed: still a valid .npy
    path.write_bytes(bytes(data))
    capfd.readouterr()
    again = mc.cached_contact_kernel(wire, 80.0, 0.5, 2e-3, cache_root=tmp_path)
    assert len(calls) == 2 and np.array_equal(again, good)
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "moving-load kernel" in err and "rebuilding it" in err
    assert np.array_equal(mc.cached_contact_kernel(wire, 80.0, 0.5, 2e-3, cache_root=tmp_path), good)
    assert len(calls) == 2                              # rewritten whole: read back, not computed


def test_damaged_statics_and_omega_markers_are_checked_again(cache, built):
    for statics in every(cache, "statics-ok/*"):
        statics.write_text("garbage")
    for omega in every(cache, "omega-max/*"):
        text, check = omega.read_text().splitlines()
        kind, name, w = text.split(" ")
        omega.write_text(f"{kind} {name} {float(w) * 10!r}\n{check}\n")   # a limit 10x too high, well-formed
    proc = healed(cache, built, "marker", expected_lines=2)
    assert {"statics-ok" in line for line in damage_lines(proc)} == {True, False}


def test_damaged_index_is_built_again(cache, built):
    for index in every(cache, "designs/*.json"):
        meta = json.loads(index.read_text())
        meta["support_x"][0] += 1.0                          # a support moved by 1 m: another line
        index.write_text(json.dumps(meta))
    healed(cache, built, "FMU index")


# ------------------------------------------------------------------ the library parts

def test_damaged_compiled_object_is_compiled_again(tmp_path, capfd):
    from fmu_builder.objects import compile_object

    def compile_it(command, cwd, what):
        subprocess.run(command, cwd=cwd, check=True, capture_output=True)
    src = tmp_path / "f.c"
    src.write_text("int f(int x) { return 3 * x + 1; }\n")
    cache = tmp_path / "cache"
    args = (("cc",), ["-O2", "-fPIC"], str(src))
    assert not compile_object(*args, tmp_path / "a.o", tmp_path, "test", compile_it, cache_root=cache)
    good = (tmp_path / "a.o").read_bytes()
    assert compile_object(*args, tmp_path / "b.o", tmp_path, "test", compile_it, cache_root=cache)
    capfd.readouterr()
    (obj,) = every(cache, "objects/*.o")
    garble(obj)
    assert not compile_object(*args, tmp_path / "c.o", tmp_path, "test", compile_it, cache_root=cache)
    assert (tmp_path / "c.o").read_bytes() == good
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "compiled object" in err and "rebuilding it" in err
    assert compile_object(*args, tmp_path / "d.o", tmp_path, "test", compile_it, cache_root=cache)
    assert (tmp_path / "d.o").read_bytes() == good


def test_checked_files_refuse_what_was_not_written(tmp_path):
    from numerics.files import DamagedFile, read_checked, write_checked
    p = write_checked(tmp_path / "x.bin", b"0123456789")
    assert read_checked(p) == b"0123456789"
    assert read_checked(tmp_path / "absent.bin") is None
    p.write_bytes(b"0123456780")
    with pytest.raises(DamagedFile, match="SHA-256"):
        read_checked(p)
    p.write_bytes(b"01234")
    with pytest.raises(DamagedFile, match="5 bytes where 10"):
        read_checked(p)
    p.unlink()
    with pytest.raises(DamagedFile, match="missing"):
        read_checked(p)


# ------------------------------------------------------------------ the cache location

def refused(proc, value: str, why: str, started: float) -> None:
    elapsed = time.perf_counter() - started
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: environment variable CATENARY_COSIM_CACHE = "), proc.stderr
    assert repr(value) in lines[0] and why in lines[0], lines[0]
    assert proc.stdout == ""
    assert elapsed < 20.0         # before any work: the interpreter's start (≈ 1 s here under load), no build


@pytest.mark.parametrize("case", ["file", "under-a-file", "proc", "sys"])
def test_bad_cache_location_is_refused_before_work(tmp_path, case):
    afile = tmp_path / "a-file"
    afile.write_text("not a folder")
    value, why = {"file": (str(afile), "it is a file"),
                  "under-a-file": (str(afile / "cache"), f"it is under {afile}, a file"),
                  "proc": ("/proc/self/cache", "a kernel file system"),
                  "sys": ("/sys/catenary-cosim", "a kernel file system")}[case]
    started = time.perf_counter()
    refused(run_cli(value, timeout=60), value, why, started)
    assert afile.read_text() == "not a folder" and sorted(tmp_path.iterdir()) == [afile]


def test_empty_cache_variable_is_refused_and_nothing_is_written_here(tmp_path):
    started = time.perf_counter()
    proc = run_cli("", cwd=tmp_path, timeout=60)
    refused(proc, "", "the empty string would put the cache in the current folder", started)
    assert list(tmp_path.iterdir()) == []


def test_every_command_checks_the_cache_first(tmp_path):
    afile = tmp_path / "a-file"
    afile.write_text("")
    for args in (["schedule", "en50318_300"], ["build-fmus", "--out", str(tmp_path / "fmus")],
                 ["evaluate", str(afile), "--scenario", "en50318_300", "--speed", "300"],
                 ["export-ssp", "en50318_300", "-o", str(tmp_path / "s.ssp")]):
        started = time.perf_counter()
        proc = run_cli(afile, [sys.executable, "-m", "scenarios", *args], timeout=60)
        refused(proc, str(afile), "it is a file", started)
    assert sorted(tmp_path.iterdir()) == [afile]


def test_unwritable_cache_is_refused_before_work(tmp_path):
    """A folder without write permission (as root, the child runs without the capabilities that
    override file permissions: setpriv)."""
    ro = tmp_path / "no-write"
    ro.mkdir()
    ro.chmod(0o555)
    wrapper = []
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("as root, needs setpriv to run the child without CAP_DAC_OVERRIDE")
        wrapper = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--inh-caps=-all", "--"]
    try:
        for value in (ro, ro / "cache"):      # the folder itself, and one that would be made in it
            started = time.perf_counter()
            proc = run_cli(value, [*wrapper, *RUN], timeout=60)
            refused(proc, str(value), "Permission denied", started)
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_read_only_file_system_is_refused_before_work(tmp_path):
    """A read-only mount (root only: a private mount namespace with a read-only bind mount)."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare for a read-only mount")
    ro = tmp_path / "mounted"
    ro.mkdir()
    probe = subprocess.run(["unshare", "-m", "sh", "-c", f"mount --bind {ro} {ro} && mount -o remount,bind,ro {ro}"],
                           capture_output=True, timeout=30)
    if probe.returncode != 0:
        pytest.skip(f"no private mount namespace here: {probe.stderr.decode(errors='replace').strip()}")
    script = (f"mount --bind {ro} {ro} && mount -o remount,bind,ro {ro} && "
              f"exec {sys.executable} -m scenarios run en50318_300")
    for value in (ro, ro / "cache"):
        started = time.perf_counter()
        proc = run_cli(value, ["unshare", "-m", "sh", "-c", script], timeout=60)
        refused(proc, str(value), "Read-only file system", started)
    assert list(ro.iterdir()) == []
