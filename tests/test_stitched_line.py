"""Issue 22 on a line of sections: stitch wires and per-support system heights in the moving
window, in the Python reference and in the catenary FMU.

A line repeats its section: the stitch wire runs at every mast of the line, the joins
between sections included (an ordinary mast), and a per-support encumbrance is the same at a
join for both sections (the gate asks its first and last values to be equal).  A window
carries the stitch wires at its interior masts; at a cut (a section join, beyond the
absorbing layer) the window ends on a fixed mast without one.  The re-basing moves the
stitch wires' state node by node like the wires' (a stitch wire's clamp is a messenger
point: a node it gains between coarse clamps is interpolated from them), in
``MovingWindow.transfer`` and its C twin (``window.c``, the resource's ``stitch_dof``
records, format version 2).

Small and coarse as tests/test_window_fmu.py: 5 sections of 3 spans (900 m), 1 m elements,
3 active spans either side and two-span layers (SETTINGS), 7 s (cuts ahead and behind); the
same tolerances: the FMU against ``simulate_line`` to 1e-9 m and 1e-6 N every step
(round-off of the same algorithm on the same systems), the window against the full line to
0.4 N on the raw force (measured 0.28 N; the plain line's 0.064 N).
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model.design import StitchWire
from catenary_model.line import LineDesign
from catenary_model.window import MovingWindow, WindowSettings, full_line_system, resolve_settings, simulate_line
from fmu_builder.resource import windows_text
from scenarios.scenario import load_scenario
from simulation.case import former_default, solver_options

ROOT = Path(__file__).resolve().parents[1]
# A stitched line carries what a cut leaves out further than a plain one: window against full
# line, raw force over 7 s on 5 sections of 3 spans (cuts ahead and behind), measured: 3 active
# spans either side and one-span layers 0.18 N plain, 0.70 N stitched; two-span layers 0.064 N
# plain, 0.28 N stitched.  So two-span layers here.
SETTINGS = WindowSettings(3, 3, 2)
T_END = 7.0                # 0 → 583 m at 300 km/h: windows cut ahead, then behind (the join at 180 m)
# [likely] a Re 330-like stitch wire (as tests/test_stitch_wire.py): 18 m, 3 kN, Bz II 35
STITCH = StitchWire(length=18.0, tension=3000.0, linear_mass=0.31, clamp_mass=0.2)


@pytest.fixture(scope="module")
def base():
    return former_default(load_scenario(ROOT / "scenarios" / "en50318_300.toml"))


@pytest.fixture(scope="module")
def line(base):
    from fmu_helpers import small_line
    return small_line(base, 5, stitch_wire=STITCH, support_encumbrance=(1.2, 1.35, 1.3, 1.2))


def window_of(line, base):
    return MovingWindow(line, resolve_settings(SETTINGS, line.section, base.run.speed), 0.0)


def test_the_full_line_has_a_stitch_wire_at_every_mast(line):
    full = full_line_system(line)
    # 8 interior masts (2 of them joins), each a stitch wire with its own DOFs
    runs = np.flatnonzero(np.diff(np.concatenate([[0], (full.stitch_dof >= 0).astype(int), [0]])) == 1)
    assert len(runs) == line.n_spans - 1
    # the section repeats: the droppers' static forces of the middle section are the first's
    n_d = len(line.section.dropper_positions[0]) * 3
    assert np.allclose(full.dropper_R0[n_d:2 * n_d], full.dropper_R0[:n_d], rtol=0.05)


def test_line_refuses_what_a_join_cannot_have(line):
    with pytest.raises(ValueError, match="equal"):
        LineDesign(replace(line.section, support_encumbrance=(1.2, 1.35, 1.3, 1.25)), 3)


@pytest.fixture(scope="module")
def against_full(line, base):
    from fmu_helpers import line_window_against_full
    return line_window_against_full(line, base, SETTINGS, T_END, 540.0)


@pytest.fixture(scope="module")
def reference(against_full):
    return against_full[0]


def test_window_runs_close_to_the_full_stitched_line(against_full):
    reference, err = against_full
    assert reference.details["window"]["shifts"] >= 2
    assert err < 0.4, err


def test_stitched_window_resource_carries_the_stitch_dofs(line, base):
    win = window_of(line, base)
    text = windows_text(win, solver_options(base))
    assert text.startswith("CATENARY_WINDOWS 2\n")
    assert text.count("\nstitch_dof ") == text.count("\nwindow ") >= 2


@pytest.mark.parametrize("fmi", (2, 3))
def test_fmu_window_equals_the_reference(tmp_path, line, base, reference, fmi):
    from fmu_helpers import line_fmu_run
    r = line_fmu_run(line, base, SETTINGS, tmp_path, fmi, T_END)
    assert np.array_equal(np.isnan(r.force), np.isnan(reference.force))
    dz = np.nanmax(np.abs(r.z_wire - reference.z_wire))
    dF = np.nanmax(np.abs(r.force - reference.force))
    assert dz <= 1e-9 and dF <= 1e-6, (dz, dF)
    # the masts the pantograph passed (the FMU's uplift outputs are the masts around it; the
    # reference's window also holds masts further ahead, which move a little)
    passed = line.support_positions_array[1:-1] <= np.nanmax(reference.x)
    assert np.max(np.abs(r.uplift_max[passed] - reference.uplift_max[passed])) <= 1e-9


def test_a_stitched_line_file_runs_the_same_in_both_modes():
    """The scenario-file form — ``[catenary.stitch_wire]``, ``encumbrance`` per support, ``[line]``
    and ``[moving_window]`` — through the gate, the Python window and the FMUs: the same run
    (≤ 1e-9 m, 1e-6 N) and the same per-section statistics."""
    import tomllib

    from simulation.run import run
    from simulation.schema import scenario_from_data
    from simulation.summary import summarize
    from fmu_helpers import line_scenario_raw
    raw = line_scenario_raw(encumbrance=[1.2, 1.4, 1.2],
                            stitch_wire={"length": 18.0, "tension": 3000.0, "linear_mass": 0.31, "clamp_mass": 0.2})
    sc = scenario_from_data(raw, "line.toml", mode="cosim")
    assert sc.catenary.stitch_wire is not None and sc.catenary.support_encumbrance == (1.2, 1.4, 1.2)
    mono = run(sc, "monolithic")
    co = run(sc, "cosim", coupling="compliance")
    assert mono.details["window"]["shifts"] >= 2
    assert np.array_equal(np.isnan(co.force), np.isnan(mono.force))
    assert np.nanmax(np.abs(co.z_wire - mono.z_wire)) <= 1e-9
    assert np.nanmax(np.abs(co.force - mono.force)) <= 1e-6
    sm, sco = summarize(sc, mono), summarize(sc, co)
    for a, b in zip(sm["line"]["per_section"], sco["line"]["per_section"]):
        for pa, pb in zip(a["pantographs"], b["pantographs"]):
            for k in ("mean_force_N", "std_force_N", "max_force_N", "stat_min_N"):
                assert pa[k] == pytest.approx(pb[k], abs=1e-6), k


def test_a_line_exports_its_line_fmu_as_ssp(tmp_path):
    """``export-ssp`` of a line packs the line's catenary FMU (its moving window: x_J over the
    whole line), not one section's — no pantograph leaves its wire — and it runs in libcosim."""
    import io
    import subprocess
    import sys
    import zipfile

    import fmu_helpers
    from fmu_helpers import line_scenario_raw
    from sweeps.results import toml_dumps
    src = tmp_path / "line.toml"
    d = line_scenario_raw(encumbrance=[1.2, 1.4, 1.2], stitch_wire={"length": 18.0, "tension": 3000.0,
                                                                     "linear_mass": 0.31})
    src.write_text(toml_dumps(d))
    out = tmp_path / "line.ssp"
    p = subprocess.run([sys.executable, "-m", "scenarios", "export-ssp", str(src), "--out", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "outside the contact wire" not in p.stderr, p.stderr
    with zipfile.ZipFile(out) as z, zipfile.ZipFile(io.BytesIO(z.read("resources/catenary.fmu"))) as cat:
        assert "resources/catenary_windows.txt" in cat.namelist()
    res, _ = fmu_helpers.libcosim_run(out, 2.0, {"pantograph": ["F_contact", "x"]}, None, 1e-3)
    assert res[("pantograph", "x")][-1] == pytest.approx(2.0 * 300 / 3.6, rel=1e-9)
    assert 100.0 < float(np.mean(res[("pantograph", "F_contact")])) < 130.0


def test_a_sweep_case_on_a_line_runs_the_line():
    """A sweep's case of a line scenario runs the line (its window, the line's FMUs), as
    ``catenary-cosim run`` does — not the section's system, whose wire the pantograph left (every
    such case failed with an empty evaluation window): the same summary in both modes."""
    import tomllib

    from scenarios.runner import run_scenario
    from simulation.schema import scenario_from_data
    from sweeps.run_case import run_case
    from fmu_helpers import line_scenario_raw
    raw = line_scenario_raw(stitch_wire={"length": 18.0, "tension": 3000.0, "linear_mass": 0.31})
    for mode in ("monolithic", "cosim"):
        case = run_case(raw, "line.toml", mode)["summary"]
        _, direct = run_scenario(scenario_from_data(raw, "line.toml", mode=mode), mode, progress=False)
        for k in ("mean_force_N", "std_force_N", "max_force_N", "stat_min_N"):
            assert case["pantographs"][0][k] == direct["pantographs"][0][k], (mode, k)
        assert case["line"]["per_section"] == direct["line"]["per_section"], mode
