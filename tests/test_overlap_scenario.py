"""A line with overlaps from a scenario file (issue 22 item 4; simulation.overlap_check): the
forms of [line], the run, summary.json's ``line.per_overlap``, timeseries.csv and the plot, the
commands that take it or refuse it in one line."""
import copy
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from simulation.schema import ScenarioError, check_scenario, scenario_from_data

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
from test_cli_abuse import toml_text  # noqa: E402


def raw_line(**line) -> dict:
    """en50318_300 as 3 sections of 5 spans (2 m elements, the former default step) joined by
    2-span overlaps; the further [line] fields set."""
    raw = tomllib.loads((ROOT / "scenarios" / "en50318_300.toml").read_text())
    raw["scenario"]["name"] = "overlaps"
    raw["catenary"].update({"local_deflection": True, "n_spans": 5, "element_length": 2.0})
    raw["run"].update(time_step=1e-3, beta=0.25)
    raw["cosim"]["communication_step"] = 1e-3
    raw.pop("evaluation", None)
    raw["evaluation"] = {"cutoff_hz": 20.0}
    raw["line"] = {"sections": 3, "joins": "overlap", "overlap": {"spans": 2}, **line}
    return raw


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "scenarios", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def one_error(p) -> str:
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(err) == 1 and err[0].startswith("error: "), p.stderr[-2000:]
    return err[0]


def test_the_forms_are_read_and_written_back():
    sc = scenario_from_data(raw_line(), "overlaps.toml")
    assert sc.line_joins == "overlap" and sc.line_overlap.spans == 2 and sc.line_designs is None
    check_scenario(sc)                                       # scenario_data round trip through the gate
    raw = raw_line(sections=[{}, {"span_lengths": [60.0, 60.0, 55.0, 60.0, 60.0],
                                  "dropper_positions": [[4.5, 10.875, 17.25, 23.625, 30.0, 36.375, 42.75, 49.125,
                                                         55.5]] * 2 + [[4.5, 12.0, 20.0, 27.5, 35.0, 42.5, 50.5]]
                                  + [[4.5, 10.875, 17.25, 23.625, 30.0, 36.375, 42.75, 49.125, 55.5]] * 2,
                                  "contact_presag": [[0.0] * 9] * 2 + [[0.0] * 7] + [[0.0] * 9] * 2,
                                  "contact_wire": {"tension": 22000.0}}, {"n_spans": 6}])
    sc = scenario_from_data(raw, "overlaps.toml")
    d = sc.line_designs
    assert [x.n_spans for x in d] == [5, 5, 6]
    assert d[1].span_lengths[2] == 55.0 and d[1].contact_wire.tension == 22000.0
    assert d[1].contact_wire.linear_mass == d[0].contact_wire.linear_mass      # merged field by field
    back = check_scenario(sc)
    assert back.line_designs == d


@pytest.mark.parametrize("change, field, words", [
    (lambda r: r["line"].update(joins="mast"), "line.overlap", ["only with [line] joins = 'overlap'"]),
    (lambda r: r.update(line={"sections": [{}, {}]}), "line.sections", ["joins = 'overlap'"]),
    (lambda r: r["line"].update(sections=[{}]), "line.sections", ["two or more"]),
    (lambda r: r.update(moving_window={}), "moving_window", ["one whole system"]),
    (lambda r: r["line"].update(sections=[{}, {"span_lengths": [58.0] * 5}]), "line.sections",
     ["same spans between the same masts"]),
    (lambda r: r["line"].update(sections=[{}, {"irregularity": {"rms": 0.01}}]), "catenary.irregularity",
     ["given once"]),
    (lambda r: r["line"]["overlap"].update(rise=1.9), "line.overlap.rise", ["droppers can hold"]),
    (lambda r: r["line"]["overlap"].update(spans=4), "line.overlap.spans", ["[2, 3]"]),
    (lambda r: r["catenary"].update(n_spans=4), "line.sections", ["needs at least 5"]),
    (lambda r: r["pantographs"][0].update(contact_damping=10.0), "pantographs[0].contact_damping",
     ["0 on a line with overlaps"]),
])
def test_what_does_not_fit_is_refused_in_one_line(change, field, words):
    raw = raw_line()
    change(raw)
    with pytest.raises(ScenarioError) as ei:
        scenario_from_data(raw, "overlaps.toml")
    e = ei.value
    assert e.field == field, str(e)
    assert "\n" not in str(e) and all(w in str(e) for w in words), str(e)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("overlaps")
    f = d / "overlaps.toml"
    f.write_text(toml_text(raw_line()))
    p = cli("run", str(f), "--mode", "monolithic", "--out", str(d / "out"))
    assert p.returncode == 0, p.stderr[-3000:]
    return f, d / "out", p.stdout


def test_a_run_reports_every_overlap(run_folder):
    f, out, stdout = run_folder
    s = json.loads((out / "summary.json").read_text())
    ln = s["line"]
    assert ln["joins"] == "overlap" and ln["sections"] == 3 and ln["spans"] == 11 and ln["length_m"] == 660.0
    assert [r["window_m"] for r in ln["per_section"]] == [[0.0, 240.0], [240.0, 420.0], [420.0, 660.0]]
    rows = ln["per_overlap"]
    assert [(r["start_m"], r["end_m"], r["crossing_m"], r["sections"]) for r in rows] == \
        [(180.0, 300.0, 240.0, [1, 2]), (360.0, 480.0, 420.0, [2, 3])]
    for r in rows:
        p = r["pantographs"][0]
        for k in ("max_force_N", "min_force_N", "std_force_N", "loss_of_contact_percent"):
            assert np.isfinite(p[k])
        t = r["transfer"][0]
        assert t["both_wires_from_m"] < r["crossing_m"] < t["both_wires_to_m"]
        assert t["max_force_entering_wire_N"] > 0 and t["max_force_leaving_wire_N"] > 0
    # the table printed: a row per section and per overlap
    assert "overlap   from–to [m]" in stdout and "\n2         360–480" in stdout
    head = (out / "timeseries.csv").open().readline().strip().split(",")
    assert "pantograph_force_on_later_wire_N" in head
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    x, F, S = (data[:, head.index(c)] for c in ("pantograph_x_m", "pantograph_contact_force_N",
                                                 "pantograph_force_on_later_wire_N"))
    on = np.isfinite(F)
    assert np.all(S[on & ((x < 180.0) | ((x > 300.0) & (x < 360.0)))] == 0.0)
    assert np.all((S[on] >= 0.0) & (S[on] <= F[on] + 1e-12))
    assert (out / "contact_force_overlaps.png").stat().st_size > 10_000


def test_the_schedule_gives_every_section_as_built(run_folder):
    f, _, _ = run_folder
    p = cli("schedule", str(f))
    assert p.returncode == 0, p.stderr
    assert p.stdout.count("\nsection ") == 3 and "dz [mm]" in p.stdout
    # section 1's last dropper: in the last span before its anchor, where its wire is highest
    sec1 = p.stdout.split("\nsection 2")[0]
    dz = [float(line.split()[5]) for line in sec1.splitlines() if line.strip()[:1].isdigit() and len(line.split()) == 6]
    assert dz[0] == 0.0 and 300.0 < dz[-1] < 500.0        # rise 0.5 m at the anchor (x = 300 m)


@pytest.mark.parametrize("command", [["run"], ["run", "--mode", "cosim"], ["export-ssp", "--output", "x.ssp"],
                                     ["build-fmus", "--out", "fmus"]])
def test_the_fmus_refuse_it_in_one_line(run_folder, tmp_path, command):
    f, _, _ = run_folder
    args = [command[0], str(f)] + [a if not a.endswith(("ssp", "fmus")) else str(tmp_path / a) for a in command[1:]]
    if command[0] == "build-fmus":
        args = ["build-fmus", "--scenario", str(f), "--out", str(tmp_path / "fmus")]
    line = one_error(cli(*args, timeout=60))
    assert "'line.joins' = 'overlap'" in line and "--mode monolithic" in line
    assert not (tmp_path / "x.ssp").exists() and not (tmp_path / "fmus").exists()


def test_everything_together_on_a_line_with_overlaps():
    """Sections of their own designs (the middle one stitched, with a shorter span and its own
    system heights), a deviation profile along the line and two pantographs 200 m apart: the
    statics as built put each wire at rise + deviation − pre-sag at every dropper (exact: held
    points), the run passes both pantographs through both overlaps from wire to wire, and the
    sections share no DOF (a run of section 1 alone is the line's until a head reaches the first
    overlap's entering wire)."""
    from catenary_model.irregularity import ContactWireIrregularity  # noqa: F401 (the kind built)
    from catenary_model.monolithic import simulate
    from catenary_model.overlap_system import overlap_line_system
    from catenary_model.statics import form_find
    from simulation.case import line_design, pantograph_runs, solver_options
    d9 = [4.5, 10.875, 17.25, 23.625, 30.0, 36.375, 42.75, 49.125, 55.5]
    raw = raw_line(sections=[{}, {"span_lengths": [60.0, 60.0, 50.0, 60.0, 60.0],
                                  "dropper_positions": [d9, d9, [5.0, 12.5, 20.0, 27.5, 35.0, 42.5], d9, d9],
                                  "contact_presag": [[0.0] * 9, [0.0] * 9, [0.0] * 6, [0.0] * 9, [0.0] * 9],
                                  "encumbrance": [1.2, 1.3, 1.3, 1.3, 1.3, 1.2],
                                  "stitch_wire": {"length": 18.0, "tension": 3000.0, "linear_mass": 0.31}},
                             {}])
    raw["catenary"]["irregularity"] = {"rms": 0.003, "wavelength_min": 5.0, "wavelength_max": 60.0, "seed": 3}
    p2 = copy.deepcopy(raw["pantographs"][0])
    p2.update(name="trailing", start_position=-200.0)
    raw["pantographs"].append(p2)
    raw["evaluation"]["window"] = [240.0, 360.0]
    sc = scenario_from_data(raw, "overlaps.toml", mode="monolithic")
    line = line_design(sc)
    assert line.sections[1].stitch_wire is not None and line.sections[0].stitch_wire is None
    irr = sc.catenary.contact_irregularity
    for k in range(3):
        d = line.section_design(k)
        st = form_find(d)
        x0 = line.section_x0(k)
        xd = st.dropper_x
        presag = np.concatenate([np.asarray(p) for p in d.contact_presag])
        rise = d.contact_irregularity.heights(xd) - irr.heights(xd + x0)     # the rise alone
        assert rise.min() >= 0.0 and (rise.max() > 0.1)
        np.testing.assert_allclose(st.contact_height[st.mesh.dropper_nodes],
                                   rise + irr.heights(xd + x0) - presag, atol=1e-12)
    system = overlap_line_system(line)
    t_end = (line.length + 200.0 - 40.0) / sc.run.speed
    r = simulate(system, pantograph_runs(sc), solver_options(sc), t_end=t_end)
    for J in range(2):
        x, F, S = r.x[J], r.force[J], r.force_split[J]
        for o in line.overlaps():
            both = (x >= o.start) & (x <= o.end) & (S > 0) & (F - S > 0)
            assert both.any() and x[both].min() < o.crossing < x[both].max(), (J, o)
    touch = int(np.argmax(r.force_split[0] > 0.0))
    one = simulate(system.parts[0], pantograph_runs(sc), solver_options(sc), t_end=r.t[touch - 1])
    np.testing.assert_allclose(r.force[:, :touch], one.force, atol=1e-9, rtol=0, equal_nan=True)


def test_a_monolithic_sweep_takes_a_line_with_overlaps(tmp_path):
    """A sweep's cases are checked in the sweep's mode: a monolithic sweep over the overlap's
    rise is read (a cosim one is refused for the FMUs, in one line)."""
    from sweeps import spec
    (tmp_path / "overlaps.toml").write_text(toml_text(raw_line()))
    f = tmp_path / "sweep.toml"
    f.write_text('[sweep]\nscenario = "overlaps.toml"\nmode = "monolithic"\n\n[grid]\n"line.overlap.rise" = [0.4, 0.6]\n')
    sw = spec.load_sweep(f)
    assert len(sw.cases) == 2
    f.write_text(f.read_text().replace('mode = "monolithic"', 'mode = "cosim"'))
    with pytest.raises(spec.SweepError, match="'line.joins' = 'overlap'"):
        spec.load_sweep(f)


def test_a_streamed_run_gives_the_same_files(run_folder, tmp_path):
    """A long run records to disk (numerics.run_result, the threshold lowered so that this one
    streams, chunk edges inside it): summary.json — per overlap too — and timeseries.csv are
    the in-memory run's, byte for byte but the wall time."""
    import os
    f, out, _ = run_folder
    env = {**os.environ, "CATENARY_COSIM_STREAM_STEPS": "1000", "CATENARY_COSIM_STREAM_CHUNK": "777"}
    p = subprocess.run([sys.executable, "-m", "scenarios", "run", str(f), "--mode", "monolithic", "--out",
                        str(tmp_path / "streamed")], cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    a = json.loads((out / "summary.json").read_text())
    b = json.loads((tmp_path / "streamed" / "summary.json").read_text())
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b
    assert (out / "timeseries.csv").read_bytes() == (tmp_path / "streamed" / "timeseries.csv").read_bytes()
