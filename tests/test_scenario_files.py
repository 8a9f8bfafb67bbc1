"""Scenario files: every bundled file loads; every kind of bad file gives one ScenarioError
whose message names the file, the field, the value and what is allowed; the CLI prints it and
exits 2 before anything runs."""
import subprocess
import sys
from pathlib import Path

import pytest

from scenarios import cli
from simulation import run as sim_run
from scenarios.scenario import ScenarioError, load_scenario

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
BUNDLED = sorted(SCEN.glob("*.toml"))
BASE = (SCEN / "en50318_300.toml").read_text()


@pytest.mark.parametrize("path", BUNDLED, ids=[p.stem for p in BUNDLED])
def test_bundled_scenarios_load(path):
    sc = load_scenario(path)
    assert sc.name == path.stem
    assert sc.catenary.n_spans >= 1 and sc.pantographs and sc.run.speed > 0
    assert len(sc.catenary.dropper_positions) == sc.catenary.n_spans


def test_en50318_files_differ_only_in_speed():
    a, b = load_scenario(SCEN / "en50318_250.toml"), load_scenario(SCEN / "en50318_300.toml")
    assert a.catenary == b.catenary and a.pantographs == b.pantographs
    assert a.run.speed * 3.6 == pytest.approx(250) and b.run.speed * 3.6 == pytest.approx(300)


def _edit(old, new, count=1):
    assert old in BASE, old
    return BASE.replace(old, new, count)


# (id, file text, field, value, words of the allowed range)
BAD = [
    ("unknown field", _edit("[catenary.messenger]\n", "[catenary.messenger]\ncolour = 3\n"),
     "catenary.messenger.colour", 3, "a known field of [catenary.messenger]"),
    ("unknown table", BASE + "\n[foo]\nx = 1\n", "foo", {"x": 1}, "one of the tables"),
    ("negative tension", _edit("tension = 16000.0", "tension = -16000.0"),
     "catenary.messenger.tension", -16000.0, "a number in (0, 1e+06] (N; wire tensions are 10-40 kN)"),
    ("kappa 1.5", _edit("kappa = 0.01 ", "kappa = 1.5 "), "catenary.droppers.kappa", 1.5,
     "a number in [0, 1]"),
    ("kappa as text", _edit("kappa = 0.01 ", 'kappa = "1%" '), "catenary.droppers.kappa", "1%",
     "a number"),
    ("wrong law word", _edit('law = "continuous"', 'law = "bilinear"'), "catenary.droppers.law",
     "bilinear", "one of ['continuous', 'paper']"),
    ("wrong algorithm", _edit('algorithm = "MK"', 'algorithm = "Newton"'), "run.algorithm", "Newton",
     "one of ['MK', 'MI']"),
    ("presag list length", _edit("contact_presag = [0, 0, 0, 0, 0, 0, 0, 0, 0]", "contact_presag = [0, 0, 0]"),
     "catenary.contact_presag", [0.0, 0.0, 0.0], "one value per dropper of span 1 (9 droppers)"),
    ("per-span list count", _edit("dropper_positions = [4.5,", "dropper_positions = [[4.5], [4.5]]\n#"),
     "catenary.dropper_positions", [[4.5], [4.5]], "one list per span (10 spans)"),
    ("dropper outside span", _edit("55.5]", "65.5]"), "catenary.dropper_positions", None,
     "ascending positions strictly inside span 1 (0, 60) m"),
    ("pantograph list lengths", _edit("stiffnesses = [4200.0, 50.0]", "stiffnesses = [4200.0]"),
     "pantographs[0].stiffnesses", [4200.0], "one value per mass (2 masses)"),
    ("pantograph base spring 0", _edit("stiffnesses = [4200.0, 50.0]", "stiffnesses = [4200.0, 0.0]"),
     "pantographs[0].stiffnesses[1]", 0.0, "must be > 0 N/m"),
    ("band_hz length", _edit("band_hz = [1.0, 20.0]", "band_hz = [1.0, 20.0, 30.0]"),
     "catenary.damping.band_hz", [1.0, 20.0, 30.0], "two ascending frequencies"),
    ("syntax error", _edit("n_spans = 10", "n_spans = = 10"), "(syntax)", None, "valid TOML"),
    ("missing required", _edit("tension = 20000.0", ""), "catenary.contact_wire.tension", None,
     "a value is required"),
    ("missing table", _edit("[catenary.steady_arm]\nmass = 1.0", "[catenary.arm_old]\nmass = 1.0"),
     "catenary.arm_old", None, "a known field of [catenary]"),
    ("time step too large", _edit("time_step = 2.0e-3", "time_step = 0.5"), "run.time_step", 0.5,
     "a number in [1e-06, 0.1]"),
    ("bool as number", _edit("holds_design_height = true", "holds_design_height = 1"),
     "catenary.steady_arm.holds_design_height", 1, "true or false"),
    ("encumbrance too small", _edit("encumbrance = 1.2", "encumbrance = 0.4"), "catenary", "(design)",
     "encumbrance 0.4 m is too small"),
]


@pytest.mark.parametrize("text,field,value,allowed", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_file_error_names_file_field_value_range(tmp_path, text, field, value, allowed):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    e = ei.value
    msg = str(e)
    assert e.path == str(p) and msg.startswith(str(p))
    assert e.field == field and f"'{field}'" in msg
    if value is not None:
        assert e.value == value
        assert repr(value) in msg or repr(float(value) if isinstance(value, int) else value) in msg
    assert allowed in msg


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="an existing TOML file"):
        load_scenario(tmp_path / "nope.toml")


def _bad(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(_edit("kappa = 0.01 ", "kappa = 1.5 "))
    return p


@pytest.mark.parametrize("command", [["run", "--mode", "monolithic"], ["schedule"]])
def test_cli_prints_error_and_exits_2_before_running(tmp_path, capsys, monkeypatch, command):
    def boom(*a, **k):
        raise AssertionError("nothing may run for a bad scenario file")
    monkeypatch.setattr(sim_run, "run_monolithic", boom)
    monkeypatch.setattr(sim_run, "run_cosim", boom)
    p = _bad(tmp_path)
    argv = [command[0], str(p)] + command[1:] + (["--out", str(tmp_path / "out")] if command[0] == "run" else [])
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and str(p) in err
    assert "catenary.droppers.kappa" in err and "1.5" in err and "[0, 1]" in err
    assert not (tmp_path / "out").exists()


def test_cli_exit_code_in_a_real_process(tmp_path):
    p = _bad(tmp_path)
    r = subprocess.run([sys.executable, "-m", "scenarios", "run", str(p), "--mode", "monolithic"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "catenary.droppers.kappa" in r.stderr and "Traceback" not in r.stderr
    assert r.stdout == ""
