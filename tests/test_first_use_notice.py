"""A cold first run says what it is doing (issue 24, item 3): while the FMUs of a catenary design
are built on first use (the moving-load kernel, then compiling, ≈ 28 s measured on the shared
2-core machine), one line on stderr says what, why and where it is cached — also when stderr is
not a terminal (here: a pipe).  A warm run says nothing of the kind.  Real processes, each with
an empty private cache."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOTICE = "(first use; typically 5–40 s, cached in "


def _run(cache: Path, scenario: str):
    """(exit code, stderr, seconds until the first stderr line, total seconds) of a run."""
    env = dict(os.environ, CATENARY_COSIM_CACHE=str(cache))
    t0 = time.monotonic()
    p = subprocess.Popen([sys.executable, "-m", "scenarios", "run", scenario], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = p.stderr.readline()           # blocks until the first line (or EOF)
        t_first = time.monotonic() - t0
        _, rest = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
    return p.returncode, first + rest, t_first, time.monotonic() - t0


def _cold_and_warm(tmp_path, scenario, what):
    cache = tmp_path / "cache"
    code, err, t_first, total = _run(cache, scenario)
    assert code == 0, err
    said = [ln for ln in err.splitlines() if "first use" in ln]
    assert said == [f"catenary-cosim: {what} {NOTICE}{cache})"] and err.startswith(said[0]), err
    # said before the work, not after it: the line comes in the first few seconds of a ≥ 10 s build
    assert total > 5.0 and t_first < 0.5 * total, (t_first, total)
    env = dict(os.environ, CATENARY_COSIM_CACHE=str(cache))
    warm = subprocess.run([sys.executable, "-m", "scenarios", "run", scenario], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert warm.returncode == 0 and "first use" not in warm.stderr, warm.stderr


def test_a_cold_run_with_the_moving_load_kernel_says_so_first(tmp_path):
    _cold_and_warm(tmp_path, "en50318_300", "computing the moving-load kernel and compiling catenary.fmu "
                   "and pantograph.fmu (FMI 2) for this catenary design")


def test_a_cold_run_without_a_kernel_says_it_compiles(tmp_path):
    _cold_and_warm(tmp_path, "paper_5span_300",
                   "compiling catenary.fmu and pantograph.fmu (FMI 2) for this catenary design")
