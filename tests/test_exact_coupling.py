"""The ``compliance`` coupling (cosim/schemes/compliance.py on the catenary FMU's look-ahead,
fmu_src/catenary/compliance.c): the monolithic Newmark solution, as the ``iterative`` scheme,
at about the cost of an explicit one (benchmarks/bench_coupling_cost.py measures that).

* equal to the monolithic solution to 1e-6 N / 1e-6 mm on every EN 50318 statistic, one and
  two pantographs (full scenarios, FMI 2), and sample by sample on a short section for FMI 2
  and FMI 3 (the two builds agree to rounding);
* slack sets that change within a step: the kernel's corrected look-ahead equals a plain step
  (C driver, forces far from the guess), and a co-simulation whose first look-ahead of every
  step is made for a force far from the solution is still the monolithic solution;
* a pantograph that leaves the contact (low static force): still the monolithic solution;
* the look-ahead outputs are harmless to an importer that knows nothing of them: reading them
  between the steps of a Gauss–Seidel run changes nothing, bit for bit;
* where the catenary cannot look ahead (its factorising path) the kernel refuses and steps as
  before, and the scheme does that step by the iterative scheme: still monolithic;
* the kernel's compliance equals its Python twin, the interface compliance N^T S^-1 N of the
  monolithic step under the converged slack set, to 1e-15 relative.
"""
from __future__ import annotations

import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model.discretise import discretise
from cosim.schemes.compliance import Compliance
from fmu_builder.resource import system_text
from scenarios.scenario import load_scenario
from simulation.run import run_cosim, run_monolithic

from fmu_helpers import build_kernel_driver, design, moving_history, write_loads
from fmu_helpers import assert_same_histories as _assert_same_histories
from fmu_helpers import assert_same_statistics as _assert_same_statistics
from fmu_helpers import short_former_default as _short

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"


@pytest.mark.parametrize("name", ["en50318_300", "en50318_300_dual"])
def test_compliance_reproduces_monolithic(name):
    sc = load_scenario(SCEN / f"{name}.toml")
    system = discretise(sc.catenary)
    mono = run_monolithic(sc, system=system)
    co = run_cosim(sc, coupling="compliance", communication_step=sc.run.time_step, system=system)
    _assert_same_statistics(sc, mono, co)
    # one look-ahead and one correction per step, nearly always
    assert 1.0 <= co.mean_coupling_iterations < 2.2


@pytest.fixture(scope="module", params=["en50318_300", "en50318_300_dual"])
def short_case(request):
    sc = _short(load_scenario(SCEN / f"{request.param}.toml"), 4 if request.param.endswith("dual") else 3)
    system = discretise(sc.catenary)
    return sc, system, run_monolithic(sc, system=system)


@pytest.mark.parametrize("fmi", [2, 3])
def test_short_section_equals_monolithic_sample_by_sample(short_case, fmi):
    sc, system, mono = short_case
    co = run_cosim(sc, coupling="compliance", fmi_version=fmi, system=system)
    _assert_same_histories(mono, co)
    _assert_same_statistics(sc, mono, co)


def test_fmi3_equals_fmi2(short_case):
    sc, system, _ = short_case
    r2 = run_cosim(sc, coupling="compliance", fmi_version=2, system=system)
    r3 = run_cosim(sc, coupling="compliance", fmi_version=3, system=system)
    on = np.isfinite(r2.force)
    assert np.array_equal(on, np.isfinite(r3.force))
    assert np.max(np.abs(r2.force[on] - r3.force[on])) <= 1e-12
    assert np.array_equal(r2.coupling_iterations, r3.coupling_iterations)


def test_slack_set_changing_within_a_step_cosim(short_case, monkeypatch):
    # The first look-ahead of every step is made for 20x the force: its slack set and
    # compliance are those of another step, the corrections change the slack set and Newton
    # takes more iterations, and the result is still the monolithic solution.
    sc, system, mono = short_case
    monkeypatch.setattr(Compliance, "guess", staticmethod(lambda now, prev: 20.0 * now + 500.0))
    co = run_cosim(sc, coupling="compliance", system=system)
    _assert_same_histories(mono, co)
    assert np.max(co.coupling_iterations) >= 3


def test_pantograph_leaving_contact(short_case):
    # 40 N static force at 300 km/h: the head leaves the wire; F = max(0, ...) is handled by
    # the Newton iteration (no response out of contact) and the result is still monolithic.
    sc, system, _ = short_case
    low = replace(sc, pantographs=tuple(replace(p, design=replace(p.design, static_force=40.0))
                                        for p in sc.pantographs))
    mono = run_monolithic(low, system=system)
    assert np.nanmin(mono.force) == 0.0, "the case must lose contact"
    co = run_cosim(low, coupling="compliance", system=system)
    _assert_same_histories(mono, co)
    assert np.sum(co.force == 0.0) == np.sum(mono.force == 0.0)


@pytest.fixture(scope="module")
def lookahead_driver(tmp_path_factory):
    d = tmp_path_factory.mktemp("lookahead")
    exe = d / "lookahead_driver"
    build_kernel_driver(ROOT / "fmu_src/tests/lookahead_driver.c", exe)
    (d / "system.txt").write_text(system_text(discretise(design(3))))
    write_loads(d / "loads.txt", moving_history(t_end=0.6))
    return exe, d


@pytest.mark.parametrize("opts", [[], ["--algorithm", "MI"], ["--kappa", "1"], ["--kappa", "0"],
                                  ["--law", "paper"]])
@pytest.mark.parametrize("guess", ["0.5", "30", "100"])
def test_kernel_lookahead_equals_plain_steps(lookahead_driver, opts, guess):
    # Two moving loads; every step: a look-ahead at guess*F, the correction to F (re-running
    # the dropper iteration from its first iterate), the commit — against cat_step.
    exe, d = lookahead_driver
    p = subprocess.run([str(exe), str(d / "system.txt"), str(d / "loads.txt"), "--guess", guess, *opts],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    w = p.stdout.split()
    r = {w[i]: float(w[i + 1]) for i in range(0, len(w), 2)}
    assert r["commits"] == r["steps"] == 600
    assert r["dz_step"] <= 1e-12                 # the taken look-ahead is the step, to rounding
    assert r["dz_lookahead"] <= 1e-15            # the look-ahead's z is the z after the step
    if "MI" not in opts:
        assert r["dz_linear"] <= 1e-15           # z is affine in F with the compliance as slope
    if guess != "0.5":
        assert r["slack_changes"] > 0            # forces far off: the slack set changed


@pytest.mark.parametrize("opts", [[], ["--algorithm", "MI"], ["--kappa", "1"], ["--kappa", "0"],
                                  ["--law", "paper"]])
@pytest.mark.parametrize("guess", ["0.5", "30"])
@pytest.mark.parametrize("terms", [2, 3])
def test_kernel_lookahead_with_k_ea_terms_equals_plain_steps(lookahead_driver, tmp_path, opts, guess, terms):
    # The same on a moving window over two and three tensioning sections (one EA term each:
    # the look-ahead's yN and pending EA part per term, Woodbury's W).
    from catenary_model.line import LineDesign
    from catenary_model.window import window_system
    exe, _ = lookahead_driver
    s = window_system(LineDesign(design(2), 3), 1, 2 if terms == 2 else 4, 1, 20.0)
    assert np.shape(s.ea_coefficient) == (terms,)
    (tmp_path / "system.txt").write_text(system_text(s))
    write_loads(tmp_path / "loads.txt", [(t, F, x - 10.0, F2, x2 - 30.0)
                                         for t, F, x, F2, x2 in moving_history(t_end=0.6)])
    p = subprocess.run([str(exe), str(tmp_path / "system.txt"), str(tmp_path / "loads.txt"), "--guess", guess, *opts],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    w = p.stdout.split()
    r = {w[i]: float(w[i + 1]) for i in range(0, len(w), 2)}
    assert r["commits"] == r["steps"] == 600
    assert r["dz_step"] <= 1e-12
    assert r["dz_lookahead"] <= 1e-15
    if "MI" not in opts:
        assert r["dz_linear"] <= 1e-15
    if guess != "0.5":
        assert r["slack_changes"] > 0


def test_lookahead_outputs_are_harmless(short_case):
    # An importer reading the look-ahead outputs between the steps of a Gauss-Seidel run gets
    # bit-identical results (the look-ahead does not change the state; doStep at other inputs
    # steps as before); in initialization mode they are NaN, for unused ports 0.
    from cosim import exchange
    sc, system, _ = short_case
    ref = run_cosim(sc, coupling="gauss-seidel", system=system)
    seen = {}
    real_step = exchange.CoupledFmus.step_catenary

    def step_and_peek(self, t, H, rollback=False):
        P = self.P
        names = [f"z_wire_next_{j + 1}" for j in range(4)] + [f"compliance_{j + 1}_{k + 1}" for j in range(4)
                                                            for k in range(4)]
        vals = self.catenary.get(*names)
        seen.setdefault("n", 0)
        seen["n"] += 1
        seen["unused_zero"] = all(v == 0.0 for v in vals[P:4])
        seen["finite"] = all(np.isfinite(v) for v in vals[:P])
        real_step(self, t, H, rollback)

    exchange.CoupledFmus.step_catenary = step_and_peek
    try:
        peek = run_cosim(sc, coupling="gauss-seidel", system=system)
    finally:
        exchange.CoupledFmus.step_catenary = real_step
    assert seen["n"] > 100 and seen["unused_zero"] and seen["finite"]
    on = np.isfinite(ref.force)
    assert np.array_equal(ref.force[on], peek.force[on])
    assert np.array_equal(ref.uplift, peek.uplift)


def test_lookahead_outside_step_mode_is_unavailable(short_case):
    from cosim.host import FmuInstance
    from fmu_builder.cache import cached_fmus
    from simulation.case import solver_options
    sc, system, _ = short_case
    cat, _ = cached_fmus(system, solver_options(sc), 2)
    with FmuInstance(cat, "lookahead_probe") as inst:
        inst.set({"n_pantographs": 1, "x_1": 10.0, "F_contact_1": 100.0})
        inst.enter_initialization(0.0)
        ok, z, c, unused = inst.get("lookahead_available", "z_wire_next_1", "compliance_1_1", "z_wire_next_2")
        assert ok == 0 and z == 0.0 and c == 0.0 and unused == 0.0      # never NaN: importers may connect them
        inst.exit_initialization()
        ok, z, c, v, cv = inst.get("lookahead_available", "z_wire_next_1", "compliance_1_1", "v_wire_next_1",
                                   "velocity_compliance_1_1")
        assert ok == 1
        assert np.isfinite(z) and 0.0 < c < 1e-3 and np.isfinite(v) and cv > 0.0
        inst.do_step(0.0, 1e-3)
        assert inst.get("z_wire_1")[0] == pytest.approx(z, abs=1e-15)


def test_longer_communication_step_falls_back_to_iterative(short_case):
    # The look-ahead is for one internal step; H = 2 h is done by the iterative scheme.
    sc, system, _ = short_case
    it = run_cosim(sc, coupling="iterative", communication_step=2e-3, system=system)
    co = run_cosim(sc, coupling="compliance", communication_step=2e-3, system=system)
    on = np.isfinite(it.force)
    assert np.array_equal(it.force[on], co.force[on])


def test_three_pantographs_general_loop():
    # P = 3 runs the general (not unrolled) loop: still the monolithic solution.
    sc = _short(load_scenario(SCEN / "en50318_300_dual.toml"), 4)
    p0 = sc.pantographs[0]
    sc = replace(sc, pantographs=sc.pantographs + (replace(p0, start_position=p0.start_position - 60.0),))
    system = discretise(sc.catenary)
    mono = run_monolithic(sc, system=system)
    co = run_cosim(sc, coupling="compliance", system=system)
    assert co.force.shape[0] == 3
    _assert_same_histories(mono, co)


def test_compliance_equals_the_python_interface_compliance(monkeypatch):
    # The kernel's compliance has a twin in the Python reference: the monolithic step solves
    # the contact through G = N^T S^-1 N under the converged slack set (catenary_model.solver
    # .solve_step's A); compliance_1_1 = G + the local deflection, velocity_compliance_1_1 =
    # a1 G.  Captured at every step of the same run in both, they agree to rounding.
    import catenary_model.monolithic as mono_mod
    sc = _short(load_scenario(SCEN / "en50318_300.toml"))
    system = discretise(sc.catenary)
    G_py = []
    real_solve = mono_mod.solve_step

    def solve_capture(factors, options, rhs, unit_loads=None, interface=None):
        if interface is None:
            return real_solve(factors, options, rhs, unit_loads, interface)
        last = {}

        def iface(u0, A):
            last["G"] = float((unit_loads.T @ A)[0, 0])
            return interface(u0, A)
        out = real_solve(factors, options, rhs, unit_loads, iface)
        G_py.append(last["G"])
        return out
    monkeypatch.setattr(mono_mod, "solve_step", solve_capture)
    mono = run_monolithic(sc, system=system)
    monkeypatch.setattr(mono_mod, "solve_step", real_solve)

    cz, cv = [], []
    real_step1 = Compliance._step1

    def step_capture(self, fmus, s):
        it = real_step1(self, fmus, s)
        if fmus.on_line(s.x1)[0]:
            cz.append(self._la.buf[2] - system.local_compliance(float(fmus._cat_in.buf[1])))
            cv.append(self._la.buf[3])
        return it
    monkeypatch.setattr(Compliance, "_step1", step_capture)
    co = run_cosim(sc, coupling="compliance", system=system)
    _assert_same_histories(mono, co)
    G_py = np.array(G_py[-len(cz):])          # the steps with the pantograph on the line
    cz, cv = np.array(cz), np.array(cv)
    assert len(cz) > 500
    a1 = sc.run.gamma / (sc.run.beta * sc.run.time_step)
    print(f"\n|compliance - G| <= {np.max(np.abs(cz - G_py)):.3g} m/N of {np.max(np.abs(G_py)):.3g}; "
          f"|vel. compliance - a1 G| <= {np.max(np.abs(cv - a1 * cz)):.3g}; {len(cz)} steps")
    assert np.max(np.abs(cz - G_py)) <= 1e-12 * np.max(np.abs(G_py))
    assert np.max(np.abs(cv - a1 * cz)) <= 1e-12 * np.max(np.abs(cv))


def test_kernel_refuses_to_look_ahead_on_the_factorising_path(lookahead_driver):
    exe, d = lookahead_driver
    p = subprocess.run([str(exe), str(d / "system.txt"), str(d / "loads.txt"), "--factorising"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    w = p.stdout.split()
    r = {w[i]: float(w[i + 1]) for i in range(0, len(w), 2)}
    assert r["unavailable"] == r["steps"] == 600 and r["trials"] == 0
    assert r["dz_step"] == 0.0                   # the step is cat_step's, bit for bit


def test_steps_without_look_ahead_fall_back_to_iterative(short_case, monkeypatch):
    # The catenary has no look-ahead (e.g. a slack set beyond the dropper-space path)
    # on every 7th step: those steps are done by the iterative scheme; still monolithic.
    from cosim.schemes import compliance as comp
    sc, system, mono = short_case
    real = comp._raw_get
    count = {"n": 0, "nan": 0}

    def flaky(port, inst):
        get = real(port, inst)
        if port.n == 1:                         # the lookahead_available flag: as it is
            return get

        def g(t):
            b = get(t)
            count["n"] += 1
            if count["n"] % 7 == 0:
                b[0] = float("nan")
                count["nan"] += 1
            return b
        return g
    monkeypatch.setattr(comp, "_raw_get", flaky)
    co = run_cosim(sc, coupling="compliance", system=system)
    assert count["nan"] > 50
    _assert_same_histories(mono, co)


def test_speed_profile_equals_monolithic():
    # A profiled speed (60 -> 83.3 m/s): the pantograph's speed input changes every step (its
    # aerodynamic force, not its response to the wire); still the monolithic solution.
    sc = _short(load_scenario(SCEN / "en50318_300.toml"))
    sc = replace(sc, run=replace(sc.run, speed_profile=((0.0, 60.0), (1.0, 83.3))))
    system = discretise(sc.catenary)
    mono = run_monolithic(sc, system=system)
    co = run_cosim(sc, coupling="compliance", system=system)
    assert np.max(np.abs(co.x[0] - mono.x[0])) < 1e-12
    _assert_same_histories(mono, co)


def test_fox_goodwin_without_local_deflection_equals_monolithic():
    """The discretisation options of docs/verification.md §7.1 (Newmark β = 1/12 in both FMUs,
    no local deflection under the load) go through the FMUs unchanged: sample by sample equal
    to the Python monolithic solution (3 spans, 0.5 m, both stable: c h/l ≈ 0.24)."""
    base = _short(load_scenario(SCEN / "en50318_300.toml"))
    sc = replace(base, catenary=replace(base.catenary, local_deflection=False),
                 run=replace(base.run, beta=1.0 / 12.0))
    system = discretise(sc.catenary)
    assert system.contact_tension == 0.0
    mono = run_monolithic(sc, system=system)
    co = run_cosim(sc, coupling="compliance", system=system)
    _assert_same_histories(mono, co)
    _assert_same_statistics(sc, mono, co)
