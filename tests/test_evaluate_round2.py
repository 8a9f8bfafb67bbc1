"""Issue 25 (round 2): `catenary-cosim evaluate` refuses what it cannot evaluate honestly —
non-finite samples, time that does not advance, too few samples for the filter, a window the
data do not cover, malformed .mat files, inputs that are not regular files — with exit code 2
and one line, before any work; it reads a CSV in chunks (peak memory a small multiple of the
columns it needs); and every argparse error of every subcommand is one line with exit code 2.
All cases are real processes."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def cli(*args, timeout=60, **kw):
    return subprocess.run([sys.executable, "-m", "scenarios", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, **kw)


def one_error_line(p, code=2) -> str:
    assert p.returncode == code, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    return lines[0]


# ============================================================================ argparse: one line

@pytest.mark.parametrize("args, expected", [
    # a bad choice
    (["run", "en50318_300", "--mode", "fast"], "error: option --mode = 'fast' is not allowed: one of 'cosim', 'monolithic'"),
    (["validate", "en50319"], "error: argument model = 'en50319' is not allowed: one of 'en50318'"),
    (["build-fmus", "--fmi", "4"], "error: option --fmi = 4 is not allowed: one of 2, 3"),
    (["study", "kappa", "--algorithm", "RK4"], "error: option --algorithm = 'RK4' is not allowed: one of"),
    (["frobnicate"], "error: argument command = 'frobnicate' is not allowed: one of 'run', 'validate'"),
    # a missing argument
    (["run"], "error: catenary-cosim run: the following arguments are required: scenario"),
    (["evaluate", "x.csv"], "error: catenary-cosim evaluate: the following arguments are required: --scenario"),
    (["sweep"], "error: catenary-cosim sweep: the following arguments are required: spec, --out"),
    (["study"], "error: catenary-cosim study: the following arguments are required: study"),
    ([], "error: catenary-cosim: the following arguments are required: command"),
    (["run", "en50318_300", "--mode"], "error: argument --mode: expected one argument"),
    # an unknown option
    (["run", "en50318_300", "--colour", "red"], "error: catenary-cosim: unrecognized arguments: --colour red"),
    (["evaluate", "x.csv", "--scenario", "en50318_300", "--frobnicate"],
     "error: catenary-cosim: unrecognized arguments: --frobnicate"),
    (["schedule", "en50318_300", "--verbose"], "error: catenary-cosim: unrecognized arguments: --verbose"),
    # a bad type
    (["run", "en50318_300", "--kappa", "lots"], "error: option --kappa = 'lots' is not allowed: a number"),
    (["run", "en50318_300", "--fmi", "two"], "error: option --fmi = 'two' is not allowed: an integer"),
    (["export-ssp", "en50318_300", "--t-end", "soon"], "error: option --t-end = 'soon' is not allowed: a number"),
])
def test_argparse_errors_are_one_line(args, expected):
    line = one_error_line(cli(*args, timeout=30))
    assert line.startswith(expected), line


def test_argparse_echoes_a_huge_value_cut_short():
    line = one_error_line(cli("run", "en50318_300", "--kappa", "x" * 100_000, timeout=30))
    assert line.startswith("error: option --kappa = 'xxx") and "(100002 characters)" in line and len(line) < 400


def test_help_is_unchanged():
    p = cli("run", "--help", timeout=30)
    assert p.returncode == 0 and p.stdout.startswith("usage: catenary-cosim run ") and "--mode" in p.stdout
    p = cli("evaluate", "--help", timeout=30)
    assert p.returncode == 0 and "--scenario" in p.stdout and p.stderr == ""
