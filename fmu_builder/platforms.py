"""Binaries for several platforms in one FMU, built on one x86_64 Linux machine.

The builder (fmu_builder.build.build_fmu) calls `compile_binaries` where it used to compile the one
host binary.  Each requested platform gets its shared library in the folder FMI 2 or FMI 3
names for it (`PLATFORMS`); the host's binary is compiled with the host C compiler exactly as
before, every other one with zig's clang (the `ziglang` PyPI package: ``python -m ziglang cc
-target ...``, installed by the ``platforms`` extra), with the same warnings-as-errors flags
(fmu_builder.build.CFLAGS) plus ``-ffp-contract=off``.

Why ``-ffp-contract=off``: gcc in ISO C mode (``-std=c99``, the host build) never fuses
``a*b + c`` into a fused multiply-add; clang fuses within an expression by default
(``-ffp-contract=on``) wherever the target has FMA, i.e. on every aarch64 CPU.  A fused
operation rounds once instead of twice, so the aarch64 results would drift from the x86_64
ones in the last bits.  With contraction off every platform performs the same IEEE-754
operations in the same order, and the models (which use no libm function whose result is
not exactly specified: sqrt, fabs, floor, fmin/fmax only) give the same bits everywhere
(tests/test_platforms.py checks this under Wine and qemu-user).

Folders (FMI 3.0 section 2.5.1.4, platform tuples; FMI 2.0 section 2.1.1 names only win32,
win64, linux32, linux64, darwin32 and darwin64, and the FMI 3 table of FMI 2 equivalents
leaves aarch64 Linux and Apple silicon empty):

=================  ===============  ==============  ========================================
platform           FMI 2 folder     FMI 3 folder    compiler
=================  ===============  ==============  ========================================
x86_64 Linux       linux64          x86_64-linux    host cc (or zig x86_64-linux-gnu.2.17)
aarch64 Linux      aarch64-linux    aarch64-linux   zig -target aarch64-linux-gnu.2.17
x86_64 Windows     win64            x86_64-windows  zig -target x86_64-windows-gnu
x86_64 macOS       darwin64         x86_64-darwin   zig -target x86_64-macos.11.0
aarch64 macOS      darwin64         aarch64-darwin  zig -target aarch64-macos.11.0
=================  ===============  ==============  ========================================

FMI 2 has no name for aarch64 Linux: its binary goes into ``aarch64-linux``, the FMI 3
tuple (an FMI 2 importer on ARM Linux looks for linux64, which must stay the x86_64 binary;
fmpy's FMI 2 loader takes ``libraryPath=`` for such folders).  For macOS, common practice
(fmpy's own loader and container FMUs on Apple silicon read ``darwin64`` for FMI 2) is one
universal ("fat") Mach-O in ``darwin64`` holding both architectures; `fat_macho` writes it
(the format is a big-endian table of slices; no lipo needed on Linux).

All or nothing: every binary is compiled into a scratch folder first; only when all of them
built are they moved into the FMU tree, so a failure leaves no FMU (build_fmu zips last).
"""
from __future__ import annotations

import os
import platform as _platform
import shlex
import shutil
import struct
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Platform", "PLATFORMS", "ALL", "host_platform", "resolve_platforms", "compile_binaries",
           "zig_available", "zig_command", "fat_macho", "CROSS_FLAGS", "CROSS_LINK_FLAGS", "binary_folder",
           "make_reproducible"]

# Added to fmu_builder.build.CFLAGS for the zig builds (see the module docstring).
CROSS_FLAGS = ("-ffp-contract=off",)
# Added to the link of the zig builds: zig cc emits debug information by default, and it names
# the scratch folders of the build (ELF DWARF, the Mach-O debug map with the objects' times):
# no two builds would be byte-identical.  -S drops it at the link (the code is unchanged).
CROSS_LINK_FLAGS = ("-Wl,-S",)


@dataclass(frozen=True)
class Platform:
    """One target: its FMI 3 platform tuple, its FMI 2 folder, shared-library suffix, the
    zig target triple and the link flags."""

    tuple: str              # FMI 3 folder, also the name used in `platforms=[...]`
    fmi2_folder: str
    suffix: str
    zig_target: str
    description: str

    @property
    def system(self) -> str:
        return self.tuple.split("-", 1)[1]

    @property
    def arch(self) -> str:
        return self.tuple.split("-", 1)[0]

    def folder(self, fmi_version: int) -> str:
        return self.fmi2_folder if fmi_version == 2 else self.tuple

    def link_flags(self, name: str) -> list[str]:
        if self.system == "linux":
            return ["-shared", "-Wl,-z,defs"]
        if self.system == "darwin":
            return ["-shared", "-Wl,-undefined,error", f"-Wl,-install_name,@rpath/{name}{self.suffix}"]
        return ["-shared"]   # PE: unresolved symbols are always link errors


PLATFORMS: dict[str, Platform] = {p.tuple: p for p in (
    Platform("x86_64-linux", "linux64", ".so", "x86_64-linux-gnu.2.17", "x86_64 Linux"),
    Platform("aarch64-linux", "aarch64-linux", ".so", "aarch64-linux-gnu.2.17", "aarch64 Linux"),
    Platform("x86_64-windows", "win64", ".dll", "x86_64-windows-gnu", "x86_64 Windows"),
    Platform("x86_64-darwin", "darwin64", ".dylib", "x86_64-macos.11.0", "x86_64 macOS"),
    Platform("aarch64-darwin", "darwin64", ".dylib", "aarch64-macos.11.0", "aarch64 macOS (Apple silicon)"),
)}
ALL = tuple(PLATFORMS)

_ALIASES = {"linux64": "x86_64-linux", "win64": "x86_64-windows", "x86_64-macos": "x86_64-darwin",
            "aarch64-macos": "aarch64-darwin", "arm64-darwin": "aarch64-darwin", "arm64-linux": "aarch64-linux"}


def _error(message: str) -> Exception:
    from .build import BuildError
    return BuildError(message)


def host_platform() -> Platform | None:
    """The platform this Python runs on, if it is one of PLATFORMS."""
    machine = _platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}.get(machine)
    system = {"Linux": "linux", "Windows": "windows", "Darwin": "darwin"}.get(_platform.system())
    return PLATFORMS.get(f"{arch}-{system}")


def resolve_platforms(platforms: str | Iterable[str] | None) -> list[Platform]:
    """None or "host" -> the host; "all" -> every platform; otherwise names (FMI 3 tuples,
    or linux64 / win64), as a list or one comma-separated string.  [] -> no binaries (a
    source-only FMU)."""
    if platforms is None:
        platforms = ["host"]
    elif isinstance(platforms, str):
        platforms = [p for p in platforms.replace(" ", ",").split(",") if p]
        if not platforms:
            raise _error("empty platform list (use [] for a source-only FMU)")
    out: list[Platform] = []
    for name in platforms:
        key = name.strip().lower()
        if key == "all":
            chosen = list(PLATFORMS.values())
        elif key == "host":
            host = host_platform()
            if host is None:
                raise _error(f"the host ({_platform.system()} {_platform.machine()}) is not one of the "
                             f"supported platforms {list(PLATFORMS)}")
            chosen = [host]
        else:
            key = _ALIASES.get(key, key)
            if key not in PLATFORMS:
                raise _error(f"unknown platform {name!r}: known are {list(PLATFORMS)}, 'host' and 'all'")
            chosen = [PLATFORMS[key]]
        out.extend(p for p in chosen if p not in out)
    return out


def binary_folder(platform: Platform | str, fmi_version: int) -> str:
    p = PLATFORMS[platform] if isinstance(platform, str) else platform
    return p.folder(fmi_version)


def zig_available() -> bool:
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return False
    return True


def zig_command() -> list[str]:
    """``python -m ziglang cc`` (the zig toolchain from PyPI), or a BuildError saying how
    to install it."""
    if not zig_available():
        raise _error("cross-compiling needs the zig toolchain: pip install 'catenary-cosim[platforms]' "
                     "(the ziglang package)")
    return [sys.executable, "-m", "ziglang", "cc"]


def _macho_cpu(data: bytes) -> tuple[int, int]:
    magic = struct.unpack_from("<I", data)[0]
    if magic != 0xFEEDFACF:
        raise _error("not a 64-bit Mach-O file")
    cputype, cpusubtype = struct.unpack_from("<ii", data, 4)
    return cputype, cpusubtype


def fat_macho(slices: Sequence[Path], out: Path, align_log2: int = 14) -> Path:
    """A universal Mach-O file (FAT_MAGIC table, big-endian) holding the thin `slices`,
    each aligned to 2**align_log2 bytes (16 KiB, the arm64 page size; what lipo uses for
    arm64)."""
    blobs = [Path(s).read_bytes() for s in slices]
    header = struct.pack(">II", 0xCAFEBABE, len(blobs))
    align = 1 << align_log2
    offset = len(header) + 20 * len(blobs)
    entries, body = [], []
    for blob in blobs:
        cputype, cpusubtype = _macho_cpu(blob)
        offset = (offset + align - 1) // align * align
        entries.append(struct.pack(">iiIII", cputype, cpusubtype, offset, len(blob), align_log2))
        body.append((offset, blob))
        offset += len(blob)
    data = bytearray(header + b"".join(entries))
    for start, blob in body:
        data.extend(b"\0" * (start - len(data)))
        data.extend(blob)
    out.write_bytes(bytes(data))
    return out


# ---------------------------------------------------------------- reproducible binaries
# zig's PE and Mach-O linkers (0.17) write the link time (PE: COFF header, export and debug
# directories; Mach-O: LC_ID_DYLIB) and a random Mach-O LC_UUID, and take no flag against it
# (--no-insert-timestamp, /Brepro, -no_uuid: "unsupported linker arg").  So the fields are set
# after linking, from the binary's own content (as lld's /Brepro does): two builds of the same
# sources give the same bytes.  The ELF builds have no such field.  A Mach-O code signature
# (ad-hoc, written by the linker; arm64 macOS runs nothing unsigned) hashes the pages the UUID
# is in, so its page hashes are recomputed.

def _content_stamp(data: bytes) -> bytes:
    import hashlib
    return hashlib.sha256(data).digest()


def _reproducible_pe(data: bytearray) -> None:
    pe = struct.unpack_from("<I", data, 0x3C)[0]
    if data[pe:pe + 4] != b"PE\0\0":
        raise _error("not a PE file")
    coff = pe + 4
    n_sections, = struct.unpack_from("<H", data, coff + 2)
    opt_size, = struct.unpack_from("<H", data, coff + 16)
    opt = coff + 20
    magic, = struct.unpack_from("<H", data, opt)
    dirs = opt + (112 if magic == 0x20B else 96)
    n_dirs, = struct.unpack_from("<I", data, dirs - 4)
    sections = [struct.unpack_from("<IIII", data, opt + opt_size + 40 * i + 8) for i in range(n_sections)]

    def offset(rva: int) -> int | None:
        for vsize, va, raw_size, raw_ptr in sections:
            if va <= rva < va + max(vsize, raw_size):
                return raw_ptr + rva - va
        return None

    fields, guids = [coff + 4], []                             # COFF TimeDateStamp; CodeView GUIDs
    for index in (0, 2):                                       # export, resource directory
        if index < n_dirs:
            rva, size = struct.unpack_from("<II", data, dirs + 8 * index)
            if rva and size and offset(rva) is not None:
                fields.append(offset(rva) + 4)
    if n_dirs > 6:                                             # debug directory: 28-byte entries
        rva, size = struct.unpack_from("<II", data, dirs + 8 * 6)
        if rva and size and offset(rva) is not None:
            for i in range(size // 28):
                entry = offset(rva) + 28 * i
                fields.append(entry + 4)
                kind, _, _, raw = struct.unpack_from("<IIII", data, entry + 12)
                if kind == 2 and data[raw:raw + 4] == b"RSDS":  # CodeView: the PDB's GUID
                    guids.append(raw + 4)
    checksum = opt + 64
    for f in fields:
        data[f:f + 4] = b"\0\0\0\0"
    for g in guids:
        data[g:g + 16] = bytes(16)
    data[checksum:checksum + 4] = b"\0\0\0\0"                # (not checked for DLLs; it covered the stamp)
    stamp = _content_stamp(bytes(data))
    for f in fields:
        data[f:f + 4] = stamp[:4]
    for g in guids:
        data[g:g + 16] = stamp[4:20]


def _reproducible_macho(data: bytearray) -> None:
    if struct.unpack_from("<I", data)[0] != 0xFEEDFACF:
        raise _error("not a 64-bit Mach-O file")
    ncmds, = struct.unpack_from("<I", data, 16)
    at, uuid, signature = 32, None, None
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", data, at)
        if cmd == 0x1B:                                        # LC_UUID
            uuid = at + 8
        elif cmd == 0x0D:                                      # LC_ID_DYLIB: its timestamp
            data[at + 12:at + 16] = struct.pack("<I", 1)
        elif cmd == 0x1D:                                      # LC_CODE_SIGNATURE
            signature = struct.unpack_from("<II", data, at + 8)
        at += size
    end = signature[0] if signature else len(data)
    if uuid is not None:
        data[uuid:uuid + 16] = bytes(16)
        u = bytearray(_content_stamp(bytes(data[:end]))[:16])
        u[6] = (u[6] & 0x0F) | 0x50                            # an RFC 4122 name-based UUID (version 5 layout)
        u[8] = (u[8] & 0x3F) | 0x80
        data[uuid:uuid + 16] = u
    if signature:
        _rehash_code_signature(data, *signature)


def _rehash_code_signature(data: bytearray, offset: int, size: int) -> None:
    import hashlib
    magic, _, count = struct.unpack_from(">III", data, offset)
    if magic != 0xFADE0CC0:                                    # embedded signature SuperBlob
        raise _error("Mach-O code signature: not a SuperBlob")
    for i in range(count):
        _, blob = struct.unpack_from(">II", data, offset + 12 + 8 * i)
        cd = offset + blob
        if struct.unpack_from(">I", data, cd)[0] != 0xFADE0C02:   # CodeDirectory
            continue
        hash_offset, = struct.unpack_from(">I", data, cd + 16)
        n_code, code_limit = struct.unpack_from(">II", data, cd + 28)
        hash_size, hash_type, _, page_log2 = struct.unpack_from(">BBBB", data, cd + 36)
        algorithm = {1: "sha1", 2: "sha256"}.get(hash_type)
        if algorithm is None:
            raise _error(f"Mach-O code signature: hash type {hash_type} not known")
        page = 1 << page_log2
        for k in range(n_code):
            chunk = bytes(data[k * page:min((k + 1) * page, code_limit)])
            slot = cd + hash_offset + k * hash_size
            data[slot:slot + hash_size] = hashlib.new(algorithm, chunk).digest()[:hash_size]


def make_reproducible(binary: Path, platform: "Platform") -> None:
    """Set the link-time and random fields of a PE or Mach-O `binary` from its content."""
    if platform.system == "linux":
        return
    data = bytearray(binary.read_bytes())
    (_reproducible_pe if platform.system == "windows" else _reproducible_macho)(data)
    binary.write_bytes(bytes(data))


def _run(command: list[str], cwd: Path, what: str) -> None:
    try:
        result = subprocess.run(command, capture_output=True, text=True, cwd=cwd, timeout=900)
    except (OSError, subprocess.SubprocessError) as exc:
        raise _error(f"{what}: the compiler could not be run: {exc}\n{' '.join(command)}") from exc
    if result.returncode != 0:
        raise _error(f"{what}: compilation failed (exit status {result.returncode}):\n{' '.join(command)}\n"
                     f"{result.stdout}{result.stderr}")


def _compile_and_link(tool: list[str], flags: list[str], link_flags: list[str], sources: list[str],
                      libs: list[str], out_dir: Path, output: Path, what: str) -> None:
    """Each source to an object file (from the object cache, fmu_builder/objects.py, when it
    was compiled so before), as many at once as the machine has cores (the kernel's sweeps
    are one large translation unit, the rest many small ones), then one link."""
    from concurrent.futures import ThreadPoolExecutor
    from .objects import compile_object
    objects = [out_dir / f"{k:02d}_{Path(src).stem}.o" for k, src in enumerate(sources)]
    with ThreadPoolExecutor(max_workers=max(1, min(len(sources), os.cpu_count() or 1))) as pool:
        jobs = [pool.submit(compile_object, tool, flags, src, obj, out_dir, what, _run)
                for obj, src in zip(objects, sources)]
        for done in jobs:
            done.result()                   # the first failure, with its compiler output
    _run([*tool, *flags, *link_flags, "-o", str(output), *map(str, objects), *libs], out_dir, what)


def compile_binaries(binaries_dir: Path, name: str, fmi_version: int, src_dir: Path, c_files: Sequence[str],
                     include_dir: Path, flags: Sequence[str], libraries: Sequence[str] = ("m",),
                     extra_cflags: Sequence[str] = (), cc: str | None = None,
                     platforms: str | Iterable[str] | None = None, sanitize: bool = False) -> list[Path]:
    """Compile `c_files` (in `src_dir`) into ``binaries_dir/<folder>/<name><suffix>`` for
    every platform in `platforms` (see resolve_platforms; default the host) and return the
    binaries written.  The host platform uses `cc` (default $CC or cc) with `flags`, as the
    builder always did; the others zig with `flags` + CROSS_FLAGS.  `sanitize` builds are
    for the host only.  Raises BuildError naming the platform and the compiler output; on
    error nothing is written into `binaries_dir`."""
    targets = resolve_platforms(platforms)
    host = host_platform()
    if sanitize and any(p != host for p in targets):
        raise _error(f"{name}: a sanitizer build is for the host only, not {[p.tuple for p in targets]}")
    common = [*flags, *extra_cflags, f"-DFMI_VERSION={fmi_version}", f"-I{src_dir}", f"-I{include_dir}"]
    sources = [str(src_dir / c) for c in c_files]
    libs = [f"-l{lib}" for lib in libraries]
    built: dict[Platform, Path] = {}
    with tempfile.TemporaryDirectory(prefix=f"fmu_platforms_{name}_") as tmp:
        scratch = Path(tmp)
        for p in targets:
            out_dir = scratch / p.tuple
            out_dir.mkdir()
            output = out_dir / f"{name}{p.suffix}"
            tool, tool_flags = ((shlex.split(cc or os.environ.get("CC", "cc")), common) if p == host
                                else ([*zig_command(), "-target", p.zig_target], [*common, *CROSS_FLAGS]))
            link_flags = p.link_flags(name) + ([] if p == host else list(CROSS_LINK_FLAGS))
            _compile_and_link(tool, tool_flags, link_flags, sources, libs, out_dir, output,
                              f"{name} (FMI {fmi_version}) for {p.tuple} ({p.description})")
            if not output.is_file():
                raise _error(f"{name} (FMI {fmi_version}) for {p.tuple}: the compiler wrote no {output.name}")
            make_reproducible(output, p)
            built[p] = output
        # Place them: FMI 2 darwin64 holds both macOS architectures in one universal file.
        placed: dict[str, list[Path]] = {}
        for p, path in built.items():
            placed.setdefault(p.folder(fmi_version), []).append(path)
        staged = scratch / "binaries"
        for folder, paths in placed.items():
            target = staged / folder / paths[0].name
            target.parent.mkdir(parents=True)
            if len(paths) == 1:
                shutil.copyfile(paths[0], target)
            else:
                fat_macho(paths, target)
        written = []
        for folder in sorted(placed):
            dest = Path(binaries_dir) / folder
            dest.mkdir(parents=True, exist_ok=True)
            for f in (staged / folder).iterdir():
                shutil.copyfile(f, dest / f.name)
                written.append(dest / f.name)
    return written


def warm_up(platforms: str | Iterable[str] | None = "all", executables: bool = True) -> list[str]:
    """Let zig build and cache its C runtimes (mingw-w64 CRT, glibc stubs, compiler-rt,
    libSystem stubs) for the cross platforms, once per machine (in ~/.cache/zig; a few
    minutes the first time, about a second per platform afterwards), by compiling a tiny
    library with the FMU flags and, for the platforms the tests run on (Windows, aarch64
    Linux), a tiny program.  Returns the platforms done."""
    from .build import CFLAGS
    host = host_platform()
    done = []
    with tempfile.TemporaryDirectory(prefix="fmu_platforms_warm_") as tmp:
        scratch = Path(tmp)
        src = scratch / "warm.c"
        src.write_text('#include <math.h>\n#include <stdio.h>\n#include <stdlib.h>\n'
                       '__attribute__((visibility("default"))) int warm(double x)\n'
                       '{ char b[32]; snprintf(b, sizeof b, "%g", sqrt(x)); return atoi(b); }\n')
        main = scratch / "main.c"
        main.write_text('#include <stdio.h>\nint main(void) { puts("ok"); return 0; }\n')
        for p in resolve_platforms(platforms):
            if p == host:
                continue
            lib = scratch / f"warm_{p.tuple}{p.suffix}"
            _run([*zig_command(), "-target", p.zig_target, *CFLAGS, *CROSS_FLAGS, *p.link_flags("warm"),
                  "-o", str(lib), str(src), "-lm"], scratch, f"warm-up for {p.tuple}")
            if executables and p.system in ("windows", "linux"):
                exe = scratch / f"main_{p.tuple}{'.exe' if p.system == 'windows' else ''}"
                _run([*zig_command(), "-target", p.zig_target, "-std=c99", "-O2", "-o", str(exe), str(main)],
                     scratch, f"warm-up for {p.tuple} (program)")
            done.append(p.tuple)
    return done


if __name__ == "__main__":
    # python -m fmu_builder.platforms --warm-up [PLATFORMS]
    import argparse
    parser = argparse.ArgumentParser(prog="python -m fmu_builder.platforms")
    parser.add_argument("--warm-up", nargs="?", const="all", metavar="PLATFORMS",
                        help="build zig's C runtimes for these platforms (default all) into its cache")
    args = parser.parse_args()
    if args.warm_up:
        print("zig runtimes ready for: " + ", ".join(warm_up(args.warm_up)))
