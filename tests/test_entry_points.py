"""Every way in, as a real process: ``python -m fmu_builder``, the installed ``catenary-cosim``
console script, ``scripts/catenary-cosim`` and ``scripts/python``, ``validate`` in its default
(monolithic) mode with exit code 0 and 1, ``study algorithms`` and ``study only-wire``, and the
scripts in scripts/ that no other test runs (each its smallest real invocation, or ``--help``
where the smallest real one takes minutes).

Every process runs from the repository root with a timeout and writes only into tmp_path (the
cache is the session's, tests/conftest.py)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu
from fmu_helpers import documented_validation_values

from evaluation.en50318 import QUANTITIES

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
CLI = [sys.executable, "-m", "scenarios"]


def run(cmd, timeout, **kw):
    return subprocess.run([str(c) for c in cmd], cwd=ROOT, capture_output=True, text=True, timeout=timeout, **kw)


def summary_without_wall_time(text: str) -> dict:
    summary = json.loads(text)
    summary.pop("wall_time_s")
    return summary


# ----------------------------------------------------------------- the command line's three names
@pytest.fixture(scope="module")
def reference_run(small):
    """`python -m scenarios run` on the 3-span scenario: what the other names must print."""
    proc = run([*CLI, "run", small, "--mode", "monolithic", "--json"], timeout=120)
    assert proc.returncode == 0, proc.stderr
    return summary_without_wall_time(proc.stdout)


def test_installed_console_script(small, reference_run, tmp_path):
    """.venv/bin/catenary-cosim (pyproject's [project.scripts]) is the same program."""
    exe = VENV_BIN / "catenary-cosim"
    assert exe.is_file(), f"{exe} missing: pip install -e . installs the console script"
    proc = run([exe, "run", small, "--mode", "monolithic", "--json", "--out", tmp_path / "out"], timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert summary_without_wall_time(proc.stdout) == reference_run
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["scenario"] == "small3"


def test_scripts_catenary_cosim(small, reference_run):
    """scripts/catenary-cosim: reuses the project's .venv (installs into it when pyproject.toml
    changed since, which may take a minute) and runs the console script."""
    proc = run([ROOT / "scripts" / "catenary-cosim", "run", small, "--mode", "monolithic", "--json"], timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert summary_without_wall_time(proc.stdout) == reference_run


def test_scripts_python():
    """scripts/python: the project's Python, with the project importable."""
    proc = run([ROOT / "scripts" / "python", "-c", "import sys, scenarios; print(sys.prefix)"], timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert Path(proc.stdout.strip()) == (ROOT / ".venv").resolve() or Path(proc.stdout.strip()) == ROOT / ".venv"


def test_python_m_fmu_builder(tmp_path):
    """python -m fmu_builder: the pantograph FMU for FMI 2 and 3, valid for fmpy's checker."""
    proc = run([sys.executable, "-m", "fmu_builder", "pantograph", "--fmi", "2", "3", "--out", tmp_path], timeout=300)
    assert proc.returncode == 0, proc.stderr
    fmus = sorted(tmp_path.glob("*.fmu"))
    assert [f.name for f in fmus] == ["pantograph_fmi2.fmu", "pantograph_fmi3.fmu"], proc.stdout + proc.stderr
    for fmu in fmus:
        assert validate_fmu(str(fmu)) == []


def test_python_m_fmu_builder_refuses_an_unknown_model(tmp_path):
    proc = run([sys.executable, "-m", "fmu_builder", "no_such_model", "--out", tmp_path], timeout=60)
    assert proc.returncode == 1 and proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "'no_such_model'" in lines[0], proc.stderr
    assert not list(tmp_path.iterdir())


# ----------------------------------------------------------------- validate, monolithic (default)
# docs/validation.md §1: which quantities the paper dropper law puts outside the ranges at κ = 1 %
PAPER_LAW_OUT = {250: {"Standard deviation σ [N]", "Statistical min Fm−3σ [N]", "Max uplift at support [mm]"},
                 300: {"Standard deviation σ [N]", "Statistical max Fm+3σ [N]", "Statistical min Fm−3σ [N]",
                       "Actual maximum [N]", "Max uplift at support [mm]"}}


@pytest.fixture(scope="module")
def validations(tmp_path_factory):
    """`validate en50318` with no --mode (monolithic), continuous and paper law, κ = 0 skipped."""
    folder = tmp_path_factory.mktemp("validate")
    out = {}
    for law in ("continuous", "paper"):
        proc = run([*CLI, "validate", "en50318", "--law", law, "--no-kappa0", "--json"], timeout=600)
        (folder / f"{law}.json").write_text(proc.stdout)
        out[law] = (proc, folder / f"{law}.json")
    return out


def test_validate_default_mode_in_range_and_as_documented(validations):
    """No --mode: the monolithic reference, whose numbers docs/validation.md prints (rounded to
    0.1, so within 0.05)."""
    proc, _ = validations["continuous"]
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["all_in_range"]
    assert [s["speed_class_kmh"] for s in report["speeds"]] == [250, 300]
    documented = documented_validation_values()
    labels = {label: key for key, label in QUANTITIES}
    for block in report["speeds"]:
        for row in block["rows"]:
            assert row["in_range"], row
            key = labels[row["quantity"]]
            assert abs(row["ours"] - documented[block["speed_class_kmh"]][key]) <= 0.05, (block["speed_class_kmh"], row)


def test_validate_exit_code_1_when_a_quantity_is_out_of_range(validations):
    proc, _ = validations["paper"]
    assert proc.returncode == 1, proc.stderr
    report = json.loads(proc.stdout)           # the rows are still written whole
    assert not report["all_in_range"]
    out = {s["speed_class_kmh"]: {r["quantity"] for r in s["rows"] if not r["in_range"]} for s in report["speeds"]}
    assert out == PAPER_LAW_OUT


def test_validation_side_by_side_script(validations):
    """scripts/validation_side_by_side.py on the two results: the docs' table, stars where out."""
    proc = run([sys.executable, ROOT / "scripts" / "validation_side_by_side.py",
                validations["continuous"][1], validations["paper"][1]], timeout=60)
    assert proc.returncode == 0, proc.stderr
    rows = [line for line in proc.stdout.splitlines() if line.startswith("| ") and "quantity" not in line]
    assert len(rows) == 8
    sigma = next(r for r in rows if r.startswith("| σ [N]")).split(" | ")
    # 250 km/h: continuous in range, paper law out (24.7 N < 26); no κ = 0 column asked
    assert not sigma[2].endswith("*") and sigma[3] == "–" and sigma[4].endswith("*")


# ----------------------------------------------------------------- study algorithms / only-wire
STUDY_SMALL = ["--spans", "2", "--element-length", "1.0", "--extra-time", "0.1", "--law", "continuous",
               "--workers", "1"]


def test_study_algorithms(tmp_path):
    out = tmp_path / "algorithms"
    proc = run([*CLI, "study", "algorithms", *STUDY_SMALL, "--kappas", "1", "--time-step", "0.002", "--out", out],
               timeout=600)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((out / "results.json").read_text())
    # MI at h, MI at h/10, MK at h and MI at h with the loose tolerance, for the one κ
    assert len(data["runs"]) == 4 and all(r["ok"] for r in data["runs"]), data["runs"]
    assert sorted(r["case"]["algorithm"] for r in data["runs"]) == ["MI", "MI", "MI", "MK"]
    assert (out / "tables.md").read_text().strip()
    assert list(out.glob("*.png"))


def test_study_only_wire(tmp_path):
    out = tmp_path / "only-wire"
    proc = run([*CLI, "study", "only-wire", *STUDY_SMALL, "--out", out], timeout=600)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((out / "results.json").read_text())
    assert data["runs"] and all(r["ok"] for r in data["runs"]), data["runs"]
    assert "only wire" in (out / "tables.md").read_text()
    assert list(out.glob("*.png"))


# ----------------------------------------------------------------- the scripts no other test runs
def test_verification_numbers_script():
    """scripts/verification_numbers.py (feeds docs/verification.md): its whole run (it has no
    options; 146 s on the shared 2-core machine).
    The string-frequency rows are checked against the analytic −θ⁴/480 error of the averaged mass
    matrix at n = 10 (the last column it prints beside it): within 7 % on 0.5–2 m elements."""
    proc = run([sys.executable, ROOT / "scripts" / "verification_numbers.py"], timeout=600)
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    section = text[text.index("## String frequencies"):].split("\n## ")[0]
    rows = [line.split("|")[1:-1] for line in section.splitlines()
            if line.startswith("| ") and line.split("|")[2].strip() == "0"]      # EI = 0: the string
    assert len(rows) == 3, text[:2000]
    for cells in rows:
        measured, analytic = float(cells[4]), float(cells[5])
        assert measured == pytest.approx(analytic, rel=0.07), cells


HELP_ONLY = {
    # script: why its smallest real invocation is not run here
    "compare_summaries.py": "runs every bundled scenario in both modes (minutes)",
    "convergence_table.py": "a mesh × time-step grid of 10-span runs (tested in part by test_dynamics_verification)",
    "coupling_accuracy.py": "co-simulation runs of a whole scenario per step size",
    "explicit_scheme_probe.py": "a full-length explicit run",
    "leadin_check.py": "10- and 14-span runs",
    "local_deflection_diagnostic.py": "a full en50318_300 run per variant",
    "sensitivity.py": "one-at-a-time variations of both EN 50318 runs (many minutes)",
}


@pytest.mark.parametrize("script", sorted(HELP_ONLY))
def test_script_help(script):
    proc = run([sys.executable, ROOT / "scripts" / script, "--help"], timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: ") and script in proc.stdout.splitlines()[0]


def line_summary(folder: Path) -> Path:
    """en50318_300_line30km shortened to 2 sections of 3 spans on 1 m elements (≈ 15 s)."""
    text = (ROOT / "scenarios" / "en50318_300_line30km.toml").read_text()
    for old, new in (("sections = 50 ", "sections = 2 "), ("\nn_spans = 10", "\nn_spans = 3"),
                     ("element_length = 0.25", "element_length = 1.0"),
                     ('name = "en50318_300_line30km"', 'name = "line_small"')):
        assert old in text, old
        text = text.replace(old, new, 1)
    scenario = folder / "line_small.toml"
    scenario.write_text(text)
    proc = run([*CLI, "run", scenario, "--mode", "monolithic", "--json",
                "--out", folder / "out"], timeout=300)
    assert proc.returncode == 0, proc.stderr
    return folder / "out" / "summary.json"


def test_compare_line_summaries_script(tmp_path):
    """scripts/compare_line_summaries.py: a line's summary compared with itself differs by 0
    everywhere; without its two arguments it prints its usage and exits 2."""
    proc = run([sys.executable, ROOT / "scripts" / "compare_line_summaries.py"], timeout=60)
    assert proc.returncode == 2 and "compare_line_summaries.py A/summary.json B/summary.json" in proc.stderr
    summary = line_summary(tmp_path)
    proc = run([sys.executable, ROOT / "scripts" / "compare_line_summaries.py", summary, summary], timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "largest |difference| 0 " in proc.stdout, proc.stdout
    assert "max_uplift_at_support_mm: |difference| 0" in proc.stdout, proc.stdout
