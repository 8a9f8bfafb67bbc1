"""Tool-chain interoperability of the FMUs, on the EN 50318 scenario at 300 km/h:

* the SSP export (pyssp-standard) is valid against the SSP 1.0 schemas and says what the
  scenario says;
* libcosim (libcosimpy) loads the exported SSP (FMI 2.0) and runs it; its contact-force
  history equals our master's ``jacobi`` run (libcosim's transfer order, initialisation and
  integer-nanosecond clock) at every step;
* Ecos (ecospy) runs the same package as it comes (``init()`` without a parameter-set name,
  which applies no set: the values are the package FMUs' defaults) and equals our master's
  ``jacobi`` run; named, the one parameter set reaches every component;
* fmu-manipulation-toolbox builds an FMU container of the same system, fmpy's
  ``simulate_fmu`` runs it, and it equals our master's ``jacobi`` run;
* FMI 3.0 FMUs give the same histories as FMI 2.0 ones in our master, for every coupling;
* a vehicle roof motion fed to the pantograph's ``z_base``/``v_base`` through libcosim
  changes the contact force as the pantograph's equations say.

The agreement measured is printed (``pytest -s``); docs/using-the-fmus.md records it.
"""
from __future__ import annotations

import io
import math
import re
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from catenary_model.discretise import discretise
from fmu_builder.cache import cached_fmus
from fmu_builder.build import build_fmu
from pantograph_model.design import en50318_pantograph
from pantograph_model.model import PantographIntegrator
from scenarios import cli
from simulation.parameters import catenary_parameters, pantograph_parameters
from cosim.host import restore_fmi2_logger
from cosim.master import PantographSpec, run_cosim_fmus
import fmu_helpers
from simulation.case import section_system, solver_options
from scenarios.scenario import load_scenario
from cosim.container import build_container_fmu
from cosim.ssp import (OSP_NAMESPACE, PARAMETER_SET, SspComponent, SspSystem, read_parameter_sets, validate_ssp,
                       write_ssp)
from simulation.case import end_time
from simulation.ssp_export import export_ssp

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
H = 2e-3                       # the scenario's communication step (= its time step)


# ============================================================================ helpers

def _quiet_logger(*args):
    pass


def libcosim_run(ssp: Path, t_end: float, observe: dict[str, list[str]], before_step=None):
    """fmu_helpers.libcosim_run at this file's step H."""
    return fmu_helpers.libcosim_run(ssp, t_end, observe, before_step, H)


def ecos_simulation(ssp: Path):
    """ecospy's EcosSimulation of the package (FMI 2.0, fixed step H): cosim.importers."""
    from cosim.importers import ecos_simulation as simulation
    try:
        return simulation(ssp, H)
    except RuntimeError as e:
        raise AssertionError(str(e)) from e


def ecos_run(ssp: Path, t_end: float, observe: list[str], parameter_set: str | None = None):
    """Run the package in Ecos step by step; {"component::variable": values after steps 1..n}."""
    from cosim.importers import ecos_run as run
    out, _ = run(ssp, t_end, _by_component(observe), H, parameter_set)
    return {f"{c}::{v}": values for (c, v), values in out.items()}


def _by_component(observe: list[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for name in observe:
        c, v = name.split("::")
        out.setdefault(c, []).append(v)
    return out


def _max_abs_diff(a, b) -> float:
    """Largest |a − b| where the master has a value (it records NaN off the section)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    on = np.isfinite(b)
    assert on.sum() > 0.9 * len(b)
    return float(np.max(np.abs(a[on] - b[on])))


# ============================================================================ fixtures

@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCEN / "en50318_300.toml")


@pytest.fixture(scope="module")
def system(sc):
    return section_system(sc)            # with the moving-load kernel of the bundled file


@pytest.fixture(scope="module")
def fmus(sc, system):
    """catenary.fmu and pantograph.fmu of the scenario, FMI 2.0 and 3.0 (built once, cached
    like `catenary-cosim run` does)."""
    return {v: cached_fmus(system, solver_options(sc), v) for v in (2, 3)}


@pytest.fixture(scope="module")
def t_end(sc):
    return end_time(sc)                  # the whole passage: 600 m at 300 km/h = 7.2 s


@pytest.fixture(scope="module")
def ssp2(sc, fmus, tmp_path_factory):
    """The explicit connection set: the interface our master's jacobi run uses (the implicit
    one, the default: tests/test_plain_importer.py)."""
    return export_ssp(sc, tmp_path_factory.mktemp("ssp") / "en50318_300.ssp", 2, fmus=fmus[2], connections="explicit")


@pytest.fixture(scope="module")
def ssp3(sc, fmus, tmp_path_factory):
    return export_ssp(sc, tmp_path_factory.mktemp("ssp3") / "en50318_300_fmi3.ssp", 3, fmus=fmus[3],
                      connections="explicit")


def master(sc, system, fmu_pair, t_end, coupling="jacobi", **kwargs):
    cat, pan = fmu_pair
    pans = [PantographSpec(p.design.name, p.start_position, sc.run.speed, pantograph_parameters(sc, p))
            for p in sc.pantographs]
    try:
        return run_cosim_fmus(cat, pan, pans, catenary_parameters(sc), t_end, H, coupling,
                              section=(float(system.wire_x[0]), float(system.wire_x[-1])),
                              support_x=system.support_x, tolerance=sc.cosim.coupling_tolerance,
                              max_iterations=sc.cosim.max_coupling_iterations, **kwargs)
    finally:
        restore_fmi2_logger()


@pytest.fixture(scope="module")
def master_libcosim_like(sc, system, fmus, t_end):
    """Our master as libcosim runs the SSP: Jacobi, libcosim's propagation of initial values
    (two rounds for two simulators), x_J from the pantograph FMU, integer-nanosecond clock."""
    t0 = time.perf_counter()
    r = master(sc, system, fmus[2], t_end, initial_equilibrium=False, positions="pantograph", time_grid="ns",
               init_rounds=2)               # libcosim: as many propagation rounds as simulators
    r.details["wall"] = time.perf_counter() - t0
    return r


@pytest.fixture(scope="module")
def master_container_like(sc, system, fmus, t_end):
    """The same, on the float time grid t_n = n·H (the container steps its FMUs by H)."""
    return master(sc, system, fmus[2], t_end, initial_equilibrium=False, positions="pantograph")


# ============================================================================ SSP export

def test_export_ssp_cli_writes_a_valid_package(tmp_path, fmus, capsys):
    out = tmp_path / "dir with spaces" / "system.ssp"
    assert cli.main(["export-ssp", "en50318_300", "-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert validate_ssp(out) == []
    with zipfile.ZipFile(out) as zf:
        names = set(zf.namelist())
    assert {"SystemStructure.ssd", "resources/catenary.fmu", "resources/pantograph.fmu",
            "resources/catenary.ssv", "resources/pantograph.ssv"} <= names


def test_ssp_says_what_the_scenario_says(ssp2, sc, fmus, t_end):
    """Read back with pyssp-standard: components, connectors, connections, parameter sets and
    default experiment are the scenario's; pyssp's connection check finds nothing."""
    from pyssp_standard import SSP
    assert validate_ssp(ssp2) == []
    with SSP(ssp2, mode="r") as ssp:
        ssd = ssp.system_structure
        assert ssd.version == "1.0" and ssd.name == "en50318_300"
        comps = {c.name: c for c in ssd.system.elements}
        assert set(comps) == {"catenary", "pantograph"}
        assert comps["catenary"].source == "resources/catenary.fmu"
        assert comps["pantograph"].source == "resources/pantograph.fmu"
        kinds = {c.name: c.kind for c in comps["pantograph"].connectors}
        assert kinds["F_contact"] == "output" and kinds["z_base"] == "input" and kinds["m_1"] == "parameter"
        got = {(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in ssd.connections()}
        assert got == {("pantograph", "x", "catenary", "x_1"), ("pantograph", "F_contact", "catenary", "F_contact_1"),
                       ("catenary", "z_wire_1", "pantograph", "z_wire"),
                       ("catenary", "v_wire_1", "pantograph", "v_wire")}
        assert ssd.check_connections(unallowed_connections=True, ambiguous_data_flow=True,
                                     connector_not_in_system=True) == []
        assert ssd.default_experiment.start_time == 0.0
        assert ssd.default_experiment.stop_time == pytest.approx(t_end, rel=1e-15)
    with zipfile.ZipFile(ssp2) as zf:
        ssd_text = zf.read("SystemStructure.ssd").decode()
        assert f'xmlns:osp="{OSP_NAMESPACE}"' in ssd_text and 'baseStepSize="0.002"' in ssd_text
        # the catenary design of the package's FMU (rebuilt with the set's values as its
        # defaults, test_package_fmus_start_at_the_parameter_sets) is the scenario's
        with zipfile.ZipFile(io.BytesIO(zf.read("resources/catenary.fmu"))) as packaged, \
                zipfile.ZipFile(fmus[2][0]) as cached:
            assert packaged.read("resources/catenary_system.txt") == cached.read("resources/catenary_system.txt")
    params = read_parameter_sets(ssp2)
    expect_pan = {**pantograph_parameters(sc, sc.pantographs[0]), "speed": sc.run.speed}
    assert {k: float(v) for k, (t, v) in params["pantograph"].items()} == expect_pan
    assert params["pantograph"]["n_masses"][0] == "Integer"
    expect_cat = {"n_pantographs": 1, **catenary_parameters(sc)}
    assert {k: float(v) for k, (t, v) in params["catenary"].items()} == expect_cat


def test_ssp_of_two_pantographs_wires_each_to_its_port(tmp_path, fmus):
    sc2 = load_scenario(SCEN / "en50318_300_dual.toml")
    with pytest.warns(UserWarning, match=r"'trailing' runs from x = -200 m .* outside the contact wire") as w:
        out = export_ssp(sc2, tmp_path / "dual.ssp", 2, t_end=1.0, fmus=fmus[2])
    assert len(w) == 1                          # the leading one stays on the wire for 1 s
    assert validate_ssp(out) == []
    params = read_parameter_sets(out)
    assert set(params) == {"catenary", "leading", "trailing"}
    assert params["catenary"]["n_pantographs"] == ("Integer", "2")
    assert params["trailing"]["x0"] == ("Real", repr(-200.0))
    from pyssp_standard import SSP
    with SSP(out, mode="r") as ssp:
        got = {(c.start_element, c.start_connector, c.end_element, c.end_connector)
               for c in ssp.system_structure.connections()}
    for J, name in ((1, "leading"), (2, "trailing")):
        assert {(name, "x", "catenary", f"x_{J}"), (name, "F_contact", "catenary", f"F_contact_{J}"),
                ("catenary", f"z_wire_{J}", name, "z_wire"), ("catenary", f"v_wire_{J}", name, "v_wire")} <= got


def test_export_refuses_a_system_the_fmus_do_not_have(tmp_path, fmus):
    cat, pan = fmus[2]
    bad = SspSystem("bad", [SspComponent("catenary", cat, {"no_such": 1.0}), SspComponent("p", pan, {})],
                    [("p", "z_wire", "catenary", "x_1")], 0.0, 1.0, H)
    with pytest.raises(ValueError) as e:
        write_ssp(bad, tmp_path / "bad.ssp")
    assert "no variable 'no_such'" in str(e.value) and "p.z_wire is not an output" in str(e.value)
    assert not (tmp_path / "bad.ssp").exists()


# ============================================================================ libcosim

def test_libcosim_runs_the_exported_ssp_as_our_jacobi_master(ssp2, master_libcosim_like, t_end):
    """libcosim (FMI 2.0, its fixed-step algorithm) against our master's jacobi run with the
    same transfer order, initialisation and clock: every step of the whole passage."""
    out, wall = libcosim_run(ssp2, t_end, {"pantograph": ["F_contact", "x", "z_head"],
                                           "catenary": ["z_wire_1", "uplift_support_5"]})
    r = master_libcosim_like
    dF = _max_abs_diff(out[("pantograph", "F_contact")], r.force[0, 1:])
    dz = _max_abs_diff(out[("catenary", "z_wire_1")], r.z_wire[0, 1:])
    dzh = _max_abs_diff(out[("pantograph", "z_head")], r.z_head[0, 1:])
    dup = _max_abs_diff(out[("catenary", "uplift_support_5")], r.uplift[4, 1:])
    dx = _max_abs_diff(out[("pantograph", "x")], r.x[0, 1:])
    print(f"\nlibcosim vs master jacobi, {len(r.t) - 1} steps: |dF| <= {dF:.3g} N, |dz_wire| <= {dz:.3g} m, "
          f"|dz_head| <= {dzh:.3g} m, |duplift| <= {dup:.3g} m, |dx| <= {dx:.3g} m; "
          f"wall libcosim {wall:.1f} s, master {r.details['wall']:.1f} s")
    assert dF <= 1e-9
    assert dz <= 1e-12 and dzh <= 1e-12 and dup <= 1e-12 and dx == 0.0
    # and it is the dynamic run, not a trivial one
    F = out[("pantograph", "F_contact")]
    assert np.nanstd(F) > 10.0 and 100.0 < np.nanmean(F) < 140.0


def test_libcosim_refuses_the_fmi3_package(ssp3):
    """libcosim (libcosimpy 0.0.6) has no FMI 3.0: it refuses the package with a message
    instead of running it (checked in a child process: adding an FMI 3 slave by hand
    crashes it)."""
    import subprocess
    import sys
    code = ("import sys\n"
            "from libcosimpy.CosimExecution import CosimExecution\n"
            "from libcosimpy._internal import get_last_error_message\n"
            "from libcosimpy.CosimLogging import CosimLogLevel, log_output_level\n"
            "log_output_level(CosimLogLevel.FATAL)\n"
            "try:\n"
            "    CosimExecution.from_ssp_file(sys.argv[1], step_size=1000000)\n"
            "except AssertionError:\n"
            "    print('REFUSED', get_last_error_message())\n"
            "else:\n"
            "    print('LOADED')\n")
    p = subprocess.run([sys.executable, "-c", code, str(ssp3)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "REFUSED" in p.stdout and "Unsupported FMI version" in p.stdout, p.stdout


@pytest.fixture(scope="module")
def ssp2_sets_only(sc, fmus, tmp_path_factory):
    """The package with the FMUs as built (their own defaults: speed 0, internal step 1 ms):
    the scenario's values only in the parameter sets."""
    from simulation.case import motions
    from simulation.ssp_export import scenario_system
    system = scenario_system(sc, *fmus[2], connections="explicit")
    assert motions(sc)[0].speed_at(0.0) != 0.0
    return write_ssp(system, tmp_path_factory.mktemp("ssp_sets") / "sets_only.ssp", fmu_defaults=False)


def _package_defaults(ssp: Path) -> dict[str, dict[str, str]]:
    """component → {variable: start value} of the FMUs inside the package."""
    from lxml import etree as ET
    from pyssp_standard.standard import ModelicaStandard
    out = {}
    with zipfile.ZipFile(ssp) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
        for comp in root.iterfind(".//ssd:Component", ModelicaStandard.namespaces):
            with zipfile.ZipFile(io.BytesIO(zf.read(comp.get("source")))) as fmu:
                md = ET.fromstring(fmu.read("modelDescription.xml"))
            out[comp.get("name")] = {v.get("name"): v[0].get("start") for v in md.iter("ScalarVariable")}
    return out


def test_package_fmus_start_at_the_parameter_sets(ssp2):
    """Every value of every .ssv is the start value of that variable in the package's FMU
    (so an importer that applies no parameter set runs the scenario), and every set has the
    one name PARAMETER_SET."""
    params = read_parameter_sets(ssp2)
    defaults = _package_defaults(ssp2)
    assert set(params) == {"catenary", "pantograph"}
    for comp, values in params.items():
        for name, (typ, text) in values.items():
            have = defaults[comp][name]
            assert (float(have) == float(text)) if typ == "Real" else (have == text), (comp, name, have, text)
    assert float(defaults["pantograph"]["speed"]) == 300 / 3.6
    with zipfile.ZipFile(ssp2) as zf:
        names = {re.search(rb' name="([^"]*)"', zf.read(f"resources/{c}.ssv")).group(1)
                 for c in params}
    assert names == {PARAMETER_SET.encode()}


@pytest.mark.parametrize("package", ["ssp2", "ssp2_sets_only"])
def test_libcosim_parameter_sets_reach_the_fmus(package, request):
    """The .ssv values are applied (speed is an input held at its start value) — also where
    the FMUs' own defaults differ (the package with the FMUs as built)."""
    out, _ = libcosim_run(request.getfixturevalue(package), 0.01,
                          {"pantograph": ["speed", "x", "static_force", "internal_step"],
                           "catenary": ["kappa", "internal_step"]})
    assert np.all(out[("pantograph", "speed")] == 300 / 3.6)
    assert out[("pantograph", "x")][-1] == pytest.approx(0.01 * 300 / 3.6, rel=1e-12)
    assert np.all(out[("pantograph", "static_force")] == 120.0)
    assert np.all(out[("pantograph", "internal_step")] == 2e-3)
    assert np.all(out[("catenary", "kappa")] == 0.01)


# ============================================================================ Ecos

_ECOS_OBSERVED = ["pantograph::F_contact", "pantograph::x", "pantograph::z_head", "catenary::uplift_support_5"]


def _ecos_against_master(out, r):
    dF = _max_abs_diff(out["pantograph::F_contact"], r.force[0, 1:])
    dx = _max_abs_diff(out["pantograph::x"], r.x[0, 1:])
    dzh = _max_abs_diff(out["pantograph::z_head"], r.z_head[0, 1:])
    dup = _max_abs_diff(out["catenary::uplift_support_5"], r.uplift[4, 1:])
    return dF, dx, dzh, dup


@pytest.fixture(scope="module")
def master_ecos_like(sc, system, fmus, t_end):
    """Our master as Ecos runs the SSP: Jacobi, one propagation round per simulator at init
    (as libcosim), x_J from the pantograph FMU, Ecos's clock t += H (our float grid)."""
    return master(sc, system, fmus[2], t_end, initial_equilibrium=False, positions="pantograph", init_rounds=2)


def test_ecos_runs_the_exported_ssp_as_it_comes(ssp2, master_ecos_like, t_end):
    """Ecos (ecospy), ``init()`` with no parameter-set name — which applies no set — on the
    exported package: the whole passage equals our master's jacobi run.  (Not compared: the
    catenary's z_wire_1 — Ecos reads its outputs again after setting the next step's inputs,
    and z_wire_1 has direct feed-through from F_contact_1 and x_1.)"""
    t0 = time.perf_counter()
    out = ecos_run(ssp2, t_end, _ECOS_OBSERVED)
    wall = time.perf_counter() - t0
    dF, dx, dzh, dup = _ecos_against_master(out, master_ecos_like)
    print(f"\nEcos (no parameter set named) vs master jacobi, {len(out['pantograph::x'])} steps: |dF| <= {dF:.3g} N, "
          f"|dx| <= {dx:.3g} m, |dz_head| <= {dzh:.3g} m, |duplift| <= {dup:.3g} m; wall {wall:.1f} s")
    # measured 0 (the same operations in the same order); 1e-9 N as for libcosim
    assert dF <= 1e-9 and dx <= 1e-12 and dzh <= 1e-12 and dup <= 1e-12
    assert out["pantograph::x"][-1] == pytest.approx(t_end * 300 / 3.6, rel=1e-9)
    assert np.nanstd(out["pantograph::F_contact"]) > 10.0


def test_ecos_applies_the_one_named_set_to_every_component(ssp2_sets_only, master_ecos_like):
    """On the package whose FMUs keep their own defaults, Ecos with no name runs those
    defaults (speed 0: x stays 0 — why the export puts the values in the FMUs); named
    PARAMETER_SET, the sets of both components are applied and the run equals our master."""
    t = 1.0
    n = int(round(t / H))
    bare = ecos_run(ssp2_sets_only, t, ["pantograph::x"])
    assert np.all(bare["pantograph::x"] == 0.0)
    out = ecos_run(ssp2_sets_only, t, _ECOS_OBSERVED, parameter_set=PARAMETER_SET)
    r = master_ecos_like
    dF = float(np.max(np.abs(out["pantograph::F_contact"] - r.force[0, 1:n + 1])))
    dx = float(np.max(np.abs(out["pantograph::x"] - r.x[0, 1:n + 1])))
    assert dF <= 1e-9 and dx <= 1e-12


# ============================================================================ FMU container

@pytest.mark.parametrize("fmu_fmi, container_fmi", [(2, 2), (2, 3), (3, 2), (3, 3)])
def test_container_fmu_in_fmpy_equals_our_jacobi_master(ssp2, ssp3, master_container_like, t_end, tmp_path,
                                                        fmu_fmi, container_fmi):
    """fmu-manipulation-toolbox builds a container of the SSP's system (its FMUs, links and
    parameter sets) — of the FMI 2.0 or the FMI 3.0 FMUs, exported as an FMI 2.0 or 3.0
    FMU; fmpy's simulate_fmu runs it."""
    from fmpy import simulate_fmu
    t0 = time.perf_counter()
    container = build_container_fmu(ssp2 if fmu_fmi == 2 else ssp3, tmp_path / "container.fmu",
                                    [("pantograph", "F_contact", "F_contact"), ("catenary", "z_wire_1", "z_wire"),
                                     ("pantograph", "x", "x"), ("catenary", "uplift_support_5", "uplift_5")],
                                    fmi_version=container_fmi)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        res = simulate_fmu(str(container), stop_time=t_end, output_interval=H,
                           output=["F_contact", "z_wire", "x", "uplift_5"],
                           logger=_quiet_logger if container_fmi == 2 else None)
    finally:
        restore_fmi2_logger()
    wall = time.perf_counter() - t0
    r = master_container_like
    n = len(r.t)
    assert len(res) == n and np.allclose(res["time"], r.t, rtol=0, atol=1e-12)
    dF = _max_abs_diff(res["F_contact"], r.force[0])
    dz = _max_abs_diff(res["z_wire"], r.z_wire[0])
    dup = float(np.max(np.abs(res["uplift_5"] - r.uplift[4])))
    dx = float(np.max(np.abs(res["x"] - r.x[0])))
    print(f"\ncontainer (FMI {container_fmi}) of FMI {fmu_fmi} FMUs in fmpy vs master jacobi, {n} samples: "
          f"|dF| <= {dF:.3g} N, "
          f"|dz_wire| <= {dz:.3g} m, |duplift| <= {dup:.3g} m; build {build:.1f} s, run {wall:.1f} s")
    assert dF <= 1e-9
    assert dz <= 1e-12 and dup <= 1e-12 and dx <= 1e-12


# ============================================================================ FMI 3.0 = FMI 2.0

@pytest.mark.parametrize("coupling, t", [("jacobi", None), ("gauss-seidel", 1.0), ("iterative", 1.0)])
def test_fmi3_histories_equal_fmi2(sc, system, fmus, t_end, coupling, t):
    """Our master with the FMI 3.0 build of both FMUs against the FMI 2.0 build (defaults of
    `catenary-cosim run`: coupled initial equilibrium)."""
    t = t or t_end
    r2 = master(sc, system, fmus[2], t, coupling)
    r3 = master(sc, system, fmus[3], t, coupling)
    diffs = {k: float(np.nanmax(np.abs(getattr(r3, k) - getattr(r2, k))))
             for k in ("force", "z_head", "z_wire", "uplift")}
    assert np.array_equal(np.isnan(r2.force), np.isnan(r3.force))
    assert np.array_equal(r2.coupling_iterations, r3.coupling_iterations)
    print(f"\nFMI 3 vs FMI 2, {coupling}, {t:g} s: " + ", ".join(f"|d{k}| <= {v:.3g}" for k, v in diffs.items()))
    assert diffs["force"] <= 1e-12
    assert max(diffs["z_head"], diffs["z_wire"], diffs["uplift"]) <= 1e-15


# ============================================================================ roof motion

A_ROOF = 0.005                     # 5 mm roof displacement amplitude


def _roof(t, A, w):
    return A * math.sin(w * t), A * w * math.cos(w * t)


def _fit(t, y, w):
    """Least squares y ≈ s sin(wt) + c cos(wt) + m.  Returns (s + ic, m): for an input
    z = A sin(wt) and a linear response y = Re(G · (−i A) e^{iwt}), s + ic = G·A."""
    X = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (s, c, m), *_ = np.linalg.lstsq(X, y, rcond=None)
    return complex(s, c), m


@pytest.fixture(scope="module")
def pantograph_fmu2(tmp_path_factory):
    return build_fmu("pantograph", tmp_path_factory.mktemp("pantograph_roof"), 2)


def test_libcosim_roof_motion_on_a_rigid_wire(pantograph_fmu2, tmp_path):
    """The pantograph FMU alone in libcosim, pressed against a fixed wire (z_wire = 0), its
    base driven each step with a 1.5 Hz, 5 mm roof motion (as a vehicle model's output
    would be): the contact force equals the Python twin of the pantograph fed the same
    inputs, and its steady oscillation has the amplitude and phase of the pantograph's
    frequency response."""
    d = en50318_pantograph()
    f, T = 1.5, 4.0
    w = 2 * math.pi * f
    speed = 300 / 3.6
    ssp = write_ssp(SspSystem("roof", [SspComponent("pantograph", pantograph_fmu2, {"speed": speed, "internal_step": H})], [],
                              0.0, T, H), tmp_path / "roof.ssp")

    def drive(k, manipulator, index, refs):
        i, r = index["pantograph"], refs["pantograph"]
        assert manipulator.slave_real_values(i, [r["z_base"], r["v_base"]], list(_roof(k * H, A_ROOF, w)))

    out, wall = libcosim_run(ssp, T, {"pantograph": ["F_contact", "z_base"]}, drive)
    F = out[("pantograph", "F_contact")]
    assert out[("pantograph", "z_base")][100] == pytest.approx(_roof(100 * H, A_ROOF, w)[0], rel=1e-15)

    twin = PantographIntegrator(d, H)
    twin.initialize(0.0, speed=speed)
    F_twin = np.array([twin.step(H, 0.0, 0.0, *_roof(k * H, A_ROOF, w), speed) for k in range(len(F))])
    d_twin = float(np.max(np.abs(F - F_twin)))

    # continuous-time response of the two-mass pantograph on the rigid wire (contact closed)
    (m1, m2), (k1, k2), (c1, c2), ks = d.masses, d.stiffnesses, d.dampings, d.contact_stiffness
    Mx = np.array([[-m1 * w * w + 1j * w * c1 + k1 + ks, -(1j * w * c1 + k1)],
                   [-(1j * w * c1 + k1), -m2 * w * w + 1j * w * (c1 + c2) + k1 + k2]])
    expected = ks * np.linalg.solve(Mx, np.array([0.0, k2 + 1j * w * c2]))[0] * A_ROOF   # for z_b = A e^{iwt}
    t = (np.arange(len(F)) + 1) * H
    late = t >= T - 2.0                                               # three periods after the start-up
    amp, mean = _fit(t[late] - H, F[late] - d.static_force, w)   # F(t_k+1) answers the input sampled at t_k
    measured = amp
    print(f"\nroof motion, rigid wire: |dF libcosim − twin| <= {d_twin:.3g} N; amplitude {abs(measured):.4f} N "
          f"(frequency response {abs(expected):.4f} N), phase {math.degrees(np.angle(measured)):.2f}° "
          f"({math.degrees(np.angle(expected)):.2f}°); libcosim {wall:.2f} s")
    assert d_twin <= 1e-9
    assert abs(measured - expected) <= 0.01 * abs(expected)
    assert abs(mean) < 0.01


def test_libcosim_roof_motion_with_the_catenary(ssp2):
    """The exported SSP in libcosim with a slow roof motion (0.5 Hz, a few mm) on the
    pantograph base, as a vehicle model would feed it: the contact force changes by the
    force of the base spring and damper, |k_base + iω c_base|·z_roof — at 0.5 Hz the frame,
    the head and the wire follow quasi-statically, so it reaches the wire — its mean does
    not change.  (Besides the roof frequency the change has side bands: the wire stiffness
    the moving pantograph sees varies with the span and dropper passing, and the droppers
    and the contact are not linear.)"""
    d = en50318_pantograph()
    f, T = 0.5, 3.0
    w = 2 * math.pi * f
    roof = {"A": 0.0}

    def drive(k, manipulator, index, refs):
        i, r = index["pantograph"], refs["pantograph"]
        assert manipulator.slave_real_values(i, [r["z_base"], r["v_base"]], list(_roof(k * H, roof["A"], w)))

    runs = {}
    for A in (0.0, A_ROOF):
        roof["A"] = A
        out, wall = libcosim_run(ssp2, T, {"pantograph": ["F_contact"]}, drive)
        runs[A] = out[("pantograph", "F_contact")]
    dF = runs[A_ROOF] - runs[0.0]
    t = (np.arange(len(dF)) + 1) * H
    late = t >= 1.0
    measured, mean = _fit(t[late], dF[late], w)
    expected = (d.stiffnesses[-1] + 1j * w * d.dampings[-1]) * A_ROOF
    print(f"\nroof motion with the catenary: change of F at {f:g} Hz: {abs(measured):.3f} N "
          f"(base spring + damper force {abs(expected):.3f} N), mean change {mean:+.3f} N, "
          f"max |dF| {np.abs(dF).max():.2f} N; "
          f"libcosim {wall:.2f} s per run")
    assert abs(abs(measured) - abs(expected)) <= 0.1 * abs(expected)
    assert abs(mean) <= 0.1
