"""Every bad input a clear error before any work, and nothing lost (issue 10):

* command-line overrides, scenario files, the Python API and the study options go through the
  one gate (simulation.schema): exit code 2, one line naming where the value came from, the
  value and what is allowed, never a traceback — and nothing is built or simulated first;
* a resource budget refuses what would not fit (memory, steps) before allocating;
* ``--out`` is checked before the run; results are written whole or not at all; SIGINT and
  SIGTERM end a run with 130 / 143 and leave an older result untouched.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from scenarios import cli
from scenarios.runner import write_outputs
from scenarios.scenario import load_scenario
from simulation import run as sim_run
from simulation.schema import ScenarioError, scenario_data, scenario_from_data

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"


@pytest.fixture
def nothing_runs(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("nothing may run for a bad input")
    monkeypatch.setattr(sim_run, "run_monolithic", boom)
    monkeypatch.setattr(sim_run, "run_cosim", boom)
    monkeypatch.setattr("catenary_model.statics.form_find", boom)


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.parametrize("argv, words", [
    (["--mode", "monolithic", "--time-step", "1e-9"], ["option --time-step", "run.time_step", "1e-09", "[1e-06, 0.1]"]),
    (["--communication-step", "1e-9"], ["option --communication-step", "cosim.communication_step", "[1e-06, 1]"]),
    (["--communication-step", "-1"], ["option --communication-step", "-1.0"]),
    (["--communication-step", "nan"], ["option --communication-step", "nan"]),
    (["--kappa", "2"], ["option --kappa", "catenary.droppers.kappa", "[0, 1]"]),
    (["--max-memory", "lots"], ["option --max-memory", "'lots'", "a unit K, M, G, T"]),
    (["--max-memory", "1M"], ["(resources)", "at most 1 MiB", "--max-memory"]),
])
def test_bad_options_exit_2_before_any_work(small, capsys, nothing_runs, argv, words):
    assert cli.main(["run", str(small), *argv]) == 2
    line = error_line(capsys)
    for w in words:
        assert w in line, (w, line)


@pytest.mark.parametrize("old, new, field", [
    ("span_length = 60.0", "span_length = 1e9", "catenary.span_length"),   # spans are at most 1000 m
    ("start_position = 0.0 ", "start_position = 700.0 ", "pantographs[0].start_position"),
    ("[evaluation]\n", "[evaluation]\nwindow = [500.0, 900.0]\n", "evaluation.window"),
    ("[evaluation]\n", "[evaluation]\nwindow = [70.0, 110.0]\n", "evaluation.window"),   # no support inside
])
def test_bad_combinations_in_a_file(tmp_path, capsys, nothing_runs, old, new, field):
    p = tmp_path / "bad.toml"
    p.write_text(_edit((SCEN / "en50318_300.toml").read_text(), old, new))
    t0 = time.perf_counter()
    for command in (["run", str(p)], ["run", str(p), "--mode", "monolithic"], ["schedule", str(p)]):
        assert cli.main(command) == 2
        line = error_line(capsys)
        assert str(p) in line and f"'{field}'" in line, line
    assert time.perf_counter() - t0 < 5.0          # refused at once, not after building anything


@pytest.mark.parametrize("make, words", [
    (lambda d: d / "missing.toml", ["(file)", "an existing TOML file"]),
    (lambda d: d, ["(file)", "not a folder"]),
    (lambda d: (d / "latin1.toml").write_bytes("name = 'Łódź'".encode("utf-16")) and d / "latin1.toml",
     ["(encoding)", "UTF-8"]),
])
def test_bad_scenario_paths_and_encodings(tmp_path, capsys, nothing_runs, make, words):
    p = make(tmp_path)
    assert cli.main(["run", str(p)]) == 2
    line = error_line(capsys)
    for w in words:
        assert w in line


def test_out_checked_before_the_run(small, tmp_path, capsys, nothing_runs):
    f = tmp_path / "a_file"
    f.write_text("x")
    assert cli.main(["run", str(small), "--out", str(f)]) == 2
    assert "exists and is not a folder" in error_line(capsys)
    assert cli.main(["run", str(small), "--out", str(f / "sub")]) == 2
    assert "is a file" in error_line(capsys)
    if os.path.isdir("/proc/self"):               # a folder where nothing can be made, even as root
        assert cli.main(["run", str(small), "--out", "/proc/catenary-out"]) == 2
        assert "'/proc' is not writable" in error_line(capsys)


def test_python_api_goes_through_the_same_gate(small, request):
    sc = load_scenario(small)
    request.getfixturevalue("nothing_runs")
    bad = replace(sc, run=replace(sc.run, time_step=1e-9))
    with pytest.raises(ScenarioError) as e:
        sim_run.run(bad, "monolithic")
    assert e.value.field == "run.time_step" and "Python API" in e.value.path
    off = replace(sc, pantographs=(replace(sc.pantographs[0], start_position=1e4),))
    with pytest.raises(ScenarioError) as e:
        sim_run.run(off, "cosim")
    assert e.value.field == "pantographs[0].start_position"


def test_scenario_data_is_the_inverse_of_the_loader():
    for f in sorted(SCEN.glob("*.toml")):
        sc = load_scenario(f)
        again = scenario_from_data(scenario_data(sc), f)
        assert again.catenary == sc.catenary and again.pantographs == sc.pantographs, f
        assert again.cosim == sc.cosim and again.evaluation == sc.evaluation
        assert again.run.speed == pytest.approx(sc.run.speed, rel=1e-15)


def test_study_options_are_checked(capsys, nothing_runs, tmp_path):
    assert cli.main(["study", "kappa", "--kappas", "150", "--out", str(tmp_path / "o")]) == 2
    assert "option --kappas" in error_line(capsys)
    assert cli.main(["study", "kappa", "--workers", "0", "--out", str(tmp_path / "o")]) == 2
    assert "option --workers" in error_line(capsys)
    assert cli.main(["study", "kappa", "--element-length", "-1", "--out", str(tmp_path / "o")]) == 2
    assert "option --element-length" in error_line(capsys)


def test_export_ssp_options(capsys, tmp_path):
    assert cli.main(["export-ssp", "en50318_300", "--t-end", "-1"]) == 2
    assert "option --t-end" in error_line(capsys)
    assert cli.main(["export-ssp", "en50318_300", "-o", str(tmp_path)]) == 2
    assert "option --output" in error_line(capsys)
    if os.path.isdir("/proc/self"):               # refused before the FMUs are built
        t0 = time.perf_counter()
        assert cli.main(["export-ssp", "en50318_300", "-o", "/proc/system.ssp"]) == 2
        assert "--output '/proc/system.ssp': '/proc' is not writable" in error_line(capsys)
        assert time.perf_counter() - t0 < 5.0


def test_export_ssp_without_the_interop_extra(capsys, monkeypatch):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyssp_standard" else real(name, *a))
    assert cli.main(["export-ssp", "en50318_300"]) == 2
    line = error_line(capsys)
    assert "interop" in line and "pyssp_standard" in line


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("catenary-cosim ")


# ------------------------------------------------------------------ nothing lost

def test_failed_write_keeps_the_previous_result(tmp_path):
    out = tmp_path / "out"
    write_outputs(out, {"run": 1}, {"time_s": [0.0, 1.0]})
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def plots(folder):
        (folder / "a.png").write_bytes(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_outputs(out, {"run": 2}, {"time_s": [0.0, 2.0]}, plots=plots)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["out"]          # no partial folder left


def test_statistics_printed_even_when_writing_fails(small, tmp_path, capsys, monkeypatch):
    import scenarios.runner as runner

    def fail(*a, **k):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(runner, "write_outputs", fail)
    assert cli.main(["run", str(small), "--mode", "monolithic", "--out", str(tmp_path / "o")]) == 1
    cap = capsys.readouterr()
    assert "Standard deviation" in cap.out and "No space left" in cap.err and "unchanged" in cap.err


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_late_in_a_run_leaves_old_or_new_result(small, tmp_path, sig, code):
    """A run into --out that holds an older run, stopped by a signal while it runs: exit code
    130 (SIGINT) / 143 (SIGTERM), a one-line message, and the folder holds the old run
    untouched (the new one was not complete)."""
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    cmd = [sys.executable, "-m", "scenarios", "run", str(small), "--mode", "monolithic", "--out", str(out)]
    subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True, timeout=120)
    old = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {"summary.json", "timeseries.csv"} <= set(old)
    # the same scenario longer (free vibration after the passage): the signal comes during the run
    longer = tmp_path / "longer.toml"
    longer.write_text(_edit(small.read_text(), "[run]\n", "[run]\nextra_time = 600.0\n"))
    long_cmd = [str(longer) if c == str(small) else c for c in cmd]
    # the child as a terminal starts it: a shell's background job (e.g. a CI runner's) ignores
    # SIGINT, and Python then keeps it ignored instead of raising KeyboardInterrupt
    proc = subprocess.Popen(long_cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        # well into the run: the start (imports, statics) takes about 1 s of CPU
        from fmu_helpers import wait_until_busy
        wait_until_busy(proc, cpu_s=4.0, timeout=120)
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == code, stderr
    lines = [l for l in stderr.splitlines() if l.strip() and "%|" not in l and "\r" not in l]
    assert len(lines) == 1 and "Traceback" not in stderr and ("SIGINT" in lines[0] or "SIGTERM" in lines[0]), stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == old
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    json.loads((out / "summary.json").read_text())


# ------------------------------------------------------------------ conditionally stable steps

def test_unstable_fox_goodwin_step_is_refused_before_any_work(monkeypatch, capsys, tmp_path):
    """β < γ/2 (Fox–Goodwin in en50318_300_accurate) is stable only for ω_max h ≤ √6: a step
    above the mesh's limit (1.49 ms at 0.2 m) is a one-line error naming the option or the
    field, before anything is built or run; ω_max is computed once per design (cache marker)."""
    monkeypatch.setenv("CATENARY_COSIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(sim_run, "run_monolithic", lambda *a, **k: pytest.fail("ran"))
    monkeypatch.setattr(sim_run, "run_cosim", lambda *a, **k: pytest.fail("ran"))
    assert cli.main(["run", "en50318_300_accurate", "--time-step", "2e-3"]) == 2
    line = error_line(capsys)
    assert "option --time-step" in line and "run.time_step" in line and "at most 0.00149" in line
    assert len(list((tmp_path / "cache" / "omega-max").iterdir())) == 1
    import catenary_model.solver as solver
    monkeypatch.setattr(solver, "largest_frequency", lambda *a: pytest.fail("computed again"))
    text = (SCEN / "en50318_300_accurate.toml").read_text().replace("time_step = 1.0e-3", "time_step = 1.6e-3")
    f = tmp_path / "fg.toml"
    f.write_text(text)
    assert cli.main(["run", str(f), "--mode", "monolithic"]) == 2
    line = error_line(capsys)
    assert "fg.toml" in line and "'run.time_step' = 0.0016" in line
    # the same file as a line of sections (its section's mesh stands for the window's)
    f.write_text(text + "\n[line]\nsections = 3\n\n[moving_window]\nspans_ahead = 2\nspans_behind = 2\n")
    assert cli.main(["run", str(f)]) == 2
    assert "'run.time_step' = 0.0016" in error_line(capsys)
    # and a stable step passes the gate
    load_scenario(f, {"run.time_step": (1e-3, "option --time-step")})
