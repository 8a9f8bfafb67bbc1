"""Python pantograph model: design validation, statics, Newmark integration."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from pantograph_model.design import PantographDesign, en50318_pantograph
from pantograph_model.model import (
    IntegratorState,
    PantographIntegrator,
    base_load,
    contact_force,
    contact_law,
    matrices,
    static_equilibrium,
    substep_partition,
)


def undamped(design: PantographDesign) -> PantographDesign:
    return PantographDesign(design.name + " undamped", design.masses, design.stiffnesses,
                            (0.0,) * design.n_masses, design.static_force, design.aero_coefficient,
                            design.contact_stiffness, 0.0)


THREE_MASS = PantographDesign("3-mass", (6.0, 9.0, 7.5), (7000.0, 15500.0, 160.0), (0.0, 0.0, 100.0),
                              static_force=100.0, aero_coefficient=0.002, contact_stiffness=80e3,
                              contact_damping=5.0)


# ------------------------------------------------------------------- design

def test_en50318_values():
    """The Python default (the pantograph FMU's start values) is the pantograph of the bundled
    EN 50318 scenario files, which carry the data sheet's values with their sources."""
    from pathlib import Path
    from scenarios.scenario import load_scenario
    d = en50318_pantograph()
    for name in ("en50318_250", "en50318_300"):
        p = load_scenario(Path(__file__).parents[1] / "scenarios" / f"{name}.toml").pantographs[0].design
        assert (d.masses, d.stiffnesses, d.dampings, d.static_force, d.contact_stiffness, d.contact_damping,
                d.aero_coefficient) == (p.masses, p.stiffnesses, p.dampings, p.static_force, p.contact_stiffness,
                                        p.contact_damping, p.aero_coefficient), name


@pytest.mark.parametrize("kwargs, field", [
    (dict(masses=[7.2, -1.0]), "pantographs[0].masses[1]"),
    (dict(masses=[7.2, 0.0]), "pantographs[0].masses[1]"),
    (dict(stiffnesses=[-1.0, 50.0]), "pantographs[0].stiffnesses[0]"),
    (dict(stiffnesses=[4200.0, 0.0]), "pantographs[0].stiffnesses[1]"),
    (dict(dampings=[10.0]), "pantographs[0].dampings"),
    (dict(dampings=[10.0, -90.0]), "pantographs[0].dampings[1]"),
    (dict(masses=[float("nan"), 15.0]), "pantographs[0].masses[0]"),
    (dict(static_force=-1.0), "pantographs[0].static_force"),
    (dict(contact_stiffness=0.0), "pantographs[0].contact_stiffness"),
    (dict(contact_damping=-1.0), "pantographs[0].contact_damping"),
    (dict(masses=[]), "pantographs[0].masses"),
])
def test_design_validation_names_field(kwargs, field):
    """The pantograph's allowed values are checked by the one scenario gate, which names the
    field (the design dataclass itself holds data only)."""
    import tomllib
    from pathlib import Path
    from simulation.schema import ScenarioError, scenario_from_data
    data = tomllib.loads((Path(__file__).parents[1] / "scenarios" / "en50318_300.toml").read_text())
    data["pantographs"][0].update(kwargs)
    with pytest.raises(ScenarioError) as info:
        scenario_from_data(data, "api")
    assert info.value.field == field


def test_matrices_layout():
    M, C, K = matrices(THREE_MASS)
    np.testing.assert_array_equal(M, np.diag([6.0, 9.0, 7.5]))
    np.testing.assert_array_equal(K, [[7000, -7000, 0], [-7000, 22500, -15500], [0, -15500, 15660]])
    np.testing.assert_array_equal(C, [[0, 0, 0], [0, 0, 0], [0, 0, 100]])
    np.testing.assert_array_equal(base_load(THREE_MASS, 0.01, 0.2), [0, 0, 160 * 0.01 + 100 * 0.2])


# ------------------------------------------------------------------- statics

def test_reference_equilibrium_is_static_force():
    d = en50318_pantograph()
    z, F = static_equilibrium(d, 0.0)
    assert F == d.static_force
    np.testing.assert_array_equal(z, [0.0, 0.0])


@pytest.mark.parametrize("z_wire", [-0.05, 0.0, 0.02, 0.3])
def test_two_mass_statics_analytic(z_wire):
    d = en50318_pantograph()
    k1, k2 = d.stiffnesses
    ks = d.contact_stiffness
    k_chain = 1.0 / (1.0 / k1 + 1.0 / k2)          # head to base, springs in series
    z_head = ks * z_wire / (k_chain + ks)
    z, F = static_equilibrium(d, z_wire)
    assert z[0] == pytest.approx(z_head, rel=1e-12, abs=1e-15)
    assert z[1] == pytest.approx(k1 * z_head / (k1 + k2), rel=1e-12, abs=1e-15)
    assert F == pytest.approx(d.static_force - k_chain * ks * z_wire / (k_chain + ks), rel=1e-12)
    assert F == pytest.approx(contact_force(d, z[0], 0.0, z_wire, 0.0), rel=1e-14)


@pytest.mark.parametrize("design", [en50318_pantograph(), THREE_MASS], ids=["EN50318", "3-mass"])
def test_static_force_balance(design):
    """Aero uplift, contact and base spring balance; every mass is in equilibrium."""
    speed, z_base, z_wire = 83.3, 0.004, 0.01
    z, F = static_equilibrium(design, z_wire, speed=speed, z_base=z_base)
    _, _, K = matrices(design)
    rhs = base_load(design, z_base, 0.0)
    rhs[0] += design.aero_coefficient * speed ** 2 - (F - design.static_force)
    np.testing.assert_allclose(K @ z, rhs, rtol=0, atol=1e-9 * design.static_force)
    # Global balance: external force change on the chain sums to zero.
    k_last = design.stiffnesses[-1]
    total = design.aero_coefficient * speed ** 2 - (F - design.static_force) + k_last * (z_base - z[-1])
    assert abs(total) < 1e-9


def test_static_loss_of_contact():
    d = en50318_pantograph()
    k_chain = 1.0 / (1.0 / 4200.0 + 1.0 / 50.0)
    z, F = static_equilibrium(d, 3.0)           # wire far above the free head position
    assert F == 0.0
    assert z[0] == pytest.approx(d.static_force / k_chain, rel=1e-12)


# ------------------------------------------------------------------- dynamics

def test_substep_partition():
    assert substep_partition(0.01, 1e-3) == (10, 0.001, 0.0)
    n, h, last = substep_partition(0.0105, 1e-3)
    assert (n, h) == (10, 1e-3) and last == pytest.approx(5e-4)
    assert substep_partition(3e-4, 1e-3) == (0, 1e-3, 3e-4)
    n, h, last = substep_partition(3 * 1e-3 * (1 + 1e-9), 1e-3)     # rounding noise: equal steps
    assert n == 3 and last == 0.0 and h == pytest.approx(1e-3)
    with pytest.raises(ValueError):
        substep_partition(0.0, 1e-3)


def test_equilibrium_is_kept():
    d = en50318_pantograph()
    p = PantographIntegrator(d, 1e-3)
    assert p.initialize(0.0) == 120.0
    for _ in range(100):
        assert p.step(1e-3, 0.0) == 120.0
    np.testing.assert_array_equal(p.z, [0.0, 0.0])


def test_long_step_equals_sub_steps():
    d = en50318_pantograph()
    p1, p2 = PantographIntegrator(d, 1e-3), PantographIntegrator(d, 1e-3)
    p1.initialize(0.0)
    p2.initialize(0.0)
    for i in range(20):
        zw = 0.01 * math.sin(0.3 * i)
        p1.step(0.01, zw, 0.1, 0.0, 0.0, 80.0)
        for _ in range(10):
            p2.step(0.001, zw, 0.1, 0.0, 0.0, 0.0)
    assert p1.F == p2.F
    np.testing.assert_array_equal(p1.z, p2.z)
    assert p1.x == pytest.approx(80.0 * 0.2)


def _energy(design, z, v, z_wire, in_contact):
    M, _, K = matrices(design)
    e = 0.5 * v @ M @ v + 0.5 * z @ K @ z
    if in_contact:
        e += 0.5 * design.contact_stiffness * (z[0] - z_wire) ** 2
    else:
        e -= design.static_force * z[0]    # the preload does work when the head moves freely
    return e


@pytest.mark.parametrize("z_wire, contact", [(0.0, True), (5.0, False)], ids=["contact", "free"])
def test_undamped_energy_conservation(z_wire, contact):
    d = undamped(en50318_pantograph())
    p = PantographIntegrator(d, 1e-3)
    p.initialize(z_wire)
    z0 = p.z + np.array([0.002, -0.001])
    M, _, K = matrices(d)
    Kc = K.copy()
    f = np.zeros(2)
    if contact:
        Kc[0, 0] += d.contact_stiffness
        f[0] = d.contact_stiffness * z_wire
    else:
        f[0] = d.static_force
    a0 = np.linalg.solve(M, f - Kc @ z0)      # consistent initial acceleration
    p.set_state(IntegratorState(z0, np.zeros(2), a0, p.F, 0.0, 0.0))
    e0 = _energy(d, p.z, p.v, z_wire, contact)
    for _ in range(3000):
        F = p.step(1e-3, z_wire)
        assert (F > 0.0) == contact
        assert _energy(d, p.z, p.v, z_wire, contact) == pytest.approx(e0, rel=1e-10)


def _expm_reference(design, z0, v0, t):
    """Exact solution of the linear in-contact system against a rigid wire at 0."""
    M, C, K = matrices(design)
    K = K.copy()
    C = C.copy()
    K[0, 0] += design.contact_stiffness
    C[0, 0] += design.contact_damping
    n = design.n_masses
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    y = expm(A * t) @ np.concatenate([z0, v0])
    return y[:n], y[n:], Minv @ (-K @ z0 - C @ v0)


@pytest.mark.parametrize("design", [en50318_pantograph(), THREE_MASS], ids=["EN50318", "3-mass"])
def test_newmark_vs_expm(design):
    n = design.n_masses
    z0 = np.linspace(1e-3, -5e-4, n)
    v0 = np.zeros(n)
    t_end = 0.2
    errors = []
    for h in (4e-5, 2e-5):
        p = PantographIntegrator(design, h)
        z_ref, v_ref, a_init = _expm_reference(design, z0, v0, t_end)
        p.set_state(IntegratorState(z0, v0, a_init, 0.0, 0.0, 0.0))
        for _ in range(round(t_end / h)):
            assert p.step(h, 0.0) > 0.0           # contact is kept: the system is linear
        errors.append(np.max(np.abs(p.z - z_ref)))
        assert np.max(np.abs(p.z - z_ref)) < 1e-4 * np.max(np.abs(z0))
        assert np.max(np.abs(p.v - v_ref)) < 2e-2 * np.max(np.abs(z0))
    # Second-order convergence of the trapezoidal rule.
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.05)


def test_contact_force_output_matches_law_and_loss_of_contact():
    d = THREE_MASS
    p = PantographIntegrator(d, 5e-4)
    p.initialize(0.0, speed=80.0)
    lost = False
    for i in range(400):
        t = (i + 1) * 1e-3
        zw = 0.03 * math.sin(2 * math.pi * 8 * t)
        vw = 0.03 * 2 * math.pi * 8 * math.cos(2 * math.pi * 8 * t)
        F = p.step(1e-3, zw, vw, 0.0, 0.0, 80.0)
        if F > 0.0:
            assert F == pytest.approx(contact_force(d, p.z[0], p.v[0], zw, vw), rel=1e-9)
        else:
            lost = True
            assert not p.in_contact
            # The output is exactly 0 and the unclipped penalty law at the end-of-step state
            # pulls (< 0): the head is really off the wire, not a positive force clipped away.
            # Measured: the law is at most -6.4 N over the 333 lost steps of this passage.
            assert F == 0.0
            assert contact_law(d, p.z[0], p.v[0], zw, vw) < 0.0
    assert lost  # 8 Hz, 3 cm wire motion makes this pantograph jump


def test_state_roundtrip():
    d = en50318_pantograph()
    p = PantographIntegrator(d, 1e-3)
    p.initialize(0.0)
    for i in range(50):
        p.step(1e-3, 0.01 * math.sin(0.1 * i))
    s = p.get_state()
    ref = [p.step(1e-3, 0.005) for _ in range(30)]
    p.set_state(s)
    again = [p.step(1e-3, 0.005) for _ in range(30)]
    assert ref == again
