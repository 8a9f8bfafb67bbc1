"""The FMUs find their resources wherever they are: loaded from another working directory,
from a path with spaces (and non-ASCII characters), after being copied or moved elsewhere,
and with every form of resource location an importer may pass (FMI 2 ``file:`` URIs with
and without percent-encoding or host, FMI 3 resource paths).

The catenary FMU is the one that needs its resource (resources/catenary_system.txt, the
catenary design it was built for); every run is compared with the same run from the
FMU's build location, and must be bit-identical.
"""
from __future__ import annotations

import math
import os
import shutil
from ctypes import byref
from pathlib import Path

import numpy as np
import pytest

from catenary_model.discretise import discretise
from fmu_builder.cache import cached_fmus
from cosim.host import FmuInstance, restore_fmi2_logger
from simulation.parameters import catenary_parameters, pantograph_parameters
from cosim.master import PantographSpec, run_cosim_fmus
from simulation.case import solver_options
from scenarios.scenario import load_scenario
from simulation.case import former_default
from cosim.container import build_container_fmu
from simulation.ssp_export import export_ssp

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
H = 1e-3
STEPS = 60
ODD_DIR = "dir with spaces/ünï cødé & 50%"      # spaces, non-ASCII, a literal '%' and '&'

@pytest.fixture(scope="module")
def sc():
    return former_default(load_scenario(SCEN / "en50318_300.toml"))   # steps of H = 1 ms below


@pytest.fixture(scope="module")
def system(sc):
    return discretise(sc.catenary)


@pytest.fixture(scope="module")
def fmus(sc, system):
    return {v: cached_fmus(system, solver_options(sc), v) for v in (2, 3)}


def _force(k):
    return 120.0 + 30.0 * math.sin(0.3 * k)


def catenary_history(fmu: Path, unzip_dir: Path | None = None):
    """The catenary FMU alone under a varying point force at x = 30 m: z_wire_1 and the
    uplift at the first support after each step."""
    inst = FmuInstance(fmu, "catenary", unzip_dir=unzip_dir)
    try:
        inst.initialize(parameters={"n_pantographs": 1}, inputs={"F_contact_1": _force(0), "x_1": 30.0})
        out = []
        for k in range(STEPS):
            inst.set({"F_contact_1": _force(k)})
            inst.do_step(k * H, H)
            out.append(inst.get("z_wire_1", "v_wire_1", "uplift_support_1"))
        inst.terminate()
    finally:
        inst.free()
        restore_fmi2_logger()
    return np.array(out)


def master_history(sc, system, cat: Path, pan: Path):
    pans = [PantographSpec(p.design.name, p.start_position, sc.run.speed, pantograph_parameters(sc, p))
            for p in sc.pantographs]
    try:
        r = run_cosim_fmus(cat, pan, pans, catenary_parameters(sc), 0.3, H, "jacobi",
                           section=(float(system.wire_x[0]), float(system.wire_x[-1])), support_x=system.support_x)
    finally:
        restore_fmi2_logger()
    return np.vstack([r.force, r.z_wire, r.uplift])


@pytest.fixture(scope="module")
def reference(fmus):
    return {v: catenary_history(fmus[v][0]) for v in (2, 3)}


@pytest.fixture(scope="module")
def master_reference(sc, system, fmus):
    return {v: master_history(sc, system, *fmus[v]) for v in (2, 3)}


@pytest.mark.parametrize("version", [2, 3])
def test_reference_run_is_not_trivial(reference, version):
    z = reference[version][:, 0]
    assert np.all(np.isfinite(reference[version])) and np.ptp(z) > 1e-4


@pytest.mark.parametrize("version", [2, 3])
def test_runs_from_another_working_directory(fmus, reference, master_reference, sc, system, tmp_path,
                                             monkeypatch, version):
    """cwd somewhere else, the FMU given by an absolute and by a relative path."""
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    cat, pan = fmus[version]
    assert np.array_equal(catenary_history(cat), reference[version])
    relative = Path(os.path.relpath(cat, elsewhere))
    assert not relative.is_absolute()
    assert np.array_equal(catenary_history(relative), reference[version])
    assert np.array_equal(master_history(sc, system, cat, pan), master_reference[version], equal_nan=True)


@pytest.mark.parametrize("version", [2, 3])
def test_runs_from_a_path_with_spaces_and_non_ascii(fmus, reference, master_reference, sc, system, tmp_path,
                                                    monkeypatch, version):
    """The FMU files and the unzip directory (hence the resource location) under a path
    with spaces, non-ASCII characters, '%' and '&'."""
    odd = tmp_path / ODD_DIR
    odd.mkdir(parents=True)
    cat = shutil.copy(fmus[version][0], odd / "catenary copy.fmu")
    pan = shutil.copy(fmus[version][1], odd / "pantograph copy.fmu")
    monkeypatch.chdir(tmp_path)
    assert np.array_equal(catenary_history(Path(cat), unzip_dir=odd / "unzipped catenary"), reference[version])
    assert np.array_equal(master_history(sc, system, Path(cat), Path(pan)), master_reference[version],
                          equal_nan=True)


@pytest.mark.parametrize("version", [2, 3])
def test_runs_after_being_copied_and_moved(fmus, reference, master_reference, sc, system, tmp_path, version):
    """Copied out of the build directory, run; the directory moved (the first copy no longer
    exists), run again: nothing refers back to where the FMU was built or unpacked."""
    first = tmp_path / "first"
    first.mkdir()
    cat = Path(shutil.copy(fmus[version][0], first / "catenary.fmu"))
    pan = Path(shutil.copy(fmus[version][1], first / "pantograph.fmu"))
    unzipped = first / "unzipped"
    assert np.array_equal(catenary_history(cat, unzip_dir=unzipped), reference[version])
    second = tmp_path / "somewhere" / "else"
    second.parent.mkdir()
    shutil.move(first, second)
    assert not first.exists()
    assert np.array_equal(catenary_history(second / "catenary.fmu"), reference[version])
    # the unpacked directory itself moved along: the resource location is the new one
    assert np.array_equal(catenary_history(second / "catenary.fmu", unzip_dir=second / "unzipped"),
                          reference[version])
    assert np.array_equal(master_history(sc, system, second / "catenary.fmu", second / "pantograph.fmu"),
                          master_reference[version], equal_nan=True)


def _raw_fmi2_history(fmu: Path, unzip_dir: Path, resource_location: str):
    """The catenary FMU (FMI 2) instantiated with an explicit fmuResourceLocation string."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CoSimulation)
    from fmpy import calloc, free
    md = read_model_description(str(fmu))
    extract(str(fmu), unzipdir=str(unzip_dir))
    messages = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: messages.append(msg))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    s = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip_dir), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="catenary")
    s.callbacks = cb
    s.component = s.fmi2Instantiate(b"catenary", fmi2CoSimulation, md.guid.encode(), resource_location.encode(),
                                    byref(cb), False, False)
    if not s.component:
        s.freeLibrary()
        return None, messages
    vr = {v.name: v.valueReference for v in md.modelVariables}
    try:
        s.setInteger([vr["n_pantographs"]], [1])
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr["F_contact_1"], vr["x_1"]], [_force(0), 30.0])
        s.exitInitializationMode()
        out = []
        for k in range(STEPS):
            s.setReal([vr["F_contact_1"]], [_force(k)])
            s.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            out.append(s.getReal([vr["z_wire_1"], vr["v_wire_1"], vr["uplift_support_1"]]))
        s.terminate()
    finally:
        s.freeInstance()
    return np.array(out), messages


@pytest.mark.parametrize("form", ["percent-encoded", "unencoded", "localhost", "file:/", "no trailing slash"])
def test_fmi2_resource_location_forms(fmus, reference, tmp_path, form):
    """fmi2Instantiate's fmuResourceLocation as different importers write it.  (An
    unencoded URI cannot hold a literal '%': that form gets a path without one.)"""
    unzip = tmp_path / (ODD_DIR if form != "unencoded" else ODD_DIR.replace(" & 50%", "")) / "u"
    res = (unzip / "resources").as_posix()
    location = {"percent-encoded": (unzip / "resources").as_uri() + "/",
                "unencoded": "file://" + res + "/",
                "localhost": "file://localhost" + (unzip / "resources").as_uri()[len("file://"):],
                "file:/": "file:" + (unzip / "resources").as_uri()[len("file://"):],
                "no trailing slash": (unzip / "resources").as_uri()}[form]
    history, messages = _raw_fmi2_history(fmus[2][0], unzip, location)
    assert history is not None, f"instantiate failed with {location!r}: {messages}"
    assert np.array_equal(history, reference[2])


def test_fmi2_unusable_resource_location_is_reported(fmus, tmp_path):
    """A location that is no local file URI: instantiation fails and says why."""
    history, messages = _raw_fmi2_history(fmus[2][0], tmp_path / "u", "http://example.org/resources")
    assert history is None
    text = " ".join(m.decode(errors="replace") for m in messages if m)
    assert "http://example.org/resources" in text and "resource" in text


def test_libcosim_and_container_from_a_path_with_spaces(sc, fmus, tmp_path, monkeypatch):
    """The SSP package and an FMU container of it, stored under a path with spaces and
    non-ASCII characters and run from another working directory, give the same results as
    from a plain path."""
    from fmpy import simulate_fmu
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)

    def libcosim_forces(ssp):
        ex = CosimExecution.from_ssp_file(str(ssp), step_size=round(H * 1e9))
        p = ex.slave_index_from_instance_name("pantograph")
        ref = {v.name.decode(): v.reference for v in ex.slave_variables(p)}["F_contact"]
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        out = []
        for _ in range(200):
            assert ex.step(1)
            out.append(obs.last_real_values(p, [ref])[0])
        return np.array(out)

    plain = export_ssp(sc, tmp_path / "plain" / "system.ssp", 2, t_end=0.2, fmus=fmus[2])
    odd = export_ssp(sc, tmp_path / ODD_DIR / "the system.ssp", 2, t_end=0.2, fmus=fmus[2])
    container = build_container_fmu(plain, tmp_path / "plain" / "container.fmu",
                                    [("pantograph", "F_contact", "F_contact")])
    odd_container = Path(shutil.copy(container, tmp_path / ODD_DIR / "the container.fmu"))
    expected = libcosim_forces(plain)
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert np.array_equal(libcosim_forces(odd), expected)
    try:
        res_plain = simulate_fmu(str(container), stop_time=0.2, output_interval=H, output=["F_contact"],
                                 logger=lambda *a: None)
        res_odd = simulate_fmu(str(odd_container), stop_time=0.2, output_interval=H, output=["F_contact"],
                               logger=lambda *a: None)
    finally:
        restore_fmi2_logger()
    assert np.array_equal(res_odd["F_contact"], res_plain["F_contact"])
    # container (time grid n·H) and libcosim (integer-ns clock) agree to rounding
    assert np.max(np.abs(res_plain["F_contact"][1:] - expected)) < 1e-9


def test_cached_fmus_are_unzipped_once_and_a_read_only_cache_still_runs(tmp_path, monkeypatch):
    """The master's instances of cached FMUs use one unzipped copy beside each FMU
    (fmu_builder.cache.unzipped_in_cache); an FMU outside the cache, or a cache where nothing
    can be written, falls back to a temporary folder per instance."""
    import zipfile

    from fmu_builder import cache

    root = tmp_path / "cache"
    fmu = root / "fmi2-x" / "m.fmu"
    fmu.parent.mkdir(parents=True)
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription/>")
        z.writestr("resources/r.txt", "data")
    d = cache.unzipped_in_cache(fmu, root)
    assert d == fmu.parent / "m.unzipped" and (d / "resources" / "r.txt").read_text() == "data"
    assert cache.unzipped_in_cache(fmu, root) == d                      # found, not made again
    outside = tmp_path / "elsewhere.fmu"
    outside.write_bytes(fmu.read_bytes())
    assert cache.unzipped_in_cache(outside, root) is None
    fmu2 = root / "fmi2-y" / "m.fmu"
    fmu2.parent.mkdir()
    fmu2.write_bytes(fmu.read_bytes())
    monkeypatch.setattr(cache.tempfile, "mkdtemp", lambda **k: (_ for _ in ()).throw(PermissionError("read-only")))
    assert cache.unzipped_in_cache(fmu2, root) is None
