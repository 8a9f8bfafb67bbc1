"""Stitch wires (issue 22, item 2): ``[catenary.stitch_wire]`` at every interior support.

* statics against the hand calculation: the stitch wire is a string between its two clamps
  on the messenger under its weight and the droppers within its reach; linear string
  elements with consistent loads are nodally exact, so the closed form
  y(x) = chord − [w x(L−x)/(2T) + Σ P_j g(x, a_j)] agrees to rounding (1e-12 m);
* the droppers within its reach hang from it (their lengths are measured to it), the whole
  weight reaches the masts, the messenger carries T_m − T_s between the clamps;
* dynamics: the stitch wire has its own DOFs, interleaved (half-bandwidth 3), and the
  catenary FMU (FMI 2 and 3, compliance coupling; the kernel's non-fast band path) gives the
  Python monolithic solution on a stitched 5-span catenary to ≤ 1e-6 N at every sample;
* the gate: a stitch wire too long for a span, not below the messenger's tension, a clamp on
  a dropper, hanging below the contact wire: exit 2, one line (a line of sections takes a
  stitch wire at every mast: tests/test_window_fmu.py).
"""
from __future__ import annotations

import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model.design import StitchWire, Wire
from catenary_model.discretise import discretise
from catenary_model.statics import dropper_schedule, form_find, total_weight
from scenarios.scenario import load_scenario
from simulation.case import former_default
from simulation.run import run_cosim, run_monolithic
from sweeps.results import toml_dumps

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
# [likely] a Re 330-like stitch wire: 18 m, about 3 kN (2.8–3.5 kN on real lines), Bz II 35
# (0.31 kg/m); the clamp mass is [open]
STITCH = StitchWire(length=18.0, tension=3000.0, linear_mass=0.31, clamp_mass=0.2)


def _section(name="en50318_300", n=5, element_length=0.5, stitch=STITCH):
    c = load_scenario(SCEN / f"{name}.toml").catenary
    return replace(c, span_lengths=c.span_lengths[:n], dropper_positions=c.dropper_positions[:n],
                   contact_presag=c.contact_presag[:n], element_length=element_length, stitch_wire=stitch)


@pytest.mark.parametrize("name", ["en50318_300", "bench55_320"])
def test_stitch_wire_statics_equal_the_closed_form(name):
    d = _section(name)
    st = form_find(d)
    g = d.gravity
    dr = d.droppers
    w = STITCH.linear_mass * g
    T = STITCH.tension
    for k, (sx, sy) in enumerate(zip(st.stitch_x, st.stitch_height)):
        L = sx[-1] - sx[0]
        assert L == pytest.approx(STITCH.length, abs=1e-9)
        s = sx - sx[0]
        chord = sy[0] + (sy[-1] - sy[0]) * s / L
        defl = w * s * (L - s) / (2 * T)
        on = np.flatnonzero(st.dropper_hanger == k)
        assert len(on) == 2                       # 4.5 m either side of the support: within 9 m
        for j in on:
            a = st.dropper_x[j] - sx[0]
            P = st.dropper_force[j] + (dr.mass + dr.clamp_mass_messenger) * g
            defl += P * np.where(s <= a, s * (L - a), a * (L - s)) / (T * L)
        assert np.max(np.abs(sy - (chord - defl))) < 1e-12
        # its clamps are on the messenger
        a_node, b_node = st.mesh.clamp_nodes[k]
        assert sy[0] == st.messenger_height[a_node] and sy[-1] == st.messenger_height[b_node]
        assert st.stitch_sag[k] == pytest.approx(np.max(defl), rel=1e-9)
        # the droppers under it are measured to it
        for j in on:
            i = st.mesh.dropper_nodes[j] - a_node
            assert st.dropper_length[j] == pytest.approx(sy[i] - st.contact_height[st.mesh.dropper_nodes[j]], abs=1e-14)
    assert np.all(st.dropper_hanger[[0, -1]] == -1)     # the droppers next to the anchors: messenger
    assert abs(st.total_weight - total_weight(d)) < 1e-9 * st.total_weight
    assert "stitch 2" in dropper_schedule(st)


def test_stitch_wire_shortens_the_droppers_under_it_and_changes_nothing_else_in_the_contact_wire():
    d = _section()
    st0, st1 = form_find(replace(d, stitch_wire=None)), form_find(d)
    # the contact wire's statics are the same (on a mesh with two more nodes per support: the
    # nodal values of string elements are exact on any mesh with nodes at the clamps)
    assert np.allclose(st1.dropper_force, st0.dropper_force, rtol=1e-11, atol=0)
    on = st1.dropper_hanger >= 0
    assert np.all(st1.dropper_length[on] < st0.dropper_length[on])
    assert np.all(st1.dropper_length > 0)


def test_messenger_carries_the_difference_between_the_clamps_and_the_band_stays_narrow():
    d = _section()
    s = discretise(d)
    s0 = discretise(replace(d, stitch_wire=None))
    assert s.bandwidth == 3 and s0.bandwidth == 2
    mesh = s.statics.mesh
    n_stitch = sum(int(b - a - 1) for a, b in mesh.clamp_nodes)
    assert s.n_dof == s0.n_dof + n_stitch
    assert np.count_nonzero(s.stitch_dof >= 0) == n_stitch
    # a messenger element between the clamps: stiffness (T_m − T_s)/l; outside: T_m/l
    a, b = mesh.clamp_nodes[0]
    le = mesh.x[a + 2] - mesh.x[a + 1]
    dm = s.messenger_dof
    i, j = dm[a + 1], dm[a + 2]
    assert -s.K[j - i, i] == pytest.approx((d.messenger.tension - STITCH.tension) / le, rel=1e-12)
    i, j = dm[a - 2], dm[a - 1]
    le = mesh.x[a - 1] - mesh.x[a - 2]
    assert -s.K[j - i, i] == pytest.approx(d.messenger.tension / le, rel=1e-12)
    # the droppers within reach are joined to stitch-wire DOFs
    st = s.statics
    on = np.flatnonzero(st.dropper_hanger >= 0)
    assert set(s.dropper_dof_m[on]) <= set(s.stitch_dof[s.stitch_dof >= 0])


def test_stitch_wire_between_held_clamps_vibrates_as_a_string():
    # the stitch-wire block of M and K (its own DOFs; the messenger, with its clamps, held and
    # the droppers removed) has the modes of a taut string of length L:
    # f_n = n/(2L)·sqrt(T/m).  Averaged mass on 0.5 m elements: dispersion O((kl)^4), below
    # 1e-5 relative for the first three modes
    from scipy.linalg import eigh

    from catenary_model import banded
    from catenary_model.droppers import DropperSet
    d = _section(stitch=replace(STITCH, clamp_mass=0.0))
    s = discretise(d)
    no_droppers = DropperSet(s.dropper_dof_m, s.dropper_dof_c, s.dropper_k, s.dropper_R0, 0.0, "paper")
    K = banded.to_dense(no_droppers.corrected_band(s.K, np.ones(len(s.dropper_k), bool)))
    M = banded.to_dense(s.M)
    a, b = s.statics.mesh.clamp_nodes[1]
    dofs = s.stitch_dof[a + 1:b]
    assert np.all(dofs >= 0)
    w2 = eigh(K[np.ix_(dofs, dofs)], M[np.ix_(dofs, dofs)], eigvals_only=True)[:3]
    f = np.sqrt(w2) / (2 * np.pi)
    exact = np.arange(1, 4) / (2 * STITCH.length) * np.sqrt(STITCH.tension / STITCH.linear_mass)
    assert np.max(np.abs(f / exact - 1)) < 1e-5, (f, exact)


@pytest.fixture(scope="module")
def stitched_case():
    sc = load_scenario(SCEN / "en50318_300.toml")
    cat = _section(element_length=0.5)
    sc = former_default(replace(sc, catenary=cat, evaluation=replace(sc.evaluation, window=(120.0, 180.0))))
    system = discretise(sc.catenary)
    return sc, system, run_monolithic(sc, system=system)


@pytest.mark.parametrize("fmi", [2, 3])
def test_catenary_fmu_equals_monolithic_on_a_stitched_catenary(stitched_case, fmi):
    sc, system, mono = stitched_case
    assert system.bandwidth == 3            # not the kernel's half-bandwidth-2 fast path
    co = run_cosim(sc, coupling="compliance", fmi_version=fmi, system=system)
    on = np.isfinite(mono.force)
    assert np.array_equal(on, np.isfinite(co.force))
    dF = float(np.max(np.abs(co.force[on] - mono.force[on])))
    print(f"\nstitched 5 spans, FMI {fmi}: max |F_FMU - F_monolithic| = {dF:.3g} N over {int(on.sum())} samples")
    assert dF <= 1e-6
    assert np.max(np.abs(co.uplift - mono.uplift)) <= 1e-9
    assert np.nanmax(mono.force) > np.nanmin(mono.force) + 10.0       # a real dynamic run


def test_catenary_fmu_equals_monolithic_on_a_stitched_catenary_with_bending(stitched_case):
    # contact-wire EI: the curvature stencil reaches two nodes, three DOFs a node where the
    # stitch wire runs: half-bandwidth 6, beyond the kernel's sweeps (b <= 4): its factorising path
    sc, _system, _ = stitched_case
    cw = sc.catenary.contact_wire
    sc = replace(sc, catenary=replace(sc.catenary, contact_wire=replace(cw, bending_stiffness=150.0)))
    system = discretise(sc.catenary)
    assert system.bandwidth == 6
    mono = run_monolithic(sc, system=system)
    co = run_cosim(sc, coupling="compliance", fmi_version=2, system=system)
    on = np.isfinite(mono.force)
    dF = float(np.max(np.abs(co.force[on] - mono.force[on])))
    print(f"\nstitched 5 spans with EI, FMI 2: max |F_FMU - F_monolithic| = {dF:.3g} N")
    assert dF <= 1e-6


# ----------------------------------------------------------------------------- the gate

def _file(tmp_path, stitch: dict | None, extra=None) -> Path:
    raw = tomllib.loads((SCEN / "en50318_300.toml").read_text())
    raw["catenary"]["n_spans"] = 5
    # the clamps cut the intervals next to them into shorter elements (ω_max 1303 rad/s against
    # the Fox–Goodwin limit 1224 rad/s of the file's 2 ms step): the gate would say so first
    raw["run"]["beta"] = 0.25
    if stitch is not None:
        raw["catenary"]["stitch_wire"] = stitch
    if extra:
        extra(raw)
    p = tmp_path / "stitched.toml"
    p.write_text(toml_dumps(raw))
    return p


def _schedule(path):
    return subprocess.run([sys.executable, "-m", "scenarios", "schedule", str(path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


def test_stitched_file_is_scheduled(tmp_path):
    r = _schedule(_file(tmp_path, {"length": 18.0, "tension": 3000.0, "linear_mass": 0.31}))
    assert r.returncode == 0, r.stderr
    assert "stitch 2" in r.stdout and "support 5:" in r.stdout


OK = {"length": 18.0, "tension": 3000.0, "linear_mass": 0.31}


@pytest.mark.parametrize("stitch, extra, words", [
    (dict(OK, length=70.0), None, ("catenary.stitch_wire.length", "70", "span 2")),
    (dict(OK, tension=16000.0), None, ("catenary.stitch_wire.tension", "16000", "less than the messenger")),
    (dict(OK, length=21.75), None, ("catenary.stitch_wire.length", "21.75", "clamp")),
    (dict(OK, tension=150.0), None, ("catenary", "below the contact wire")),
    ({"length": 18.0, "tension": 3000.0}, None, ("catenary.stitch_wire.linear_mass", "required")),
    (dict(OK, colour="red"), None, ("catenary.stitch_wire.colour",)),
    (dict(OK, length=-1.0), None, ("catenary.stitch_wire.length", "-1")),
])
def test_gate_refuses_bad_stitch_wires(tmp_path, stitch, extra, words):
    r = _schedule(_file(tmp_path, stitch, extra))
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_python_api_stitched_scenario_goes_through_the_gate():
    from simulation.schema import ScenarioError, check_scenario
    sc = load_scenario(SCEN / "en50318_300.toml")
    good = replace(sc, catenary=_section(element_length=sc.catenary.element_length),
                   run=replace(sc.run, beta=0.25))        # (the clamps' shorter elements: see _file)
    assert check_scenario(good) is good
    bad = replace(good, catenary=replace(good.catenary, messenger=Wire(1.07, 2000.0, 12e6)))
    with pytest.raises(ScenarioError, match="stitch_wire.tension"):
        check_scenario(bad)
