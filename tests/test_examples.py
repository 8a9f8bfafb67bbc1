"""Every example runs as written and checks what it claims (issue 24, item 6): each script under
examples/ as a real process from the repository root, as its README says.

examples/vehicle/run.py: our master and libcosim run the three FMUs (catenary, pantograph, car
body) and must agree — the script exits 1 when the largest F_contact difference exceeds 0.05 N
(its default: our exact master, libcosim on the implicit package; measured 9e-8 N, with the
documented track 0.01 N at one step where a slack set changes with the force) or 1e-9 N
(--connections explicit: Jacobi with libcosim's initialisation rounds, measured exactly 0 N);
this test asserts that and the statistics it prints."""
from __future__ import annotations

import re
import subprocess
import sys

import pytest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_example_is_tested_here():
    assert sorted(str(p.relative_to(ROOT)) for p in (ROOT / "examples").glob("**/*.py")) == ["examples/vehicle/run.py"]


@pytest.mark.parametrize("connections", ["implicit", "explicit"])
def test_the_vehicle_example_exits_0_with_master_and_libcosim_equal(connections):
    """Default: our exact master and libcosim on the implicit package (the same solution, to
    the rounding of two orders of operations: 1e-7 N); explicit: our Jacobi master and
    libcosim bit for bit."""
    p = subprocess.run([sys.executable, "examples/vehicle/run.py", "--connections", connections], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, (p.returncode, p.stdout[-1500:], p.stderr[-1500:])
    scheme = "exact coupling" if connections == "implicit" else "Jacobi"
    assert f"our master (catenary + pantograph + car body, {scheme}):" in p.stdout
    tol = 1e-6 if connections == "implicit" else 0.0          # the statistics
    rows = re.findall(r"^  (\w+)\s+master\s+(\S+)\s+libcosim\s+(\S+)\s+difference (\S+)$", p.stdout, re.M)
    assert [r[0] for r in rows] == ["mean_force_N", "std_force_N", "max_force_N", "min_force_N"], p.stdout
    assert all(abs(float(d)) <= tol for _, m, lc, d in rows), rows
    m = re.search(r"largest difference over (\d+) steps: F_contact (\S+) N, F_base (\S+) N, roof (\S+) m", p.stdout)
    # every sample: the odd slack-set step of the implicit set publishes a force a few 0.01 N off
    tol_sample = 0.05 if connections == "implicit" else 0.0
    assert m and int(m.group(1)) > 1000 and all(float(m.group(k)) <= tol_sample for k in (2, 3, 4)), p.stdout[-600:]


def test_the_vehicle_example_explains_its_options():
    p = subprocess.run([sys.executable, "examples/vehicle/run.py", "--help"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0 and p.stderr == ""
    text = " ".join(p.stdout.split())
    for option, words in (("--scenario", "bundled name (default: en50318_300)"), ("--sine", "[m, m, rad]"),
                          ("--mass", "[kg] (default: 30000)"), ("--stiffness", "[N/m] (default: 1.2e+06)"),
                          ("--damping", "[N s/m] (default: 60000)"), ("--rigid", "follows the track"),
                          ("--ssp", "(default: a temporary file)"), ("--out", "master run (default: none)"),
                          ("--connections", "(default: implicit, exact in libcosim)")):
        assert option in text and words in text, (option, words)
