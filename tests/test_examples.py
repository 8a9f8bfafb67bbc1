"""Every example runs as written and checks what it claims (issue 24, item 6): each script under
examples/ as a real process from the repository root, as its README says.

examples/vehicle/run.py: our master and libcosim run the three FMUs (catenary, pantograph, car
body) and must agree — the script exits 1 when the largest F_contact difference exceeds 1e-9 N;
with the initialisation rounds libcosim makes (init_rounds=3) the difference is exactly 0 N
(measured), and this test asserts that and the equal statistics it prints."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_example_is_tested_here():
    assert sorted(str(p.relative_to(ROOT)) for p in (ROOT / "examples").glob("**/*.py")) == ["examples/vehicle/run.py"]


def test_the_vehicle_example_exits_0_with_master_and_libcosim_equal():
    p = subprocess.run([sys.executable, "examples/vehicle/run.py"], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, (p.returncode, p.stdout[-1500:], p.stderr[-1500:])
    assert "our master (catenary + pantograph + car body, Jacobi):" in p.stdout
    rows = re.findall(r"^  (\w+)\s+master\s+(\S+)\s+libcosim\s+(\S+)\s+difference (\S+)$", p.stdout, re.M)
    assert [r[0] for r in rows] == ["mean_force_N", "std_force_N", "max_force_N", "min_force_N"], p.stdout
    assert all(float(m) == float(lc) and float(d) == 0.0 for _, m, lc, d in rows), rows
    m = re.search(r"largest difference over (\d+) steps: F_contact (\S+) N, F_base (\S+) N, roof (\S+) m", p.stdout)
    assert m and int(m.group(1)) > 1000 and all(float(m.group(k)) == 0.0 for k in (2, 3, 4)), p.stdout[-600:]


def test_the_vehicle_example_explains_its_options():
    p = subprocess.run([sys.executable, "examples/vehicle/run.py", "--help"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0 and p.stderr == ""
    text = " ".join(p.stdout.split())
    for option, words in (("--scenario", "bundled name (default: en50318_300)"), ("--sine", "[m, m, rad]"),
                          ("--mass", "[kg] (default: 30000)"), ("--stiffness", "[N/m] (default: 1.2e+06)"),
                          ("--damping", "[N s/m] (default: 60000)"), ("--rigid", "follows the track"),
                          ("--ssp", "(default: a temporary file)"), ("--out", "master run (default: none)")):
        assert option in text and words in text, (option, words)
