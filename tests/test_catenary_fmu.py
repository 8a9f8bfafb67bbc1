"""The catenary FMU (FMI 2.0 and 3.0) against the checkers and the Python solver.

A small section (the first 3 spans of scenarios/en50318_300.toml at 0.5 m elements, 728
DOFs) is exported and built with fmu_builder.cache.build_fmus.  The FMU is driven
through fmpy (cosim.host.FmuInstance) by a prescribed contact force
F(t) = 120 + 30 sin(2π·5 t) N moving at 83.3 m/s, and compared at every step with
catenary_model.solver.CatenaryIntegrator given the same loads.

Input convention: the inputs set before doStep(t_n, H) are the loads at t_{n+1}; they are
held over the step (as CatenaryIntegrator.step applies them), and the outputs read after
the step are at x(t_{n+1}) with the local deflection under F(t_{n+1}).

The builds (FMI 2, FMI 3, an FMU with a truncated resource and, if a sanitizer test is
selected, an ASan/UBSan build) run in background threads as soon as the first test needs
one.  The sanitizer build is driven twice: from Python with libasan preloaded (the fmpy
path), and by fmu_src/tests/catenary_fmu_driver.c (a C host, so LeakSanitizer runs too).
"""
from __future__ import annotations

import math
import struct
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from catenary_model.discretise import discretise, with_droppers
from fmu_builder.cache import build_fmus
from fmu_builder.resource import system_text
from fmu_builder.build import build_fmu
from fmu_builder.catenary_fmu import ALGORITHMS, LAWS, MAX_PANTOGRAPHS, RESOURCE
from catenary_model.solver import CatenaryIntegrator, SolverError
from fmu_helpers import SANITIZER_OK, assert_fmutool_compliant, require, run_python_sanitized
from cosim.host import FmuInstance
from simulation.case import solver_options
from scenarios.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
VERSIONS = (2, 3)
H = 1e-3                 # communication step = the resource's internal step
N_STEPS = 400            # 0.4 s: the load runs from 50 m over the support at 60 m to 83 m
X0, SPEED = 50.0, 83.3
TOL_Z = 1e-9             # [m] FMU vs Python, every step


def force(t):
    return 120.0 + 30.0 * math.sin(2 * math.pi * 5.0 * t)


def position(t):
    return X0 + SPEED * t


def one_port(t):
    return [force(t)], [position(t)]


def two_ports(t):
    """Port 1 as above; port 2 moving back from 150 m with its own force."""
    return [force(t), 90.0 + 25.0 * math.sin(2 * math.pi * 3.3 * t + 1.0)], [position(t), 150.0 - 40.0 * t]


# --------------------------------------------------------------------------- system, builds

@pytest.fixture(scope="module")
def scenario():
    return load_scenario(ROOT / "scenarios" / "en50318_300.toml")


@pytest.fixture(scope="module")
def system(scenario):
    c = scenario.catenary
    return discretise(replace(c, span_lengths=c.span_lengths[:3], dropper_positions=c.dropper_positions[:3],
                              contact_presag=c.contact_presag[:3], element_length=0.5))


@pytest.fixture(scope="module")
def options(scenario):
    return solver_options(scenario)


def truncated_resource(system, options) -> bytes:
    text = system_text(system, options).encode("ascii")
    return text[: len(text) // 2]            # cut in the middle of a matrix line


@pytest.fixture(scope="module")
def builds(request, tmp_path_factory, system, options):
    """Futures of every build this module needs, started together (two at a time)."""
    out = tmp_path_factory.mktemp("catenary_fmus")
    selected = {item.name for item in request.session.items if getattr(item, "module", None) is not None
                and item.module.__name__ == __name__}
    pool = ThreadPoolExecutor(max_workers=2)
    jobs = {v: pool.submit(build_fmus, system, options, out / f"fmi{v}", v) for v in VERSIONS}
    if any("sanitizer" in name for name in selected):
        # The builder's own sanitizer flags (-O1), as the fuzzer's builds (scripts/fuzz_fmus.py,
        # tests/test_fuzz_fmus.py): the kernel's instrumented objects are compiled once per run
        # into the object cache (fmu_builder/objects.py) and shared, where an -O0 build of our
        # own compiled them a second time.
        jobs["asan"] = pool.submit(build_fmu, "catenary", out / "asan", 2,
                                   resources={RESOURCE: system_text(system, options).encode("ascii")},
                                   sanitize=True)
    if any("resource" in name for name in selected):
        jobs["truncated"] = pool.submit(build_fmu, "catenary", out / "truncated", 2,
                                        resources={RESOURCE: truncated_resource(system, options)})
    yield jobs
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.fixture(scope="module")
def fmus(builds):
    return {v: builds[v].result()[0] for v in VERSIONS}


@pytest.fixture(params=VERSIONS, ids=lambda v: f"fmi{v}")
def fmu(request, fmus):
    return fmus[request.param]


# --------------------------------------------------------------------------- drivers

def output_names(n_ports: int, n_supports: int) -> list[str]:
    return ([f"z_wire_{j}" for j in range(1, n_ports + 1)] + [f"v_wire_{j}" for j in range(1, n_ports + 1)]
            + [f"uplift_support_{k}" for k in range(1, n_supports + 1)] + ["iterations", "slack_droppers"])


def lookahead_output_names(n_ports: int) -> list[str]:
    """The look-ahead outputs of the compliance coupling (tests/test_exact_coupling.py)."""
    r = range(1, n_ports + 1)
    return (["lookahead_available"] + [f"z_wire_next_{j}" for j in r] + [f"v_wire_next_{j}" for j in r]
            + [f"compliance_{j}_{k}" for j in r for k in r]
            + [f"velocity_compliance_{j}_{k}" for j in r for k in r])


def contact_solve_output_names(n_ports: int) -> list[str]:
    """The wire's law of the coming step for the pantographs (tests/test_plain_importer.py)."""
    r = range(1, n_ports + 1)
    return ([f"{v}_{j}" for v in ("z_wire_free", "v_wire_free", "wire_compliance", "wire_velocity_compliance",
                                  "F_wire") for j in r] + ["wire_law_time"])


def fmu_parameters(algorithm="MK", law="continuous", kappa=0.01, n_ports=1, **extra) -> dict:
    return {"n_pantographs": n_ports, "algorithm": ALGORITHMS.index(algorithm),
            "dropper_law": LAWS.index(law), "kappa": kappa, **extra}


def inputs(loads, t) -> dict:
    F, x = loads(t)
    values = {f"F_contact_{j + 1}": f for j, f in enumerate(F)}
    values.update({f"x_{j + 1}": xj for j, xj in enumerate(x)})
    return values


def start(inst, loads, **params):
    """Parameters, then the inputs at t = 0 in initialization mode (static start under them)."""
    params.setdefault("n_ports", len(loads(0.0)[0]))
    inst.initialize(parameters=fmu_parameters(**params), inputs=inputs(loads, 0.0))


def drive(inst, loads, steps, t0=0.0, n_supports=2):
    """doStep over the communication steps `steps` from t0 with the loads at the end of
    each step; one row of outputs (output_names) per step."""
    names = output_names(len(loads(0.0)[0]), n_supports)
    rows, t = [], t0
    for dt in steps:
        inst.set(inputs(loads, t + dt))
        inst.do_step(t, dt)
        t += dt
        rows.append(inst.get(*names))
    return np.array(rows, dtype=float)


def python_run(system, options, loads, steps, kappa=None, law=None, **opts):
    """The same history through CatenaryIntegrator: static start, then step(dt, F, x)."""
    ci = CatenaryIntegrator(with_droppers(system, kappa, law), replace(options, **opts))
    ci.static(*loads(0.0))
    rows, t = [], 0.0
    for dt in steps:
        t += dt
        F, x = loads(t)
        ci.step(dt, F, x)
        zv = [ci.wire_displacement(xj, fj) for fj, xj in zip(F, x)]
        rows.append([z for z, _ in zv] + [v for _, v in zv] + list(ci.support_uplift())
                    + [ci.last_iterations, int(ci.slack.sum())])
    return np.array(rows, dtype=float)


def compare(fmu_rows, py_rows, n_ports, n_supports=2):
    P, S = n_ports, n_supports
    assert fmu_rows.shape == py_rows.shape
    dz = np.max(np.abs(fmu_rows[:, :P] - py_rows[:, :P]))
    assert dz <= TOL_Z, f"max |z_wire FMU - Python| = {dz:.3e} m"
    du = np.max(np.abs(fmu_rows[:, 2 * P:2 * P + S] - py_rows[:, 2 * P:2 * P + S]))
    assert du <= TOL_Z, f"max |uplift FMU - Python| = {du:.3e} m"
    dv = np.max(np.abs(fmu_rows[:, P:2 * P] - py_rows[:, P:2 * P]))
    assert dv <= 1e-6, f"max |v_wire FMU - Python| = {dv:.3e} m/s"
    # iteration and slack counts: equal except where a near-tie slack decision differs
    assert np.mean(fmu_rows[:, -2] == py_rows[:, -2]) >= 0.99
    assert np.mean(fmu_rows[:, -1] == py_rows[:, -1]) >= 0.99
    return dz


def run_fmu(path, loads, steps, **params):
    with FmuInstance(path) as inst:
        start(inst, loads, **params)
        return drive(inst, loads, steps)


def status_logged(inst_or_messages, status, *words):
    messages = inst_or_messages.messages if hasattr(inst_or_messages, "messages") else inst_or_messages
    return any(s == status and all(w in m for w in words) for s, _, m in messages)


# --------------------------------------------------------------------------- checkers

def test_validate_fmu(fmu):
    assert validate_fmu(str(fmu)) == []


def test_fmutool_check(fmu):
    assert_fmutool_compliant(fmu)


def test_model_description(fmus, system, options):
    from fmpy import read_model_description
    for v, path in fmus.items():
        md = read_model_description(str(path))
        names = [x.name for x in md.modelVariables]
        assert [n for n in names if n.startswith("uplift_support_")] == ["uplift_support_1", "uplift_support_2"]
        assert len(system.support_x) == 2
        by_name = {x.name: x for x in md.modelVariables}
        assert float(by_name["internal_step"].start) == options.h
        assert float(by_name["kappa"].start) == system.design.droppers.kappa
        assert "[0, 180] m" in by_name["x_1"].description
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        assert {o.variable.name for o in md.outputs} == set(output_names(4, 2) + lookahead_output_names(4)
                                                           + contact_solve_output_names(4))
        with zipfile.ZipFile(path) as zf:
            assert zf.read(f"resources/{RESOURCE}").decode() == system_text(system, options)


# --------------------------------------------------------------------------- numbers

@pytest.mark.parametrize("kappa", [0.01, 0.0])
@pytest.mark.parametrize("law", ["continuous", "paper"])
@pytest.mark.parametrize("algorithm", ["MK", "MI"])
def test_moving_force_matches_python(fmus, system, options, algorithm, law, kappa):
    steps = [H] * N_STEPS
    py = python_run(system, options, one_port, steps, algorithm=algorithm, law=law, kappa=kappa)
    assert py[:, -1].max() > 0, "the history should slacken droppers"
    assert np.ptp(py[:, 2]) > 1e-3, "support 1 (x = 60 m) should be lifted as the load passes"
    out = {v: run_fmu(path, one_port, steps, algorithm=algorithm, law=law, kappa=kappa) for v, path in fmus.items()}
    for v in VERSIONS:
        compare(out[v], py, 1)
    assert np.array_equal(out[2], out[3]), "FMI 3 must give FMI 2's numbers bit for bit"


@pytest.mark.parametrize("algorithm, law, kappa", [("MK", "continuous", 0.01), ("MI", "paper", 0.0)])
def test_two_pantographs_match_python(fmus, system, options, algorithm, law, kappa):
    steps = [H] * N_STEPS
    py = python_run(system, options, two_ports, steps, algorithm=algorithm, law=law, kappa=kappa)
    out = {v: run_fmu(path, two_ports, steps, algorithm=algorithm, law=law, kappa=kappa, n_ports=2)
           for v, path in fmus.items()}
    for v in VERSIONS:
        compare(out[v], py, 2)
    assert np.array_equal(out[2], out[3])
    # the second port really acts: the same run without it differs at port 1
    alone = python_run(system, options, one_port, steps, algorithm=algorithm, law=law, kappa=kappa)
    assert np.max(np.abs(alone[:, 0] - py[:, 0])) > 1e-5


# Communication steps that are not multiples of h = 1 ms (a shorter last sub-step), or
# shorter than h (only the short sub-step).
RAGGED = [2.5e-3, 1e-3, 7e-4, 3e-3, 1.3e-3, 1.05e-3, 4e-3, 2e-3] * 12


@pytest.mark.parametrize("algorithm", ["MK", "MI"])
def test_ragged_communication_steps_match_python(fmus, system, options, algorithm):
    py = python_run(system, options, one_port, RAGGED, algorithm=algorithm, kappa=0.01)
    assert py[:, -1].max() > 0
    out = {v: run_fmu(path, one_port, RAGGED, algorithm=algorithm, kappa=0.01) for v, path in fmus.items()}
    for v in VERSIONS:
        compare(out[v], py, 1)
    assert np.array_equal(out[2], out[3])


@pytest.mark.parametrize("internal_step", [4e-4, 2.5e-3])
def test_internal_step_parameter_matches_python(fmus, system, options, internal_step):
    """internal_step other than the resource's default: H = 1 ms is 2 steps of 0.4 ms and a
    0.2 ms rest, or (h > H) one short step per doStep."""
    steps = [H] * 200
    py = python_run(system, options, one_port, steps, h=internal_step, kappa=0.0)
    out = {v: run_fmu(path, one_port, steps, kappa=0.0, internal_step=internal_step) for v, path in fmus.items()}
    for v in VERSIONS:
        compare(out[v], py, 1)
    assert np.array_equal(out[2], out[3])


def test_initialization_mode_outputs_are_the_static_solution(fmu, system, options):
    """In initialization mode the outputs follow the inputs (static solve on demand)."""
    with FmuInstance(fmu) as inst:
        inst.initialize(parameters=fmu_parameters(), exit=False)
        for F, x in ((120.0, 30.0), (150.0, 75.25), (0.0, 100.0)):
            inst.set({"F_contact_1": F, "x_1": x})
            ci = CatenaryIntegrator(system, options)
            ci.static([F], [x])
            z, uplift = inst.get("z_wire_1", "uplift_support_2")
            assert abs(z - ci.wire_displacement(x, F)[0]) <= TOL_Z
            assert abs(uplift - ci.support_uplift()[1]) <= TOL_Z
        inst.exit_initialization()            # state = the static solution for the last inputs
        assert inst.get("z_wire_1", "v_wire_1") == pytest.approx([ci.wire_displacement(100.0, 0.0)[0], 0.0],
                                                                abs=TOL_Z)


# --------------------------------------------------------------------------- FMU state

def test_get_set_state_bit_identical(fmu):
    steps = [H] * 150
    with FmuInstance(fmu) as inst:
        start(inst, two_ports, kappa=0.0, n_ports=2)
        drive(inst, two_ports, steps)
        state = inst.get_state()
        first = drive(inst, two_ports, steps, t0=0.15)
        assert first[:, -1].max() > 0
        inst.set_state(state)
        again = drive(inst, two_ports, steps, t0=0.15)
        inst.set_state(inst.deserialize(inst.serialize(state)))      # serialized round trip too
        third = drive(inst, two_ports, steps, t0=0.15)
        inst.free_state(state)
    assert np.array_equal(first, again) and np.array_equal(first, third)


def test_serialize_into_other_instance(fmu, tmp_path):
    shared = tmp_path / "shared"
    steps = [H] * 150
    with FmuInstance(fmu, "a", unzip_dir=shared) as a, FmuInstance(fmu, "b", unzip_dir=shared) as b:
        start(a, two_ports, algorithm="MI", law="paper", kappa=0.0, n_ports=2)
        drive(a, two_ports, steps)
        data = a.serialize(a.get_state())
        reference = drive(a, two_ports, steps, t0=0.15)
        # b is only instantiated (other parameters): the state carries parameters and inputs
        b.set_state(b.deserialize(data))
        assert b.get("n_pantographs", "algorithm", "dropper_law", "kappa") == [2, 1, 1, 0.0]
        assert np.array_equal(drive(b, two_ports, steps, t0=0.15), reference)


# Layout of the catenary's part of an FMU state (fmu_src/catenary/model.c, model_state_save):
# CatenaryValues (4 ints, 5 doubles, F and x of MAX_PANTOGRAPHS ports), int has_state,
# cat_params made_with (n_loads at byte 52), then the kernel state; after the layer's header.
STATE_HEADER = 80
# CatenaryValues: 5 ints (padded to 24 bytes), 5 doubles, F, x and the contact_solve inputs
# (F0, Fdz, Fdv, law_t, speed, Fs0, Fsdz) per port
VALUES_SIZE = 24 + 8 * (5 + 9 * MAX_PANTOGRAPHS)
CONTACT_SOLVE_SIZE = 8 * 3 * MAX_PANTOGRAPHS + 8     # ContactSolveState, after the last valid loads
N_LOADS_AT = STATE_HEADER + VALUES_SIZE + 4 + 52


def test_corrupt_serialized_state_is_rejected(fmu):
    """Truncated or foreign bytes are refused by the layer; a state whose (checksum-free)
    model image says it has more loads than the FMU has ports is refused too, instead of
    letting the next doStep read past the input arrays."""
    with FmuInstance(fmu) as inst:
        start(inst, two_ports, n_ports=2)
        drive(inst, two_ports, [H] * 10)
        data = inst.serialize(inst.get_state())
        assert struct.unpack_from("<iii", data, STATE_HEADER)[0] == 2, "state layout changed"
        assert struct.unpack_from("<i", data, STATE_HEADER + VALUES_SIZE)[0] == 1, "state layout changed"
        assert struct.unpack_from("<i", data, N_LOADS_AT)[0] == 2, "state layout changed"
        reference = drive(inst, two_ports, [H] * 10, t0=0.01)
        for bad in (data[:-8], b"\xff" + data[1:]):
            with pytest.raises(FMICallException) as info:
                inst.set_state(inst.deserialize(bad))
            assert info.value.status == 3
            assert status_logged(inst, 3, "cannot use the FMU state"), inst.messages
            inst.reset()
        for loads in (60, MAX_PANTOGRAPHS + 1, -1):
            forged = bytearray(data)
            struct.pack_into("<i", forged, N_LOADS_AT, loads)
            with pytest.raises(FMICallException) as info:
                inst.set_state(inst.deserialize(bytes(forged)))
            assert info.value.status == 3, loads
            assert status_logged(inst, 3, "FMU state"), inst.messages
            inst.reset()
        # a forged port count in the values (99 pantographs) is refused, with the reason: the
        # restore checks the parameters it carries (measured: Error, "n_pantographs = 99: must be
        # 1 .. 4 (compiled maximum)", in FMI 2 and 3)
        forged = bytearray(data)
        struct.pack_into("<i", forged, STATE_HEADER, 99)
        with pytest.raises(FMICallException) as info:
            inst.set_state(inst.deserialize(bytes(forged)))
        assert info.value.status == 3
        assert status_logged(inst, 3, "n_pantographs = 99: must be 1 .. 4"), inst.messages
        inst.reset()
        inst.set_state(inst.deserialize(data))       # the genuine state still works
        assert np.array_equal(drive(inst, two_ports, [H] * 10, t0=0.01), reference)


# The kernel's state (fmu_src/catenary/state.c) follows cat_params (56 bytes) and the last
# valid loads (int have_good, good_F[4], good_x[4]): magic, version, 8 ints, 6 doubles (t at
# index 4), 3 int64 counters, n_droppers int32 slack entries, then q, u_prev, w_prev, u_cur,
# w_cur (n_dof doubles each, natural order).
KERNEL_AT = N_LOADS_AT + 4 + 4 + 2 * 4 * 8 + CONTACT_SOLVE_SIZE
KERNEL_T_AT = KERNEL_AT + 8 + 32 + 4 * 8
KERNEL_COUNTERS_AT = KERNEL_AT + 8 + 32 + 48
KERNEL_SLACK_AT = KERNEL_COUNTERS_AT + 24


def test_corrupt_kernel_payload_is_rejected(fmu, system):
    """A state whose header is genuine but whose payload is not (a NaN or Inf in q or a
    history vector, a non-finite time, a slack set out of range or out of order, negative
    counters) is refused by the kernel with a message naming the problem, and the instance
    keeps the state it had: the outputs read in the error mode are those of that state, its
    serialized state is unchanged (FMI 2; FMI 3 allows no getFMUState in the error mode)
    and, after restoring a genuine state, it continues bit for bit."""
    n, nd = system.n_dof, len(system.dropper_dof_m)
    q_at = KERNEL_SLACK_AT + 4 * nd
    with FmuInstance(fmu) as inst:
        start(inst, two_ports, kappa=0.0, n_ports=2)
        drive(inst, two_ports, [H] * 170)                        # two droppers slack
        data = inst.serialize(inst.get_state())                  # state A (t = 0.17 s)
        assert data[KERNEL_AT:KERNEL_AT + 4] == b"CATS", "state layout changed"
        assert struct.unpack_from("<d", data, KERNEL_T_AT)[0] == pytest.approx(0.17), "state layout changed"
        slack = struct.unpack_from(f"<{nd}i", data, KERNEL_SLACK_AT)
        n_slack = struct.unpack_from("<i", data, KERNEL_AT + 8 + 20)[0]
        assert n_slack >= 2 and list(slack[:n_slack]) == sorted(slack[:n_slack]), "state layout changed"
        drive(inst, two_ports, [H] * 10, t0=0.17)
        current = inst.get_state()                               # state B (t = 0.18 s)
        names = output_names(2, 2)
        outputs = inst.get(*names)
        reference = drive(inst, two_ports, [H] * 10, t0=0.18)
        inst.set_state(current)
        cases = [
            ("<d", q_at, math.nan, "q[0] = nan is not finite"),
            ("<d", q_at + 8 * (n - 1), math.inf, f"q[{n - 1}] = inf is not finite"),
            ("<d", q_at + 8 * (1 * n + 5), math.nan, "u_prev[5] = nan"),
            ("<d", q_at + 8 * (4 * n + 7), -math.inf, "w_cur[7] = -inf"),
            ("<d", KERNEL_T_AT, math.nan, "time t = nan is not finite"),
            ("<i", KERNEL_SLACK_AT + 4 * (n_slack - 1), nd, "corrupt slack set"),
            ("<i", KERNEL_SLACK_AT, slack[1], "corrupt slack set"),           # not ascending
            ("<i", KERNEL_SLACK_AT + 4 * n_slack, 3, "corrupt slack set"),    # unused entry set
            ("<i", KERNEL_AT + 8 + 20, nd + 1, "slack droppers"),
            ("<q", KERNEL_COUNTERS_AT, -1, "iteration counters"),
        ]
        for fmt, at, value, words in cases:
            forged = bytearray(data)
            struct.pack_into(fmt, forged, at, value)
            inst.messages.clear()
            with pytest.raises(FMICallException) as info:
                inst.set_state(inst.deserialize(bytes(forged)))
            assert info.value.status == 3, words
            assert status_logged(inst, 3, "FMU state", words), (words, inst.messages[-3:])
            assert inst.get(*names) == outputs, words      # (a state cannot be taken in the error state)
        inst.set_state(current)                       # leaves the error mode, state B
        assert np.array_equal(drive(inst, two_ports, [H] * 10, t0=0.18), reference)
        inst.free_state(current)


def test_two_instances_do_not_disturb_each_other(fmu, tmp_path):
    """Two instances in one loaded library, driven differently and interleaved, each give
    its solo run bit for bit; an error in one leaves the other alone."""
    steps = [H] * 200
    pa = dict(algorithm="MK", law="continuous", kappa=0.01)
    pb = dict(algorithm="MI", law="paper", kappa=0.0, n_ports=2)
    solo_a = run_fmu(fmu, one_port, steps, **pa)
    solo_b = run_fmu(fmu, two_ports, steps + [H] * 50, **pb)
    shared = tmp_path / "shared"
    rows_a, rows_b = [], []
    with FmuInstance(fmu, "a", unzip_dir=shared) as a, FmuInstance(fmu, "b", unzip_dir=shared) as b:
        start(a, one_port, **pa)
        start(b, two_ports, **pb)
        t = 0.0
        for dt in steps:
            rows_a.append(drive(a, one_port, [dt], t0=t)[0])
            rows_b.append(drive(b, two_ports, [dt], t0=t)[0])
            t += dt
        with pytest.raises(FMICallException):
            a.set({"F_contact_1": float("nan")})           # a is in the error state now ...
        rows_b.extend(drive(b, two_ports, [H] * 50, t0=t))  # ... b carries on
    assert np.array_equal(np.array(rows_a), solo_a)
    assert np.array_equal(np.array(rows_b), solo_b)


# --------------------------------------------------------------------------- bad use

@pytest.mark.parametrize("name, value", [("F_contact_1", float("nan")), ("x_1", float("inf")),
                                         ("F_contact_2", float("-inf"))])
def test_nonfinite_input_is_an_error(fmu, name, value):
    with FmuInstance(fmu) as inst:
        start(inst, one_port)
        drive(inst, one_port, [H] * 5)
        with pytest.raises(FMICallException) as info:
            inst.set({name: value})
        assert info.value.status == 3
        assert status_logged(inst, 3, name, "not finite"), inst.messages
        with pytest.raises(FMICallException):        # the instance is in the error state
            inst.do_step(5 * H, H)
        inst.reset()                                  # ... and usable again after reset
        start(inst, one_port)
        assert np.all(np.isfinite(drive(inst, one_port, [H] * 5)))


def test_position_outside_the_section(fmu):
    """At initialization: Error.  In a step: Discard with the state as before the step, so
    the importer can restore and carry on.  Unused ports are not checked."""
    with FmuInstance(fmu) as inst:
        inst.initialize(parameters=fmu_parameters(), inputs={"F_contact_1": 120.0, "x_1": -0.5}, exit=False)
        with pytest.raises(FMICallException) as info:
            inst.exit_initialization()
        assert info.value.status == 3
        assert status_logged(inst, 3, "x_1 = -0.5", "outside the contact wire [0, 180] m"), inst.messages

    with FmuInstance(fmu) as inst:
        start(inst, two_ports, n_ports=2)
        inst.set({"x_3": 1e6, "F_contact_3": 1e3})       # port 3 is not used: ignored
        drive(inst, two_ports, [H] * 20)
        state = inst.get_state()
        before = inst.get(*output_names(2, 2))
        reference = drive(inst, two_ports, [H] * 30, t0=0.02)
        for name, x in (("x_1", 180.0 + 1e-9), ("x_2", -3.0)):
            inst.set_state(state)
            inst.set({**inputs(two_ports, 0.021), name: x})
            with pytest.raises(FMICallException) as info:
                inst.do_step(0.02, H)
            assert info.value.status == 2, name
            assert status_logged(inst, 2, name, "outside the contact wire"), inst.messages
            if inst.version == 3:                        # FMI 3: still in Step Mode, outputs readable
                inst.set({name: inputs(two_ports, 0.021)[name]})
                assert inst.get("uplift_support_1", "iterations") == [before[4], before[6]]
        inst.set_state(state)
        assert np.array_equal(drive(inst, two_ports, [H] * 30, t0=0.02), reference)
        # the section ends themselves are on the wire
        inst.set({"x_1": 180.0, "x_2": 0.0})
        inst.do_step(0.05, H)


@pytest.mark.parametrize("name, value, words", [
    ("kappa", 1.5, ("kappa = 1.5", "[0, 1]")),
    ("kappa", -0.1, ("kappa = -0.1", "[0, 1]")),
    ("internal_step", -1e-3, ("internal_step = -0.001", "> 0")),
    ("internal_step", 0.0, ("internal_step = 0", "> 0")),
    ("n_pantographs", 5, ("n_pantographs = 5", "1 .. 4")),
    ("n_pantographs", 0, ("n_pantographs = 0", "1 .. 4")),
    ("dropper_law", 2, ("dropper_law = 2",)),
    ("algorithm", -1, ("algorithm = -1",)),
    ("beta", 0.75, ("beta = 0.75",)),
    ("gamma", 1.5, ("gamma = 1.5",)),
    ("tolerance", 0.0, ("tolerance = 0",)),
    ("max_iterations", 0, ("max_iterations = 0", ">= 1")),
])
def test_bad_parameter_is_rejected(fmu, name, value, words):
    """Rejected when set or, at the latest, at exitInitializationMode (with the variable,
    its value and the allowed range in the message); reset makes the instance usable."""
    with FmuInstance(fmu) as inst:
        try:
            inst.set({name: value})
        except FMICallException as e:
            assert e.status == 3
        else:
            inst.initialize(inputs=inputs(one_port, 0.0), exit=False)
            with pytest.raises(FMICallException) as info:
                inst.exit_initialization()
            assert info.value.status == 3
        assert status_logged(inst, 3, *words), inst.messages
        with pytest.raises(FMICallException):
            inst.do_step(0.0, H)
        inst.reset()
        start(inst, one_port)
        drive(inst, one_port, [H] * 3)


def test_bad_parameter_in_initialization_mode_output(fmu):
    """Reading an output in initialization mode solves the statics: with a bad parameter
    that is an error with the reason, not a crash."""
    with FmuInstance(fmu) as inst:
        inst.initialize(parameters=fmu_parameters(kappa=1.5), inputs=inputs(one_port, 0.0), exit=False)
        with pytest.raises(FMICallException) as info:
            inst.get("z_wire_1")
        assert info.value.status == 3
        assert status_logged(inst, 3, "kappa = 1.5"), inst.messages


@pytest.mark.parametrize("name, value", [("kappa", 0.5), ("n_pantographs", 1), ("internal_step", 2e-3),
                                         ("algorithm", 1)])
def test_fixed_parameter_cannot_change_after_initialization(fmu, name, value):
    with FmuInstance(fmu) as inst:
        start(inst, two_ports, n_ports=2)
        drive(inst, two_ports, [H] * 3)
        assert inst.get("z_wire_3", "v_wire_3", "z_wire_4") == [0.0, 0.0, 0.0]     # unused ports
        with pytest.raises(FMICallException) as info:
            inst.set({name: value})
        assert info.value.status == 3
        assert status_logged(inst, 3, f"'{name}'", "cannot be set"), inst.messages


def test_do_step_before_initialization(fmu):
    with FmuInstance(fmu) as inst:
        with pytest.raises(FMICallException) as info:
            inst.do_step(0.0, H)
        assert info.value.status == 3
        assert status_logged(inst, 3, "oStep", "must not be called in state"), inst.messages
        inst.reset()
        inst.initialize(inputs=inputs(one_port, 0.0), exit=False)
        with pytest.raises(FMICallException):                # in initialization mode
            inst.do_step(0.0, H)
        inst.reset()
        start(inst, one_port)
        drive(inst, one_port, [H])


@pytest.mark.parametrize("algorithm", ["MK", "MI"])
def test_nonconvergence_is_a_discard(fmu, system, options, algorithm):
    """max_iterations = 1 fails at the first step whose slack set changes: Discard, a
    message naming the iterations, and the model state exactly as before the step; the
    Python solver fails at the same step."""
    steps = [H] * N_STEPS
    ci = CatenaryIntegrator(with_droppers(system, kappa=0.0), replace(options, algorithm=algorithm, max_iterations=1))
    ci.static(*one_port(0.0))
    failing = None
    for k, dt in enumerate(steps):
        try:
            ci.step(dt, *one_port((k + 1) * dt))
        except SolverError:
            failing = k
            break
    assert failing is not None and failing > 0
    with FmuInstance(fmu) as inst:
        start(inst, one_port, algorithm=algorithm, kappa=0.0, max_iterations=1)
        drive(inst, one_port, steps[:failing])
        names = output_names(1, 2)
        t = sum(steps[:failing])                 # the FMU's clock (drive adds up the steps)
        inst.set(inputs(one_port, t + H))
        before_out = inst.get(*names)
        before = inst.serialize(inst.get_state())
        with pytest.raises(FMICallException) as info:
            inst.do_step(t, H)
        assert info.value.status == 2
        assert status_logged(inst, 2, "doStep", "after 1 iterations"), inst.messages
        after = inst.serialize(inst.get_state())
        assert inst.get(*names) == before_out
        # ... and that is the Python integrator's state, unchanged by its failed step
        assert abs(before_out[0] - ci.wire_displacement(position(t + H), force(t + H))[0]) <= TOL_Z
    model_part = struct.unpack_from("<Q", before, 24)[0]      # StateHeader.model_size
    assert len(before) == len(after) and model_part < len(before)
    assert before[-model_part:] == after[-model_part:], "a discarded step must not change the model state"
    if inst.version == 3:
        assert before == after                                  # FMI 3: nothing changed at all


@pytest.mark.parametrize("case", ["truncated_build", "missing", "corrupt_digit", "cut_file", "other_system"])
def test_resource_problem_fails_instantiate_cleanly(builds, fmus, scenario, options, tmp_path, case):
    """A missing or corrupt resources/catenary_system.txt: instantiate fails with a message
    (the loader names the line); nothing is left behind, a good instance still works."""
    messages = []
    log = lambda status, category, message: messages.append((status, category, message))  # noqa: E731
    for v in VERSIONS:
        messages.clear()
        if case == "truncated_build":
            if v == 3:
                continue
            path = builds["truncated"].result()
            root = None
        else:
            path = fmus[v]
            root = tmp_path / f"u{v}"
            with zipfile.ZipFile(path) as zf:
                zf.extractall(root)
            res = root / "resources" / RESOURCE
            text = res.read_text()
            if case == "missing":
                res.unlink()
            elif case == "corrupt_digit":
                lines = text.splitlines(keepends=True)
                i = next(k for k, ln in enumerate(lines) if ln.startswith("matrix M")) + 1
                lines[i] = lines[i].replace("1", "7", 1)
                res.write_text("".join(lines))
            elif case == "cut_file":
                res.write_text(text[: 2 * len(text) // 3])
            else:                                   # a valid system with one support, not two
                c = scenario.catenary
                two = discretise(replace(c, span_lengths=c.span_lengths[:2], dropper_positions=c.dropper_positions[:2],
                                         contact_presag=c.contact_presag[:2], element_length=0.5))
                res.write_text(system_text(two, options))
        with pytest.raises(Exception, match="nstantiate"):
            FmuInstance(path, unzip_dir=root, log=log)
        errors = [m for s, _, m in messages if s >= 3]
        expected = {"truncated_build": ("resource catenary_system.txt: line",),
                    "missing": ("cannot open resource file", RESOURCE),
                    "corrupt_digit": ("resource catenary_system.txt: line", "checksum mismatch"),
                    "cut_file": ("resource catenary_system.txt: line",),
                    "other_system": ("has 1 interior supports", "built with 2 uplift outputs")}[case]
        assert any(all(w in m for w in expected) for m in errors), messages
        with FmuInstance(fmus[v]) as good:             # the library is still fine
            start(good, one_port)
            drive(good, one_port, [H] * 3)


# --------------------------------------------------------------------------- sanitizers

def test_sanitizer_run_through_fmpy(builds, system, tmp_path):
    """ASan + UBSan build (FMI 2) driven from Python with libasan preloaded: a full passage
    over the 3 spans (2 161 steps) and every bad-input case above; no sanitizer report."""
    fmu = builds["asan"].result()
    n_passage = int(math.ceil(float(system.wire_x[-1]) / SPEED / H))
    script = f"""
import math, shutil, struct, zipfile
from pathlib import Path
from fmpy.fmi1 import FMICallException
from cosim.host import FmuInstance

FMU = {str(fmu)!r}
TMP = Path({str(tmp_path)!r})
H = {H!r}
F = lambda t: 120.0 + 30.0 * math.sin(2 * math.pi * 5.0 * t)
OUT = ["z_wire_1", "v_wire_1", "z_wire_2", "uplift_support_1", "uplift_support_2", "iterations", "slack_droppers"]

def expect(status, fn):
    try:
        fn()
    except FMICallException as e:
        assert e.status == status, (e.status, status)
        return
    raise AssertionError("call did not fail")

def run(inst, n, t=0.0, x0=0.0, dt=H, second=False):
    for k in range(n):
        t1 = t + dt
        values = {{"F_contact_1": F(t1), "x_1": min(x0 + 83.3 * t1, 180.0)}}
        if second:
            values.update({{"F_contact_2": 90.0, "x_2": 150.0 - 40.0 * t1}})
        inst.set(values)
        inst.do_step(t, dt)
        t = t1
        out = inst.get(*OUT)
        assert all(math.isfinite(v) for v in out), out
    return t

# a full passage, MK, kappa = 1 %
with FmuInstance(FMU) as inst:
    inst.initialize(parameters={{"n_pantographs": 1}}, inputs={{"F_contact_1": F(0.0), "x_1": 0.0}})
    run(inst, {n_passage})
# MI, kappa = 0, paper law, two ports, states, ragged steps
with FmuInstance(FMU, "a", unzip_dir=TMP / "shared") as a, FmuInstance(FMU, "b", unzip_dir=TMP / "shared") as b:
    a.initialize(parameters={{"n_pantographs": 2, "algorithm": 1, "kappa": 0.0, "dropper_law": 1}},
                 inputs={{"F_contact_1": F(0.0), "x_1": 50.0, "F_contact_2": 90.0, "x_2": 150.0}})
    t = run(a, 300, x0=50.0, second=True)
    s = a.get_state()
    data = a.serialize(s)
    b.set_state(b.deserialize(data))
    run(b, 200, t=t, x0=50.0, second=True)
    a.set_state(s)
    a.free_state(s)
    t = run(a, 20, t=t, x0=50.0, dt=2.5e-3, second=True)
    t = run(a, 20, t=t, x0=50.0, dt=7e-4, second=True)
    expect(3, lambda: b.deserialize(data[:-8]))
    # forged model images: too many loads, too many ports in the values of an initialized
    # state (both refused: the payload is checked, not only the header)
    forged = bytearray(data)
    struct.pack_into("<i", forged, {N_LOADS_AT}, 60)
    expect(3, lambda: b.set_state(b.deserialize(bytes(forged))))
    b.reset()
    forged = bytearray(data)
    struct.pack_into("<i", forged, {STATE_HEADER}, 99)
    expect(3, lambda: b.set_state(b.deserialize(bytes(forged))))
    b.reset()
    # position off the wire: Discard, then restore
    s = a.get_state()
    a.set({{"x_1": 181.0}})
    expect(2, lambda: a.do_step(t, H))
    a.set_state(s)
    a.free_state(s)
    run(a, 10, t=t, x0=50.0, second=True)
    # non-finite input: Error, then reset
    expect(3, lambda: a.set({{"F_contact_1": float("nan")}}))
    expect(3, lambda: a.set({{"x_2": float("inf")}}))
    a.reset()
# bad parameters, doStep before initialization, non-convergence
for name, value in (("kappa", 1.5), ("internal_step", -1e-3), ("n_pantographs", 5), ("beta", 0.75)):
    with FmuInstance(FMU) as inst:
        inst.set({{name: value}})
        inst.initialize(inputs={{"F_contact_1": 120.0, "x_1": 30.0}}, exit=False)
        expect(3, lambda: inst.get("z_wire_1"))
        inst.reset()
        inst.set({{name: value}})
        inst.initialize(inputs={{"F_contact_1": 120.0, "x_1": 30.0}}, exit=False)
        expect(3, inst.exit_initialization)
with FmuInstance(FMU) as inst:
    expect(3, lambda: inst.do_step(0.0, H))
    inst.reset()
    inst.initialize(parameters={{"max_iterations": 1, "kappa": 0.0}}, inputs={{"F_contact_1": F(0.0), "x_1": 50.0}})
    t, failed = 0.0, False
    for k in range(400):
        inst.set({{"F_contact_1": F(t + H), "x_1": 50.0 + 83.3 * (t + H)}})
        try:
            inst.do_step(t, H)
        except FMICallException as e:
            assert e.status == 2
            failed = True
            break
        t += H
    assert failed
    inst.get(*OUT)
# missing and truncated resource
src = TMP / "unzipped"
with zipfile.ZipFile(FMU) as zf:
    zf.extractall(src)
res = src / "resources" / "catenary_system.txt"
text = res.read_bytes()
for data in (text[: len(text) // 2], text[: len(text) - 5], b"", None):
    if data is None:
        res.unlink()
    else:
        res.write_bytes(data)
    try:
        FmuInstance(FMU, unzip_dir=src)
    except Exception as e:
        assert "nstantiate" in str(e), e
    else:
        raise AssertionError("instantiate should fail")
print({SANITIZER_OK!r})
"""
    run_python_sanitized(script, timeout=600)


def test_sanitizer_c_driver_with_leak_check(builds, system, options, tmp_path):
    """The same ASan/UBSan build under fmu_src/tests/catenary_fmu_driver.c, an instrumented
    C host, so that LeakSanitizer runs too and every byte allocated through the FMI 2
    callbacks is accounted for (failed instantiations included)."""
    from fmu_builder.build import FMU_SRC, fmi_include_dir
    cc = require("cc")
    fmu = builds["asan"].result()
    root = tmp_path / "with space"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(root)
    driver = tmp_path / "driver"
    cmd = [cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-O1", "-fsanitize=address,undefined",
           "-fno-sanitize-recover=undefined", "-DFMI_VERSION=2", f"-I{root / 'sources'}", f"-I{fmi_include_dir()}",
           str(FMU_SRC / "tests" / "catenary_fmu_driver.c"), "-o", str(driver), "-ldl", "-lm"]
    built = subprocess.run(cmd, capture_output=True, text=True)
    assert built.returncode == 0 and not built.stderr, built.stderr
    truncated = tmp_path / "truncated" / "resources"
    truncated.mkdir(parents=True)
    (truncated / RESOURCE).write_bytes(truncated_resource(system, options))
    empty = tmp_path / "empty" / "resources"
    empty.mkdir(parents=True)
    so = next((root / "binaries").glob("*/catenary.so"))
    result = subprocess.run([str(driver), str(so), (root / "resources").as_uri(), truncated.as_uri(), empty.as_uri()],
                            capture_output=True, text=True, timeout=300,
                            env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
                                 "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1", "DRIVER_VERBOSE": "1"})
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-6000:]
    assert "DRIVER OK" in result.stdout
    assert "Sanitizer" not in output and "runtime error" not in output, output[-6000:]
    # the failures were the intended ones, each with its reason
    for words in ("resource catenary_system.txt: line", "cannot open resource file", "kappa = 1.5",
                  "outside the contact wire", "not settled after 1 iterations", "is not finite"):
        assert words in output, words


def test_an_absurd_contact_force_is_refused_before_the_look_ahead_is_touched(fmu):
    """The fuzzer's finding of 2026-12-24 (seed 16430660390718673647 of the table of then):
    F_contact_1 = -1e308 made the step fail (non-finite displacements) after it had spent the
    look-ahead, whose recomputation after the Discard differed in the last digit.  doStep now
    refuses |F| > 1e6 N with Discard before anything is touched: the look-ahead read before
    and after is the same, bit for bit."""
    from fmpy.fmi1 import FMICallException
    with FmuInstance(fmu, "absurd") as inst:
        start(inst, one_port)
        drive(inst, one_port, [H] * 5)
        inst.set({"x_1": position(6 * H), "F_contact_1": force(6 * H)})
        before = inst.get("v_wire_next_1", "z_wire_next_1")
        state = inst.get_state()
        inst.set({"F_contact_1": -1e308})
        with pytest.raises(FMICallException) as e:
            inst.do_step(5 * H, H)
        assert e.value.status == 2
        assert any("F_contact_1 = -1e+308 N: not a contact force (allowed: |F| <= 1e+06 N)" in m
                   for _, _, m in inst.messages)
        inst.set_state(state)           # FMI 2 stepFailed: back to the state before the step
        assert inst.get("v_wire_next_1", "z_wire_next_1") == before
