#!/usr/bin/env bash
# Installs what the multi-platform FMU builds and tests (tests/test_platforms.py,
# docs/platforms.md) need on a Debian 12 machine:
#
#   apt (Debian):  wine64            runs the Windows DLL (64-bit Wine only; no i386 architecture
#                                    and no 32-bit wine needed: the binaries and drivers are x86_64)
#                  qemu-user         qemu-aarch64, runs the aarch64 Linux binary
#                  libc6-arm64-cross the aarch64 glibc (/usr/aarch64-linux-gnu) that
#                                    qemu-aarch64 -L loads the dynamically linked driver with
#   pip (PyPI):    the project's "platforms" extra: ziglang (the cross compiler), lief
#                  (structural checks of the Mach-O / PE binaries)
#
# Idempotent and quick when everything is there: apt-get update runs only when a package is
# missing, and pip only when ziglang or lief cannot be imported.  Needs root (or sudo) for apt.
#   usage: scripts/install_platform_tools.sh [--no-pip]
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
APT_PACKAGES=(wine64 qemu-user libc6-arm64-cross)

missing=()
for pkg in "${APT_PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$pkg")
    fi
done

if ((${#missing[@]})); then
    if ! command -v apt-get >/dev/null 2>&1; then
        echo "install_platform_tools: apt-get not found; install ${missing[*]} by hand" >&2
        exit 1
    fi
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
    echo "install_platform_tools: installing ${missing[*]}"
    source scripts/apt.sh
    apt_run update -qq
    apt_run install -y -qq --no-install-recommends "${missing[@]}"
fi

if [ "${1:-}" != "--no-pip" ]; then
    if ! "$PYTHON" -c "import ziglang, lief" >/dev/null 2>&1; then
        echo "install_platform_tools: installing the platforms extra (ziglang, lief)"
        # the extra's requirements only (read from pyproject.toml), so that an existing
        # (editable) install of the project is left as it is
        mapfile -t reqs < <("$PYTHON" -c 'import tomllib; print("\n".join(
            tomllib.load(open("pyproject.toml", "rb"))["project"]["optional-dependencies"]["platforms"]))')
        "$PYTHON" -m pip install -q "${reqs[@]}"
    fi
fi

# zig builds its C runtimes for each target on first use (mingw-w64 CRT, glibc stubs,
# compiler-rt: a few minutes on 2 cores); do it here, once per zig installation, so that
# builds and tests do not pay for it.  Zig's cache keys these by the path of its own lib
# folder, so a zig in a new virtual environment (a fresh clone) builds them anew (2 min 44 s
# for the Windows runtime alone, measured 2026-12-18): the stamp names the version and the
# folder.  It makes the next call instant.
if [ "${1:-}" != "--no-pip" ] || "$PYTHON" -c "import ziglang" >/dev/null 2>&1; then
    zig_version=$("$PYTHON" -m ziglang version)
    zig_where=$("$PYTHON" -c 'import hashlib, os, ziglang
print(hashlib.sha256(os.path.dirname(os.path.abspath(ziglang.__file__)).encode()).hexdigest()[:12])')
    stamp="${XDG_CACHE_HOME:-$HOME/.cache}/catenary-cosim/zig-runtimes-$zig_version-$zig_where"
    if [ ! -e "$stamp" ]; then
        echo "install_platform_tools: building zig $zig_version C runtimes for the cross targets (once)"
        "$PYTHON" -m fmu_builder.platforms --warm-up all
        mkdir -p "$(dirname "$stamp")" && touch "$stamp"
    fi
fi

# Report what is there (the tests look for the same tools).
wine=$(command -v wine64 || command -v wine || echo /usr/lib/wine/wine64)
[ -x "$wine" ] || { echo "install_platform_tools: no wine64 after install" >&2; exit 1; }
command -v qemu-aarch64 >/dev/null || { echo "install_platform_tools: no qemu-aarch64 after install" >&2; exit 1; }
[ -e /usr/aarch64-linux-gnu/lib/ld-linux-aarch64.so.1 ] || {
    echo "install_platform_tools: no aarch64 C library in /usr/aarch64-linux-gnu" >&2; exit 1; }
echo "install_platform_tools: ok (wine: $wine, qemu: $(command -v qemu-aarch64))"
