#!/usr/bin/env bash
# System tools the tests run (clang, cmake, binutils, gcc with libasan), from Debian's packages; quick
# when they are there already.
set -euo pipefail
need=()
command -v clang >/dev/null || need+=(clang)
command -v cmake >/dev/null || need+=(cmake)
command -v nm >/dev/null || need+=(binutils)
# gcc's AddressSanitizer runtime (libasan.so, in libgcc-<N>-dev: gcc brings it) for the sanitizer tests
{ command -v gcc >/dev/null && [ -e "$(gcc -print-file-name=libasan.so)" ]; } || need+=(gcc)
[ ${#need[@]} -eq 0 ] && exit 0
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
    echo "error: the tests need ${need[*]}; install them with your package manager" >&2
    exit 2
fi
echo "installing ${need[*]} (Debian packages)" >&2
source "$(dirname "$0")/apt.sh"
apt_run update -qq
apt_run install -y -qq --no-install-recommends "${need[@]}"
