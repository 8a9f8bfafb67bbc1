"""Error semantics and resource bounds of the catenary and pantograph FMUs (FMI 2.0 and 3.0).

* Discard as the standard intends: a discarded doStep leaves the state as it was; the
  getters then give the outputs at the last successful time (never an Error, which would
  cost the importer the instance), and the instance stays usable: FMI 3 stays in Step Mode
  (doStep with good inputs goes on), FMI 2 is in stepFailed, from where fmi2SetFMUstate
  (or reset) leads back to stepComplete.
* The internal_step bound: refused at exitInitializationMode below the stated minimum, and
  a doStep needing more than 10^6 internal steps is discarded at once, with a message
  naming the value and the bound.
* FMU states restored from importer bytes: the payload is checked (finite values,
  consistent sizes and parameters), not only the header.

The catenary is a small section (2 spans of scenarios/en50318_300.toml, 2 m elements) so
that the builds and steps are fast.
"""
from __future__ import annotations

import math
import struct
import time

import pytest
from fmpy.fmi1 import FMICallException

from fmu_builder.build import build_fmu
from cosim.host import FmuInstance

VERSIONS = (2, 3)
H = 1e-3
STATE_HEADER = 80        # the layer's StateHeader (cosimulation.c)
HEADER_TIME_AT = 32      # StateHeader.time


@pytest.fixture(scope="module")
def resource():
    from fmu_helpers import load_script
    return load_script("fuzz_fmus").fuzz_resource()


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, resource):
    out = tmp_path_factory.mktemp("robustness_fmus")
    return {(m, v): build_fmu(m, out, v, resources={"catenary_system.txt": resource} if m == "catenary" else {})
            for m in ("catenary", "pantograph") for v in VERSIONS}


def status_of(call):
    try:
        call()
    except FMICallException as exc:
        return exc.status
    return 0


def logged(inst, status, *words):
    return any(s == status and all(w in m for w in words) for s, _, m in inst.messages)


CAT_OUT = ("z_wire_1", "v_wire_1", "uplift_support_1", "iterations", "slack_droppers")


def cat_start(inst, **parameters):
    inst.initialize(parameters=parameters, inputs={"F_contact_1": 120.0, "x_1": 30.0})


def cat_drive(inst, n, t=0.0, x=30.0):
    for _ in range(n):
        inst.set({"F_contact_1": 120.0, "x_1": x})
        inst.do_step(t, H)
        t += H
    return t


# ----------------------------------------------------------------------------- Discard

@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"fmi{v}")
def test_catenary_getters_after_discard_give_last_valid_values(fmus, version):
    with FmuInstance(fmus["catenary", version]) as inst:
        cat_start(inst)
        t = cat_drive(inst, 10)
        good = inst.get(*CAT_OUT)
        state = inst.get_state()
        inst.set({"x_1": 1e3})                                  # off the wire
        assert status_of(lambda: inst.do_step(t, H)) == 2
        assert logged(inst, 2, "x_1 = 1000", "outside the contact wire")
        # the getters: the values at the last successful time, a Warning saying so, no Error
        assert inst.get(*CAT_OUT) == good
        assert logged(inst, 1, "z_wire_1", "last valid position 30")
        assert not any(s >= 3 for s, _, _ in inst.messages), inst.messages
        if version == 3:
            # still in Step Mode: good inputs, and the step goes on from the same time
            cat_drive(inst, 3, t=t)
        else:
            # stepFailed: restoring a state returns to stepComplete
            inst.set_state(state)
            cat_drive(inst, 3, t=t)
    # the continuation after a discarded step and a restore is the one without it
    with FmuInstance(fmus["catenary", version]) as inst:
        cat_start(inst)
        t = cat_drive(inst, 10)
        state = inst.get_state()
        cat_drive(inst, 5, t=t)
        reference = inst.get(*CAT_OUT)
        inst.set_state(state)
        inst.set({"x_1": -5.0})
        assert status_of(lambda: inst.do_step(t, H)) == 2
        inst.set_state(state)
        cat_drive(inst, 5, t=t)
        assert inst.get(*CAT_OUT) == reference


@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"fmi{v}")
def test_catenary_output_with_input_off_the_wire_is_not_an_error(fmus, version):
    """In Step Mode an importer may set x_J off the wire and read before stepping: the
    output at the last valid position, with a Warning (the step would be discarded)."""
    with FmuInstance(fmus["catenary", version]) as inst:
        cat_start(inst)
        t = cat_drive(inst, 5)
        before = inst.get("z_wire_1", "v_wire_1")
        inst.set({"x_1": 500.0})
        assert inst.get("z_wire_1", "v_wire_1") == before
        assert logged(inst, 1, "x_1 = 500", "outside the contact wire")
        inst.set({"x_1": 30.0})
        cat_drive(inst, 2, t=t)                                   # usable, nothing was discarded


@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"fmi{v}")
def test_pantograph_discarded_step_keeps_the_state(fmus, version):
    """A communication step of 5e-324 s (a denormal) would make the Newmark coefficients
    infinite: Discard, outputs as before, instance usable."""
    names = ("F_contact", "z_head", "z_2", "v_head", "x")
    with FmuInstance(fmus["pantograph", version]) as inst:
        inst.initialize(inputs={"z_wire": 0.0, "speed": 80.0})
        t = 0.0
        for _ in range(5):
            inst.do_step(t, H)
            t += H
        before = inst.get(*names)
        state = inst.get_state()
        assert status_of(lambda: inst.do_step(t, 5e-324)) == 2
        assert logged(inst, 2, "non-finite")
        after = inst.get(*names)
        assert after == before and all(math.isfinite(v) for v in after)
        if version == 2:
            inst.set_state(state)
        inst.do_step(t, H)
        assert all(math.isfinite(v) for v in inst.get(*names))


# ----------------------------------------------------------------------------- bounds

@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"fmi{v}")
@pytest.mark.parametrize("model", ["catenary", "pantograph"])
def test_internal_step_below_minimum_is_refused_at_initialization(fmus, model, version):
    with FmuInstance(fmus[model, version]) as inst:
        inputs = {"F_contact_1": 120.0, "x_1": 30.0} if model == "catenary" else {}
        inst.initialize(parameters={"internal_step": 1e-12}, inputs=inputs, exit=False)
        t0 = time.perf_counter()
        assert status_of(inst.exit_initialization) == 3
        assert time.perf_counter() - t0 < 5.0
        assert logged(inst, 3, "internal_step = 1e-12", "below the minimum", "1e+06"), inst.messages


@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"fmi{v}")
@pytest.mark.parametrize("model", ["catenary", "pantograph"])
def test_step_needing_too_many_internal_steps_is_discarded(fmus, model, version):
    with FmuInstance(fmus[model, version]) as inst:
        inputs = {"F_contact_1": 120.0, "x_1": 30.0} if model == "catenary" else {}
        inst.initialize(parameters={"internal_step": 1e-6}, inputs=inputs)
        state = inst.get_state()
        t0 = time.perf_counter()
        assert status_of(lambda: inst.do_step(0.0, 10.0)) == 2        # 1e7 internal steps
        assert time.perf_counter() - t0 < 5.0
        assert logged(inst, 2, "communicationStepSize = 10 s", "internal_step = 1e-06 s",
                      "bound of 1e+06"), inst.messages
        if version == 2:
            inst.set_state(state)
        inst.do_step(0.0, 1e-4)                                      # 100 internal steps: fine


# ----------------------------------------------------------------------------- state payload

def _corrupt(data: bytes, offset: int, fmt: str, value) -> bytes:
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


def rejected(inst, data: bytes) -> bool:
    """deserialize (header checks) or setFMUstate (payload checks) fails with Error."""
    try:
        state = inst.deserialize(data)
    except FMICallException as exc:
        return exc.status == 3
    return status_of(lambda: inst.set_state(state)) == 3


# PantographData (fmu_src/pantograph/config.h), MAX_MASSES = 3: int n_masses (+4 padding),
# m, k, c [3], 8 parameters, 5 inputs, z, v, a [3], F, x, then M, C, K [3][3].
PAN_N_MASSES = STATE_HEADER
PAN_M1 = STATE_HEADER + 16
PAN_Z1 = STATE_HEADER + 16 + 72 + 72 + 40     # 4 ints (n_masses, contact_solve, 2 flags), m k c, 9 scalar parameters, 5 inputs
PAN_MATRIX_M = PAN_Z1 + 72 + 16


@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"fmi{v}")
def test_pantograph_state_payload_is_checked(fmus, version):
    with FmuInstance(fmus["pantograph", version]) as inst:
        inst.initialize(inputs={"z_wire": 0.0})
        inst.do_step(0.0, H)
        data = inst.serialize(inst.get_state())
        assert struct.unpack_from("<i", data, PAN_N_MASSES)[0] == inst.get("n_masses")[0]
        assert struct.unpack_from("<d", data, PAN_M1)[0] == inst.get("m_1")[0]
        assert struct.unpack_from("<d", data, PAN_Z1)[0] == inst.get("z_head")[0]
        cases = [
            (_corrupt(data, PAN_Z1, "<d", math.nan), ("non-finite",)),
            (_corrupt(data, PAN_M1, "<d", math.inf), ("non-finite",)),
            (_corrupt(data, PAN_N_MASSES, "<i", 99), ("n_masses = 99",)),
            (_corrupt(data, PAN_M1, "<d", -1.0), ("m_1 = -1",)),
            (_corrupt(data, PAN_MATRIX_M, "<d", 123.0), ("matrices do not belong",)),
            (_corrupt(data, HEADER_TIME_AT, "<d", math.nan), ("recorded times",)),
        ]
        for corrupt, words in cases:
            with FmuInstance(fmus["pantograph", version]) as other:
                assert rejected(other, corrupt), words
                assert logged(other, 3, *words), (words, other.messages)
        # the unchanged bytes are a good state
        with FmuInstance(fmus["pantograph", version]) as other:
            other.set_state(other.deserialize(data))
            other.do_step(H, H)


# the catenary's model part: CatenaryValues (4 ints, kappa, internal_step, beta, gamma,
# tolerance, F[4], x[4]), int has_state, cat_params, int have_good, good_F[4], good_x[4], kernel
CAT_KAPPA = STATE_HEADER + 24          # after 5 ints (n_pantographs, ..., contact_solve) and padding
CAT_F1 = STATE_HEADER + 24 + 40


@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"fmi{v}")
def test_catenary_state_payload_is_checked(fmus, version):
    with FmuInstance(fmus["catenary", version]) as inst:
        cat_start(inst)
        cat_drive(inst, 2)
        data = inst.serialize(inst.get_state())
        assert struct.unpack_from("<d", data, CAT_F1)[0] == 120.0
        cases = [
            (_corrupt(data, CAT_F1, "<d", math.nan), ("non-finite parameters or inputs",)),
            (_corrupt(data, CAT_KAPPA, "<d", 0.5), ("integrator parameters differ",)),
            (_corrupt(data, CAT_KAPPA, "<d", 7.0), ("kappa = 7",)),
        ]
        for corrupt, words in cases:
            with FmuInstance(fmus["catenary", version]) as other:
                assert rejected(other, corrupt), words
                assert logged(other, 3, *words), (words, other.messages)
        with FmuInstance(fmus["catenary", version]) as other:
            other.set_state(other.deserialize(data))
            cat_drive(other, 2, t=2 * H)


# ----------------------------------------------------------------------------- resource

@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"fmi{v}")
def test_directory_in_place_of_the_resource_file(fmus, version, tmp_path):
    """Instantiate fails with a message that says what is wrong (it used to report "out of
    memory (9223372036854775808 bytes requested)": ftell of a directory on ext4)."""
    import zipfile
    with zipfile.ZipFile(fmus["catenary", version]) as zf:
        zf.extractall(tmp_path)
    res = tmp_path / "resources" / "catenary_system.txt"
    res.unlink()
    res.mkdir()
    messages = []
    with pytest.raises(Exception):
        FmuInstance(fmus["catenary", version], unzip_dir=tmp_path, log=lambda *m: messages.append(m))
    assert any(s == 3 and "cannot read resource file" in m for s, _, m in messages), messages
    assert not any("out of memory" in m for _, _, m in messages), messages
