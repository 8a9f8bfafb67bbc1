"""Geometry deviations of the contact wire, ``[catenary.irregularity]`` (issue 22, item 5;
catenary_model.irregularity, docs/physics.md section 14): the profile's reproducibility and
spectrum, the statics as built, the contact law in the monolithic solver and the catenary FMU
(FMI 2 and 3, one and two pantographs), a measured CSV profile through the CLI, the gate's
refusals as real processes, and the Monte Carlo over seeds on the sweep engine."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model.discretise import discretise
from catenary_model.irregularity import ContactWireIrregularity
from catenary_model.statics import form_find
from fmu_builder.resource import system_text
from scenarios.scenario import load_scenario
from simulation.case import former_default
from simulation.run import run_cosim, run_monolithic
from sweeps.results import toml_dumps

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
PSD = {"wavelength_min": 8.0, "wavelength_max": 120.0, "rms": 0.003, "slope": 2.0, "seed": 7}


def _psd(**kw) -> ContactWireIrregularity:
    args = dict(wavelength_min=8.0, wavelength_max=120.0, slope=2.0, rms=0.003, seed=7, n_waves=2048)
    args.update(kw)
    return ContactWireIrregularity("psd", **args)


def _raw(name="en50318_300", n_spans=5, irregularity=None, edit=None) -> dict:
    raw = tomllib.loads((SCEN / f"{name}.toml").read_text())
    raw["catenary"]["n_spans"] = n_spans
    raw["catenary"]["element_length"] = 0.5
    if irregularity is not None:
        raw["catenary"]["irregularity"] = irregularity
    if edit:
        edit(raw)
    return raw


def _file(tmp_path, raw, name="case.toml") -> Path:
    p = tmp_path / name
    p.write_text(toml_dumps(raw))
    return p


# ----------------------------------------------------------------------------- the profile

def test_same_seed_same_profile_bit_for_bit_and_another_seed_another():
    x = np.linspace(0.0, 600.0, 2401)
    a, b = _psd().heights(x), _psd().heights(x)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, _psd(seed=8).heights(x))
    # in a fresh process too (the recipe depends on nothing but the inputs)
    code = ("import numpy as np; from catenary_model.irregularity import ContactWireIrregularity as C; "
            "print(C('psd', wavelength_min=8.0, wavelength_max=120.0, slope=2.0, rms=0.003, seed=7, "
            "n_waves=2048).heights(np.linspace(0.0, 600.0, 2401)).tobytes().hex())")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert bytes.fromhex(r.stdout.strip()) == a.tobytes()


def test_psd_of_the_profile_is_the_requested_one():
    # one realisation over its whole period (8.5 km), Welch's estimate with 1024 m Hann segments
    # at 50 % overlap: ≈ 30 effective averages per bin (relative sd ≈ 0.18), and ≥ 14 bins per
    # octave (≈ 9 independent with the window's correlation): an octave's mean has a relative sd
    # ≈ 6 %, so 20 % is > 3 sd (measured: within 3.5 % for seeds 11-13; fitted slope within 0.03).
    # The mean square over the period is the ensemble's Σ a_i²/2 but for the cross terms of sum
    # wavenumbers, which a period averages to nearly 0 (measured ≤ 0.07 %): 1 % is the tolerance.
    from scipy.signal import welch
    irr = _psd(wavelength_min=4.0, wavelength_max=100.0, slope=2.5, rms=0.004, seed=11)
    dx = 0.5
    x = np.arange(0.0, irr.period, dx)
    dz = irr.heights(x)
    assert abs(np.sqrt(np.mean(dz ** 2)) / 0.004 - 1.0) < 0.01
    _k, a, _phi = irr.waves()
    assert abs(np.sqrt(np.sum(a ** 2) / 2) / 0.004 - 1.0) < 1e-3      # midpoint rule of ∫ S dk
    f, P = welch(dz, fs=1.0 / dx, nperseg=2048)
    k, S_est = 2 * np.pi * f, P / (2 * np.pi)                         # per (cycle/m) -> per (rad/m)
    k1, k2 = irr.band
    edges = k1 * 2.0 ** np.arange(0.5, np.log2(k2 / k1) - 0.4, 1.0)  # octaves inside the band
    slopes = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (k >= lo) & (k < hi)
        assert sel.sum() >= 14
        ratio = S_est[sel].mean() / irr.psd(k[sel]).mean()
        assert abs(ratio - 1.0) < 0.2, (lo, hi, ratio)
        slopes.append((np.log(np.sqrt(lo * hi)), np.log(S_est[sel].mean())))
    fit = np.polyfit(*np.array(slopes).T, 1)[0]
    assert abs(fit + 2.5) < 0.1, fit


# ----------------------------------------------------------------------------- the statics

def test_static_wire_is_at_design_height_plus_deviation_at_every_point_that_holds_it():
    c = load_scenario(SCEN / "bench55_320.toml").catenary          # with pre-sag
    c = replace(c, span_lengths=c.span_lengths[:5], dropper_positions=c.dropper_positions[:5],
                contact_presag=c.contact_presag[:5], element_length=0.5)
    irr = _psd()
    s0, s1 = form_find(c), form_find(replace(c, contact_irregularity=irr))
    m = s1.mesh
    dn = m.dropper_nodes
    dz = irr.heights(m.x[dn])
    presag = np.concatenate([np.asarray(p, float) for p in c.contact_presag])
    assert np.max(np.abs(s1.contact_height[dn] - (-presag + dz))) < 1e-9
    assert np.max(np.abs(s1.contact_deviation[dn] - dz)) < 1e-9
    ends = m.support_nodes[[0, -1]]
    assert np.max(np.abs(s1.contact_height[ends] - irr.heights(m.x[ends]))) < 1e-9
    # the wire's own statics between the held points: the design's sag plus the deviation,
    # a string straight between clamps
    assert np.max(np.abs(s1.contact_height - s0.contact_height - s1.contact_deviation)) < 1e-9
    # the droppers are cut to it; the weight the masts carry is the same
    assert np.max(np.abs(s1.dropper_length - s0.dropper_length)) > 1e-3
    assert abs(s1.total_weight - s0.total_weight) < 1e-9 * s0.total_weight
    assert s0.contact_deviation is None


def test_held_supports_are_at_design_height_plus_deviation():
    sc = load_scenario(SCEN / "en50318_300.toml")                    # holds_design_height = true
    c = replace(sc.catenary, contact_irregularity=_psd())
    st = form_find(c)
    sn = st.mesh.support_nodes
    assert np.max(np.abs(st.contact_height[sn] - c.contact_irregularity.heights(st.mesh.x[sn]))) < 1e-9


def test_zero_amplitude_is_the_design_without_the_table(tmp_path):
    base = load_scenario(_file(tmp_path, _raw(), "a.toml"))
    for zero in ({**PSD, "rms": 0.0}, {"wavelength_min": 8.0, "wavelength_max": 120.0, "level": 0.0}):
        sc = load_scenario(_file(tmp_path, _raw(irregularity=zero), "b.toml"))
        assert sc.catenary == base.catenary and sc.catenary.contact_irregularity is None
    (tmp_path / "zeros.csv").write_text("x,dz\n0,0\n100,0\n")
    sc = load_scenario(_file(tmp_path, _raw(irregularity={"profile": "zeros.csv"}), "c.toml"))
    assert sc.catenary == base.catenary
    # and the resource the FMU reads is the same, byte for byte; with a deviation it has the record
    s0 = system_text(discretise(base.catenary))
    assert "wire_height" not in s0
    irr = load_scenario(_file(tmp_path, _raw(irregularity=PSD), "d.toml"))
    assert "\nwire_height " in system_text(discretise(irr.catenary))


# ----------------------------------------------------------------------------- monolithic = FMU

@pytest.fixture(scope="module")
def deviated(tmp_path_factory):
    out = {}
    for name, P in (("en50318_300", 1), ("en50318_300_dual", 2)):
        p = _file(tmp_path_factory.mktemp(name), _raw(name, 5, PSD))
        sc = load_scenario(p)
        sc = former_default(replace(sc, evaluation=replace(sc.evaluation, window=(120.0, 180.0))))
        system = discretise(sc.catenary)
        assert system.wire_height is not None and len(sc.pantographs) == P
        out[P] = (sc, system, run_monolithic(sc, system=system))
    return out


@pytest.mark.parametrize("P", [1, 2])
@pytest.mark.parametrize("fmi", [2, 3])
def test_catenary_fmu_equals_monolithic_with_a_deviation_profile(deviated, P, fmi):
    sc, system, mono = deviated[P]
    co = run_cosim(sc, coupling="compliance", fmi_version=fmi, system=system)
    on = np.isfinite(mono.force)
    assert np.array_equal(on, np.isfinite(co.force))
    dF = float(np.max(np.abs(co.force[on] - mono.force[on])))
    dz = float(np.max(np.abs(co.z_wire[on] - mono.z_wire[on])))
    print(f"\ndeviation profile, {P} pantograph(s), FMI {fmi}: max |F_FMU - F_mono| = {dF:.3g} N, "
          f"|z_wire| {dz:.3g} m")
    assert dF <= 1e-6 and dz <= 1e-9
    assert np.max(np.abs(co.uplift - mono.uplift)) <= 1e-9


@pytest.fixture(scope="module")
def flat(deviated):
    """The same run on the design without the deviation."""
    sc, _system, _mono = deviated[1]
    system = discretise(replace(sc.catenary, contact_irregularity=None))
    return system, run_monolithic(replace(sc, catenary=system.design), system=system)


def test_the_deviation_is_what_the_pantograph_sees(deviated, flat):
    # z_wire (the wire under the head from the undisturbed design height) includes h(x), and the
    # contact force changes with it: the same run without the deviation differs by far more
    # than the solvers' agreement
    sc, system, mono = deviated[1]
    _s, ref = flat
    on = np.isfinite(mono.force[0])
    h = np.array([system.height_at(x) for x in mono.x[0, on]])
    assert np.max(np.abs(h)) > 1e-3
    assert np.max(np.abs(mono.force[0, on] - ref.force[0, on])) > 5.0


def test_the_iterative_coupling_reads_the_deviation_from_z_wire(deviated):
    # every scheme exchanges the same z_wire_J outputs (compliance also z_wire_next_J, above):
    # the strong iterative coupling converges to the monolithic solution
    sc, system, mono = deviated[1]
    co = run_cosim(sc, coupling="iterative", fmi_version=2, system=system)
    on = np.isfinite(mono.force)
    dF = float(np.max(np.abs(co.force[on] - mono.force[on])))
    print(f"\ndeviation profile, iterative coupling: max |F_FMU - F_mono| = {dF:.3g} N")
    assert dF <= 1e-6


# ----------------------------------------------------------------------------- measured CSV, CLI

def test_measured_csv_profile_runs_the_same_in_both_modes(tmp_path):
    xs = np.arange(-10.0, 320.0, 1.0)
    dz = np.round(0.004 * np.sin(2 * np.pi * xs / 37.0) + 0.002 * np.sin(2 * np.pi * xs / 11.0), 6)
    (tmp_path / "profile").mkdir()
    (tmp_path / "profile" / "dz.csv").write_text(
        "# recording car, run 3\nx_m,dz_m\n" + "".join(f"{a:.3f},{b:.6f}\n" for a, b in zip(xs, dz)))
    p = _file(tmp_path, _raw(irregularity={"profile": "profile/dz.csv"}))
    sc = load_scenario(p)
    irr = sc.catenary.contact_irregularity
    assert irr.kind == "profile" and len(irr.x) == len(xs)
    assert irr.heights([5.5])[0] == pytest.approx(np.interp(5.5, xs, dz), abs=1e-15)
    assert irr.heights([-20.0, 400.0]).tolist() == [0.0, 0.0]
    out = {}
    for mode in ("monolithic", "cosim"):          # from another folder: the CSV is the file's neighbour
        r = subprocess.run([sys.executable, "-m", "scenarios", "run", str(p), "--mode", mode, "--json"],
                           cwd="/", env={**os.environ, "PYTHONPATH": str(ROOT)},
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        out[mode] = json.loads(r.stdout)
    a, b = out["monolithic"]["pantographs"][0], out["cosim"]["pantographs"][0]
    for k in ("mean_force_N", "std_force_N", "max_force_N", "min_force_N"):
        assert abs(a[k] - b[k]) <= 1e-6, (k, a[k], b[k])
    r = subprocess.run([sys.executable, "-m", "scenarios", "schedule", str(p)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert len([ln for ln in r.stdout.splitlines() if ln.strip()[:1].isdigit()]) == 45   # 5 spans x 9


# ----------------------------------------------------------------------------- the gate

def _refused(path, *words, command="schedule"):
    r = subprocess.run([sys.executable, "-m", "scenarios", command, str(path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def _csv(tmp_path, text):
    (tmp_path / "p.csv").write_text(text)
    return {"profile": "p.csv"}


@pytest.mark.parametrize("make, words", [
    (lambda t: {**PSD, "profile": "p.csv"}, ("catenary.irregularity.wavelength_min", "not both")),
    (lambda t: {"slope": 2.0}, ("catenary.irregularity", "profile")),
    (lambda t: {**PSD, "wavelength_min": 200.0}, ("catenary.irregularity.wavelength_max", "above wavelength_min")),
    (lambda t: {**PSD, "level": 1e-6}, ("catenary.irregularity.level", "one or the other")),
    (lambda t: {k: v for k, v in PSD.items() if k != "rms"}, ("catenary.irregularity.rms", "amplitude")),
    (lambda t: {**PSD, "rms": -0.001}, ("catenary.irregularity.rms", "-0.001")),
    (lambda t: {**PSD, "seed": 1.5}, ("catenary.irregularity.seed", "an integer")),
    (lambda t: {**PSD, "n_waves": 16}, ("catenary.irregularity.n_waves", "repeats after")),
    (lambda t: {**PSD, "amplitude": 1.0}, ("catenary.irregularity.amplitude", "a known field")),
    (lambda t: {**PSD, "rms": 0.05, "wavelength_min": 2.0}, ("compression", "deviation")),
    (lambda t: {"profile": "missing.csv"}, ("catenary.irregularity.profile", "missing.csv", "cannot be read")),
    (lambda t: _csv(t, "0,0\n10,0.001\n5,0.002\n"), ("p.csv, line 3", "strictly ascending")),
    (lambda t: _csv(t, "0,0\n10,nan\n"), ("p.csv, line 2", "finite")),
    (lambda t: _csv(t, "0,0,1\n"), ("p.csv, line 1", "two are wanted")),
    (lambda t: _csv(t, "x,dz\n0,0\n10,5\n"), ("p.csv, line 3", "metres")),
    (lambda t: _csv(t, "x,dz\n0,0\n"), ("p.csv", "at least two")),
])
def test_gate_refuses_bad_irregularities(tmp_path, make, words):
    _refused(_file(tmp_path, _raw(irregularity=make(tmp_path))), *words)


def test_gate_refuses_contact_damping_and_a_line(tmp_path):
    def damped(raw):
        raw["pantographs"][0]["contact_damping"] = 10.0
    _refused(_file(tmp_path, _raw(irregularity=PSD, edit=damped)), "pantographs[0].contact_damping", "rate")

    # a line takes a profile along it (tests/test_irregular_line.py), up to 10 000 spans: its
    # statics as built are found over the whole line in the gate
    def line(raw):
        raw["catenary"]["local_deflection"] = True
        raw["line"] = {"sections": 5000}
    _refused(_file(tmp_path, _raw(irregularity=PSD, edit=line)), "line.sections", "at most 10000 spans")


def test_python_api_scenario_with_a_deviation_goes_through_the_gate(tmp_path):
    from simulation.schema import check_scenario, scenario_data
    (tmp_path / "dz.csv").write_text("0,0.001\n300,-0.001\n")
    for irr in (PSD, {"profile": "dz.csv"}):
        sc = load_scenario(_file(tmp_path, _raw(irregularity=irr)))
        assert check_scenario(sc) is sc
        back = scenario_data(sc)["catenary"]["irregularity"]
        assert back.get("seed", 0) == irr.get("seed", 0)


# ----------------------------------------------------------------------------- Monte Carlo

def test_monte_carlo_over_seeds_on_the_sweep_engine(tmp_path):
    def short(raw):
        raw["catenary"]["n_spans"] = 3
        raw["catenary"]["local_deflection"] = True
        raw["run"]["speed_kmh"] = 250.0
        raw["evaluation"]["speed_class_kmh"] = 250
    _file(tmp_path, _raw(n_spans=3, irregularity=PSD, edit=short), "base.toml")
    (tmp_path / "mc.toml").write_text(
        '[sweep]\nscenario = "base.toml"\nmode = "monolithic"\n\n'
        '[grid]\n"catenary.irregularity.rms" = [0.001, 0.003]\n\n'
        '[sample]\nmethod = "random"\nn = 3\nseed = 5\n"catenary.irregularity.seed" = [1, 1000000]\n')
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "scenarios", "sweep", str(tmp_path / "mc.toml"), "--out", str(out),
                          "--workers", "1", "--no-progress"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _o, err = p.communicate(timeout=420)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 0, err
    d = json.loads((out / "distribution.json").read_text())
    assert d["sampled"] == ["catenary.irregularity.seed"]
    assert d["grouped_by"] == ["catenary.irregularity.rms"]
    assert sorted(g["inputs"]["catenary.irregularity.rms"] for g in d["groups"]) == [0.001, 0.003]
    for g in d["groups"]:
        s = g["pantographs"][0]["std_force_N"]
        assert g["n"] == 3 and s["n"] == 3 and s["min"] <= s["mean"] <= s["max"] and s["std"] > 0.0
        for k in ("max_force_N", "min_force_N"):
            assert k in g["pantographs"][0]
    assert (out / "plots" / "distribution.png").stat().st_size > 1000


# ----------------------------------------------------------------------------- the other commands

def test_export_ssp_evaluate_and_schedule_take_a_deviated_section(tmp_path):
    import zipfile
    p = _file(tmp_path, _raw(irregularity=PSD, edit=lambda r: r["catenary"].update(local_deflection=True)))
    ssp = tmp_path / "irr.ssp"
    r = subprocess.run([sys.executable, "-m", "scenarios", "export-ssp", str(p), "-o", str(ssp)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(z.open("resources/catenary.fmu")) as fmu:
        text = fmu.read("resources/catenary_system.txt").decode()
    def height_record(t):
        return next(ln for ln in t.splitlines() if ln.startswith("wire_height "))
    # the deviation in the FMU it ships
    assert height_record(text) == height_record(system_text(discretise(load_scenario(p).catenary)))
    # evaluate: the run's own time series gives the run's statistics
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "scenarios", "run", str(p), "--mode", "monolithic", "--out", str(out),
                        "--json"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    e = subprocess.run([sys.executable, "-m", "scenarios", "evaluate", "--scenario", str(p),
                        str(out / "timeseries.csv"), "--json"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert e.returncode == 0, e.stderr
    a, b = json.loads(r.stdout)["pantographs"][0], json.loads(e.stdout)["pantographs"][0]
    assert a["std_force_N"] == b["std_force_N"] and a["max_force_N"] == b["max_force_N"]
    # the schedule: lengths as built and the deviation at each dropper
    s = subprocess.run([sys.executable, "-m", "scenarios", "schedule", str(p)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert s.returncode == 0 and "dz [mm]" in s.stdout, s.stderr
    st = form_find(load_scenario(p).catenary)
    row = next(ln for ln in s.stdout.splitlines() if ln.strip().startswith("1 "))
    assert float(row.split()[5]) == pytest.approx(1e3 * st.contact_deviation[st.mesh.dropper_nodes[0]], abs=0.006)


def test_the_c_loader_checks_the_wire_height_record(tmp_path):
    # the kernel alone (as tests/test_catenary_kernel.py builds it): a record of the wrong length
    # or with a deviation beyond 1 m is refused with the line that failed; the good one loads
    import shutil
    gcc = shutil.which("gcc") or "gcc"
    src = [ROOT / "fmu_src/tests/catenary_kernel_driver.c"] + sorted(
        p for p in (ROOT / "fmu_src/catenary").glob("*.c") if p.name != "model.c")
    drv = tmp_path / "driver"
    c = subprocess.run([gcc, "-std=c99", "-O0", "-o", str(drv), *map(str, src), "-lm"], capture_output=True,
                       text=True, timeout=300)
    assert c.returncode == 0, c.stderr
    sc = load_scenario(_file(tmp_path, _raw(irregularity=PSD, edit=lambda r: r["catenary"].update(
        local_deflection=True))))
    text = system_text(discretise(sc.catenary))
    (tmp_path / "loads.txt").write_text("0 120 50\n")

    def load(t):
        f = tmp_path / "sys.txt"
        f.write_text(t)
        return subprocess.run([str(drv), str(f), str(tmp_path / "loads.txt"), str(tmp_path / "out.txt")],
                              capture_output=True, text=True, timeout=60)
    assert load(text).returncode == 0
    lines = text.splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if ln.startswith("wire_height "))
    short = lines[i].rsplit(" ", 1)[0] + "\n"
    r = load("".join(lines[:i] + [short] + lines[i + 1:]))
    assert r.returncode != 0 and f"line {i + 1}" in r.stderr and "wire_height" in r.stderr, r.stderr
    big = lines[i].split(" ")
    big[1] = "2.5"
    r = load("".join(lines[:i] + [" ".join(big)] + lines[i + 1:]))
    assert r.returncode != 0 and "at most 1 m" in r.stderr, r.stderr
