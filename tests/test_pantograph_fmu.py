"""The pantograph FMU (FMI 2.0 and 3.0) against the checkers and the Python model."""

import math

import numpy as np
import pytest
from fmu_helpers import SANITIZER_OK, assert_fmutool_compliant, require_libasan, run_python_sanitized
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmu_builder.build import build_fmu
from pantograph_model import PantographDesign, PantographIntegrator, en50318_pantograph
from cosim.host import FmuInstance

VERSIONS = (2, 3)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    # Same directory as tests/test_fmi_layer.py: the session builds each FMU once.
    out = tmp_path_factory.getbasetemp() / "pantograph_fmus"
    return {v: (out / f"pantograph_fmi{v}.fmu") if (out / f"pantograph_fmi{v}.fmu").exists()
            else build_fmu("pantograph", out, v) for v in VERSIONS}


@pytest.fixture(params=VERSIONS, ids=lambda v: f"fmi{v}")
def fmu(request, fmus):
    return fmus[request.param]


def wire(t):
    """A prescribed contact-wire motion that makes the EN 50318 pantograph lose contact."""
    w = 2 * math.pi * 3.0
    return 0.02 * math.sin(w * t) + 0.004 * math.sin(7.3 * w * t), \
        0.02 * w * math.cos(w * t) + 0.004 * 7.3 * w * math.cos(7.3 * w * t)


def drive(inst, n_steps, h, first=0, speed=80.0, z_base=0.0):
    """Run the FMU with the prescribed wire for steps first .. first+n_steps-1 (step i goes
    from i*h to (i+1)*h with the wire at (i+1)*h); returns (F, z_head, z_2, v_head,
    in_contact, x) per step."""
    rows = []
    for i in range(first, first + n_steps):
        zw, vw = wire((i + 1) * h)
        inst.set({"z_wire": zw, "v_wire": vw, "speed": speed, "z_base": z_base, "v_base": 0.0})
        inst.do_step(i * h, h)
        rows.append(inst.get("F_contact", "z_head", "z_2", "v_head", "in_contact", "x"))
    return rows


# ------------------------------------------------------------------- checkers

def test_validate_fmu(fmu):
    assert validate_fmu(str(fmu)) == []


def test_fmutool_check(fmu):
    assert_fmutool_compliant(fmu)


def test_model_description_content(fmus):
    from fmpy import read_model_description
    for v, path in fmus.items():
        md = read_model_description(str(path))
        cs = md.coSimulation
        assert cs.canHandleVariableCommunicationStepSize
        assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
        assert not cs.needsExecutionTool
        units = {u.name for u in md.unitDefinitions}
        assert {"m", "m/s", "N", "kg", "N/m", "N.s/m", "s"} <= units
        by_name = {x.name: x for x in md.modelVariables}
        assert by_name["F_contact"].unit == "N" and by_name["F_contact"].causality == "output"
        assert by_name["m_1"].start in ("7.2", 7.2)
        assert md.defaultExperiment.stepSize in ("0.001", 1e-3)
        # 8 outputs of the state and the roof force, 4 of the head's law of the coming step and
        # 2 of its static law (contact_solve, tests/test_plain_importer.py)
        assert len(md.outputs) == 14 and len(md.initialUnknowns) == 14
    guids = {read_model_description(str(p)).guid for p in fmus.values()}
    assert len(guids) == 2, "FMI 2 and FMI 3 builds must have different GUIDs"


# ------------------------------------------------------------------- numbers

def test_matches_python_integrator(fmu):
    h = 2e-3
    with FmuInstance(fmu) as inst:
        inst.initialize(inputs={"speed": 80.0})
        rows = drive(inst, 1500, h)
    p = PantographIntegrator(en50318_pantograph(), 1e-3)
    p.initialize(0.0, speed=80.0)
    lost = False
    for i, (F, z0, z1, v0, contact, x) in enumerate(rows):
        zw, vw = wire((i + 1) * h)
        F_ref = p.step(h, zw, vw, 0.0, 0.0, 80.0)
        assert F == pytest.approx(F_ref, rel=1e-12, abs=1e-12)
        assert z0 == pytest.approx(p.z[0], rel=1e-12, abs=1e-15)
        assert z1 == pytest.approx(p.z[1], rel=1e-12, abs=1e-15)
        assert v0 == pytest.approx(p.v[0], rel=1e-12, abs=1e-14)
        assert contact == (F_ref > 0.0)
        assert x == pytest.approx(p.x, rel=1e-15)
        lost |= not contact
    assert lost, "the test history should include loss of contact"


def test_three_masses_uneven_steps_match_python(fmus):
    """3-mass pantograph, contact damping, aero force, base motion, steps not multiples of h."""
    design = PantographDesign("3-mass", (6.0, 9.0, 7.5), (7000.0, 15500.0, 160.0), (1.0, 2.0, 100.0),
                              static_force=100.0, aero_coefficient=0.002, contact_stiffness=80e3,
                              contact_damping=5.0)
    params = {"n_masses": 3, "static_force": 100.0, "aero_coefficient": 0.002, "contact_stiffness": 80e3,
              "contact_damping": 5.0, "internal_step": 4e-4, "x0": 12.5}
    for i in range(3):
        params[f"m_{i + 1}"] = design.masses[i]
        params[f"k_{i + 1}"] = design.stiffnesses[i]
        params[f"c_{i + 1}"] = design.dampings[i]
    results = {}
    steps = [1e-3, 7e-4, 2.5e-3, 4e-4, 3.3e-3] * 60
    for v, path in fmus.items():
        with FmuInstance(path) as inst:
            inst.initialize(parameters=params, inputs={"speed": 90.0, "z_base": 0.001, "z_wire": 0.003})
            p = PantographIntegrator(design, 4e-4, x0=12.5)
            p.initialize(0.003, speed=90.0, z_base=0.001)
            assert inst.get("F_contact")[0] == pytest.approx(p.F, rel=1e-14)
            t = 0.0
            out = []
            for h in steps:
                zw, vw = wire(t + h)
                vb = 0.05 * math.cos(40 * t)
                inst.set({"z_wire": zw, "v_wire": vw, "speed": 90.0, "z_base": 0.001, "v_base": vb})
                inst.do_step(t, h)
                t += h
                F_ref = p.step(h, zw, vw, 0.001, vb, 90.0)
                F, z0, z1, z2, x = inst.get("F_contact", "z_head", "z_2", "z_3", "x")
                assert F == pytest.approx(F_ref, rel=1e-12, abs=1e-12)
                np.testing.assert_allclose([z0, z1, z2], p.z, rtol=1e-12, atol=1e-15)
                assert x == pytest.approx(p.x, rel=1e-14)
                out.append((F, z0, z1, z2))
            results[v] = out
    assert results[2] == results[3]


def test_fmi3_equals_fmi2(fmus):
    rows = {}
    for v, path in fmus.items():
        with FmuInstance(path) as inst:
            inst.initialize(inputs={"speed": 70.0})
            rows[v] = drive(inst, 800, 1e-3, speed=70.0)
    assert rows[2] == rows[3]   # bit-identical: same C core, same arithmetic


def test_initialization_mode_tracks_inputs(fmu):
    """During initialization every output read is the static equilibrium for the current inputs."""
    d = en50318_pantograph()
    k_chain = 1.0 / (1.0 / 4200.0 + 1.0 / 50.0)
    with FmuInstance(fmu) as inst:
        inst.initialize(exit=False)
        assert inst.get("F_contact", "in_contact") == [120.0, True]
        for z_wire in (0.01, 0.05, -0.02):
            inst.set({"z_wire": z_wire})
            F, z0 = inst.get("F_contact", "z_head")
            assert F == pytest.approx(d.static_force - k_chain * d.contact_stiffness * z_wire
                                      / (k_chain + d.contact_stiffness), rel=1e-12)
            assert z0 == pytest.approx(d.contact_stiffness * z_wire / (k_chain + d.contact_stiffness), rel=1e-12)
        inst.set({"z_wire": 5.0})             # far above: no contact
        assert inst.get("F_contact", "in_contact") == [0.0, False]
        inst.set({"z_wire": 0.0})
        inst.exit_initialization()
        assert inst.get("F_contact", "z_head", "x") == [120.0, 0.0, 0.0]


def test_substep_rule_in_fmu(fmu):
    """A 10.5 ms step = 10 steps of 1 ms + one of 0.5 ms, as in pantograph_model."""
    with FmuInstance(fmu) as inst:
        inst.initialize()
        inst.set({"z_wire": 0.01})
        inst.do_step(0.0, 0.0105)
        F = inst.get("F_contact")[0]
    p = PantographIntegrator(en50318_pantograph(), 1e-3)
    p.initialize(0.0)
    assert F == p.step(0.0105, 0.01)


# ------------------------------------------------------------------- FMU state

def test_get_set_state_bit_identical(fmu):
    with FmuInstance(fmu) as inst:
        inst.initialize(inputs={"speed": 80.0})
        drive(inst, 300, 1e-3)
        state = inst.get_state()
        first = drive(inst, 400, 1e-3, first=300)
        inst.set_state(state)
        again = drive(inst, 400, 1e-3, first=300)
        inst.free_state(state)
    assert first == again


def test_serialize_into_other_instance(fmu, tmp_path):
    unzipped = tmp_path / "shared"
    with FmuInstance(fmu, "a", unzip_dir=unzipped) as a, FmuInstance(fmu, "b", unzip_dir=unzipped) as b:
        a.initialize(inputs={"speed": 80.0})
        drive(a, 250, 1e-3)
        data = a.serialize(a.get_state())
        reference = drive(a, 300, 1e-3, first=250)
        # b is only instantiated: the state carries the whole instance (time, mode, parameters).
        b.set_state(b.deserialize(data))
        assert b.get("x") == [pytest.approx(0.25 * 80.0)]
        assert drive(b, 300, 1e-3, first=250) == reference


def test_restore_state_after_error(fmu):
    """fmi2Error/fmi3Error: a state saved before the error can be restored and continued."""
    with FmuInstance(fmu) as inst:
        inst.initialize(inputs={"speed": 80.0})
        drive(inst, 100, 1e-3)
        state = inst.get_state()
        reference = drive(inst, 100, 1e-3, first=100)
        with pytest.raises(FMICallException):
            inst.set({"z_wire": float("nan")})
        inst.set_state(state)
        assert drive(inst, 100, 1e-3, first=100) == reference


def test_corrupt_serialized_state_is_rejected(fmu):
    with FmuInstance(fmu) as inst:
        inst.initialize()
        data = inst.serialize(inst.get_state())
        with pytest.raises(FMICallException):
            inst.deserialize(data[:-8])
        assert any("cannot use the FMU state" in m for _, _, m in inst.messages)
        inst.reset()
        bad = bytearray(data)
        bad[0] ^= 0xFF                      # magic
        with pytest.raises(FMICallException):
            inst.deserialize(bytes(bad))


# ------------------------------------------------------------------- robustness

def test_two_instances_are_independent(fmu, tmp_path):
    # One unzip directory: both instances live in the same loaded library.
    unzipped = tmp_path / "shared"
    with FmuInstance(fmu, "one", unzip_dir=unzipped) as a, FmuInstance(fmu, "two", unzip_dir=unzipped) as b:
        a.initialize(inputs={"speed": 80.0})
        b.initialize(parameters={"m_1": 9.0, "static_force": 100.0}, inputs={"speed": 50.0})
        pa = PantographIntegrator(en50318_pantograph(), 1e-3)
        pa.initialize(0.0, speed=80.0)
        d = en50318_pantograph()
        pb = PantographIntegrator(PantographDesign("b", (9.0, 15.0), d.stiffnesses, d.dampings, 100.0), 1e-3)
        pb.initialize(0.0, speed=50.0)
        t, h = 0.0, 1e-3
        for i in range(500):
            zw, vw = wire(t + h)
            a.set({"z_wire": zw, "v_wire": vw, "speed": 80.0})
            b.set({"z_wire": -zw, "v_wire": -vw, "speed": 50.0})
            a.do_step(t, h)
            b.do_step(t, h)
            t += h
            assert a.get("F_contact")[0] == pytest.approx(pa.step(h, zw, vw, 0, 0, 80.0), rel=1e-12, abs=1e-12)
            assert b.get("F_contact")[0] == pytest.approx(pb.step(h, -zw, -vw, 0, 0, 50.0), rel=1e-12, abs=1e-12)


def _error_logged(inst, *words):
    return any(status >= 3 and all(w in m for w in words) for status, _, m in inst.messages)


def test_nan_input_is_an_error(fmu):
    with FmuInstance(fmu) as inst:
        inst.initialize()
        with pytest.raises(FMICallException) as info:
            inst.set({"z_wire": float("nan")})
        assert info.value.status == 3
        assert _error_logged(inst, "z_wire", "not finite")
        with pytest.raises(FMICallException):     # the instance is in the error state now
            inst.do_step(0.0, 1e-3)
        inst.reset()                              # ... and usable again after reset
        inst.initialize()
        inst.do_step(0.0, 1e-3)
        assert inst.get("F_contact") == [120.0]


@pytest.mark.parametrize("name, value, words", [
    ("m_2", -1.0, ("m_2", "mass must be > 0")),
    ("k_2", 0.0, ("k_2", "base")),
    ("n_masses", 4, ("n_masses", "1 .. 3")),
    ("internal_step", 0.0, ("internal_step", "> 0")),
    ("beta", 0.7, ("beta",)),
])
def test_bad_parameter_fails_at_exit_initialization(fmu, name, value, words):
    with FmuInstance(fmu) as inst:
        inst.set({name: value})
        inst.initialize(exit=False)
        with pytest.raises(FMICallException):
            inst.exit_initialization()
        assert _error_logged(inst, *words), inst.messages


def test_call_sequence_errors(fmu):
    with FmuInstance(fmu) as inst:
        with pytest.raises(FMICallException):
            inst.do_step(0.0, 1e-3)                # before initialization
        assert _error_logged(inst, "DoStep", "must not be called in state")
        inst.reset()
        inst.initialize()
        with pytest.raises(FMICallException):
            inst.set({"m_1": 3.0})                 # fixed parameter after initialization
        assert _error_logged(inst, "m_1", "cannot be set")
        inst.reset()
        inst.initialize()
        with pytest.raises(FMICallException):
            inst.do_step(0.5, 1e-3)                # not the current communication point
        assert _error_logged(inst, "currentCommunicationPoint")
        inst.reset()
        inst.initialize()
        with pytest.raises(FMICallException):
            inst.do_step(0.0, -1e-3)
        inst.reset()
        inst.initialize()
        with pytest.raises(FMICallException):
            inst.fmu.getReal([999]) if inst.version == 2 else inst.fmu.getFloat64([999])
        assert _error_logged(inst, "999", "does not exist")


def test_long_passage_stays_finite(fmu):
    """A 2 s passage at 1 ms steps stays finite and fast."""
    with FmuInstance(fmu) as inst:
        inst.initialize(inputs={"speed": 83.3})
        rows = drive(inst, 2000, 1e-3, speed=83.3)
    assert all(math.isfinite(r[0]) and r[0] >= 0.0 for r in rows)


def test_build_with_sanitizer_runs_in_python(tmp_path):
    """The ASan/UBSan build driven from Python (libasan preloaded in a subprocess, fmpy's FMI 2
    host allocator pointed at the interposed calloc/free: fmu_helpers.run_python_sanitized)."""
    require_libasan()               # before the build: a missing runtime fails with the hint
    fmu = build_fmu("pantograph", tmp_path, 2, sanitize=True)
    script = f"""
import math
from fmpy.fmi1 import FMICallException
from cosim.host import FmuInstance
for trial in range(2):
    with FmuInstance({str(fmu)!r}) as inst:
        inst.initialize(inputs={{"speed": 80.0}})
        t = 0.0
        for i in range(500):
            inst.set({{"z_wire": 0.02 * math.sin(20 * t)}})
            inst.do_step(t, 1e-3)
            t += 1e-3
        s = inst.get_state(); data = inst.serialize(s); inst.set_state(inst.deserialize(data)); inst.free_state(s)
        try:
            inst.set({{"z_wire": float("nan")}})
        except FMICallException:
            pass
        inst.reset()
        inst.set({{"m_1": -1.0}})
        try:
            inst.initialize()
        except FMICallException:
            pass
print({SANITIZER_OK!r})
"""
    run_python_sanitized(script, timeout=120)
