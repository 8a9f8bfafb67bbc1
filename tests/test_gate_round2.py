"""The gate, round 2 (issue 25, items 4, 6, 7, 9): what was accepted and then gave garbage with
exit 0 or a traceback is refused before any work — exit 2 and one line naming the field.

* Newmark: γ in [1/2, 1] (below 1/2 every mode grows); with β < γ/2 (Fox–Goodwin, the bundled
  default) a pantograph whose own highest frequency with its contact spring the step does not
  resolve (ω h > 1/√(γ/2 − β)) is refused — a 1e-30 kg head gave forces of 1e290;
* pantograph names are file names (contact_force_<name>.png) and columns: unique, 1–64 safe
  characters;
* the line has ≥ 2 spans; the evaluation window holds the samples the statistics and the filter
  need, and cutoff_hz is below half the sampling rate, of the run's mode (1/communication_step
  in co-simulation, 1/time_step in monolithic); ≤ 4 pantographs of ≤ 3 masses in co-simulation;
  spans ≤ 1000 m;
* a scenario file is a regular file of ≤ 16 MiB (not /dev/zero or a FIFO); TOML nested too deep
  is one line; a refused value is shown cut at 200 characters, an integer as an integer.
"""
from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from scenarios.scenario import BUNDLED, load_scenario
from simulation.schema import (ScenarioError, check_pantograph_step, pantograph_frequency, scenario_from_data,
                               shown)
from pantograph_model.design import PantographDesign

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
TEXT = (SCEN / "en50318_300.toml").read_text()
BASE = tomllib.loads(TEXT)


def _edit(old: str, new: str, text: str = TEXT) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


SECOND = '\n[[pantographs]]\nname = "{name}"\nmasses = [7.2, 15.0]\nstiffnesses = [4200.0, 50.0]\n' \
         'dampings = [10.0, 90.0]\nstatic_force = 120.0\nstart_position = {x0}\n'


def _more_pantographs(names, text=TEXT):
    extra = "".join(SECOND.format(name=n, x0=-20.0 * (i + 1)) for i, n in enumerate(names))
    return _edit("\n[run]", extra + "\n[run]", text)


# (id, file text, extra argv, the field the line names, words it holds)
CASES = [
    ("gamma 0", _edit("beta = 0.0833", "gamma = 0.0\nbeta = 0.0833"), ["--mode", "monolithic"], "run.gamma",
     ["[0.5, 1]", "amplifies every mode"]),
    ("head mass 1e-30 kg", _edit("masses = [7.2, 15.0]", "masses = [1e-30, 15.0]"), ["--mode", "monolithic"],
     "pantographs[0].masses", ["omega h <= 2.449", "beta >= gamma/2"]),
    ("contact stiffness 5e8", _edit("contact_stiffness = 50.0e3", "contact_stiffness = 5.0e8"), [],
     "pantographs[0].contact_stiffness", ["run.time_step <="]),
    ("two pantographs of one name", _more_pantographs(["pantograph"]), ["--mode", "monolithic"],
     "pantographs[1].name", ["no other pantograph"]),
    ("names differing in case only", _more_pantographs(["Pantograph"]), [], "pantographs[1].name", ["case"]),
    ("a slash in a name", _edit('name = "pantograph"', 'name = "front/rear"'), [], "pantographs[0].name",
     ["file names"]),
    ("a 300-character name", _edit('name = "pantograph"', f'name = "{"p" * 300}"'), [], "pantographs[0].name",
     ["1 to 64", "(302 characters)"]),
    ("a control character in a name", _edit('name = "pantograph"', 'name = "pan\\u0007"'), [],
     "pantographs[0].name", ["file names"]),
    ("an empty name", _edit('name = "pantograph"', 'name = ""'), [], "pantographs[0].name", ["1 to 64"]),
    ("one span", _edit("n_spans = 10 ", "n_spans = 1 "), [], "catenary.n_spans", ["= 1 is", "at least 2 spans"]),
    ("n_spans 0 shown as an integer", _edit("n_spans = 10 ", "n_spans = 0 "), [], "catenary.n_spans", ["= 0 is"]),
    ("a window of 1 m", _edit("[evaluation]\n", "[evaluation]\nwindow = [240.0, 241.0]\n"), [],
     "evaluation.window", ["at least 2.667 m", "16 samples", "cosim.communication_step"]),
    ("a start beyond the default window (a traceback after the run before)",
     _edit("start_position = 0.0", "start_position = 400.0"), [], "evaluation.window",
     ["[240.0, 360.0]", "inside [400, 600] m", "the default window", "give [evaluation] window"]),
    ("cutoff at half the sampling rate", _edit("cutoff_hz = 20.0", "cutoff_hz = 250.0"), [],
     "evaluation.cutoff_hz", ["< 250 Hz", "1/cosim.communication_step = 500 Hz"]),
    ("the default cutoff at time_step 0.1", _edit('local_deflection = "moving-load"', "local_deflection = true",
                                                  _edit("time_step = 2.0e-3", "time_step = 0.1",
                                                        _edit("beta = 0.0833", "beta = 0.25\n#"))),
     ["--mode", "monolithic"], "evaluation.cutoff_hz", ["< 5 Hz", "1/run.time_step = 10 Hz"]),
    ("five pantographs in co-simulation", _more_pantographs(["p2", "p3", "p4", "p5"],
                                                           _edit('local_deflection = "moving-load"',
                                                                 "local_deflection = true")),
     [], "pantographs", ["at most 4 in co-simulation", "--mode monolithic"]),
    ("a span of 1e307 m", _edit("span_length = 60.0", "span_length = 1e307"), [], "catenary.span_length",
     ["(0, 1000]"]),
    ("droppers of 1e300 N/m (an ARPACK traceback before)", _edit("stiffness = 100.0e3", "stiffness = 1e300"), [],
     "catenary.droppers.stiffness", ["(0, 1e+09]", "N/m"]),
    ("an encumbrance of 1e300 m (overflow before)", _edit("encumbrance = 1.2 ", "encumbrance = 1e300 "), [],
     "catenary.encumbrance", ["(0, 20]"]),
    ("a cut-off of 1e-6 Hz (the mean 300 % off before)", _edit("cutoff_hz = 20.0", "cutoff_hz = 1e-6"), [],
     "evaluation.cutoff_hz", [">= 0.005 Hz"]),
    ("an unknown key with a 1 MB value", _edit("[run]\n", f'[run]\ncolour = "{"x" * 1_000_000}"\n'), [],
     "run.colour", ["… (1000002 characters)"]),
    ("a 3000-deep array", TEXT + "\n[line]\nsections = " + "[" * 3000 + "]" * 3000 + "\n", [], "(syntax)",
     ["nested too deeply"]),
]


def error_line(p) -> str:
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in p.stderr, p.stderr[-3000:]
    return err[0]


def run_cli(*argv, timeout=60):
    return subprocess.run([sys.executable, "-m", "scenarios", *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("text, argv, field, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_refused_before_work_as_a_real_process(tmp_path, text, argv, field, words):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    t0 = time.perf_counter()
    p = run_cli("run", str(f), *argv)
    assert p.returncode == 2, p.stderr[-3000:]
    line = error_line(p)
    assert f"{f}: field '{field}'" in line, line[:400]
    for w in words:
        assert w in line, (w, line[:600])
    assert len(line) < 1500
    assert time.perf_counter() - t0 < 20.0      # a refusal, not a run (the process start is most of it)
    assert p.stdout == ""


@pytest.mark.parametrize("make, words", [
    (lambda d: Path("/dev/zero"), ["a regular TOML file", "not a device"]),
    (lambda d: (os.mkfifo(d / "fifo.toml"), d / "fifo.toml")[1], ["a regular TOML file"]),
    (lambda d: (os.truncate((d / "big.toml").open("wb").name, 17 * 2 ** 20), d / "big.toml")[1],
     ["'17825792 bytes'", "at most 16 MiB"]),
], ids=["/dev/zero", "a FIFO", "17 MiB"])
def test_special_and_huge_files_refused_before_reading(tmp_path, make, words):
    """/dev/zero was read until MemoryError; a FIFO blocked; every input file is a regular file
    of at most 16 MiB, checked before it is read."""
    f = make(tmp_path)
    p = run_cli("run", str(f), timeout=30)
    assert p.returncode == 2
    line = error_line(p)
    assert f"{f}: field '(file)'" in line
    for w in words:
        assert w in line, (w, line)


# ---------------------------------------------------------------------------- in-process

def _data(**tables) -> dict:
    d = copy.deepcopy(BASE)
    for path, fields in tables.items():
        node = d
        for part in path.split("__"):
            node = node[int(part)] if part.isdigit() else node[part]
        node.update(fields)
    return d


def test_every_bundled_scenario_passes_the_gate_in_both_modes():
    for name in BUNDLED:
        for mode in ("cosim", "monolithic"):
            load_scenario(SCEN / f"{name}.toml", mode=mode)


def test_pantograph_frequency_equals_the_generalised_eigenproblem_and_the_closed_form():
    """Independent checks: scipy's generalised symmetric eigensolver on (K, M) assembled here
    spring by spring, and for a 1-mass pantograph the closed form of the 2-DOF head–wire-node
    system, ω² = (a + b ± √((a − b)² + 4 c²)) / 2 with a = k_c/m_w, b = (k_c + k_1)/m_0,
    c = k_c/√(m_w m_0).  Tolerance 1e-10 relative: both are O(1e-15) accurate on these
    well-conditioned 2–4 DOF problems."""
    from scipy.linalg import eigh
    rng = np.random.default_rng(25)
    for n in (1, 2, 3):
        for _ in range(20):
            m = rng.uniform(1.0, 20.0, n)
            k = rng.uniform(50.0, 1e4, n)
            d = PantographDesign("p", tuple(m), tuple(k), (1.0,) * n, 100.0, contact_stiffness=float(rng.uniform(1e4, 1e5)))
            mw = float(rng.uniform(0.1, 1.0))
            M = np.diag([mw, *m])
            K = np.zeros((n + 1, n + 1))
            K[0, 0] = K[1, 1] = d.contact_stiffness
            K[0, 1] = K[1, 0] = -d.contact_stiffness
            for i in range(n):
                K[i + 1, i + 1] += k[i]
                if i + 1 < n:
                    K[i + 2, i + 2] += k[i]
                    K[i + 1, i + 2] -= k[i]
                    K[i + 2, i + 1] -= k[i]
            w_ref = math.sqrt(eigh(K, M, eigvals_only=True)[-1])
            assert pantograph_frequency(d, mw) == pytest.approx(w_ref, rel=1e-10)
    kc, k1, m0, mw = 5e4, 4200.0, 7.2, 0.4725
    a, b, c = kc / mw, (kc + k1) / m0, kc / math.sqrt(mw * m0)
    w2 = 0.5 * (a + b + math.sqrt((a - b) ** 2 + 4 * c * c))
    d = PantographDesign("p", (m0,), (k1,), (0.0,), 120.0, contact_stiffness=kc)
    assert pantograph_frequency(d, mw) == pytest.approx(math.sqrt(w2), rel=1e-12)


def test_the_pantograph_step_bound_is_the_newmark_bound():
    """Refused exactly where ω h crosses 1/√(γ/2 − β) = √6 for Fox–Goodwin: the head mass that
    puts ω h at √6 ± 1 %, with the step of en50318_300 (2 ms)."""
    sc = load_scenario(SCEN / "en50318_300.toml")
    node = sc.catenary.contact_wire.linear_mass * sc.catenary.element_length
    h, bound = sc.run.time_step, math.sqrt(6.0)

    def at(m0):
        return pantograph_frequency(PantographDesign("p", (m0, 15.0), (4200.0, 50.0), (10.0, 90.0), 120.0), node) * h

    lo, hi = 1e-9, 7.2                    # ω h falls as the head mass grows: bisect for ω h = √6
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if at(mid) > bound else (lo, mid)
    for factor, refused in ((0.98, True), (1.02, False)):
        data = _data(pantographs__0={"masses": [hi * factor, 15.0]})
        if refused:
            assert at(hi * factor) > bound
            # the head's own chain is resolved at this mass (sqrt(4200/0.03) h < 1): the contact spring is named
            with pytest.raises(ScenarioError, match=r"pantographs\[0\]\.contact_stiffness.*omega h <= 2\.449"):
                scenario_from_data(data, "x", mode="cosim")
        else:
            assert at(hi * factor) < bound
            scenario_from_data(data, "x", mode="cosim")


def test_a_massless_head_is_accepted_with_an_unconditionally_stable_scheme():
    """β ≥ γ/2 is stable at any step: a 1e-30 kg head is the well-posed massless limit (it runs
    to the same statistics as the 7.2 kg head within 1 N), so only the conditional scheme refuses it."""
    data = _data(pantographs__0={"masses": [1e-30, 15.0]}, run={"beta": 0.25})
    sc = scenario_from_data(data, "x", mode="monolithic")
    check_pantograph_step(sc, "x")


@pytest.mark.parametrize("gamma, beta, ok", [(0.5, 0.25, True), (0.6, 0.3025, True), (1.0, 0.5, True),
                                              (0.49, 0.25, False), (0.0, 0.25, False), (1.01, 0.5, False),
                                              (0.5, 0.51, False), (0.5, 0.0, False)])
def test_newmark_parameters(gamma, beta, ok):
    data = _data(run={"gamma": gamma, "beta": beta})
    if ok:
        scenario_from_data(data, "x", mode="monolithic")
    else:
        with pytest.raises(ScenarioError, match=r"run\.(gamma|beta)"):
            scenario_from_data(data, "x", mode="monolithic")


def test_pantograph_counts_and_masses_by_mode():
    """The catenary FMU couples at most 4 pantographs and the pantograph FMU's chain has at most
    3 masses: refused in co-simulation, accepted in monolithic mode (and with no mode: no run)."""
    from fmu_builder.pantograph_fmu import MAX_MASSES
    from simulation.schema import FMU_MAX_MASSES
    assert FMU_MAX_MASSES == MAX_MASSES
    five = _data(catenary={"local_deflection": True})
    five["pantographs"] += [dict(BASE["pantographs"][0], name=f"p{i}", start_position=-20.0 * i) for i in range(1, 5)]
    scenario_from_data(five, "x", mode="monolithic")
    scenario_from_data(five, "x")
    with pytest.raises(ScenarioError, match="at most 4 in co-simulation"):
        scenario_from_data(five, "x", mode="cosim")
    four = _data(pantographs__0={"masses": [7.2, 15.0, 5.0, 5.0], "stiffnesses": [4200.0, 50.0, 50.0, 50.0],
                                 "dampings": [10.0, 90.0, 1.0, 1.0]})
    scenario_from_data(four, "x", mode="monolithic")
    with pytest.raises(ScenarioError, match=r"pantographs\[0\]\.masses.*at most 3 masses"):
        scenario_from_data(four, "x", mode="cosim")
    many = _data(pantographs__0={"masses": [1.0] * 11, "stiffnesses": [100.0] * 11, "dampings": [1.0] * 11})
    with pytest.raises(ScenarioError, match="at most 10 masses"):
        scenario_from_data(many, "x", mode="monolithic")


def test_window_and_cutoff_follow_the_mode_sampling():
    """One sample per communication step in co-simulation, per time step in monolithic mode: a
    communication step of 0.02 s (50 Hz) keeps the 20 Hz cut-off (< 25 Hz), 0.03 s (33 Hz) does
    not; the monolithic run of the same scenario samples at 1/2 ms and is accepted."""
    data = _data(catenary={"local_deflection": True}, cosim={"communication_step": 0.02})
    scenario_from_data(data, "x", mode="cosim")
    data = _data(catenary={"local_deflection": True}, cosim={"communication_step": 0.03})
    with pytest.raises(ScenarioError, match=r"evaluation\.cutoff_hz.*< 16\.6667 Hz"):
        scenario_from_data(data, "x", mode="cosim")
    scenario_from_data(data, "x", mode="monolithic")
    scenario_from_data(_data(evaluation={"filter": "none"}, cosim={"communication_step": 0.03},
                             catenary={"local_deflection": True}), "x", mode="cosim")   # no low-pass: no bound


def test_a_design_the_eigen_solver_fails_on_is_one_scenario_error(monkeypatch, tmp_path):
    """Whatever the statics or ARPACK raise inside the bounds (overflow, a singular matrix, no
    convergence) is a ScenarioError naming the design, not a traceback."""
    import catenary_model.solver as solver
    from scipy.sparse.linalg import ArpackNoConvergence
    monkeypatch.setenv("CATENARY_COSIM_CACHE", str(tmp_path / "cache"))     # no remembered omega_max

    def fails(*a, **k):
        raise ArpackNoConvergence("ARPACK error -1: No convergence", [], [])
    monkeypatch.setattr(solver, "largest_frequency", fails)
    with pytest.raises(ScenarioError, match=r"field 'catenary' = '\(design\)'.*ArpackNoConvergence"):
        scenario_from_data(copy.deepcopy(BASE), "x", mode="cosim")


def test_the_physical_bounds_hold_the_bundled_values_with_a_margin():
    """Every bound is at least 10x beyond the value the bundled scenarios use."""
    from simulation.schema import PHYSICAL, SCHEMA
    checked = 0
    for name in BUNDLED:
        d = tomllib.loads((SCEN / f"{name}.toml").read_text())
        for table, fields in SCHEMA.items():
            node = d["pantographs"][0] if table == "pantographs" else d
            for part in ([] if table == "pantographs" else table.split(".")):
                node = node.get(part, {}) if isinstance(node, dict) else {}
            for fname, kind, allowed, _ in fields:
                if fname not in node or not any(allowed is b for b in PHYSICAL):
                    continue
                values = node[fname] if isinstance(node[fname], list) else [node[fname]]
                for v in values:
                    assert abs(v) * 10 <= allowed[1], (name, table, fname, v, allowed)
                    checked += 1
    assert checked > 100


def test_names_allowed():
    for name in ("pantograph", "EN 50318", "Bügel_1", "leading-2", "p.1", "A+B"):
        scenario_from_data(_data(pantographs__0={"name": name}), "x", mode="cosim")


def test_shown_values():
    assert shown("x" * 1000) == "'" + "x" * 199 + "… (1002 characters)"
    assert shown(0) == "0" and shown(1.5) == "1.5"
    assert "digits" in shown(10 ** 5000)
    nested = []
    for _ in range(100_000):
        nested = [nested]
    assert shown(nested) == "(a value nested too deeply to show)"
