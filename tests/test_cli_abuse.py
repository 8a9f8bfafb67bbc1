"""No field and no option enters without its bad-input tests (issue 25, item 6).

* Fields: for EVERY field of ``simulation.schema.SCHEMA`` bad values are generated from its kind
  and allowed range (wrong type, below / above the range, nan, ±inf, a huge string, the wrong
  list shape) and put into valid scenario data (en50318_300): ``scenario_from_data`` must refuse
  each with a ScenarioError naming that field, in one short line (in-process: all of them);
  a sample goes through a real ``python -m scenarios run FILE`` (exit 2, one line).  A new kind
  without a generator here fails the test.
* Options: ``BAD_OPTIONS`` registers bad argv values for every option and positional argument of
  every subcommand; a test walks ``scenarios.cli.build_parser()`` and fails if any lacks an entry
  (a flag without a value: an empty list and its reason in ``FLAGS``).  Every registered value is
  run in-process (exit 2, one ``error:`` line, nothing run); a representative subset as real
  processes.
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from scenarios import cli
from simulation import run as sim_run
from simulation.schema import SCHEMA, ScenarioError, scenario_from_data

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
BASE = tomllib.loads((SCEN / "en50318_300.toml").read_text())
HUGE = "x" * 1_000_000          # 1 MB: echoed whole, the line would be 1 MB
LINE_MAX = 1500                 # an error line: the value is cut at 200 characters (schema.shown)


# ---------------------------------------------------------------------------- generated field values

def _outside(lo, hi, lo_open, hi_open, integer):
    """Numbers just outside [lo, hi] (the bound itself where the interval is open)."""
    out = []
    if math.isfinite(lo):
        v = lo if lo_open else lo - max(1.0, abs(lo))
        out.append(("below the range", int(math.floor(v)) if integer else v))
    if math.isfinite(hi):
        v = hi if hi_open else hi + max(1.0, abs(hi))
        out.append(("above the range", int(math.ceil(v)) if integer else v))
    return out


def bad_values(kind: str, allowed) -> list[tuple[str, object]] | None:
    """(label, value) pairs no field of this kind may accept; None: no generator for the kind."""
    wrong_types = [("a string", "1.0"), ("a bool", True), ("a table", {"x": 1.0})]
    if kind in ("float", "int"):
        out = wrong_types + [("a list", [1.0]), ("nan", math.nan), ("inf", math.inf), ("-inf", -math.inf),
                             ("a huge string", HUGE)] + _outside(*allowed[:4], kind == "int")
        if kind == "int":
            out += [("a fraction", allowed[0] + 0.5), ("a float", float(allowed[0])), ("a huge integer", 10 ** 400)]
        return out
    if kind == "bool":
        return [("an integer", 1), ("a string", "true"), ("nan", math.nan), ("a list", [True])]
    if kind == "bool|str":
        return [("an integer", 2), ("another word", "no-such-word"), ("a huge string", HUGE), ("nan", math.nan)]
    if kind == "str":
        return [("another word", "no-such-word"), ("an integer", 1), ("a huge string", HUGE),
                ("a list", [allowed[0]]), ("a word in another case", allowed[0].upper() + "!")]
    if kind == "text":
        return [("an integer", 1), ("too long", "x" * (allowed + 1)), ("a control character", "a\x00b"),
                ("an escape", "a\x1b[31m"), ("a list", ["a"]), ("a huge string", HUGE)]
    if kind == "name":
        return [("an integer", 1), ("a slash", "a/b"), ("300 characters", "x" * 300), ("empty", ""),
                ("a control character", "a\x07"), ("a dot", "."), ("dot-dot", ".."), ("a trailing space", "a "),
                ("a newline", "a\nb"), ("a huge string", HUGE)]
    if kind in ("floats", "floatss"):
        out = [("a number", 1.0), ("empty", []), ("a string", "1.0"), ("strings", ["a"]), ("nan item", [math.nan]),
               ("inf item", [math.inf]), ("a huge string", HUGE), ("a bool item", [True])]
        out += [(f"item {label}", [v]) for label, v in _outside(*allowed[:4], False)]
        if kind == "floats":
            out.append(("nested lists", [[1.0]]))
        else:
            out += [("nested nan", [[math.nan]]), ("mixed shape", [[1.0], 1.0]), ("three levels", [[[1.0]]])]
        return out
    return None


def _field_path(table: str, name: str) -> str:
    return f"pantographs[0].{name}" if table == "pantographs" else f"{table}.{name}"


# valid content of the tables en50318_300 has not (a new optional table needs its entry here)
VALID_TABLES = {"line": {}, "line.overlap": {}, "moving_window": {}, "catenary.messenger_support": {}, "catenary.irregularity": {},
                "catenary.stitch_wire": {"length": 18.0, "tension": 3000.0, "linear_mass": 0.5}}


def _has(data: dict, table: str) -> bool:
    node = data
    for part in table.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _with(table: str, name: str, value) -> dict:
    """The valid base data with one field set (its table created from VALID_TABLES if the base has none)."""
    data = copy.deepcopy(BASE)
    if table == "pantographs":
        node = data["pantographs"][0]
    else:
        node = data
        for part in table.split("."):
            node = node.setdefault(part, {})
        if not _has(BASE, table):
            node.update(copy.deepcopy(VALID_TABLES[table]))
    node[name] = value
    return data


FIELD_CASES = []
for _table, _fields in SCHEMA.items():
    for _name, _kind, _allowed, _default in _fields:
        _values = bad_values(_kind, _allowed)
        if _values is None:
            FIELD_CASES.append(pytest.param(_table, _name, _kind, None, id=f"{_table}.{_name}-NO GENERATOR"))
            continue
        for _label, _value in _values:
            FIELD_CASES.append(pytest.param(_table, _name, _kind, _value, id=f"{_table}.{_name}-{_label}"))


def _check_refusal(e: ScenarioError, fp: str):
    assert e.field == fp or e.field.startswith(fp + "["), (e.field, fp, str(e)[:300])
    line = str(e)
    assert "\n" not in line and len(line) < LINE_MAX and f"'{e.field}'" in line, line[:300]


@pytest.mark.parametrize("table, name, kind, value", FIELD_CASES)
def test_every_field_refuses_its_generated_bad_values(table, name, kind, value):
    if value is None:
        pytest.fail(f"no bad values for the kind {kind!r} of {table}.{name}: add them to bad_values()")
    fp = _field_path(table, name)
    with pytest.raises(ScenarioError) as ei:
        scenario_from_data(_with(table, name, value), "abuse.toml", mode="cosim")
    _check_refusal(ei.value, fp)


def test_the_base_data_is_accepted_and_every_field_has_bad_values():
    """The refusals are the bad values' (the base passes), and no field has a thin set."""
    scenario_from_data(copy.deepcopy(BASE), "abuse.toml", mode="cosim")
    absent = [t for t in SCHEMA if t != "pantographs" and not _has(BASE, t)]
    assert sorted(absent) == sorted(VALID_TABLES), "a table the base has not needs valid content in VALID_TABLES"
    for table, fields in SCHEMA.items():
        for name, kind, allowed, _ in fields:
            assert len(bad_values(kind, allowed) or ()) >= 4, (table, name, kind)


# ---- a sample as real processes: a file of the data, `python -m scenarios run FILE`

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)         # JSON's escapes are TOML basic-string escapes (no astral characters here)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(data: dict, prefix: str = "") -> str:
    """Scenario data as TOML (tables, arrays of tables, inline values)."""
    lines, sub = [], []
    for k, v in data.items():
        if isinstance(v, dict):
            sub.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for x in v:
                sub.append((k, [x]))
        else:
            lines.append(f"{json.dumps(k)} = {_toml_value(v)}")
    text = "\n".join(lines) + "\n"
    for k, v in sub:
        name = f"{prefix}{k}"
        if isinstance(v, list):
            text += f"\n[[{name}]]\n" + toml_text(v[0], name + ".")
        else:
            text += f"\n[{name}]\n" + toml_text(v, name + ".")
    return text


def test_the_toml_writer_round_trips_the_base():
    assert tomllib.loads(toml_text(BASE)) == BASE


def error_line_of(p) -> str:
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in p.stderr, p.stderr[-2000:]
    return err[0]


# one per kind, and the values the issue named (a 1 MB string, a huge integer, a control character)
PROCESS_FIELDS = [("run", "gamma", 0.0), ("catenary", "n_spans", 10 ** 400), ("scenario", "description", HUGE),
                  ("pantographs", "name", "a/b"), ("pantographs", "masses", [math.nan, 15.0]),
                  ("catenary", "contact_presag", [[0.0], 0.0]), ("catenary.droppers", "law", 3),
                  ("catenary", "local_deflection", "no-such-word"), ("moving_window", "enabled", 1)]


@pytest.mark.parametrize("table, name, value", PROCESS_FIELDS, ids=[f"{t}.{n}" for t, n, _ in PROCESS_FIELDS])
def test_a_sample_of_bad_fields_through_a_real_process(tmp_path, table, name, value):
    f = tmp_path / "bad.toml"
    f.write_text(toml_text(_with(table, name, value)))
    p = subprocess.run([sys.executable, "-m", "scenarios", "run", str(f)], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2, p.stderr[-2000:]
    line = error_line_of(p)
    assert f"field '{_field_path(table, name)}" in line and str(f) in line and len(line) < LINE_MAX, line[:300]


# ---------------------------------------------------------------------------- registered option values

# {command: {option or positional: [bad values]}}; a flag (no value): [] and its reason in FLAGS
_STUDY = {"--out": ["/proc/x"], "--workers": ["0", "many", "100000"], "--oversubscribe": [],
          "--scheduler": ["garbage://::"],
          "--scenario": ["/dev/zero"], "--law": ["x"], "--spans": ["0", "1"], "--element-length": ["nan"],
          "--extra-time": ["-1"]}
BAD_OPTIONS: dict[str, dict[str, list[str]]] = {
    "": {"--version": []},
    "run": {"scenario": ["/dev/zero", "no_such_scenario", "/"], "--mode": ["fast"], "--out": ["/proc/x"],
            "--json": [], "--fmi": ["4", "two"], "--coupling": ["x"], "--communication-step": ["nan", "-1", "0"],
            "--kappa": ["2", "nan"], "--law": ["x"], "--algorithm": ["x"], "--time-step": ["-1", "inf", "1"],
            "--max-memory": ["lots", "0"]},
    "validate": {"model": ["x"], "--mode": ["x"], "--law": ["x"], "--no-kappa0": [], "--json": [],
                 "--max-memory": ["lots"]},
    "schedule": {"scenario": ["/dev/zero", "/"]},
    "build-fmus": {"--scenario": ["/dev/zero"], "--fmi": ["1"], "--out": ["/proc/x"], "--platforms": ["vax-vms"]},
    "export-ssp": {"scenario": ["/dev/zero"], "--output": ["/proc/x.ssp", "/"], "--fmi": ["5"],
                   "--connections": ["both", ""], "--t-end": ["-1", "nan"], "--communication-step": ["0"]},
    "study kappa": dict(_STUDY, **{"--kappas": ["200", "nan"], "--algorithm": ["x"], "--time-step": ["0"]}),
    "study algorithms": dict(_STUDY, **{"--kappas": ["-5"], "--max-iterations": ["0"], "--time-step": ["nan"]}),
    "study only-wire": dict(_STUDY),
    "evaluate": {"results": ["/dev/zero", "missing.csv"], "--scenario": ["/dev/zero"], "--time": ["nosuch"],
                 "--force": ["nosuch"], "--position": ["nosuch"], "--speed": ["fast", "-300"], "--out": ["/proc/x"],
                 "--json": []},
    "sweep": {"spec": ["/dev/zero", "/", "missing.toml"], "--out": ["/proc/x"], "--scheduler": ["garbage://::"],
              "--workers": ["0", "x", "100000"], "--oversubscribe": [], "--keep-timeseries": [], "--skip-failed": [],
              "--no-plots": [], "--no-progress": [], "--dry-run": []},
    "elasticity": {"scenario": ["/dev/zero"], "--span": ["0", "x", "11"], "--force": ["nan", "1e300"],
                   "--step": ["0", "nan"], "--json": [], "--out": ["/proc/x"]},
}
FLAGS = {"--version": "prints the version: no value", "--json": "output format: no value",
         "--no-kappa0": "skips a column: no value", "--keep-timeseries": "writes more: no value",
         "--skip-failed": "a rerun choice: no value", "--no-plots": "writes less: no value",
         "--no-progress": "no progress bar: no value", "--dry-run": "runs nothing: no value",
         "--oversubscribe": "allows more workers (their number is --workers'): no value"}


def _key(action) -> str:
    return max(action.option_strings, key=len) if action.option_strings else action.dest


def parser_options(parser=None, command: str = "") -> dict[str, dict[str, argparse.Action]]:
    """{command: {option or positional: action}} of the whole command line, subcommands included."""
    parser = parser or cli.build_parser()
    out = {command: {}}
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        if isinstance(a, argparse._SubParsersAction):
            for name, p in a.choices.items():
                out.update(parser_options(p, f"{command} {name}".strip()))
            continue
        out[command][_key(a)] = a
    return {c: o for c, o in out.items() if o or c == ""}


def test_every_option_of_every_command_has_bad_values_registered():
    found = parser_options()
    missing = [f"{c or 'catenary-cosim'} {o}" for c, opts in found.items() for o in opts if o not in BAD_OPTIONS.get(c, {})]
    assert not missing, f"options without bad-input values in BAD_OPTIONS: {missing}"
    stale = [f"{c} {o}" for c, opts in BAD_OPTIONS.items() for o in opts if o not in found.get(c, {})]
    assert not stale, f"BAD_OPTIONS entries for options that no longer exist: {stale}"
    for c, opts in found.items():
        for o, a in opts.items():
            if a.nargs == 0:
                assert BAD_OPTIONS[c][o] == [] and o in FLAGS, (c, o, "a flag: [] and its reason in FLAGS")
            else:
                assert BAD_OPTIONS[c][o], (c, o, "takes a value: register at least one bad value")


def _base_argv(command: str, tmp: Path) -> tuple[dict, dict]:
    """(positionals, options) of a command that would be accepted, in a scratch folder."""
    (tmp / "r.csv").write_text("time_s,F\n0,100\n0.001,100\n")
    (tmp / "spec.toml").write_text('[sweep]\nscenario = "en50318_300"\n[grid]\n"run.speed_kmh" = [250.0]\n')
    first = command.split()[0] if command else ""
    return {
        "run": ({"scenario": "en50318_300"}, {}),
        "validate": ({"model": "en50318"}, {}),
        "schedule": ({"scenario": "en50318_300"}, {}),
        "build-fmus": ({}, {"--out": str(tmp / "fmus")}),
        "export-ssp": ({"scenario": "en50318_300"}, {"--output": str(tmp / "x.ssp")}),
        "study": ({}, {"--out": str(tmp / "study")}),
        "evaluate": ({"results": str(tmp / "r.csv")}, {"--scenario": "en50318_300", "--force": "F", "--speed": "300"}),
        "sweep": ({"spec": str(tmp / "spec.toml")}, {"--out": str(tmp / "sweep"), "--dry-run": None}),
        "elasticity": ({"scenario": "en50318_300"}, {}),
    }[first]


def bad_argv(command: str, option: str, value: str, tmp: Path) -> list[str]:
    pos, opts = _base_argv(command, tmp)
    if option in pos:
        pos = dict(pos, **{option: value})
    argv = command.split() + list(pos.values())
    for o, v in opts.items():
        if o != option:
            argv += [o] if v is None else [o, v]
    if option not in pos:
        argv += [option, value]
    return argv


OPTION_CASES = [pytest.param(c, o, v, id=f"{c or 'top'} {o} {v}") for c, opts in BAD_OPTIONS.items()
                for o, values in opts.items() for v in values]


@pytest.fixture
def nothing_runs(monkeypatch, tmp_path):
    """A bad value is refused before any work: running, building or a cluster fails the test."""
    def boom(*a, **k):
        raise AssertionError("nothing may run for a bad input")
    monkeypatch.setattr(sim_run, "run_monolithic", boom)
    monkeypatch.setattr(sim_run, "run_cosim", boom)
    monkeypatch.setattr("fmu_builder.cache.build_fmus", boom)
    monkeypatch.setattr("fmu_builder.cache.build_line_fmus", boom)
    monkeypatch.setattr("sweeps.engine.Engine.start", boom)        # a cluster (sweeps and studies)
    monkeypatch.chdir(tmp_path)      # nothing written in the repository whatever happens


@pytest.mark.parametrize("command, option, value", OPTION_CASES)
def test_every_registered_bad_option_value_in_process(command, option, value, tmp_path, capsys, nothing_runs):
    try:
        rc = cli.main(bad_argv(command, option, value, tmp_path))
    except SystemExit as e:          # argparse's refusals
        rc = e.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and len(err[0]) < LINE_MAX, err


# one per command (and the option kinds: a file, a choice, a number, a size, an address)
PROCESS_OPTIONS = [("run", "--time-step", "inf"), ("run", "scenario", "/dev/zero"), ("validate", "--max-memory", "lots"),
                   ("schedule", "scenario", "/"), ("build-fmus", "--platforms", "vax-vms"),
                   ("export-ssp", "--t-end", "nan"), ("study kappa", "--kappas", "200"),
                   ("study only-wire", "--spans", "0"), ("evaluate", "--speed", "fast"),
                   ("sweep", "--scheduler", "garbage://::"), ("elasticity", "--step", "nan")]


@pytest.mark.parametrize("command, option, value", PROCESS_OPTIONS, ids=[" ".join(c) for c in PROCESS_OPTIONS])
def test_a_sample_of_bad_options_through_a_real_process(command, option, value, tmp_path):
    assert value in BAD_OPTIONS[command][option]
    p = subprocess.run([sys.executable, "-m", "scenarios", *bad_argv(command, option, value, tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr[-2000:]
    line = error_line_of(p)
    assert len(line) < LINE_MAX
