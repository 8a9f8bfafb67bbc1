"""The two-way vehicle example (simulation.vehicle, examples/vehicle/): the car-body FMU
(fmu_src/carbody/) under the pantograph, coupled by our master and by libcosim through the
SSP of the three FMUs.

* a rigid, motionless body gives today's scenario exactly (every output at every step);
* a slow sine of track irregularity moves the roof by the body's transmissibility and the
  contact force by the base spring and damper's force on that roof motion (hand calculation);
* libcosim runs the three-FMU SSP with the same result as our master (Jacobi, libcosim's
  initialisation and clock);
* the car body alone has the frequency response of a sprung mass.
"""
from __future__ import annotations

from dataclasses import replace

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from fmu_helpers import assert_fmutool_compliant

from catenary_model.discretise import discretise
from cosim.host import FmuInstance, restore_fmi2_logger
from cosim.master import PantographSpec, run_cosim_fmus
from fmu_builder.cache import cached_fmus
from fmu_builder.build import build_fmu
from fmu_builder.carbody_fmu import STATIC_LOAD
from scenarios.scenario import load_scenario
from simulation.case import end_time, solver_options
from simulation.parameters import catenary_parameters, pantograph_parameters
from simulation.vehicle import CarBody, export_vehicle_ssp, roof_response, run_with_vehicle, static_base_force

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
FIELDS = ("force", "z_head", "z_wire", "uplift", "x", "coupling_iterations", "iterations")


@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCEN / "en50318_300.toml")


@pytest.fixture(scope="module")
def carbody(tmp_path_factory):
    out = tmp_path_factory.mktemp("carbody")
    return {v: build_fmu("carbody", out, v) for v in (2, 3)}


def _fit(t, y, w):
    """Least squares y ≈ s sin(wt) + c cos(wt) + m; returns (s + ic, m)."""
    X = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (s, c, m), *_ = np.linalg.lstsq(X, y, rcond=None)
    return complex(s, c), m


# ============================================================================ the car body alone

@pytest.mark.parametrize("version", (2, 3))
def test_carbody_fmu_is_compliant(carbody, version):
    assert validate_fmu(str(carbody[version])) == []
    assert_fmutool_compliant(carbody[version])


def test_static_load_is_the_pantographs_static_base_force(sc):
    assert static_base_force(sc.pantographs[0]) == STATIC_LOAD == 120.0 + 9.81 * 22.2


@pytest.mark.parametrize("version", (2, 3))
def test_carbody_frequency_response(carbody, version):
    """1 Hz sine of 10 mm (wavelength 83.3 m at 300 km/h), constant roof load: the steady
    body motion is the sprung mass's transmissibility (k + iωc)/(k − mω² + iωc); rigid: the
    body is the track; a roof load step settles at ΔF/k lower."""
    body = CarBody()
    V, f, A = 300 / 3.6, 1.0, 0.01
    w = 2 * math.pi * f
    params = {"amplitude_1": A, "wavelength_1": V / f, "train_speed": V}
    H, n = 1e-3, 8000
    with FmuInstance(carbody[version]) as inst:
        inst.initialize(parameters=params)
        assert inst.get("z_base", "v_base", "z_track") == [0.0, pytest.approx(A * w, rel=1e-14), 0.0]
        z = np.empty(n)
        for k in range(n):
            inst.do_step(k * H, H)
            z[k] = inst.get("z_base")[0]
        x = inst.get("x")[0]
    t = (np.arange(n) + 1) * H
    late = t >= 5.0                                                # start-up decayed to e^-5
    measured, mean = _fit(t[late], z[late], w)
    expected = roof_response(body, f) * A
    assert x == pytest.approx(V * n * H, rel=1e-12)
    assert abs(measured - expected) <= 5e-3 * abs(expected)        # near resonance (|T| = 3.3)
    assert abs(mean) <= 1e-3 * abs(expected)
    with FmuInstance(carbody[version]) as inst:                    # rigid: the roof is the track
        inst.initialize(parameters={**params, "rigid": 1})
        for k in range(300):
            inst.do_step(k * H, H)
            zb, zt = inst.get("z_base", "z_track")
            assert zb == zt
    with FmuInstance(carbody[version]) as inst:                    # 1 kN more on the roof
        inst.initialize(parameters=params | {"amplitude_1": 0.0})
        inst.set({"F_base": STATIC_LOAD + 1000.0})
        for k in range(20000):
            inst.do_step(k * H, H)
        assert inst.get("z_base")[0] == pytest.approx(-1000.0 / body.stiffness, rel=1e-6)


def test_carbody_refuses_bad_parameters(carbody):
    from fmpy.fmi1 import FMICallException
    with FmuInstance(carbody[2]) as inst:
        with pytest.raises(FMICallException):
            inst.initialize(parameters={"wavelength_3": 0.0})
        assert any("wavelength_3 = 0: a wavelength must be > 0 m" in m for _, _, m in inst.messages)


FOX_GOODWIN = {"beta": 1.0 / 12.0, "gamma": 0.5, "internal_step": 2e-3}


@pytest.mark.parametrize("version", (2, 3))
def test_carbody_refuses_a_stiffness_its_step_cannot_integrate(carbody, version):
    """Fox–Goodwin (beta = 1/12) is stable for k h²/m <= 6: at 2 ms and 30 t that is
    k <= 4.5e10 N/m.  Above it the FMU refuses at initialisation with the reason (before, it
    diverged to z_base = -inf with status OK); just below it, it runs and stays finite."""
    from fmpy.fmi1 import FMICallException
    m, h = 30000.0, FOX_GOODWIN["internal_step"]
    limit = 6.0 * m / h ** 2
    with FmuInstance(carbody[version]) as inst:
        with pytest.raises(FMICallException):
            inst.initialize(parameters={**FOX_GOODWIN, "mass": m, "stiffness": 1.01 * limit})
        assert any("unstable" in msg and "stiffness <= 4.5e+10 N/m" in msg for _, _, msg in inst.messages), \
            inst.messages
    with FmuInstance(carbody[version]) as inst:
        inst.initialize(parameters={**FOX_GOODWIN, "mass": m, "stiffness": 0.99 * limit, "amplitude_1": 0.01})
        for k in range(2000):
            inst.do_step(k * h, h)
            z, v = inst.get("z_base", "v_base")
            assert math.isfinite(z) and math.isfinite(v)
        assert abs(z) < 0.1


@pytest.mark.parametrize("version", (2, 3))
def test_carbody_accepts_the_documented_stiffness_limit_itself(carbody, version):
    """k = 6 m/h² (Fox–Goodwin's documented "at most") is accepted although 1/(gamma/2 - beta)
    rounds to 6 - 1 ulp (it was refused: "k h^2 / m = 6 exceeds 1/(gamma/2 - beta) = 6"); at the
    limit the undamped scheme is neutrally stable, so 2000 steps stay finite and bounded."""
    m, h = 30000.0, FOX_GOODWIN["internal_step"]
    stiffness = 6.0 * m / h ** 2
    b, g = FOX_GOODWIN["beta"], FOX_GOODWIN["gamma"]
    assert stiffness / m * h * h > 1.0 / (g / 2.0 - b)       # the rounding that refused it
    with FmuInstance(carbody[version]) as inst:
        inst.initialize(parameters={**FOX_GOODWIN, "mass": m, "stiffness": stiffness, "amplitude_1": 0.01})
        for k in range(2000):
            inst.do_step(k * h, h)
        z, v = inst.get("z_base", "v_base")
        assert math.isfinite(z) and math.isfinite(v) and abs(z) < 0.1


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("parameters, reason", [
    ({"beta": 0.25, "gamma": 0.4}, "gamma = 0.40000000000000002: Newmark gamma must be in [0.5, 1]"),
    ({"beta": 0.6}, "beta = 0.59999999999999998: Newmark beta must be in (0, 0.5]"),
    ({"amplitude_1": 1e308}, "amplitude_1 = 1e+308: a track irregularity amplitude must be in [-1, 1] m"),
    ({"amplitude_2": 0.01, "wavelength_2": 1e-3},
     "wavelength_2 = 0.001: the wavelength of a sine with an amplitude must be in [0.01, 1e5] m"),
    ({"amplitude_1": 1.0, "wavelength_1": 0.01, "train_speed": 1e306}, "the track irregularity's rate"),
])
def test_carbody_refuses_an_unstable_scheme_or_an_absurd_track(carbody, version, parameters, reason):
    """Refused at initialisation with the reason: gamma < 1/2 (it amplified every mode, z_base
    5e69 m with OK: the fuzzer), beta > 1/2, an irregularity whose height or rate is absurd or
    overflows (amplitude 1e308 gave v_base = inf with OK)."""
    from fmpy.fmi1 import FMICallException
    with FmuInstance(carbody[version]) as inst:
        with pytest.raises(FMICallException):
            inst.initialize(parameters=parameters)
        assert any(reason in msg for _, _, msg in inst.messages), inst.messages


@pytest.mark.parametrize("version", (2, 3))
def test_carbody_never_returns_a_non_finite_output_with_ok(carbody, version):
    """A roof force at the edge of the doubles (1e308 N) overflows the state: the step that
    makes it non-finite fails with the reason; every step before returned finite outputs, and
    after the refusal the getters return the last good state (it was the inf/nan one)."""
    from fmpy.fmi1 import FMICallException
    h = 1e-3
    names = ("z_base", "v_base", "a_base", "x", "z_track")
    with FmuInstance(carbody[version]) as inst:
        inst.initialize(parameters={"amplitude_1": 0.01, "wavelength_1": 30.0})
        last = inst.get(*names)
        inst.set({"F_base": 1e308})
        with pytest.raises(FMICallException):
            for k in range(100):
                inst.do_step(k * h, h)
                last = inst.get(*names)
                assert all(math.isfinite(x) for x in last)
        assert any("no longer finite" in msg for _, _, msg in inst.messages), inst.messages
        assert inst.get(*names) == last


# ============================================================================ with the catenary

@pytest.mark.parametrize("coupling, t", [("jacobi", None), ("iterative", None), ("gauss-seidel", 1.0)])
def test_rigid_motionless_body_is_todays_scenario(sc, coupling, t):
    """A rigid body on a perfect track: every output at every step equals the run without a
    vehicle, bit for bit."""
    t_end = t or end_time(sc)
    system = discretise(sc.catenary)
    cat, pan = cached_fmus(system, solver_options(sc), 2)
    pans = [PantographSpec(p.design.name, p.start_position, sc.run.speed, pantograph_parameters(sc, p))
            for p in sc.pantographs]
    try:
        r0 = run_cosim_fmus(cat, pan, pans, catenary_parameters(sc), t_end, sc.cosim.communication_step,
                            coupling, section=(float(system.wire_x[0]), float(system.wire_x[-1])),
                            support_x=system.support_x, tolerance=sc.cosim.coupling_tolerance,
                            max_iterations=sc.cosim.max_coupling_iterations)
        r1 = run_with_vehicle(sc, CarBody(rigid=True), coupling=coupling, fmi_version=2, t_end=t_end,
                              system=system)
    finally:
        restore_fmi2_logger()
    for k in FIELDS:
        assert np.array_equal(getattr(r0, k), getattr(r1, k), equal_nan=True), k
    assert np.all(r1.details["z_base"] == 0.0)
    # and the roof carries the static force, the weight and the lower spring's change
    Fb = r1.details["F_base"][0]
    assert Fb[0] == STATIC_LOAD and 300.0 < np.nanmin(Fb) < np.nanmax(Fb) < 400.0


def test_slow_sine_changes_the_contact_force_as_the_hand_calculation(sc):
    """Track irregularity 10 mm at 0.25 Hz (wavelength 333 m at 300 km/h), sprung body:
    the roof moves by the body's transmissibility T = (k + iωc)/(k − mω² + iωc) times the
    irregularity, and at that slow frequency the frame, the head and the wire follow
    quasi-statically (the pantograph on the catenary has its first mode near 2 Hz, and the
    wire is far stiffer than the frame spring k_2 = 50 N/m): the contact force changes by
    the base spring and damper's force on the roof motion, (k_2 + iωc_2)·T·A."""
    f, A = 0.25, 0.01
    w = 2 * math.pi * f
    body = CarBody(sines=((A, sc.run.speed / f, 0.0),))
    try:
        r0 = run_with_vehicle(sc, CarBody(), coupling="jacobi", fmi_version=2)
        r1 = run_with_vehicle(sc, body, coupling="jacobi", fmi_version=2)
    finally:
        restore_fmi2_logger()
    on = np.isfinite(r1.force[0]) & (r1.t >= 2.0)            # the body's start-up has decayed
    t = r1.t[on]
    roof, _ = _fit(t, r1.details["z_base"][0][on], w)
    dF, mean = _fit(t, (r1.force[0] - r0.force[0])[on], w)
    d = sc.pantographs[0].design
    T = roof_response(body, f)
    expected = (d.stiffnesses[-1] + 1j * w * d.dampings[-1]) * T * A
    print(f"\nslow sine {f:g} Hz, {1e3 * A:g} mm: roof {1e3 * abs(roof):.4f} mm (|T|·A = {1e3 * abs(T) * A:.4f} mm), "
          f"contact force change {abs(dF):.4f} N at {math.degrees(np.angle(dF)):.1f}° (hand calculation "
          f"{abs(expected):.4f} N at {math.degrees(np.angle(expected)):.1f}°), mean change {mean:+.4f} N")
    assert abs(roof - T * A) <= 1e-3 * abs(T * A)
    assert abs(abs(dF) - abs(expected)) <= 0.05 * abs(expected)
    assert abs(np.angle(dF / expected)) <= math.radians(10.0)
    assert abs(mean) <= 0.05


def test_libcosim_runs_the_vehicle_ssp_as_our_master(sc, tmp_path):
    """The three-FMU SSP (catenary, pantograph, car body on a track of two sines) in libcosim
    against our master with libcosim's transfer order (Jacobi), initialisation and clock:
    the whole passage."""
    from fmu_helpers import libcosim_run
    body = CarBody(sines=((0.01, sc.run.speed / 0.25, 0.0), (0.002, 20.0, 1.0)))
    ssp = export_vehicle_ssp(sc, body, tmp_path / "vehicle.ssp", connections="explicit")
    t_end = end_time(sc)
    out, wall = libcosim_run(ssp, t_end, {"pantograph": ["F_contact", "x", "z_head", "F_base"],
                                          "carbody": ["z_base"], "catenary": ["z_wire_1"]})
    try:
        r = run_with_vehicle(sc, body, coupling="jacobi", fmi_version=2, initial_equilibrium=False,
                             positions="pantograph", time_grid="ns", init_rounds=3)
    finally:
        restore_fmi2_logger()
    on = np.isfinite(r.force[0, 1:])
    diffs = {"F_contact": out[("pantograph", "F_contact")][on] - r.force[0, 1:][on],
             "F_base": out[("pantograph", "F_base")][on] - r.details["F_base"][0, 1:][on],
             "z_base": out[("carbody", "z_base")] - r.details["z_base"][0, 1:],
             "z_head": out[("pantograph", "z_head")] - r.z_head[0, 1:],
             "z_wire": out[("catenary", "z_wire_1")][on] - r.z_wire[0, 1:][on],
             "x": out[("pantograph", "x")] - r.x[0, 1:]}
    worst = {k: float(np.max(np.abs(v))) for k, v in diffs.items()}
    print(f"\nlibcosim vs master, three FMUs, {len(r.t) - 1} steps: "
          + ", ".join(f"|d{k}| <= {v:.3g}" for k, v in worst.items()) + f"; libcosim {wall:.1f} s")
    assert on.sum() > 0.95 * (len(r.t) - 1)         # the pantograph is on the wire nearly all the run
    assert worst["F_contact"] <= 1e-9 and worst["F_base"] <= 1e-9
    assert max(worst["z_base"], worst["z_head"], worst["z_wire"], worst["x"]) <= 1e-12
    assert np.ptp(out[("carbody", "z_base")]) > 0.015            # the roof did move


def test_carbody_state_is_a_bit_identical_continuation(carbody):
    params = {"amplitude_1": 0.01, "wavelength_1": 60.0, "amplitude_2": 0.003, "wavelength_2": 7.0,
              "phase_2": 0.4, "internal_step": 4e-4}

    def run(inst, k0, n, h=1e-3):
        out = []
        for k in range(k0, k0 + n):
            inst.set({"F_base": STATIC_LOAD + 30.0 * math.sin(11.0 * k * h)})
            inst.do_step(k * h, h)
            out.append(inst.get("z_base", "v_base", "a_base", "x"))
        return out

    for v, fmu in carbody.items():
        with FmuInstance(fmu) as inst:
            inst.initialize(parameters=params)
            run(inst, 0, 200)
            state = inst.get_state()
            data = inst.serialize(state)
            first = run(inst, 200, 300)
            inst.set_state(inst.deserialize(data))
            again = run(inst, 200, 300)
            inst.free_state(state)
        assert first == again


def test_carbody_sanitized(tmp_path):
    """The ASan/UBSan build of the car body driven from Python: steps, state, errors, reset."""
    from fmu_helpers import SANITIZER_OK, run_python_sanitized
    fmu = build_fmu("carbody", tmp_path, 2, sanitize=True)
    run_python_sanitized(f"""
from fmpy.fmi1 import FMICallException
from cosim.host import FmuInstance
for trial in range(2):
    with FmuInstance({str(fmu)!r}) as inst:
        inst.initialize(parameters={{"amplitude_1": 0.01, "amplitude_4": 0.001, "wavelength_4": 3.0,
                                     "n_profile": 16 if trial else 0,
                                     **{{f"profile_t_{{i}}": 0.02 * (i - 1) for i in range(1, 17)}}}})
        t = 0.0
        for i in range(300):
            h = 1e-3 if i % 7 else 2.3e-3
            inst.set({{"F_base": 340.0 + i}})
            inst.do_step(t, h)
            t += h
        s = inst.get_state(); data = inst.serialize(s); inst.set_state(inst.deserialize(data)); inst.free_state(s)
        inst.reset()
        inst.set({{"rigid": 2, "n_profile": 17}})
        try:
            inst.initialize()
        except FMICallException:
            pass
print({SANITIZER_OK!r})
""")


@pytest.fixture(scope="module")
def profiled(tmp_path_factory):
    """en50318_300 with a speed profile: 250 km/h accelerating to 300 km/h at 4 s."""
    text = (SCEN / "en50318_300.toml").read_text()
    old = "speed_kmh = 300.0"
    assert old in text
    text = text.replace(old, "speed_kmh = 300.0\nspeed_profile_kmh = [[0.0, 250.0], [4.0, 300.0], [5.0, 300.0]]", 1)
    # a speed profile takes the static local deflection (the moving-load kernel is for one speed)
    old = 'local_deflection = "moving-load"'
    assert old in text
    text = text.replace(old, "local_deflection = true", 1)
    p = tmp_path_factory.mktemp("profile") / "profiled.toml"
    p.write_text(text)
    return load_scenario(p)


def test_carbody_speed_profile_is_the_scenarios_kinematics(profiled, carbody):
    """The car body's speed and position follow the scenario's profile (numerics.kinematics)."""
    from simulation.case import motions
    from simulation.vehicle import carbody_parameters
    m = motions(profiled)[0]
    params = carbody_parameters(profiled, profiled.pantographs[0], CarBody(sines=((0.005, 50.0, 0.0),)))
    H, t = 1e-3, 0.0
    with FmuInstance(carbody[2]) as inst:
        inst.initialize(parameters=params)
        for k in range(6000):
            speed, x = inst.get("speed", "x")
            assert speed == pytest.approx(m.speed_at(t), rel=1e-14)
            assert x == pytest.approx(m.position(t), rel=1e-13, abs=1e-12)
            inst.do_step(t, H if k % 5 else 1.7e-3)
            t += H if k % 5 else 1.7e-3


def test_libcosim_runs_the_vehicle_ssp_with_a_speed_profile(profiled, tmp_path):
    """The speed comes from the car body: an SSP can drive a speed profile now, and libcosim
    still equals our master."""
    from fmu_helpers import libcosim_run
    body = CarBody(sines=((0.01, 300.0, 0.0),))
    t_end = 3.0
    ssp = export_vehicle_ssp(profiled, body, tmp_path / "profiled.ssp", t_end=t_end, connections="explicit")
    out, _ = libcosim_run(ssp, t_end, {"pantograph": ["F_contact", "x", "speed"]})
    try:
        r = run_with_vehicle(profiled, body, coupling="jacobi", fmi_version=2, t_end=t_end,
                             initial_equilibrium=False, positions="pantograph", time_grid="ns", init_rounds=3)
    finally:
        restore_fmi2_logger()
    assert out[("pantograph", "speed")][-1] > 250 / 3.6 + 5.0          # it accelerated
    assert np.max(np.abs(out[("pantograph", "F_contact")] - r.force[0, 1:])) <= 1e-9
    assert np.max(np.abs(out[("pantograph", "x")] - r.x[0, 1:])) <= 1e-9


def test_the_vehicle_ssp_with_a_speed_profile_is_within_the_bounds_in_libcosim(profiled, tmp_path):
    """Issue 23 items 2 and 4: the default (implicit) three-FMU package with the car body's
    speed profile (250 → 300 km/h), in libcosim at the FMUs' step, against the monolithic
    run of the same scenario (no FMU in it; the car body on a straight track, so that the
    roof does not move and the monolithic run is the same system).  The contact of each step
    is exact; what is left is the pantograph FMU's kinematics: its x integrates the speed held
    over each step (first order), 1.4 cm behind the profile's exact position after the
    acceleration (3.5 m/s²) — σ −0.10 %, max −0.03 N, min +0.23 N, within issue 23's bounds
    (0.3 %, 0.5 N).  The explicit set in the same importer: σ −0.31 %, max −1.5 N."""
    from evaluation.statistics import contact_statistics
    from fmu_helpers import libcosim_run
    from simulation.run import run_monolithic
    body = CarBody(sines=())
    H = profiled.cosim.communication_step
    t_end = round(end_time(profiled) / H) * H
    mono = run_monolithic(profiled)
    errors = {}
    for connections in ("implicit", "explicit"):
        ssp = export_vehicle_ssp(profiled, body, tmp_path / f"{connections}.ssp", t_end=t_end,
                                 connections=connections, warn=lambda m: None)
        out, _ = libcosim_run(ssp, t_end, {"pantograph": ["F_contact", "x"]})
        F = out[("pantograph", "F_contact")]
        n = len(F)
        t, x, ref = mono.t[1:n + 1], mono.x[0, 1:n + 1], mono.force[0, 1:n + 1]
        assert np.max(np.abs(out[("pantograph", "x")] - x)) <= 0.02
        a = contact_statistics("mono", t, x, ref, (240.0, 360.0))
        b = contact_statistics("fmu", t, x, np.where(np.isfinite(ref), F, np.nan), (240.0, 360.0))
        errors[connections] = (100 * (b.std_force_N / a.std_force_N - 1), b.max_force_N - a.max_force_N,
                               b.min_force_N - a.min_force_N, b.loss_of_contact_percent - a.loss_of_contact_percent)
    print(f"\nvehicle SSP, speed profile, libcosim vs monolithic (σ %, max, min, loss): {errors}")
    sigma, dmax, dmin, loss = errors["implicit"]
    assert abs(sigma) <= 0.3 and abs(dmax) <= 0.5 and abs(dmin) <= 0.5 and loss == 0.0
    assert abs(errors["explicit"][1]) > 1.0
