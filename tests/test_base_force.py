"""F_base, the force of the pantograph on the vehicle roof (downward positive):

    F_base = (F_static + g·Σm_i) + (k_n (z_base − z_n) + c_n (v_base − v_n))

in the pantograph FMU and its Python reference (``pantograph_model.base_force``, the same
operations in the same order): static equilibrium, FMU = Python to 1e-12, and the momentum
balance of the chain over an EN 50318 passage,
Σ m_i a_i = F_aero − F_contact + F_base − g·Σm_i.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from catenary_model.discretise import discretise
from cosim.host import FmuInstance
from fmu_builder.build import build_fmu
from fmu_builder.cache import cached_fmus
from pantograph_model import PantographDesign, PantographIntegrator, en50318_pantograph, static_equilibrium
from pantograph_model.model import GRAVITY, base_force
from scenarios.scenario import load_scenario
from simulation.case import former_default
from simulation.case import solver_options
from simulation.parameters import catenary_parameters, pantograph_parameters

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
VERSIONS = (2, 3)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("base_force")
    return {v: build_fmu("pantograph", out, v) for v in VERSIONS}


def _weight(d: PantographDesign, g: float = GRAVITY) -> float:
    w = 0.0
    for m in d.masses:
        w += m
    return g * w


def test_static_equilibrium_python():
    d = en50318_pantograph()
    z, F = static_equilibrium(d, 0.0)
    assert F == d.static_force
    # the reference equilibrium: the uplift reaction plus the weight of 22.2 kg
    assert base_force(d, z, [0.0, 0.0], 0.0, 0.0) == d.static_force + GRAVITY * 22.2
    # any static state: F_base − weight = F_contact − F_aero (the chain is in equilibrium)
    d3 = PantographDesign("3-mass", (6.0, 9.0, 7.5), (7000.0, 15500.0, 160.0), (1.0, 2.0, 100.0),
                          static_force=100.0, aero_coefficient=0.002, contact_stiffness=80e3)
    for z_wire, speed, z_base in ((0.03, 90.0, 0.01), (-0.02, 50.0, -0.005), (2.0, 80.0, 0.0)):
        z, F = static_equilibrium(d3, z_wire, speed, z_base)
        Fb = base_force(d3, z, [0.0] * 3, z_base, 0.0)
        assert Fb - _weight(d3) == pytest.approx(F - d3.aero_coefficient * speed ** 2, rel=1e-12, abs=1e-9)


def test_static_equilibrium_fmu(fmus):
    d = en50318_pantograph()
    for v, fmu in fmus.items():
        with FmuInstance(fmu) as inst:
            inst.initialize(exit=False)
            assert inst.get("F_base") == [d.static_force + GRAVITY * 22.2]
            inst.set({"z_wire": 0.02, "z_base": 0.004})     # in initialization: follows the inputs
            F, Fb = inst.get("F_contact", "F_base")
            assert Fb - GRAVITY * 22.2 == pytest.approx(F, rel=1e-12)
            inst.set({"z_wire": 0.0, "z_base": 0.0, "gravity": 0.0})
            assert inst.get("F_base") == [d.static_force]   # gravity = 0: without the weight
            inst.set({"gravity": GRAVITY})
            inst.exit_initialization()
            assert inst.get("F_base") == [d.static_force + GRAVITY * 22.2]
            # direct feed-through of the roof inputs: 1 mm of roof lift pushes 0.05 N more
            inst.set({"z_base": 1e-3})
            assert inst.get("F_base")[0] == pytest.approx(d.static_force + GRAVITY * 22.2 + 50.0 * 1e-3,
                                                          rel=1e-15)


def test_fmu_equals_python_with_contact_loss_and_roof_motion(fmus):
    """3 masses, aero force, roof motion, uneven steps: F_base of the FMU = Python to 1e-12."""
    d = PantographDesign("3-mass", (6.0, 9.0, 7.5), (7000.0, 15500.0, 160.0), (1.0, 2.0, 100.0),
                         static_force=100.0, aero_coefficient=0.002, contact_stiffness=80e3, contact_damping=5.0)
    params = {"n_masses": 3, "static_force": 100.0, "aero_coefficient": 0.002, "contact_stiffness": 80e3,
              "contact_damping": 5.0, "internal_step": 4e-4, "gravity": 9.80665}
    for i in range(3):
        params[f"m_{i + 1}"], params[f"k_{i + 1}"], params[f"c_{i + 1}"] = d.masses[i], d.stiffnesses[i], d.dampings[i]
    steps = [1e-3, 7e-4, 2.5e-3, 4e-4, 3.3e-3] * 80
    histories = {}
    for v, fmu in fmus.items():
        with FmuInstance(fmu) as inst:
            inst.initialize(parameters=params, inputs={"speed": 90.0, "z_base": 0.001, "z_wire": 0.003})
            p = PantographIntegrator(d, 4e-4)
            p.initialize(0.003, speed=90.0, z_base=0.001)
            assert inst.get("F_base")[0] == p.base_force(0.001, 0.0, 9.80665)
            t, lost, out = 0.0, False, []
            for h in steps:
                zw = 0.02 * math.sin(19 * t) + 0.004 * math.sin(140 * t)
                vw = 0.38 * math.cos(19 * t) + 0.56 * math.cos(140 * t)
                zb, vb = 0.004 * math.sin(9 * t), 0.036 * math.cos(9 * t)
                inst.set({"z_wire": zw, "v_wire": vw, "speed": 90.0, "z_base": zb, "v_base": vb})
                inst.do_step(t, h)
                t += h
                F_ref = p.step(h, zw, vw, zb, vb, 90.0)
                Fb_ref = p.base_force(zb, vb, 9.80665)
                F, Fb = inst.get("F_contact", "F_base")
                assert F == pytest.approx(F_ref, rel=1e-12, abs=1e-12)
                assert Fb == pytest.approx(Fb_ref, rel=1e-12, abs=1e-12)
                lost |= F_ref == 0.0
                out.append(Fb)
            assert lost, "the history should include loss of contact"
            histories[v] = out
    assert histories[2] == histories[3]


def test_momentum_balance_over_a_passage():
    """EN 50318 at 300 km/h, the whole passage (catenary and pantograph FMUs, Jacobi at 1 ms)
    with a 1.2 Hz, 4 mm roof motion; the Python pantograph is fed the same inputs.  Per
    sample Σ m_i a_i = F_aero − F_contact + F_base − g·Σm_i (the Newmark step's equilibrium
    at its end); over the passage mean F_base − mean F_contact = mean Σ m_i a_i + g·Σm_i
    (F_aero = 0), and the mean acceleration is the momentum change over the time."""
    sc = former_default(load_scenario(SCEN / "en50318_300.toml"))   # the twin below steps with β = 1/4
    system = discretise(sc.catenary)
    cat_fmu, pan_fmu = cached_fmus(system, solver_options(sc), 2)
    d, entry = sc.pantographs[0].design, sc.pantographs[0]
    H, speed = sc.run.time_step, sc.run.speed
    n = int((system.wire_x[-1] - entry.start_position) / (speed * H)) - 1
    W = _weight(d)
    with FmuInstance(cat_fmu, "catenary") as cat, FmuInstance(pan_fmu, "pantograph") as pan:
        cat.initialize(parameters={"n_pantographs": 1, **catenary_parameters(sc)},
                       inputs={"F_contact_1": d.static_force, "x_1": 0.0})
        pan.initialize(parameters=pantograph_parameters(sc, entry), inputs={"speed": speed})
        twin = PantographIntegrator(d, H)
        twin.initialize(0.0, speed=speed)
        F_c, F_b, F_b_twin, Ma = (np.empty(n) for _ in range(4))
        p0 = float(np.dot(d.masses, twin.v))
        F = pan.get("F_contact")[0]
        w = 2 * math.pi * 1.2
        for k in range(n):
            t = k * H
            zw, vw = cat.get("z_wire_1", "v_wire_1")
            zb, vb = 0.004 * math.sin(w * t), 0.004 * w * math.cos(w * t)
            cat.set({"F_contact_1": F, "x_1": speed * t})
            pan.set({"z_wire": zw, "v_wire": vw, "z_base": zb, "v_base": vb})
            cat.do_step(t, H)
            pan.do_step(t, H)
            twin.step(H, zw, vw, zb, vb, speed)
            F, F_b[k] = pan.get("F_contact", "F_base")
            F_c[k] = F
            F_b_twin[k] = twin.base_force(zb, vb)
            Ma[k] = float(np.dot(d.masses, twin.a))
        p1 = float(np.dot(d.masses, twin.v))
    assert np.max(np.abs(F_b - F_b_twin)) <= 1e-9
    assert F_c.min() < 80.0 and F_c.max() > 160.0           # a real passage
    per_sample = Ma - (F_b - F_c - W)
    assert np.max(np.abs(per_sample)) <= 1e-8
    lhs = F_b.mean() - F_c.mean()
    rhs = Ma.mean() + W
    # mean of the accelerations by the trapezoidal rule = momentum change / time (Newmark γ = 1/2)
    a_trapz = (p1 - p0) / (n * H)
    Ma_trapz = (Ma.sum() - 0.5 * Ma[-1] + 0.5 * 0.0) / n       # a = 0 at the start (static)
    print(f"\nmomentum over {n} steps: mean F_base − mean F_contact = {lhs:.6f} N, "
          f"mean Σma + W = {rhs:.6f} N (W = {W:.4f} N, mean Σma = {Ma.mean():.3e} N, "
          f"Δp/T = {a_trapz:.3e} N)")
    assert abs(lhs - rhs) <= 1e-3 * abs(rhs)
    assert abs((lhs - W) - Ma.mean()) <= 1e-3 * max(abs(Ma.mean()), 1e-6) + 1e-9
    assert Ma_trapz == pytest.approx(a_trapz, rel=1e-6, abs=1e-9)
