"""The moving-load local deflection on a line and in its moving window (issue 23, item 2;
catenary_model.window.MovingWindow.set_kernel, fmu_src/catenary/window.c: the loads' past
forces go on through every re-basing, cat_kernel_copy).

The kernel (catenary_model.moving_contact) depends on the contact wire, the element length, the
speed and h only, so every window of a line carries the same one; what it convolves is each
pantograph's history of forces, which is the pantograph's, not the window's."""
from dataclasses import replace

import numpy as np
import pytest

from catenary_model.discretise import discretise
from catenary_model.line import LineDesign
from catenary_model.monolithic import simulate
from catenary_model.moving_contact import with_contact_kernel
from catenary_model.window import WindowSettings, simulate_line
from fmu_helpers import line_scenario_raw
from scenarios.scenario import load_scenario
from simulation.case import pantograph_runs, solver_options
from simulation.schema import scenario_from_data
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def base():
    return load_scenario(ROOT / "scenarios" / "en50318_300.toml")     # moving-load, 0.35 m, FG 2 ms


def _section(base, n=3, **kw):
    c = base.catenary
    return replace(c, span_lengths=c.span_lengths[:n], dropper_positions=c.dropper_positions[:n],
                   contact_presag=c.contact_presag[:n], **kw)


def test_a_line_of_one_section_is_the_section(base):
    """A line of one section with the kernel is today's section run, bit for bit."""
    sec = _section(base)
    runs, opts = pantograph_runs(base), solver_options(base)
    a = simulate_line(LineDesign(sec, 1), runs, opts, t_end=1.0)
    b = simulate(with_contact_kernel(discretise(sec), [base.run.speed], opts.h), runs, opts, t_end=1.0)
    assert np.array_equal(a.force, b.force, equal_nan=True) and np.array_equal(a.z_wire, b.z_wire, equal_nan=True)


def test_the_window_with_the_kernel_against_the_full_line(base):
    """5 sections of 3 spans, 6 s at 300 km/h on the default window: the window against the full
    line, each with the kernel, to 0.05 N on the raw force (measured 0.007 N; the same window with
    the static local deflection against its full line: 0.008 N — the kernel adds no error of its
    own at the re-basings)."""
    runs, opts = pantograph_runs(base), solver_options(base)
    line = LineDesign(_section(base), 5)
    w = simulate_line(line, runs, opts, t_end=6.0)
    f = simulate_line(line, runs, opts, full=True, t_end=6.0)
    assert w.details["window"]["shifts"] >= 3
    on = np.isfinite(f.force[0]) & (f.x[0] < 480.0)
    d = float(np.max(np.abs(w.force[0][on] - f.force[0][on])))
    print(f"\nwindow against full with the kernel: {d:.4f} N")
    assert d < 0.05


def _line_scenario(fmi: int = 2):
    raw = line_scenario_raw(5, local_deflection="moving-load", n_spans=3)
    raw["moving_window"] = {"spans_ahead": 2, "spans_behind": 2, "layer_spans": 1}
    raw["cosim"]["fmi_version"] = fmi
    return scenario_from_data(raw, "line_kernel.toml")


@pytest.fixture(scope="module")
def python_window():
    from simulation.run import run_monolithic
    return run_monolithic(_line_scenario())


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_line_fmu_carries_the_kernel_through_every_rebasing(python_window, fmi):
    """The catenary FMU of a line with the moving-load kernel against the Python window, every
    step: 1e-6 N (compliance coupling; measured 3e-9 N: the same equations, the kernel's sums in
    another order)."""
    from simulation.run import run_cosim
    m = python_window
    c = run_cosim(_line_scenario(fmi), coupling="compliance")
    assert m.details["window"]["shifts"] >= 5
    n = min(m.force.shape[1], c.force.shape[1])
    assert np.nanmax(np.abs(m.force[:, :n] - c.force[:, :n])) < 1e-6
    assert np.nanmax(np.abs(m.z_wire[:, :n] - c.z_wire[:, :n])) < 1e-9


def test_what_a_line_with_the_kernel_refuses(base):
    from simulation.schema import ScenarioError, check_scenario
    from catenary_model.overlap import OverlapGeometry
    sc = replace(base, catenary=_section(base, n=5), line_sections=3)
    check_scenario(sc)                                              # a line takes it now
    with pytest.raises(ScenarioError, match="speed_profile_kmh"):
        check_scenario(replace(sc, run=replace(sc.run, speed_profile=((0.0, 80.0), (1.0, 83.3)))))
    with pytest.raises(ScenarioError, match="one contact wire under each head"):
        check_scenario(replace(sc, line_joins="overlap", line_overlap=OverlapGeometry(spans=2)))
