"""The install step waits for another apt/dpkg that holds its lock (scripts/apt.sh, used by
scripts/_env.sh, install_tools.sh and install_platform_tools.sh) — bounded, saying what it waits
for — instead of failing with apt's raw message.  apt-get is replaced by a stand-in on PATH
that answers as apt does while another process holds the lock."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCKED = "E: Could not get lock /var/lib/apt/lists/lock. It is held by process 4242 (apt-get)"


def fake_apt(tmp_path: Path, locked_calls: int, other_error: str = "") -> Path:
    """An apt-get that is 'locked' for its first ``locked_calls`` calls, then succeeds (or fails
    with ``other_error``); it counts its calls in tmp_path/calls."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    script = bin_dir / "apt-get"
    script.write_text(f"""#!/usr/bin/env bash
n=$(( $(cat {tmp_path}/calls 2>/dev/null || echo 0) + 1 )); echo $n > {tmp_path}/calls
echo "$*" >> {tmp_path}/args
if [ $n -le {locked_calls} ]; then echo "{LOCKED}" >&2; exit 100; fi
{f'echo "{other_error}" >&2; exit 100' if other_error else 'exit 0'}
""")
    script.chmod(0o755)
    return bin_dir


def apt_run(tmp_path: Path, bin_dir: Path, wait: str = "60") -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}", APT_LOCK_WAIT=wait, APT_LOCK_RETRY="0.05",
               SUDO="")
    return subprocess.run(["bash", "-c", f'set -euo pipefail; source "{ROOT}/scripts/apt.sh"; apt_run update -qq'],
                          env=env, capture_output=True, text=True, timeout=60)


def test_a_held_lock_is_waited_for_and_said(tmp_path):
    p = apt_run(tmp_path, fake_apt(tmp_path, locked_calls=2))
    assert p.returncode == 0, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 2 and all(ln.startswith("waiting for another apt/dpkg to release its lock") for ln in lines)
    assert (tmp_path / "calls").read_text().strip() == "3"
    assert "DPkg::Lock::Timeout=60" in (tmp_path / "args").read_text()      # apt waits for dpkg's lock itself


def test_the_wait_is_bounded(tmp_path):
    p = apt_run(tmp_path, fake_apt(tmp_path, locked_calls=10 ** 6), wait="0")
    assert p.returncode == 100
    assert p.stderr.strip().splitlines()[-1].startswith("error: another apt/dpkg still holds its lock after ")


def test_another_failure_is_passed_on_at_once(tmp_path):
    p = apt_run(tmp_path, fake_apt(tmp_path, locked_calls=0, other_error="E: Unable to locate package nosuch"))
    assert p.returncode == 100 and p.stderr.strip() == "E: Unable to locate package nosuch"
    assert (tmp_path / "calls").read_text().strip() == "1"
