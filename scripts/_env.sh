# Shared by scripts/catenary-cosim and scripts/test: a project virtual environment in .venv
# (works on a stock Debian/Ubuntu Python, whose system pip refuses "externally managed"
# installs), with the project installed into it once and again when pyproject.toml changes.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CATENARY_COSIM_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"

say() { printf '%s\n' "$*" >&2; }

stamped() {   # $1: stamp file, $2: "HASH EXTRAS": a line with HASH holds every wanted extra
    local line e ok                     # (scripts/test installs more extras than scripts/python needs)
    [ -f "$1" ] || return 1
    while IFS= read -r line; do
        [ "${line%% *}" = "${2%% *}" ] || continue
        ok=1
        for e in $(tr ',' ' ' <<<"${2#* }"); do
            case ",${line#* }," in *",$e,"*) ;; *) ok=0 ;; esac
        done
        [ "$ok" = 1 ] && return 0
    done <"$1"
    return 1
}

ensure_venv() {   # $1: pip extras, e.g. "test,interop" or ""
    local extras="$1" spec stamp want
    if [ ! -x "$VENV/bin/python" ]; then
        if ! "$PY" -m venv "$VENV" >/dev/null 2>&1; then
            # Debian/Ubuntu ship the venv module separately
            if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
                say "installing python3-venv (Debian's venv module)"
                source "$ROOT/scripts/apt.sh"; apt_run update -qq && apt_run install -y -qq python3-venv
                rm -rf "$VENV"; "$PY" -m venv "$VENV"
            else
                say "error: '$PY -m venv' failed: install your distribution's venv package (Debian/Ubuntu: python3-venv)"
                exit 2
            fi
        fi
    fi
    spec="."; [ -n "$extras" ] && spec=".[$extras]"
    want="$(cat "$ROOT/pyproject.toml" | sha256sum | cut -c1-16) $extras"
    stamp="$VENV/.catenary-cosim-installed"
    if ! stamped "$stamp" "$want"; then
        say "installing catenary-cosim$([ -n "$extras" ] && echo " with [$extras]") into $VENV"
        "$VENV/bin/python" -m pip install -q --disable-pip-version-check -e "$ROOT$([ -n "$extras" ] && echo "[$extras]")"
        printf '%s\n' "$want" >> "$stamp"
    fi
}
