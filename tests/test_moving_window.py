"""Issue 12: a line of tensioning sections and the moving window (catenary_model.line,
catenary_model.window).  Small and coarse: the 30-span accuracy study and the 1000-span cost
are benchmarks/bench_moving_window.py."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model import banded
from catenary_model.discretise import discretise
from catenary_model.line import LineDesign
from catenary_model.monolithic import simulate
from catenary_model.window import (MovingWindow, WindowSettings, default_spans, full_line_system,
                                   resolve_settings, simulate_line, window_system)
from scenarios.scenario import load_scenario
from simulation.case import former_default
from simulation.case import pantograph_runs, solver_options
from simulation.schema import ScenarioError, scenario_from_data

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def base():
    # the EN 50318 case on the former default discretisation (static local deflection, trapezoidal
    # 1 ms: what these tests' steps are written for); a line or a moving window refuses the
    # moving-load local deflection of the bundled file
    return former_default(load_scenario(ROOT / "scenarios" / "en50318_300.toml"))


def _section(sc, n_spans, element_length=1.0):
    c = sc.catenary
    return replace(c, span_lengths=(c.span_lengths[0],) * n_spans,
                   dropper_positions=(c.dropper_positions[0],) * n_spans,
                   contact_presag=(c.contact_presag[0],) * n_spans, element_length=element_length)


def test_rank_k_factor_matches_dense():
    rng = np.random.default_rng(1)
    n, b = 40, 2
    off = -rng.random(n - 1)
    A = np.diag(4.0 + rng.random(n)) + np.diag(off, 1) + np.diag(off, -1)
    ab = np.zeros((b + 1, n))
    ab[0] = np.diag(A); ab[1, :-1] = np.diag(A, -1)
    G = rng.standard_normal((n, 2)); c = np.array([3.0, 0.5])
    f = banded.BandedFactor(ab, c, G)
    r = rng.standard_normal(n)
    dense = A + G @ np.diag(c) @ G.T
    assert np.allclose(f.solve(r), np.linalg.solve(dense, r), rtol=1e-12, atol=1e-12)
    R = rng.standard_normal((n, 3))
    assert np.allclose(f.solve(R), np.linalg.solve(dense, R), rtol=1e-12, atol=1e-12)


def test_window_covering_the_section_is_bit_identical(base):
    sec = _section(base, 4)
    runs = pantograph_runs(base)
    opts = solver_options(base)
    ref = simulate(discretise(sec), runs, opts, t_end=0.4)
    r = simulate_line(LineDesign(sec, 1), runs, opts, WindowSettings(3, 3, 2), t_end=0.4)
    assert r.details["window"] is None
    assert np.array_equal(ref.force, r.force, equal_nan=True)
    assert np.array_equal(ref.uplift, r.uplift)


def test_window_placement_and_transfer(base):
    sec = _section(base, 4)
    line = LineDesign(sec, 6)                                # 24 spans, sections of 4
    win = MovingWindow(line, WindowSettings(1, 1, 1, 10.0), 0.0)
    assert win.width == 3
    p = win.placement(9 * 60.0 + 10.0)                       # trailing pantograph in span 9
    assert p == (4, 12, 8, 11)                               # whole sections 1-2, active spans 8-10
    assert win.key(win.placement(13 * 60.0 + 1.0)) == win.key(p)    # the same one section on
    assert win.key(win.placement(10 * 60.0 + 1.0)) != win.key(p)
    a = win.system(p)
    assert a is win.system(win.placement(13 * 60.0 + 1.0))
    # coarse spans: one element between two clamps; active ones on the scenario's mesh
    x = a.wire_x
    assert np.sum((x > 0) & (x < 60.0)) == 9                 # span 4: its 9 droppers only
    assert np.sum((x > 4 * 60.0) & (x < 5 * 60.0)) > 50      # span 8: fine (1 m elements)
    # re-basing: the nodes both windows share keep their values exactly
    q = np.linspace(1.0, 2.0, a.n_dof)
    p2 = win.placement(10 * 60.0 + 10.0)
    (q2,) = win.transfer(p, p2, [q])
    b = win.system(p2)
    xa, xb = a.wire_x + 240.0, b.wire_x + win.offset(p2)
    for dm_a, dm_b in ((a.wire_dof, b.wire_dof), (a.messenger_dof, b.messenger_dof)):
        for i, xv in enumerate(xb):
            j = np.flatnonzero(np.abs(xa - xv) < 1e-9)
            if dm_b[i] >= 0 and j.size and dm_a[j[0]] >= 0:
                assert q2[dm_b[i]] == q[dm_a[j[0]]]


def test_window_ea_is_the_sections(base):
    sec = _section(base, 4)
    line = LineDesign(sec, 3)
    full = discretise(sec)
    inner = window_system(line, 0, 4)                       # section 1, whole
    assert inner.ea_coefficient == full.ea_coefficient
    assert np.allclose(inner.ea_vector, full.ea_vector)
    across = window_system(line, 2, 4)                      # spans 2-5: across the first join
    assert np.shape(across.ea_coefficient) == (2,) and across.ea_vector.shape == (across.n_dof, 2)
    assert np.allclose(across.ea_coefficient, full.ea_coefficient)
    # the line is periodic: the static dropper forces of a window equal the section's interior ones
    mid = window_system(line, 1, 2)
    assert np.allclose(mid.dropper_R0, full.dropper_R0[9:27])
    whole = full_line_system(line)
    assert np.shape(whole.ea_coefficient) == (3,)


def test_absorbing_layer_only_at_cuts(base):
    line = LineDesign(_section(base, 10), 1)
    at_start = window_system(line, 0, 5, 1, 20.0)
    inside = window_system(line, 2, 5, 1, 20.0)
    plain = window_system(line, 2, 5, 0, 0.0)
    d = inside.C[0] - plain.C[0]
    x = inside.wire_x
    assert np.all(d >= 0) and d.max() > 0
    xd = np.zeros(inside.n_dof)
    for dm in (inside.messenger_dof, inside.wire_dof):
        xd[dm[dm >= 0]] = x[dm >= 0]
    assert np.all(d[(xd > 60.0) & (xd < 240.0)] == 0.0)     # no damping added in the active spans
    d0 = at_start.C[0] - window_system(line, 0, 5, 0, 0.0).C[0]
    assert np.all(d0[xd < 240.0] == 0.0)                     # rear = real anchor: no layer


def test_moving_window_runs_along_a_line_close_to_the_full_model(base):
    sec = _section(base, 3)
    line = LineDesign(sec, 3)                               # 9 spans, 540 m, 2 joins
    runs = pantograph_runs(base)
    opts = solver_options(base)
    t_end = 5.0
    full = simulate_line(line, runs, opts, full=True, t_end=t_end)
    win = simulate_line(line, runs, opts, WindowSettings(2, 2, 1), t_end=t_end)
    wd = win.details["window"]
    assert wd["spans"] == 5 and wd["shifts"] >= 2
    assert win.uplift.shape == (8, len(win.t)) and win.uplift_max.shape == (8,)
    on = np.isfinite(full.force[0]) & (full.x[0] < 300.0)
    # measured 0.17 N on the raw contact force through two joins (docs/physics.md section 12)
    err = np.nanmax(np.abs(full.force[0][on] - win.force[0][on]))
    assert err < 0.5
    assert np.nanmean(win.force[0]) == pytest.approx(np.nanmean(full.force[0]), abs=0.05)
    # the absorbing layers are what makes the cuts quiet: fixed cuts without them, 3.5 N
    bare = simulate_line(line, runs, opts, WindowSettings(2, 2, 0), t_end=t_end)
    assert np.nanmax(np.abs(full.force[0][on] - bare.force[0][on])) > 5 * err


def test_speed_profile_on_a_long_line(base):
    sec = _section(base, 2, element_length=2.0)
    line = LineDesign(sec, 20)                              # 40 spans, 2.4 km
    runs = [replace(p, speed_profile=((0.0, 1.0), (2.0, 60.0))) for p in pantograph_runs(base)]
    r = simulate_line(line, runs, solver_options(base), WindowSettings(1, 1, 1), t_end=3.0)
    assert r.details["window"]["spans"] == 3
    assert r.x[0, -1] == pytest.approx(61.0 + 60.0, rel=1e-6)
    assert np.all(np.isfinite(r.force[0]))


def test_default_extents_follow_the_physics(base):
    d = base.catenary
    slow, fast = default_spans(d, 100 / 3.6), default_spans(d, 300 / 3.6)
    assert 3 <= fast <= slow
    s = resolve_settings(WindowSettings(spans_ahead=4), d, 300 / 3.6)
    assert s.spans_ahead == 4 and s.spans_behind == fast and s.layer_damping > 0


def _raw(**tables):
    import tomllib
    raw = tomllib.loads((ROOT / "scenarios" / "en50318_300.toml").read_text())
    raw["catenary"]["local_deflection"] = True     # a line refuses the moving-load local deflection;
    raw["run"].update(time_step=1e-3, beta=0.25)   # the former default step these tests are written for
    raw["cosim"]["communication_step"] = 1e-3
    raw.update(tables)
    return raw


def test_schema_line_and_window_tables():
    sc = scenario_from_data(_raw(line={"sections": 5}, moving_window={"spans_ahead": 4}), "t.toml")
    assert sc.line_sections == 5 and sc.moving_window.spans_ahead == 4
    assert sc.moving_window.spans_behind is None
    plain = scenario_from_data(_raw(), "t.toml")
    assert plain.line_sections == 1 and plain.moving_window is None
    with pytest.raises(ScenarioError, match="line.sections"):
        scenario_from_data(_raw(line={"sections": 0}), "t.toml")
    with pytest.raises(ScenarioError, match="moving_window.span_ahead"):
        scenario_from_data(_raw(moving_window={"span_ahead": 3}), "t.toml")
    with pytest.raises(ScenarioError, match="moving_window"):
        scenario_from_data(_raw(moving_window=3), "t.toml")
    off = scenario_from_data(_raw(line={"sections": 2}, moving_window={"enabled": False}), "t.toml")
    assert off.moving_window is None


def test_bundled_long_line_scenario_parses():
    from simulation.case import end_time, line_length
    sc = load_scenario(ROOT / "scenarios" / "en50318_300_line30km.toml")
    assert line_length(sc) == pytest.approx(30000.0)
    assert end_time(sc) == pytest.approx(30000.0 / (300 / 3.6))


def test_line_scenario_runs_summarises_and_plots(tmp_path):
    from scenarios.runner import save_run
    from simulation.run import run
    from simulation.summary import summarize
    raw = _raw(line={"sections": 3}, moving_window={"spans_ahead": 1, "spans_behind": 1, "layer_spans": 1})
    raw["catenary"].update(n_spans=2, element_length=2.0)
    raw["evaluation"]["window"] = [120.0, 240.0]
    sc = scenario_from_data(raw, "line.toml")
    r = run(sc, "monolithic")
    s = summarize(sc, r)
    ln = s["line"]
    assert ln["sections"] == 3 and ln["spans"] == 6 and len(ln["per_section"]) == 3
    assert ln["moving_window"]["spans"] == 3
    assert len(ln["two_span_std_along_line"]["x_m"]) == 5
    assert s["max_uplift_at_support_mm"] > 0
    out = tmp_path / "out"
    assert save_run(out, sc, r, s) == 0
    assert (out / "std_along_line.png").exists() and (out / "summary.json").exists()
    # mode cosim runs a line too (the catenary FMU's moving window): tests/test_window_fmu.py
