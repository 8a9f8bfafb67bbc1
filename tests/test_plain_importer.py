"""Issue 23, item 4: a plain fixed-step importer at the FMUs' own step, with nothing of our
master, gets the monolithic solution.

The exported SSP's default connection set ("implicit", docs/coupling.md "Implicit contact in a
plain importer") has each FMU solve the contact of every step with the other's law of that
step (``contact_solve = 1``).  Measured here against the monolithic Python run
(simulation.run.run_monolithic, no FMU in it), on the package as it is, in libcosim, in Ecos
and in an FMU container run by fmpy (importers this project did not write), and in a plain
Jacobi / Gauss–Seidel loop (either order) over the package's own connections; then off the
built case (250 and 350 km/h, two pantographs), and what happens when the laws are not
connected or the step is not the FMUs' step.

Tolerances: the catenary's step is solved exactly (its look-ahead is exact under a slack set);
the pantograph's side linearises the catenary over the step, so at a step where the slack set
changes with the force the two forces differ by up to a few 0.01 N for that step (measured:
0.039 N at one step of 3600) and agree again after it.  So 0.1 N on any force sample and
1e-3 N / 1e-4 % on the statistics — against 35 N and 1.4 % for the explicit set.
"""
from __future__ import annotations

import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.importers import container_run, ecos_run, libcosim_run
from evaluation.statistics import contact_statistics
from scenarios.scenario import load_scenario
from simulation.case import end_time
from simulation.run import run_monolithic
from simulation.ssp_export import export_ssp

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


def observe(names):
    return {n: ["F_contact", "x"] for n in names}


def statistics(sc, t, x, F, window):
    s = contact_statistics("p", t, x, F, window)
    return np.array([s.mean_force_N, s.std_force_N, s.max_force_N, s.min_force_N, s.loss_of_contact_percent])


def compare(sc, mono, out, names, n, window, offset=1, tol_F=0.1, tol_stat=1e-3):
    """The importer's force and position of each pantograph (samples after steps 1..n, or
    from t = 0 with offset 0) against the monolithic run; returns the largest differences."""
    worst = {"F": 0.0, "stat": 0.0}
    for J, name in enumerate(names):
        F, x = out[(name, "F_contact")], out[(name, "x")]
        ref_F, ref_x = mono.force[J, offset:offset + len(F)], mono.x[J, offset:offset + len(F)]
        assert np.max(np.abs(x - ref_x)) <= 1e-9
        on = np.isfinite(ref_F)
        worst["F"] = max(worst["F"], float(np.max(np.abs(F[on] - ref_F[on]))))
        t = mono.t[offset:offset + len(F)]
        a = statistics(sc, t, ref_x, ref_F, window)
        # the same window samples (x = 240 m falls on a sample: rounding must not pick it)
        b = statistics(sc, t, ref_x, np.where(on, F, np.nan), window)
        worst["stat"] = max(worst["stat"], float(np.max(np.abs(a - b))))
    assert worst["F"] <= tol_F and worst["stat"] <= tol_stat, worst
    return worst


@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCEN / "en50318_300.toml")


@pytest.fixture(scope="module")
def mono(sc):
    return run_monolithic(sc)


@pytest.fixture(scope="module")
def packages(sc, tmp_path_factory):
    d = tmp_path_factory.mktemp("plain")
    return {(fmi, conn): export_ssp(sc, d / f"{conn}_{fmi}.ssp", fmi, connections=conn)
            for fmi in (2, 3) for conn in ("implicit", "explicit")}


WINDOW = (240.0, 360.0)       # en50318_300's evaluation window (its two central spans)


def test_libcosim_on_the_package_as_it_is_is_the_monolithic_solution(sc, mono, packages):
    T = end_time(sc)
    out, wall = libcosim_run(packages[(2, "implicit")], T, observe(["pantograph"]), H=sc.cosim.communication_step)
    worst = compare(sc, mono, out, ["pantograph"], len(out[("pantograph", "F_contact")]), WINDOW)
    print(f"\nlibcosim, implicit set: |dF| <= {worst['F']:.2g} N, statistics {worst['stat']:.2g}; {wall:.2f} s")
    # the explicit set in the same importer: what the implicit one removes
    out, _ = libcosim_run(packages[(2, "explicit")], T, observe(["pantograph"]), H=sc.cosim.communication_step)
    with pytest.raises(AssertionError):
        compare(sc, mono, out, ["pantograph"], len(out[("pantograph", "F_contact")]), WINDOW, tol_F=1.0)


def test_ecos_on_the_package_as_it_comes_is_the_monolithic_solution(sc, mono, packages):
    out, wall = ecos_run(packages[(2, "implicit")], end_time(sc), observe(["pantograph"]), sc.cosim.communication_step)
    worst = compare(sc, mono, out, ["pantograph"], len(out[("pantograph", "F_contact")]), WINDOW)
    print(f"\nEcos, implicit set: |dF| <= {worst['F']:.2g} N, statistics {worst['stat']:.2g}; {wall:.2f} s")


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_container_of_the_package_is_the_monolithic_solution(sc, mono, packages, fmi):
    """The toolbox breaks the loop of links at initialization (it says so: "initialized without
    the values its inputs get from the loop"), so the pantograph's first step has no law and
    couples explicitly (the 7.6 N of its first samples); that transient decays (0.01 N after
    6 s) and leaves the statistics 0.002 N off — within the bounds by two orders, not to
    round-off like the importers that propagate initial values."""
    out, wall, _ = container_run(packages[(fmi, "implicit")], end_time(sc), observe(["pantograph"]),
                                 sc.cosim.communication_step, fmi_version=fmi)
    worst = compare(sc, mono, out, ["pantograph"], None, WINDOW, offset=0, tol_F=10.0, tol_stat=5e-3)
    F, ref = out[("pantograph", "F_contact")], mono.force[0, :len(out[("pantograph", "F_contact")])]
    assert np.max(np.abs(F - ref)[int(1.0 / sc.cosim.communication_step):-1]) <= 0.3   # after the first second
    print(f"\ncontainer (FMI {fmi}), implicit set: |dF| <= {worst['F']:.2g} N, statistics {worst['stat']:.2g}; "
          f"{wall:.2f} s")


# ---------------------------------------------------------------- a plain loop, either order

class PlainLoop:
    """A minimal fixed-step FMI 2 importer over the package: its FMUs at their own defaults,
    its connections, outputs read after every doStep and copied to the inputs before the
    next (Jacobi) or after each FMU's doStep (Gauss–Seidel, in `order`).  Each FMU's log is
    kept (cosim.host.FmuInstance.messages)."""

    def __init__(self, ssp: Path, folder: Path, log=None):
        from cosim.host import FmuInstance
        from cosim.ssp import read_connections
        self.links = read_connections(ssp)
        with zipfile.ZipFile(ssp) as zf:
            zf.extractall(folder)
        names = sorted({e for link in self.links for e in (link[0], link[2])})
        self.instances = {n: FmuInstance(folder / "resources" / f"{n}.fmu", n, logging_on=bool(log)) for n in names}
        self.fmus = {n: i.fmu for n, i in self.instances.items()}
        self.refs = {n: i.vr for n, i in self.instances.items()}

    def messages(self) -> list[str]:
        return [m for i in self.instances.values() for _, _, m in i.messages]

    def transfer(self, source=None):
        """Every output first, then every input (an output may depend on an input directly)."""
        links = [link for link in self.links if source is None or link[0] == source]
        values = [self.fmus[se].getReal([self.refs[se][sc_]])[0] for se, sc_, _, _ in links]
        for (_, _, ee, ec), v in zip(links, values):
            self.fmus[ee].setReal([self.refs[ee][ec]], [v])

    def start(self):
        for f in self.fmus.values():
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
        self.transfer()
        self.transfer()
        for f in self.fmus.values():
            f.exitInitializationMode()

    def run(self, T: float, H: float, order=None, observe=()):
        self.start()
        n = int(round(T / H))
        out = {key: np.empty(n) for key in observe}
        for k in range(n):
            t = k * H
            if order is None:                     # Jacobi (fmpy raises on a status above Warning)
                for f in self.fmus.values():
                    f.doStep(t, H)
                self.observe(out, observe, k)
                self.transfer()
            else:                                 # Gauss–Seidel
                for name in order:
                    self.fmus[name].doStep(t, H)
                    self.transfer(name)
                self.observe(out, observe, k)
        self.free()
        return out

    def observe(self, out, observe, k):
        for c, v in observe:
            out[(c, v)][k] = self.fmus[c].getReal([self.refs[c][v]])[0]

    def free(self):
        for i in self.instances.values():
            i.free()


@pytest.mark.parametrize("order", [None, ("pantograph", "catenary"), ("catenary", "pantograph")],
                         ids=["jacobi", "gauss-seidel pantograph first", "gauss-seidel catenary first"])
def test_a_plain_loop_in_either_order_is_the_monolithic_solution(sc, mono, packages, tmp_path, order):
    loop = PlainLoop(packages[(2, "implicit")], tmp_path)
    out = loop.run(end_time(sc), sc.cosim.communication_step, order,
                   [("pantograph", "F_contact"), ("pantograph", "x"), ("catenary", "F_wire_1")])
    worst = compare(sc, mono, out, ["pantograph"], None, WINDOW)
    both = float(np.max(np.abs(out[("pantograph", "F_contact")] - out[("catenary", "F_wire_1")])))
    print(f"\nplain loop {order or 'jacobi'}: |dF| <= {worst['F']:.2g} N, statistics {worst['stat']:.2g}; "
          f"pantograph vs catenary force {both:.2g} N")
    assert both <= 0.1


# ---------------------------------------------------------------- off the built case

def _on_wire_dual(sc_dual):
    """en50318_300_dual with both pantographs on the wire from the start (100 m apart: plain
    SSP connections cannot hold a pantograph off the wire), run until the leading one is 1 m
    from the end."""
    lead, trail = sc_dual.pantographs
    sc = replace(sc_dual, pantographs=[replace(lead, start_position=100.0), replace(trail, start_position=0.0)])
    return sc, (600.0 - 100.0 - 1.0) / sc.run.speed


def _on_wire_triple():
    """benchmarks/scenarios/en50318_300_triple.toml (three pantographs 100 m apart) with all
    three on the wire from the start (at 200, 100 and 0 m), until the leading one is 1 m from
    the end."""
    sc = load_scenario(SCEN.parent / "benchmarks" / "scenarios" / "en50318_300_triple.toml")
    sc = replace(sc, pantographs=[replace(p, start_position=x) for p, x in zip(sc.pantographs, (200.0, 100.0, 0.0))])
    return sc, (600.0 - 200.0 - 1.0) / sc.run.speed


@pytest.mark.parametrize("case", ["en50318_250", "en50318_300 at 350 km/h", "two pantographs", "three pantographs"])
def test_off_the_built_case_too(case, tmp_path):
    if case in ("two pantographs", "three pantographs"):
        if case == "two pantographs":
            sc, T = _on_wire_dual(load_scenario(SCEN / "en50318_300_dual.toml"))
        else:
            sc, T = _on_wire_triple()
        names = [p.design.name for p in sc.pantographs]
        T = round(T / sc.cosim.communication_step) * sc.cosim.communication_step
    else:
        name = case.split()[0]
        sc = load_scenario(SCEN / f"{name}.toml")
        if "350" in case:
            sc = replace(sc, run=replace(sc.run, speed=350 / 3.6))
        T, names = end_time(sc), ["pantograph"]
    mono = run_monolithic(sc)
    window = (240.0, 360.0)
    ssp = export_ssp(sc, tmp_path / "system.ssp", 2, t_end=T, warn=lambda m: None)
    out, _ = libcosim_run(ssp, T, observe(names), H=sc.cosim.communication_step)
    # Two or three pantographs: the leading ones start mid-span, where the loaded static
    # equilibrium is not the anchor's; the catenary solves it at initialization with the
    # pantographs' static laws (F_static_0, F_static_dz), so libcosim's two propagation rounds
    # start exactly where the monolithic run starts (without those laws they were a fixed-point
    # iteration 0.3–1.1 N off at the first sample).
    worst = compare(sc, mono, out, names, None, window)
    if "pantographs" in case:
        # the coupling alone: the two FMUs' forces agree (each solved the same contact) but at
        # the odd step where a slack set changed with the force (then the pantograph takes that
        # step again with the catenary's force)
        out2, _ = libcosim_run(ssp, T, {"catenary": [f"F_wire_{J}" for J in range(1, len(names) + 1)],
                                        **observe(names)}, H=sc.cosim.communication_step)
        for J, name in enumerate(names, start=1):
            d = np.abs(out2[(name, "F_contact")] - out2[("catenary", f"F_wire_{J}")])
            assert np.sum(d > 1e-6) <= 3 and np.max(d) <= 0.1, (name, np.sum(d > 1e-6), np.max(d))
    print(f"\n{case}: |dF| <= {worst['F']:.2g} N, statistics {worst['stat']:.2g}")


# ---------------------------------------------------------------- what a user gets wrong

def test_laws_not_connected_fall_back_to_the_explicit_coupling_and_say_so(sc, packages, tmp_path):
    """contact_solve = 1 on both FMUs but only the explicit connections: each says once (a
    warning through the logger) that it couples explicitly, and the run is the explicit set's."""
    T, H = 0.2, sc.cosim.communication_step
    loop = PlainLoop(packages[(2, "explicit")], tmp_path / "a", log=True)
    for name, f in loop.fmus.items():
        f.setInteger([loop.refs[name]["contact_solve"]], [1])
    a = loop.run(T, H, observe=[("pantograph", "F_contact")])
    text = "\n".join(loop.messages())
    assert text.count("is neither this step's start nor its end") == 2, text
    assert "connect the pantograph's F_next_0" in text and "connect the catenary's z_wire_free_J" in text
    b = PlainLoop(packages[(2, "explicit")], tmp_path / "b").run(T, H, observe=[("pantograph", "F_contact")])
    assert np.max(np.abs(a[("pantograph", "F_contact")] - b[("pantograph", "F_contact")])) <= 1e-9


@pytest.mark.parametrize("name", ["catenary", "pantograph"])
def test_a_step_that_is_not_the_fmus_step_is_discarded_with_a_reason(packages, tmp_path, name):
    """With contact_solve = 1 a communication step must be the FMU's one internal step (the
    DefaultExperiment's stepSize): another is discarded (state untouched) and the log says why."""
    from fmpy.fmi2 import fmi2Discard
    loop = PlainLoop(packages[(2, "implicit")], tmp_path, log=True)
    loop.start()
    inst = loop.instances[name]
    step = float(inst.md.defaultExperiment.stepSize)
    assert step == pytest.approx(2e-3) == float(inst.md.defaultExperiment.stepSize)
    from fmpy.fmi1 import FMICallException
    with pytest.raises(FMICallException) as e:
        inst.fmu.doStep(0.0, 2 * step)
    assert e.value.status == fmi2Discard
    assert any("contact_solve = 1 takes communication steps of one internal_step" in m for m in loop.messages())
    # FMI 2 after a Discard: stepFailed, the outputs of the last good time still readable
    F = inst.fmu.getReal([inst.vr["F_contact" if name == "pantograph" else "F_wire_1"]])[0]
    assert F == pytest.approx(120.0)
    loop.free()


def test_a_line_in_its_moving_window_too(tmp_path):
    """The package of a line (5 sections of 3 spans, the moving-load kernel, a 2-2-1 moving
    window; the line's catenary FMU re-bases its window as the pantograph runs) in libcosim,
    against the Python moving window (run_monolithic of the same scenario, no FMU).

    A line with slack droppers is sensitive to round-off: the reference itself with its speed
    changed by one part in 1e15 (positions 1e-12 m apart) moves by up to 0.11 N at a sample
    (a dropper's slack decision flips a step earlier; measured here).  The pantograph FMU
    integrates its position (x += speed h, 1e-10 m from the reference's x0 + v t after 9000
    steps), so the package's run is held to the reference's own sensitivity, not to 1e-9 N."""
    from fmu_helpers import line_scenario_raw
    from simulation.schema import scenario_from_data
    raw = line_scenario_raw(5, local_deflection="moving-load", n_spans=3)
    raw["moving_window"] = {"spans_ahead": 2, "spans_behind": 2, "layer_spans": 1}
    sc = scenario_from_data(raw, "line_kernel.toml")
    mono = run_monolithic(sc)
    assert mono.details["window"]["shifts"] >= 5
    nudged = run_monolithic(replace(sc, run=replace(sc.run, speed=sc.run.speed * (1 + 1e-15))))
    sensitivity = float(np.nanmax(np.abs(nudged.force[0] - mono.force[0])))
    T = round(end_time(sc) / sc.cosim.communication_step) * sc.cosim.communication_step
    ssp = export_ssp(sc, tmp_path / "line.ssp", 2, t_end=T, warn=lambda m: None)
    out, _ = libcosim_run(ssp, T, observe(["pantograph"]), H=sc.cosim.communication_step)
    worst = compare(sc, mono, out, ["pantograph"], None, (120.0, 240.0), tol_F=max(0.1, 3 * sensitivity))
    print(f"\nline in its moving window, libcosim: |dF| <= {worst['F']:.2g} N, statistics {worst['stat']:.2g}; "
          f"the reference's own round-off sensitivity {sensitivity:.2g} N")
    assert sensitivity > 1e-3          # the tolerance's reason is real


def test_a_state_saved_mid_run_continues_bit_for_bit(sc, packages, tmp_path):
    """contact_solve = 1 keeps its history (the last two steps' forces and load positions,
    the pantograph's step before the last) in the FMU state: a master that saves both FMUs'
    states, runs on, restores and runs again gets the same steps bit for bit."""
    H = sc.cosim.communication_step
    loop = PlainLoop(packages[(2, "implicit")], tmp_path)
    loop.start()
    for k in range(100):
        for f in loop.fmus.values():
            f.doStep(k * H, H)
        loop.transfer()
    states = {n: f.getFMUState() for n, f in loop.fmus.items()}

    def run_on(k0, n):
        out = []
        for k in range(k0, k0 + n):
            for f in loop.fmus.values():
                f.doStep(k * H, H)
            loop.transfer()
            out.append((loop.fmus["pantograph"].getReal([loop.refs["pantograph"]["F_contact"]])[0],
                        loop.fmus["catenary"].getReal([loop.refs["catenary"]["F_wire_1"]])[0]))
        return out
    first = run_on(100, 200)
    for n, f in loop.fmus.items():
        f.setFMUState(states[n])
    loop.transfer()            # the inputs as they were after step 100
    assert run_on(100, 200) == first
    for n, f in loop.fmus.items():
        f.freeFMUState(states[n])
    loop.free()


def test_the_package_fmus_are_standard_clean(packages, tmp_path):
    """fmpy validate finds nothing in the package's FMUs (contact_solve = 1 by default, the
    laws' variables), FMI 2 and FMI 3."""
    from fmpy.validation import validate_fmu
    for fmi in (2, 3):
        with zipfile.ZipFile(packages[(fmi, "implicit")]) as zf:
            zf.extractall(tmp_path / f"fmi{fmi}")
        for name in ("catenary", "pantograph"):
            problems = validate_fmu(str(tmp_path / f"fmi{fmi}" / "resources" / f"{name}.fmu"))
            assert problems == [], (fmi, name, problems)


def test_an_absurd_law_is_refused_with_a_reason(packages, tmp_path):
    """A pantograph law that gives a force no pantograph exerts (a broken connection, a wrong
    unit) is refused by the catenary's doStep (Discard, the state untouched) and the log says
    which law and which force."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Discard
    loop = PlainLoop(packages[(2, "implicit")], tmp_path, log=True)
    loop.start()
    cat, vr = loop.fmus["catenary"], loop.refs["catenary"]
    cat.setReal([vr["F_next_0_1"], vr["F_next_dz_1"], vr["F_next_dv_1"], vr["law_time_1"]], [1e9, 0.0, 0.0, 0.0])
    with pytest.raises(FMICallException) as e:
        cat.doStep(0.0, 2e-3)
    assert e.value.status == fmi2Discard
    assert any("the pantographs' laws give pantograph 1 a contact force of 1000000000 N: not a contact force" in m
               for m in loop.messages()), loop.messages()
    loop.free()


@pytest.mark.parametrize("name", ["catenary", "pantograph"])
def test_contact_solve_other_than_0_or_1_is_refused_at_initialization(packages, tmp_path, name):
    from fmpy.fmi1 import FMICallException
    loop = PlainLoop(packages[(2, "implicit")], tmp_path, log=True)
    f = loop.fmus[name]
    f.setInteger([loop.refs[name]["contact_solve"]], [2])
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    with pytest.raises(FMICallException):
        f.exitInitializationMode()
    assert any("contact_solve = 2: must be 0" in m for m in loop.messages()), loop.messages()
    loop.free()
