"""local_deflection = "moving-load" (catenary_model.moving_contact, fmu_src/catenary/contact_kernel.c):
the moving-load kernel of the missing compliance under the contact, in the Python reference and in
the catenary FMU, which agree to round-off; its cache; its state; and the inputs it refuses.

Tolerances: the FMUs against the monolithic solution as every exact coupling is held (1e-6 N,
1e-9 m sample by sample; measured 1e-8 N and 1e-12 m at 0.35 m / 2 ms on en50318_300); the
kernel's own properties against the analysis they come from (docs/verification.md §7.1).
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model import moving_contact as mc
from catenary_model.discretise import discretise
from scenarios.scenario import load_scenario
from simulation.case import section_system, solver_options
from simulation.run import run_cosim, run_monolithic
from simulation.schema import ScenarioError, check_scenario

from fmu_helpers import assert_same_histories as _assert_same_histories
from fmu_helpers import assert_same_statistics as _assert_same_statistics
from fmu_helpers import short_former_default as _short

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"


def _moving(sc, h=2e-3, element=0.5):
    cat = replace(sc.catenary, element_length=element, local_deflection="moving-load")
    return replace(sc, catenary=cat, run=replace(sc.run, time_step=h, beta=1.0 / 12.0),
                   cosim=replace(sc.cosim, communication_step=h))


@pytest.fixture(scope="module", params=["en50318_300", "en50318_300_dual"])
def moving_case(request):
    sc = _moving(_short(load_scenario(SCEN / f"{request.param}.toml"), 4 if request.param.endswith("dual") else 3))
    system = section_system(sc)
    return sc, system, run_monolithic(sc, system=system)


def test_the_system_carries_one_kernel_per_pantograph(moving_case):
    sc, system, _ = moving_case
    assert system.contact_tension == 0.0                  # the static correction is off
    assert system.contact_kernel.shape[0] == len(sc.pantographs)
    assert system.contact_kernel_step == sc.run.time_step
    # at 300 km/h on 0.5 m the kernel's sum (its static compliance) is 0.20–0.21 l/T, below the
    # l/(6T) ≈ 0.167 l/T of the static correction plus what the moving load adds at low frequency
    # (scripts/moving_load_lattice.py tables: ≈ 0.23 l/T below 20 Hz, falling above)
    T, el = sc.catenary.contact_wire.tension, sc.catenary.element_length
    total = system.contact_kernel.sum(axis=1) * T / el
    assert np.all((0.15 < total) & (total < 0.26)), total


def test_kernel_share_falls_to_zero_at_the_anchors(moving_case):
    # the anchor holds the wire: on the first and last element the kernel's share is linear from
    # 0 at the anchored node to 1 at the next, 1 everywhere else (the same rule in C: the FMU
    # tests below start at the anchor, where F(0) = F_static exactly)
    sc, system, mono = moving_case
    x = system.wire_x
    assert system.kernel_weight(x[0]) == 0.0 and system.kernel_weight(x[-1]) == 0.0
    assert system.kernel_weight(0.5 * (x[0] + x[1])) == pytest.approx(0.5)
    assert system.kernel_weight(0.5 * (x[-2] + x[-1])) == pytest.approx(0.5)
    assert system.kernel_weight(x[1]) == 1.0 and system.kernel_weight(0.5 * (x[5] + x[6])) == 1.0
    for J, p in enumerate(sc.pantographs):
        if p.start_position == 0.0:
            assert mono.force[J, 0] == pytest.approx(p.design.static_force, abs=1e-9)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("coupling", ["compliance", "iterative"])
def test_fmus_equal_the_monolithic_solution(moving_case, fmi, coupling):
    # the kernel's history, its first tap in the look-ahead's compliance and its history part in
    # the look-ahead's displacement: the exact couplings reproduce the Python reference
    sc, system, mono = moving_case
    co = run_cosim(sc, coupling=coupling, fmi_version=fmi, system=system)
    _assert_same_histories(mono, co)
    _assert_same_statistics(sc, mono, co)


def test_the_kernel_changes_the_result(moving_case):
    # not a no-op: the same run with the static correction differs by far more than round-off
    sc, _, mono = moving_case
    static = run_monolithic(replace(sc, catenary=replace(sc.catenary, local_deflection=True)))
    on = np.isfinite(mono.force)
    assert np.max(np.abs(static.force[on] - mono.force[on])) > 0.5


def _inputs(P, t):
    return {**{f"F_contact_{j + 1}": 120.0 + 30.0 * np.sin(2 * np.pi * 5 * t) for j in range(P)},
            **{f"x_{j + 1}": 10.0 + 83.3 * t + 20.0 * j for j in range(P)}}


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmu_state_holds_the_force_history(moving_case, fmi):
    """Get the FMU state mid-run, step on, set it back and step again: the same outputs bit for
    bit — the kernel's force history is in the state (a later step depends on it) — and through
    a serialized state in a fresh instance too."""
    from cosim.host import FmuInstance
    from fmu_builder.cache import cached_fmus
    sc, system, _ = moving_case
    fmu, _ = cached_fmus(system, solver_options(sc), fmi)
    P, h = len(sc.pantographs), sc.run.time_step
    zs = [f"z_wire_{j + 1}" for j in range(P)]

    def run_on(inst, t, n):
        out = []
        for _ in range(n):
            inst.set(_inputs(P, t + h))
            inst.do_step(t, h)
            t += h
            out.append(inst.get(*zs))
        return np.array(out)
    with FmuInstance(fmu, "catenary") as inst, FmuInstance(fmu, "other") as fresh:
        inst.initialize(parameters={"n_pantographs": P}, inputs=_inputs(P, 0.0))
        run_on(inst, 0.0, 40)
        state = inst.get_state()
        data = inst.serialize(state)
        first = run_on(inst, 40 * h, 30)
        inst.set_state(state)
        again = run_on(inst, 40 * h, 30)
        inst.free_state(state)
        fresh.initialize(parameters={"n_pantographs": P}, inputs=_inputs(P, 0.0))
        fresh.set_state(fresh.deserialize(data))
        elsewhere = run_on(fresh, 40 * h, 30)
    assert np.array_equal(first, again) and np.array_equal(first, elsewhere)


def test_kernel_cache(tmp_path, monkeypatch):
    wire = mc.UniformWire(20000.0, 1.35, 0.1, 1e-4, 0.5)
    calls = []
    real = mc.contact_kernel

    def counted(*a, **k):
        calls.append(a)
        return real(*a, **k)
    monkeypatch.setattr(mc, "contact_kernel", counted)
    a = mc.cached_contact_kernel(wire, 80.0, 0.5, 2e-3, cache_root=tmp_path)
    b = mc.cached_contact_kernel(wire, 80.0, 0.5, 2e-3, cache_root=tmp_path)
    assert len(calls) == 1 and np.array_equal(a, b)
    c = mc.cached_contact_kernel(wire, 70.0, 0.5, 2e-3, cache_root=tmp_path)     # another speed: another key
    assert len(calls) == 2 and not np.array_equal(a, c)
    for f in (tmp_path / "contact_kernels").glob("*.npy"):       # a damaged entry is computed again
        f.write_bytes(b"not a kernel")
    d = mc.cached_contact_kernel(wire, 80.0, 0.5, 2e-3, cache_root=tmp_path)
    assert len(calls) == 3 and np.array_equal(a, d)


def test_inputs_it_refuses():
    sc = _moving(load_scenario(SCEN / "en50318_300.toml"))
    with pytest.raises(ScenarioError, match="speed_profile_kmh"):
        check_scenario(replace(sc, run=replace(sc.run, speed_profile=((0.0, 80.0), (1.0, 83.3)))))
    with pytest.raises(ScenarioError, match="communication_step.*whole multiple"):
        check_scenario(replace(sc, cosim=replace(sc.cosim, communication_step=1e-3)))
    from catenary_model.overlap import OverlapGeometry
    with pytest.raises(ScenarioError, match="one contact wire under each head"):
        check_scenario(replace(sc, line_sections=3, line_joins="overlap", line_overlap=OverlapGeometry()))
    with pytest.raises(ScenarioError, match="true, false or 'moving-load'"):
        check_scenario(replace(sc, catenary=replace(sc.catenary, local_deflection="dynamic")))
    with pytest.raises(ValueError, match="must be true, false or 'moving-load'"):
        discretise(replace(sc.catenary, local_deflection="dynamic"))
    system = discretise(_moving(_short(sc)).catenary)
    with pytest.raises(ValueError, match="speed"):
        mc.with_contact_kernel(system, [0.0], 2e-3)
    # a system whose kernel is for another step or pantograph count is refused by the solver
    from catenary_model.monolithic import simulate
    from simulation.case import pantograph_runs
    k = mc.with_contact_kernel(system, [83.3], 2e-3)
    with pytest.raises(ValueError, match="sampled at h"):
        simulate(k, pantograph_runs(sc), replace(solver_options(sc), h=1e-3))
    with pytest.raises(ValueError, match="for 1 pantographs, the run has 2"):
        simulate(k, pantograph_runs(sc) * 2, solver_options(sc))


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmu_refuses_another_step_or_pantograph_count(moving_case, fmi):
    """The catenary FMU with a kernel: an internal step other than the kernel's, another number
    of pantographs, or a communication step that is not a whole number of steps are errors with a
    message through the logger (never a crash)."""
    from cosim.host import FmuInstance
    from fmu_builder.cache import cached_fmus
    sc, system, _ = moving_case
    fmu, _ = cached_fmus(system, solver_options(sc), fmi)
    P, h = len(sc.pantographs), sc.run.time_step

    def attempt(parameters=None, dt=h):
        with FmuInstance(fmu, "catenary") as inst:
            try:
                inst.initialize(parameters={"n_pantographs": P, **(parameters or {})}, inputs=_inputs(P, 0.0))
                inst.set(_inputs(P, dt))
                inst.do_step(0.0, dt)
                return "ok", inst.log_tail(20)
            except Exception:             # fmpy raises on a status other than OK
                return "refused", inst.log_tail(20)
    assert attempt()[0] == "ok"
    status, log = attempt({"internal_step": h / 2})
    assert status == "refused" and "sampled at h" in log, log
    status, log = attempt({"n_pantographs": P + 1})
    assert status == "refused" and f"is for {P} loads" in log, log
    status, log = attempt(dt=1.5 * h)
    assert status == "refused" and "not a whole number of steps" in log, log


@pytest.fixture(scope="module")
def moving_convergence():
    """4 spans of en50318_300 on the bundled moving-load discretisation (0.35 m, Fox–Goodwin 2 ms)
    and each refinement on its own: h/2, then the mesh 0.35 → 0.25 m at 1 ms (Python monolithic)."""
    from simulation.summary import summarize
    sc = load_scenario(SCEN / "en50318_300.toml")
    d = sc.catenary
    cat = replace(d, span_lengths=d.span_lengths[:4], dropper_positions=d.dropper_positions[:4],
                  contact_presag=d.contact_presag[:4])
    out = {}
    for el, h in [(0.35, 2e-3), (0.35, 1e-3), (0.25, 1e-3)]:
        s2 = replace(sc, catenary=replace(cat, element_length=el), run=replace(sc.run, time_step=h),
                     cosim=replace(sc.cosim, communication_step=h))
        s = summarize(s2, run_monolithic(s2))
        out[(el, h)] = s["pantographs"][0]["std_force_N"], s["max_uplift_at_support_mm"]
    return out


@pytest.mark.parametrize("coarse, finer", [((0.35, 2e-3), (0.35, 1e-3)), ((0.35, 1e-3), (0.25, 1e-3))],
                         ids=["h/2", "mesh"])
def test_convergence_moving_load(moving_convergence, coarse, finer):
    """Each refinement on its own moves σ by < 0.3 % and the uplift by < 0.1 mm (issue 11's
    bounds; measured on these 4 spans: σ +0.03 % (h/2), −0.06 % (mesh); uplift +0.085 / −0.027 mm)
    — where the former default moves σ by ≈ 0.8 % each way (tests/test_dynamics_verification.py)."""
    s0, u0 = moving_convergence[coarse]
    s1, u1 = moving_convergence[finer]
    assert abs(s1 / s0 - 1) < 0.003
    assert abs(u1 - u0) < 0.1
