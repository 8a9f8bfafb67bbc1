# Sourced by the install scripts: `apt_run ARGS...` runs apt-get, waiting for another apt or dpkg
# that holds its lock (an unattended upgrade, a second install) instead of failing with apt's raw
# "Could not get lock" message: apt itself waits for the dpkg lock (DPkg::Lock::Timeout), and a
# lock of the package lists (apt-get update) is retried here, each wait said on stderr.
APT_LOCK_WAIT=${APT_LOCK_WAIT:-900}      # seconds, in all, before giving up
APT_LOCK_RETRY=${APT_LOCK_RETRY:-10}     # seconds between two tries

apt_run() {
    local start=$SECONDS waited out rc
    while :; do
        set +e
        out="$(DEBIAN_FRONTEND=noninteractive ${SUDO:-} apt-get -o DPkg::Lock::Timeout=60 "$@" 2>&1 >/dev/null)"
        rc=$?
        set -e
        if [ $rc -eq 0 ]; then return 0; fi
        if ! printf '%s' "$out" | grep -q "Could not get lock\|Unable to acquire the dpkg frontend lock\|Unable to lock"; then
            printf '%s\n' "$out" >&2
            return $rc
        fi
        waited=$((SECONDS - start))
        if [ $waited -ge "$APT_LOCK_WAIT" ]; then
            echo "error: another apt/dpkg still holds its lock after ${waited} s (apt-get $*); try again when it has finished" >&2
            return $rc
        fi
        echo "waiting for another apt/dpkg to release its lock (apt-get $1; ${waited} s of at most ${APT_LOCK_WAIT} s)" >&2
        sleep "$APT_LOCK_RETRY"
    done
}
