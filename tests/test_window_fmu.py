"""Issue 12 in the catenary FMU: the moving window over a line (fmu_src/catenary/window.c,
resources/catenary_windows.txt) against the Python reference (catenary_model.window).

Small and coarse, as tests/test_moving_window.py: a line of 3 sections of 3 spans (540 m,
two joins), 1 m elements, 2 active spans either side, one-span absorbing layers.

Tolerance, FMU vs ``simulate_line``: |Δz_wire| ≤ 1e-9 m and |ΔF| ≤ 1e-6 N every step (the
project's rule for the full model, and the coupling schemes' stopping residual); the
single-pantograph run, whose Newton steps land far below that residual, to 1e-8 N.  The
compliance coupling runs on the kernel's rank-k look-ahead in these windows over two and
three sections.  The two are the same algorithm on the same systems
(the resource is the reference's window systems, the placement table is its
``MovingWindow.placement``, the transfer its ``transfer``); they differ only in the order of
floating-point operations (the kernel's twisted LDLᵀ and its history form vs scipy's banded
Cholesky and v, a; the Woodbury term of a window over several sections), so the difference
is round-off: measured 2.6e-13 m on z and 1.3e-9 N on F over 5 s, four re-basings and both
joins (before the kernel's fast paths took k EA terms the compliance scheme fell back to
the iterative one here: 5e-12 m, 3e-7 N, 4 coupling iterations a step instead of 2); with
two pantographs 3.3e-12 m and 2.1e-7 N (at the first step, as with the iterative scheme).
"""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from catenary_model.window import MovingWindow, WindowSettings, resolve_settings, simulate_line
from cosim.host import FmuInstance
from cosim.master import PantographSpec, run_cosim_fmus
from fmu_builder.cache import build_line_fmus
from fmu_builder.resource import window_placements, windows_text
from scenarios.scenario import load_scenario
from simulation.case import former_default
from simulation.case import pantograph_runs, solver_options
from simulation.parameters import catenary_parameters, pantograph_parameters

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = WindowSettings(2, 2, 1)
T_END = 5.0                # 0 → 417 m at 300 km/h: four re-basings, both joins (180 m, 360 m)
TOL_Z, TOL_F = 1e-9, 1e-6
TOL_F_LOOKAHEAD = 1e-8     # one pantograph, the compliance scheme on the rank-k look-ahead: measured 1.3e-9 N
SEPARATION = 60.0          # the dual case: 60 m apart (200 m would make the window cover this short line)


@pytest.fixture(scope="module")
def base():
    # the EN 50318 case on the former default discretisation (static local deflection, trapezoidal
    # 1 ms: what these tests' steps are written for); a line or a moving window refuses the
    # moving-load local deflection of the bundled file
    return former_default(load_scenario(ROOT / "scenarios" / "en50318_300.toml"))


@pytest.fixture(scope="module")
def line(base):
    from fmu_helpers import small_line
    return small_line(base)


def window_of(line, base, separation):
    return MovingWindow(line, resolve_settings(SETTINGS, line.section, base.run.speed), separation)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, line, base):
    """{(fmi version, separation): folder with catenary.fmu, pantograph.fmu}, built two at a time."""
    out = tmp_path_factory.mktemp("window_fmus")
    opts = solver_options(base)
    jobs = {(2, 0.0), (3, 0.0), (2, SEPARATION)}
    with ThreadPoolExecutor(max_workers=2) as pool:
        fut = {k: pool.submit(build_line_fmus, window_of(line, base, k[1]), opts, out / f"fmi{k[0]}_{k[1]:g}", k[0])
               for k in jobs}
        return {k: f.result()[0].parent for k, f in fut.items()}


def specs(base, starts):
    p = base.pantographs[0]
    return [PantographSpec(f"{p.design.name}{i}", x0, base.run.speed, dict(pantograph_parameters(base, p), x0=x0))
            for i, x0 in enumerate(starts)]


def runs(base, starts):
    r = pantograph_runs(base)[0]
    return [replace(r, x0=x0) for x0 in starts]


def cosim(folder, line, base, starts, coupling="compliance", t_end=T_END):
    return run_cosim_fmus(folder / "catenary.fmu", folder / "pantograph.fmu", specs(base, starts),
                          catenary_parameters(base), t_end, 1e-3, coupling, section=(0.0, line.length),
                          support_x=line.support_positions_array[1:-1], line=True)


def assert_same_run(r, ref, tol_z=TOL_Z, tol_f=TOL_F):
    dz = np.nanmax(np.abs(r.z_wire - ref.z_wire))
    dF = np.nanmax(np.abs(r.force - ref.force))
    assert np.array_equal(np.isnan(r.force), np.isnan(ref.force))
    assert dz <= tol_z, f"|Δz_wire| = {dz:.3e} m"
    assert dF <= tol_f, f"|ΔF| = {dF:.3e} N"
    return dz, dF


# --------------------------------------------------------------------------- the resource

def test_window_resource_is_the_references_windows(line, base):
    win = window_of(line, base, 0.0)
    rows, reps = window_placements(win)
    sup = line.support_positions_array
    for s, (e0, e1, f0, f1, k) in enumerate(rows):
        assert (e0, e1, f0, f1) == win.placement(float(sup[s])) == win.placement(float(sup[s + 1]) - 1e-6)
        assert win.key(win.placement(float(sup[s]))) == win.key(reps[k])
    text = windows_text(win, solver_options(base))
    assert text.startswith("CATENARY_WINDOWS 1\n") and text.endswith("END\n")
    assert text.count("\nwindow ") == len(reps) and "CATENARY_SYSTEM 2" in text    # a window over two sections


# --------------------------------------------------------------------------- FMU = reference

@pytest.mark.parametrize("fmi", (2, 3))
def test_single_pantograph_equals_reference(fmus, line, base, fmi):
    ref = simulate_line(line, runs(base, [0.0]), solver_options(base), SETTINGS, t_end=T_END)
    assert ref.details["window"]["shifts"] >= 4
    r = cosim(fmus[(fmi, 0.0)], line, base, [0.0])
    assert_same_run(r, ref, tol_f=TOL_F_LOOKAHEAD)
    # every window of this line holds two or three sections (2 or 3 EA terms): the
    # compliance scheme runs on the kernel's look-ahead throughout (as on one section:
    # 2 coupling iterations a step), not the iterative fallback (4 a step before rank k)
    assert 1.0 <= np.mean(r.coupling_iterations) < 2.2
    # per-mast uplift maxima from the outputs around the pantograph: the same maxima here
    assert np.max(np.abs(r.uplift_max - ref.uplift_max)) <= TOL_Z
    assert ref.uplift_max.max() > 0.03


def test_dual_pantograph_equals_reference(fmus, line, base):
    starts = [SEPARATION, 0.0]
    ref = simulate_line(line, runs(base, starts), solver_options(base), SETTINGS, t_end=T_END)
    assert ref.details["window"] is not None and ref.details["window"]["shifts"] >= 3
    r = cosim(fmus[(2, SEPARATION)], line, base, starts)
    # measured 3.3e-12 m and 2.1e-7 N, the force difference at the first step (the same with
    # the iterative scheme before rank k): the coupling tolerance applies
    assert_same_run(r, ref)
    assert 1.0 <= np.mean(r.coupling_iterations) < 2.2


def test_speed_profile_equals_reference(fmus, line, base):
    """A train accelerating along the line (20 → 83 m/s over 4 s) through the windowed FMU:
    the master sets the pantograph's speed, the catenary re-bases on the positions; = the
    reference with the same profile (the window's extents are the scenario's, not the speed's)."""
    prof = ((0.0, 20.0), (4.0, 83.0))
    ref = simulate_line(line, [replace(runs(base, [0.0])[0], speed_profile=prof)], solver_options(base), SETTINGS,
                        t_end=T_END)
    assert ref.details["window"]["shifts"] >= 2
    sp = [replace(specs(base, [0.0])[0], speed_profile=prof)]
    r = run_cosim_fmus(fmus[(2, 0.0)] / "catenary.fmu", fmus[(2, 0.0)] / "pantograph.fmu", sp,
                       catenary_parameters(base), T_END, 1e-3, "compliance", section=(0.0, line.length),
                       support_x=line.support_positions_array[1:-1], line=True)
    assert_same_run(r, ref, tol_f=TOL_F_LOOKAHEAD)
    assert r.x[0, -1] == pytest.approx(ref.x[0, -1], abs=1e-9)


def test_window_covering_the_line_is_the_full_model(base, tmp_path):
    """No window: the [line] runs the whole line (3 EA terms: the kernel's rank-k path) in
    the ordinary catenary FMU; with a window that covers the line, the same."""
    from simulation.run import run
    from simulation.schema import scenario_from_data
    import tomllib
    raw = tomllib.loads((ROOT / "scenarios" / "en50318_300.toml").read_text())
    raw["catenary"]["local_deflection"] = True     # a line refuses the moving-load local deflection;
    raw["run"].update(time_step=1e-3, beta=0.25)   # the former default step these tests are written for
    raw["cosim"]["communication_step"] = 1e-3
    raw["catenary"].update(n_spans=2, element_length=2.0)
    raw["evaluation"]["window"] = [120.0, 240.0]
    raw["line"] = {"sections": 3}
    sc_full = scenario_from_data(raw, "line.toml")
    sc_cover = scenario_from_data(dict(raw, moving_window={"spans_ahead": 6, "spans_behind": 6}), "line.toml")
    mono = run(sc_full, "monolithic")
    full = run(sc_full, "cosim", coupling="compliance")
    cover = run(sc_cover, "cosim", coupling="compliance")
    assert full.details["window"] is None and cover.details["window"] is None
    assert np.array_equal(full.force, cover.force, equal_nan=True)
    assert_same_run(full, mono)


def test_single_section_with_covering_window_is_todays_fmu(base):
    """A one-section scenario whose [moving_window] covers it runs today's FMU and model:
    bit-identical to the scenario without the table."""
    from simulation.run import run
    from simulation.schema import scenario_from_data
    import tomllib
    raw = tomllib.loads((ROOT / "scenarios" / "en50318_300.toml").read_text())
    raw["catenary"]["local_deflection"] = True     # a line refuses the moving-load local deflection;
    raw["run"].update(time_step=1e-3, beta=0.25)   # the former default step these tests are written for
    raw["cosim"]["communication_step"] = 1e-3
    raw["catenary"].update(n_spans=3, element_length=2.0)
    plain = scenario_from_data(raw, "s.toml")
    cover = scenario_from_data(dict(raw, moving_window={"spans_ahead": 4, "spans_behind": 4}), "s.toml")
    a = run(plain, "cosim", coupling="compliance")
    b = run(cover, "cosim", coupling="compliance")
    assert np.array_equal(a.force, b.force, equal_nan=True) and np.array_equal(a.uplift, b.uplift)


def test_line_through_run_cosim_has_the_monolithic_summary(base):
    from simulation.run import run
    from simulation.schema import scenario_from_data
    from simulation.summary import summarize
    import tomllib
    raw = tomllib.loads((ROOT / "scenarios" / "en50318_300.toml").read_text())
    raw["catenary"]["local_deflection"] = True     # a line refuses the moving-load local deflection;
    raw["run"].update(time_step=1e-3, beta=0.25)   # the former default step these tests are written for
    raw["cosim"]["communication_step"] = 1e-3
    raw["catenary"].update(n_spans=2, element_length=2.0)
    raw["evaluation"]["window"] = [120.0, 240.0]
    raw["line"] = {"sections": 3}
    raw["moving_window"] = {"spans_ahead": 1, "spans_behind": 1, "layer_spans": 1}
    sc = scenario_from_data(raw, "line.toml", mode="cosim")
    mono = run(sc, "monolithic")
    co = run(sc, "cosim", coupling="compliance")
    assert_same_run(co, mono)
    sm, sc_ = summarize(sc, mono), summarize(sc, co)

    def keys(d, prefix=""):
        out = set()
        for k, v in d.items():
            out.add(prefix + k)
            if isinstance(v, dict):
                out |= keys(v, prefix + k + ".")
        return out
    assert keys(sm["line"]) == keys(sc_["line"])            # the mode's own keys differ, as for a section
    assert sm["max_uplift_at_support_mm"] == pytest.approx(sc_["max_uplift_at_support_mm"], abs=1e-6)
    assert sc_["line"]["moving_window"] == sm["line"]["moving_window"]
    for a, b in zip(sm["line"]["per_section"], sc_["line"]["per_section"]):
        assert a["max_uplift_at_support_mm"] == pytest.approx(b["max_uplift_at_support_mm"], abs=1e-6)
        for pa, pb in zip(a["pantographs"], b["pantographs"]):
            for k in ("mean_force_N", "std_force_N", "max_force_N", "stat_min_N"):
                assert pa[k] == pytest.approx(pb[k], abs=1e-6), k


# --------------------------------------------------------------------------- FMU states, inputs

def outputs(P=1):
    r = range(1, P + 1)
    return ([f"z_wire_{j}" for j in r] + [f"v_wire_{j}" for j in r] + [f"uplift_{j}_{k}" for j in r for k in range(3)]
            + [f"uplift_x_{j}_{k}" for j in r for k in range(3)] + ["iterations", "slack_droppers"])


def load(t, shift=0.0):
    return {"F_contact_1": 120.0 + 30.0 * math.sin(2 * math.pi * 5.0 * t), "x_1": 150.0 + shift + 83.3 * t}


def start(inst, shift=0.0):
    inst.initialize(parameters={"n_pantographs": 1}, inputs=load(0.0, shift))


def drive(inst, n, t0, shift=0.0, h=1e-3):
    rows, t = [], t0
    for _ in range(n):
        inst.set(load(t + h, shift))
        inst.do_step(t, h)
        t += h
        rows.append(inst.get(*outputs()))
    return np.array(rows, float)


def runs_from_a_saved_state(fmu, n: int, serialized: bool = False) -> list:
    """From x_1 = 150 m: 300 steps, the state saved at 0.3 s, then n steps from it — first as
    they come, then after restoring the state (and with ``serialized`` once more after restoring
    it through its bytes); the output rows of each."""
    with FmuInstance(fmu) as inst:
        start(inst)
        drive(inst, 300, 0.0)
        state = inst.get_state()
        out = [drive(inst, n, 0.3)]
        inst.set_state(state)
        out.append(drive(inst, n, 0.3))
        if serialized:
            inst.set_state(inst.deserialize(inst.serialize(state)))
            out.append(drive(inst, n, 0.3))
        inst.free_state(state)
    return out


@pytest.mark.parametrize("fmi", (2, 3))
def test_state_restored_across_a_rebasing_continues_bit_identically(fmus, fmi):
    """x_1 from 150 m: the window re-bases at 180 m (t ≈ 0.36 s, into a window over two
    sections) and at 240 m; a state saved before them continues bit for bit."""
    first, again, third = runs_from_a_saved_state(fmus[(fmi, 0.0)] / "catenary.fmu", 900, serialized=True)
    assert np.array_equal(first, again) and np.array_equal(first, third)
    masts = first[:, 5:8]                                   # uplift_x_1_k: the masts around x_1
    assert set(masts[:, 0]) == {120.0, 180.0, 240.0}                # re-based at 180 m and 240 m
    assert np.all(masts[:, 1] == masts[:, 0] + 60.0) and np.all(masts[:, 2] == masts[:, 0] + 120.0)


WINDOW_INTEGRATORS = 3   # CAT_WINDOW_INTEGRATORS of fmu_src/catenary/window.h: integrators held at once


def test_state_restored_into_a_freshly_made_window_integrator(fmus, line, base):
    """A state saved in one window, restored after the window has moved through more window
    keys than the FMU holds integrators (so the state's integrator was freed and is made
    again by the restore): the run continues bit for bit, as it did the first time through
    (where every re-basing made its integrator too, and the state was never restored)."""
    fmu = fmus[(2, 0.0)] / "catenary.fmu"
    rows, _ = window_placements(window_of(line, base, 0.0))
    span = line.span_of
    x0, x1 = load(0.3)["x_1"], load(3.3)["x_1"]
    keys = [rows[s][4] for s in range(span(x0), span(x1) + 1)]
    assert len(set(keys)) > WINDOW_INTEGRATORS and keys[0] not in keys[1:]    # the state's own was freed
    first, again = runs_from_a_saved_state(fmu, 3000)
    assert np.array_equal(first, again)
    assert len(set(first[:, 5])) >= len(set(keys))                  # it did re-base through them


@pytest.mark.parametrize("fmi", (2, 3))
def test_lookahead_on_windows_over_two_and_three_sections(fmus, line, base, fmi):
    """The look-ahead (lookahead_available, z_wire_next_1, compliance_1_1) in windows over two
    sections (x = 150 m: spans 0-5) and three (x > 180 m: spans 0-8), i.e. with 2 and 3 EA
    terms: available, and its prediction is the step's z_wire to round-off."""
    win = window_of(line, base, 0.0)
    assert [win.placement(x)[:2] for x in (150.0, 190.0)] == [(0, 6), (0, 9)]
    with FmuInstance(fmus[(fmi, 0.0)] / "catenary.fmu") as inst:
        start(inst)
        t = 0.0
        for n in (0, 500):                     # x = 150 m, then 191.7 m
            if n:
                drive(inst, n, t)
                t += n * 1e-3
            inst.set(load(t + 1e-3))
            ok, z, c = inst.get("lookahead_available", "z_wire_next_1", "compliance_1_1")
            assert ok == 1, n
            assert 0.0 < c < 1e-3
            inst.do_step(t, 1e-3)
            t += 1e-3
            assert inst.get("z_wire_1")[0] == pytest.approx(z, abs=1e-15)


def test_bad_positions_are_refused_with_a_message(fmus, line):
    fmu = fmus[(2, 0.0)] / "catenary.fmu"
    with FmuInstance(fmu) as inst:
        inst.initialize(parameters={"n_pantographs": 1}, inputs={"F_contact_1": 120.0, "x_1": 541.0}, exit=False)
        with pytest.raises(FMICallException) as info:
            inst.exit_initialization()
        assert info.value.status == 3
        assert any("x_1 = 541" in m and "of the line [0, 540]" in m for _, _, m in inst.messages), inst.messages
    with FmuInstance(fmu) as inst:
        start(inst)
        drive(inst, 20, 0.0)
        state = inst.get_state()
        reference = drive(inst, 50, 0.02)
        for bad in (line.length + 1e-6, -1.0):
            inst.set_state(state)
            inst.set({"x_1": bad, "F_contact_1": 120.0})
            with pytest.raises(FMICallException) as info:
                inst.do_step(0.02, 1e-3)
            assert info.value.status == 2, bad
            assert any(s == 2 and "x_1 = " in m and "outside the contact wire of the line" in m
                       for s, _, m in inst.messages), inst.messages
        inst.set_state(state)
        assert np.array_equal(drive(inst, 50, 0.02), reference)
        # NaN: refused when set (the FMI layer: Error, the instance needs a reset)
        with pytest.raises(FMICallException) as info:
            inst.set({"x_1": float("nan")})
        assert info.value.status == 3
        assert any(s == 3 and "x_1" in m and "not finite" in m for s, _, m in inst.messages), inst.messages


def test_two_instances_are_independent(fmus):
    fmu = fmus[(2, 0.0)] / "catenary.fmu"
    with FmuInstance(fmu) as solo:
        start(solo, 100.0)
        alone = np.array([drive(solo, 1, n * 1e-3, 100.0)[0] for n in range(600)])
    with FmuInstance(fmu) as a, FmuInstance(fmu) as b:
        start(a)
        start(b, 100.0)
        ra, rb = [], []
        for n in range(600):
            ra.append(drive(a, 1, n * 1e-3)[0])
            rb.append(drive(b, 1, n * 1e-3, 100.0)[0])
    assert np.array_equal(np.array(rb), alone)
    assert not np.array_equal(np.array(ra), alone)


@pytest.mark.parametrize("fmi", (2, 3))
def test_validate_window_fmu(fmus, fmi):
    assert validate_fmu(str(fmus[(fmi, 0.0)] / "catenary.fmu")) == []


def test_fmutool_check_window_fmu(fmus):
    from fmu_helpers import assert_fmutool_compliant
    assert_fmutool_compliant(fmus[(2, 0.0)] / "catenary.fmu")
