"""Issue 22 item 5 on a line of sections: a contact-wire deviation profile along the line, in
the moving window, in the Python reference and in the catenary FMU.

On a line the profile's x is the line's abscissa (from its first mast): a piece of the line
(``LineDesign.spans_design``) sees it from the piece's first mast on (the irregularity's
``offset``), its statics as built are the line's there, and — the line no longer repeating —
every placement of the window is a window system of its own (``MovingWindow.key`` takes the
first span).  Through the FMUs their number is bounded (simulation.budget
MAX_DISTINCT_WINDOWS: the resource holds them all); the Python window forms them as it goes.

Tolerances as tests/test_stitched_line.py: FMU against ``simulate_line`` 1e-9 m, 1e-6 N every
step (round-off of the same algorithm on the same systems); window against the full line
0.3 N on the raw force (3 active spans either side, one-span layers: the plain line's own
error there is 0.18 N, the profile's 0.20 N).
"""
from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model.irregularity import ContactWireIrregularity
from catenary_model.line import LineDesign
from catenary_model.window import MovingWindow, WindowSettings, full_line_system, resolve_settings, simulate_line
from cosim.master import PantographSpec, run_cosim_fmus
from fmu_builder.cache import build_line_fmus
from scenarios.scenario import load_scenario
from simulation.case import former_default, pantograph_runs, solver_options
from simulation.parameters import catenary_parameters, pantograph_parameters

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = WindowSettings(3, 3, 1)
T_END = 7.0                # 0 → 583 m at 300 km/h: windows cut ahead, then behind (the join at 180 m)
# [open] 2 mm RMS over 5-120 m, k^-2 (docs/validation.md section 4's form), a fixed seed
PSD = ContactWireIrregularity("psd", wavelength_min=5.0, wavelength_max=120.0, slope=2.0, rms=0.002, seed=11,
                              n_waves=2048)


@pytest.fixture(scope="module")
def base():
    return former_default(load_scenario(ROOT / "scenarios" / "en50318_300.toml"))


@pytest.fixture(scope="module")
def line(base):
    from fmu_helpers import small_line
    return small_line(base, 5, contact_irregularity=PSD)


def test_a_piece_of_the_line_sees_the_profile_from_where_it_starts(line):
    x = np.linspace(0.0, 180.0, 721)
    piece = line.spans_design(3, 6)                      # the second section: 180 .. 360 m
    assert piece.contact_irregularity.offset == 180.0
    assert np.array_equal(piece.contact_irregularity.heights(x), PSD.heights(x + 180.0))
    assert line.spans_design(0, 15).contact_irregularity is PSD        # from the line's start: itself
    # the full line's statics as built: the wire at design height + dz at every dropper clamp
    full = full_line_system(line)
    d = full.statics.dropper_x
    assert np.max(np.abs(full.statics.contact_deviation[np.searchsorted(full.wire_x, d)] - PSD.heights(d))) <= 1e-9


def test_every_place_is_its_own_window(line, base):
    # 12 sections: a plain line repeats in the middle, so its windows share keys there
    settings = resolve_settings(SETTINGS, line.section, base.run.speed)
    win = MovingWindow(LineDesign(line.section, 12), settings, 0.0)
    plain = MovingWindow(LineDesign(replace(line.section, contact_irregularity=None), 12), settings, 0.0)
    sup = win.line.support_positions_array
    places = {win.placement(float(x)) for x in sup[:-1]}
    assert len({win.key(p) for p in places}) == len(places)
    assert len({plain.key(p) for p in places}) < len(places) / 2


@pytest.fixture(scope="module")
def against_full(line, base):
    from fmu_helpers import line_window_against_full
    return line_window_against_full(line, base, SETTINGS, T_END, 540.0)


def test_window_runs_close_to_the_full_irregular_line(line, base, against_full):
    reference, err = against_full
    assert reference.details["window"]["shifts"] >= 2
    # the window's own approximation: the plain line's is 0.18 N here (0.20 N with the profile;
    # with two-span layers 0.064 N and 0.073 N)
    assert err < 0.3, err
    # and the profile is felt: the same line without it runs differently
    plain = simulate_line(LineDesign(replace(line.section, contact_irregularity=None), 5), pantograph_runs(base),
                          solver_options(base), SETTINGS, t_end=T_END)
    on = np.isfinite(plain.force[0]) & (plain.x[0] < 540.0)
    assert np.nanmax(np.abs(plain.force[0][on] - reference.force[0][on])) > 1.0


def test_fmu_window_equals_the_reference(tmp_path, line, base, against_full):
    from fmu_helpers import line_fmu_run
    reference = against_full[0]
    r = line_fmu_run(line, base, SETTINGS, tmp_path, 2, T_END)
    assert np.array_equal(np.isnan(r.force), np.isnan(reference.force))
    dz = np.nanmax(np.abs(r.z_wire - reference.z_wire))
    dF = np.nanmax(np.abs(r.force - reference.force))
    assert dz <= 1e-9 and dF <= 1e-6, (dz, dF)


def _file(tmp_path, sections: int, n_waves: int = 2048) -> Path:
    from fmu_helpers import line_scenario_raw
    from sweeps.results import toml_dumps
    d = line_scenario_raw(sections, n_spans=3, irregularity={"rms": 0.002, "wavelength_min": 5.0,
                                                            "wavelength_max": 120.0, "seed": 3, "n_waves": n_waves})
    del d["evaluation"]["window"]
    f = tmp_path / f"line{sections}.toml"
    f.write_text(toml_dumps(d))
    return f


def _one_line(p) -> str:
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "Traceback" not in p.stderr, p.stderr[-2000:]
    return lines[0]


def test_the_gate_bounds_what_an_irregular_line_costs(tmp_path):
    run = lambda f, *a: subprocess.run([sys.executable, "-m", "scenarios", "schedule", str(f), *a], cwd=ROOT,  # noqa
                                       capture_output=True, text=True, timeout=120)
    # the profile must not repeat along the line (not only the section)
    line = _one_line(run(_file(tmp_path, 40, n_waves=64)))
    assert "catenary.irregularity.n_waves" in line and "shorter than the line (7200 m)" in line, line
    # through the FMUs every place is a window system of the FMU's resource: bounded
    long_line = _file(tmp_path, 150, n_waves=8192)
    p = subprocess.run([sys.executable, "-m", "scenarios", "run", str(long_line), "--mode", "cosim"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    line = _one_line(p)
    assert "at most 400 distinct windows" in line and "--mode monolithic" in line, line


def test_everything_together_with_two_pantographs(tmp_path, base):
    """Stitch wires, per-support encumbrance and the deviation profile on one line, two
    pantographs 60 m apart (the window spans both): the FMU's window is the reference's
    (≤ 1e-9 m, 1e-6 N every step, both pantographs)."""
    from catenary_model.design import StitchWire
    from fmu_helpers import small_line
    line = small_line(base, 5, contact_irregularity=PSD, stitch_wire=StitchWire(18.0, 3000.0, 0.31, 0.2),
                      support_encumbrance=(1.2, 1.35, 1.3, 1.2))
    settings = WindowSettings(2, 2, 2)
    starts = (60.0, 0.0)
    runs = [replace(pantograph_runs(base)[0], x0=x0) for x0 in starts]
    ref = simulate_line(line, runs, solver_options(base), settings, t_end=4.0)
    assert ref.details["window"]["shifts"] >= 2
    win = MovingWindow(line, resolve_settings(settings, line.section, base.run.speed), 60.0)
    cat, pan = build_line_fmus(win, solver_options(base), tmp_path, 2)
    p = base.pantographs[0]
    specs = [PantographSpec(f"{p.design.name}{i}", x0, base.run.speed, dict(pantograph_parameters(base, p), x0=x0))
             for i, x0 in enumerate(starts)]
    # the coupling iterated to 1e-11 N: at the default tolerance the stitched pair stops 1.2e-5 N
    # from the monolithic fixed point at the first step (2e-7 N without the stitch wires); iterated
    # out, the FMU and the reference agree to 1.6e-9 N
    r = run_cosim_fmus(cat, pan, specs, catenary_parameters(base), 4.0, 1e-3, "compliance",
                       section=(0.0, line.length), support_x=line.support_positions_array[1:-1], line=True,
                       tolerance=1e-11, max_iterations=200)
    assert np.array_equal(np.isnan(r.force), np.isnan(ref.force))
    for J in range(2):
        dz = np.nanmax(np.abs(r.z_wire[J] - ref.z_wire[J]))
        dF = np.nanmax(np.abs(r.force[J] - ref.force[J]))
        assert dz <= 1e-9 and dF <= 1e-6, (J, dz, dF)
