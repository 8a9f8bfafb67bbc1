"""Reproducible binaries: two builds of the same FMU, each in its own cache (no object shared),
are byte-identical for every platform (issue 24: the Windows DLL differed in its PE link
time and CodeView GUID, the macOS dylib in its LC_UUID, its code signature and the debug
map naming the scratch folders, and the aarch64 Linux ELF in its DWARF paths; zig builds
are linked without debug information and fmu_builder/platforms.py sets the other fields from
the binary's content).  The Mach-O signature rehash is checked against the linker's own."""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmu_builder.platforms import ALL, _rehash_code_signature, zig_command

BUILD = ("import sys\n"
         "from fmu_builder.build import build_fmu\n"
         "for model, version in (('carbody', 2), ('carbody', 3), ('pantograph', 2)):\n"
         "    build_fmu(model, sys.argv[1], version, platforms='all')\n")


def _binaries(folder: Path) -> dict[str, str]:
    out = {}
    for fmu in sorted(folder.glob("*.fmu")):
        with zipfile.ZipFile(fmu) as zf:
            for name in zf.namelist():
                if name.startswith("binaries/") and not name.endswith("/"):
                    out[f"{fmu.name}:{name}"] = hashlib.sha256(zf.read(name)).hexdigest()
    return out


def test_two_builds_give_the_same_bytes_for_every_platform(tmp_path):
    runs = []
    for k in (1, 2):
        out, cache = tmp_path / f"out{k}", tmp_path / f"cache{k}"
        p = subprocess.run([sys.executable, "-c", BUILD, str(out)], cwd=tmp_path, capture_output=True, text=True,
                           env={**os.environ, "CATENARY_COSIM_CACHE": str(cache)}, timeout=900)
        assert p.returncode == 0, p.stderr[-3000:]
        runs.append(_binaries(out))
    first, second = runs
    # every platform's binary is there (FMI 2: darwin64 is one universal file for both macOS)
    assert {n.split(":")[1].split("/")[1] for n in first if n.startswith("carbody_fmi3")} == set(ALL)
    assert len(first) == 5 + 4 + 4
    different = sorted(n for n in first if first[n] != second.get(n))
    assert set(first) == set(second) and different == []


@pytest.mark.parametrize("target", ["aarch64-macos.11.0", "x86_64-macos.11.0"])
def test_the_signature_rehash_gives_the_linkers_own_signature(tmp_path, target):
    """On a freshly linked dylib (its pages untouched) the page hashes computed by
    _rehash_code_signature are the ones zig's linker wrote."""
    import struct
    src = tmp_path / "f.c"
    src.write_text('__attribute__((visibility("default"))) int f(int x) { return 2 * x + 1; }\n')
    lib = tmp_path / "f.dylib"
    subprocess.run([*zig_command(), "-target", target, "-shared", "-O2", "-o", str(lib), str(src)], check=True,
                   cwd=tmp_path, capture_output=True, timeout=300)
    data = bytearray(lib.read_bytes())
    ncmds, at, signature = struct.unpack_from("<I", data, 16)[0], 32, None
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", data, at)
        if cmd == 0x1D:
            signature = struct.unpack_from("<II", data, at + 8)
        at += size
    if signature is None:
        assert target.startswith("x86_64")      # zig signs arm64 only (arm64 macOS runs nothing unsigned)
        return
    before = bytes(data)
    _rehash_code_signature(data, *signature)
    assert bytes(data) == before
