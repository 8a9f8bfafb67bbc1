"""Overlaps between tensioning sections (issue 22 item 4; catenary_model.overlap, overlap_system,
monolithic.contact_step with a contact spring per wire; docs/physics.md §15).

The line: 3 sections of 5 spans of en50318_300 (60 m) with 2-span overlaps, 1 m elements, the
former default step (trapezoidal, 1 ms) — small enough to run in seconds; the claims do not
depend on the mesh."""
from dataclasses import replace

import numpy as np
import pytest

from catenary_model.monolithic import PantographRun, simulate
from catenary_model.overlap import OverlapGeometry, OverlapLine, line_of_sections
from catenary_model.overlap_system import overlap_line_system
from catenary_model.solver import CatenaryIntegrator
from catenary_model.statics import form_find, total_weight
from simulation.case import former_default, pantograph_runs, solver_options
from scenarios.scenario import load_scenario
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def base():
    return former_default(load_scenario(ROOT / "scenarios" / "en50318_300.toml"))


def _section(base, n=5, **kw):
    c = base.catenary
    return replace(c, span_lengths=(c.span_lengths[0],) * n, dropper_positions=(c.dropper_positions[0],) * n,
                   contact_presag=(c.contact_presag[0],) * n, element_length=1.0, **kw)


@pytest.fixture(scope="module")
def line(base):
    return line_of_sections(_section(base), 3, OverlapGeometry(spans=2))


@pytest.fixture(scope="module")
def system(line):
    return overlap_line_system(line)


@pytest.fixture(scope="module")
def run(base, system, line):
    return simulate(system, pantograph_runs(base), solver_options(base), t_end=(line.length - 30.0) / base.run.speed)


def test_geometry_of_the_line(line):
    # 5 + 3 + 3 spans of 60 m: the overlaps are spans 4-5 of each section = spans 1-2 of the next
    assert line.n_spans == 11 and line.length == pytest.approx(660.0, abs=1e-12)
    ov = line.overlaps()
    assert [(o.start, o.end, o.crossing) for o in ov] == [(180.0, 300.0, 240.0), (360.0, 480.0, 420.0)]
    assert line.section_windows() == [(0.0, 240.0), (240.0, 420.0), (420.0, 660.0)]


def test_sections_that_do_not_fit_are_refused(base):
    a = _section(base)
    with pytest.raises(ValueError, match="same spans between the same masts"):
        OverlapLine((a, replace(a, span_lengths=(55.0,) + a.span_lengths[1:])), OverlapGeometry(spans=2))
    with pytest.raises(ValueError, match="needs at least 5"):
        line_of_sections(_section(base, n=4), 3, OverlapGeometry(spans=2))
    with pytest.raises(ValueError, match="kappa and law"):
        OverlapLine((a, replace(a, droppers=replace(a.droppers, kappa=0.05))), OverlapGeometry(spans=2))
    with pytest.raises(ValueError, match="2 or 3 spans"):
        OverlapGeometry(spans=4)


def test_each_wire_hangs_as_built(line):
    """Form-finding of a section as built: its wire at the rise H(x) = rise ((x − x_c)/(x_a − x_c))²
    at every dropper and at its anchor (exact: they are held points), 0 where it is in running;
    the weight the masts carry is the section's own (the rise moves no weight)."""
    g = line.geometry
    for k in range(3):
        d = line.section_design(k)
        st = form_find(d)
        x0 = line.section_x0(k)
        xd = st.dropper_x + x0
        H = np.zeros_like(xd)
        for o in line.overlaps():
            if o.left == k:                  # its wire leaves: rises after the crossing
                s = np.clip((xd - o.crossing) / (o.end - o.crossing), 0, None)
                H += g.rise * s * s
            if o.left + 1 == k:              # its wire comes in: descends to the crossing
                s = np.clip((o.crossing - xd) / (o.crossing - o.start), 0, None)
                H += g.rise * s * s
        presag = np.concatenate([np.asarray(p) for p in d.contact_presag])
        np.testing.assert_allclose(st.contact_height[st.mesh.dropper_nodes], H - presag, atol=1e-12)
        ends = st.contact_height[st.mesh.support_nodes[[0, -1]]]
        assert ends[0] == pytest.approx(g.rise if k > 0 else 0.0, abs=1e-12)
        assert ends[1] == pytest.approx(g.rise if k < 2 else 0.0, abs=1e-12)
        assert st.total_weight == pytest.approx(total_weight(d), rel=1e-10)
        assert np.all(st.dropper_force > 0) and np.all(st.dropper_length > 0)


def test_sections_share_no_dof(line, system):
    """A static load on section 1's wire (outside the overlaps) moves section 1 exactly as its own
    system does, and nothing else: the line's blocks are independent (1e-12 m: the two solves
    differ only in the Woodbury arithmetic of three EA terms against one)."""
    from dataclasses import replace as rep
    from catenary_model.options import SolverOptions
    opts = SolverOptions()
    whole = CatenaryIntegrator(system, opts)
    whole.static([200.0], [100.0])
    own = CatenaryIntegrator(system.parts[0], opts)
    own.static([200.0], [100.0])
    o1 = system.dof_offsets[1]
    np.testing.assert_allclose(whole.q[:o1], own.q, atol=1e-12)
    assert np.all(whole.q[o1:] == 0.0)


def test_static_contact_with_two_wires_at_the_crossing(base, line, system):
    """The pantograph at rest at the crossing point, where both wires are at the working height:
    each wire carries its own contact spring.  Against an independent solve of the same statics —
    each section's compliance under the head from its own system (unit-load static solves), the
    pantograph's chain compliance Σ 1/k_i, the springs F_w = F_s + k_s (z − c_w F_w), z = C (F_s −
    F_1 − F_2) — to 1e-9 N (a linear 3 × 3 system; no dropper goes slack at 120 N)."""
    from catenary_model.options import SolverOptions
    o = line.overlaps()[0]
    pan = base.pantographs[0].design
    r = simulate(system, [PantographRun(pan, o.crossing, base.run.speed)], solver_options(base), t_end=0.0)
    c = []
    for k in (0, 1):
        cat = CatenaryIntegrator(system.parts[k], SolverOptions())
        xl = o.crossing - system.x_offsets[k]
        cat.static([1.0], [xl])
        c.append(cat.wire_displacement(xl, 1.0)[0])
    C = sum(1.0 / kk for kk in pan.stiffnesses)
    ks, Fs = pan.contact_stiffness, pan.static_force
    # unknowns z, F1, F2: F_w − ks (z − c_w F_w) = Fs ; z + C (F1 + F2) = C Fs
    A = np.array([[-ks, 1 + ks * c[0], 0.0], [-ks, 0.0, 1 + ks * c[1]], [1.0, C, C]])
    z, F1, F2 = np.linalg.solve(A, [Fs, Fs, C * Fs])
    assert r.force[0, 0] == pytest.approx(F1 + F2, abs=1e-9)
    assert r.force_split[0, 0] == pytest.approx(F2, abs=1e-9)
    assert r.z_head[0, 0] == pytest.approx(z, abs=1e-12)
    assert 0.3 < F2 / (F1 + F2) < 0.7           # both wires carry a good part of it


def test_the_line_is_its_first_section_until_the_second_wire_is_touched(base, line, system, run):
    """Until the head first touches section 2's wire, the run is that of section 1 alone, as built
    (its own system): to 1e-9 N (the same equations; only the factorisation's arithmetic differs)."""
    touch = int(np.argmax(run.force_split[0] > 0.0))
    assert touch > 0 and run.x[0, touch] > line.overlaps()[0].start
    one = simulate(system.parts[0], pantograph_runs(base), solver_options(base), t_end=run.t[touch - 1])
    np.testing.assert_allclose(run.force[0, :touch], one.force[0], atol=1e-9, rtol=0)
    np.testing.assert_allclose(run.z_head[0, :touch], one.z_head[0], atol=1e-12, rtol=0)


def test_the_contact_passes_from_wire_to_wire_without_a_jump(line, run):
    """Through every overlap the force passes continuously from the leaving wire to the entering
    one: each wire takes up and lets go of its part in no more than the force changes in one step
    on the plain spans before the overlap (a spring that begins to press, not a step), both
    carry force together over a stretch around the crossing point, and the total force changes
    from step to step through the overlap no more than 1.5 × on those plain spans (a jump at the
    crossing would show there)."""
    x, F, S = run.x[0], run.force[0], run.force_split[0]
    dF = np.abs(np.diff(F))
    for o in line.overlaps():
        if o.end > x.max():
            continue
        inside = (x >= o.start) & (x <= o.end) & np.isfinite(F)
        plain = (x >= o.start - 120.0) & (x < o.start)
        step = dF[plain[:-1]].max()
        idx = np.flatnonzero(inside)
        first_on = idx[np.argmax(S[idx] > 0)]
        leaving = F - S
        last_on = idx[np.flatnonzero(leaving[idx] > 0)[-1]]
        assert 0 < S[first_on] <= step and 0 < leaving[last_on] <= step, (o, S[first_on], leaving[last_on], step)
        both = inside & (S > 0) & (leaving > 0)
        xs = x[both]
        assert xs.min() < o.crossing < xs.max()
        assert dF[inside[:-1]].max() <= 1.5 * step


def test_MI_and_MK_agree_through_an_overlap(base, system, line, run):
    """The dropper iteration with two contact springs on one head: MI against MK over the first
    overlap (their difference is MI's convergence tolerance times the system's stiffness: 0.05 N
    over 6 000 steps with slack droppers)."""
    o = line.overlaps()[0]
    t_end = (o.end + 10.0) / base.run.speed
    mi = simulate(system, pantograph_runs(base), solver_options(base, algorithm="MI"), t_end=t_end)
    n = len(mi.t)
    assert np.nanmax(np.abs(mi.force[0] - run.force[0, :n])) < 0.05
    assert np.nanmax(np.abs(mi.force_split[0] - run.force_split[0, :n])) < 0.05


def test_the_transfer_is_continuous_under_refinement(base, system, line, run):
    """An independent check that no force jumps through the overlap: the largest change of the
    force from one step to the next inside it halves with the step (1 ms → 0.5 ms: measured 59.4
    → 34.3 N, and 18.8 N at 0.25 ms; the plain spans before it 54.4 → 37.6 → 20.2 N) — a
    continuous force changes per step in proportion to h; a jump, at the crossing point or where
    a wire takes up or lets go, would not shrink (ratio ≤ 0.7)."""
    o = line.overlaps()[0]

    def largest_step(r):
        x, F = r.x[0], r.force[0]
        ins = (x[1:] >= o.start) & (x[1:] <= o.end) & np.isfinite(F[1:]) & np.isfinite(F[:-1])
        return float(np.abs(np.diff(F))[ins].max())

    half = simulate(system, pantograph_runs(base), solver_options(base, h=5e-4), t_end=(o.end + 5.0) / base.run.speed)
    assert largest_step(half) <= 0.7 * largest_step(run)
