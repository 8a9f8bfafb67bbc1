"""Static elasticity (issue 22, item 3: catenary_model.elasticity, ``catenary-cosim elasticity``).

Against independent results:

* a plain tensioned string on rigid supports (the contact wire alone, droppers removed,
  held at every support: ``only_wire(..., "held")``): e(x) = a·b/(T·L) at any point, nodes or
  not (the nodal values of string elements are exact, the local term a·b/(T·l) adds the rest);
  agreement to 1e-12 relative (rounding);
* a hand-calculable two-wire case: one span, messenger and contact wire anchored at both ends,
  one dropper at midspan (no EA term).  With the string Green's function
  G(s, x) = s(L − x)/(T L) (s ≤ x) and the dropper's compression D,
  z_c(x) = G_c(x, x) F − G_c(x, m) D with D = k G_c(m, x) F / (1 + k (G_c(m, m) + G_m(m, m)))
  while the dropper stays taut, and D = R0 once it is slack (κ = 0, continuous law: its
  tension is zero) — the MK iteration finds the slack dropper; 1e-12 relative;
* a stitch wire lowers the non-uniformity of the same catenary, as on real lines.

The command: JSON keys, the --out folder whole (elasticity.json, .csv, .png), and bad options
refused with exit 2 and one line before any work.
"""
from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model.design import CatenaryDesign, Droppers, SteadyArm, StitchWire, Wire
from catenary_model.discretise import discretise
from catenary_model.elasticity import elasticity, span_points
from catenary_model.only_wire import only_wire
from scenarios.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"


def _green(s, x, T, L):
    s, x = np.broadcast_arrays(np.asarray(s, float), np.asarray(x, float))
    return np.where(s <= x, s * (L - x), x * (L - s)) / (T * L)


def test_string_on_rigid_supports_is_ab_over_TL():
    c = load_scenario(SCEN / "en50318_300.toml").catenary
    c = replace(c, span_lengths=c.span_lengths[:3], dropper_positions=c.dropper_positions[:3],
                contact_presag=c.contact_presag[:3], element_length=0.5)
    wire = only_wire(discretise(c), "held")
    T, L = c.contact_wire.tension, 60.0
    for step in (None, 0.7):                 # every node, and points between the nodes
        pts = span_points(wire, 1, step)
        el = elasticity(wire, pts, force=100.0)
        a = pts - 60.0
        exact = a * (L - a) / (T * L)
        assert np.max(np.abs(el.elasticity - exact)) <= 1e-12 * exact.max()
        assert el.e_min == 0.0 and el.uniformity_percent == pytest.approx(100.0)
    assert el.e_max == pytest.approx(L / (4 * T), rel=1e-12) or el.e_max < L / (4 * T)


def _one_span(kappa=0.01, L=40.0):
    return CatenaryDesign(span_lengths=(L,), encumbrance=1.2, dropper_positions=((L / 2,),),
                          contact_presag=((0.0,),), messenger=Wire(1.07, 16000.0), contact_wire=Wire(1.35, 20000.0),
                          droppers=Droppers(stiffness=100e3, kappa=kappa, law="continuous"),
                          steady_arm=SteadyArm(0.0, 0.0), element_length=1.0, messenger_ea_coupling=False)


@pytest.mark.parametrize("force, slack", [(100.0, False), (1000.0, True)])
def test_two_wire_case_by_hand(force, slack):
    d = _one_span(kappa=0.0)
    s = discretise(d)
    L, m = 40.0, 20.0
    Tc, Tm, k = d.contact_wire.tension, d.messenger.tension, d.droppers.stiffness
    R0 = float(s.dropper_R0[0])
    assert R0 == pytest.approx(d.contact_wire.linear_mass * d.gravity * L / 2, rel=1e-12)
    x = np.linspace(0.3, 39.7, 41)                      # nodes and points between them
    el = elasticity(s, x, force=force)
    Gc_mm, Gm_mm = L / (4 * Tc), L / (4 * Tm)
    D = k * _green(m, x, Tc, L) * force / (1 + k * (Gc_mm + Gm_mm))
    assert bool(np.any(D > R0)) == slack
    D = np.minimum(D, R0)                               # slack (κ = 0): the dropper carries nothing
    z = _green(x, x, Tc, L) * force - _green(x, m, Tc, L) * D
    assert np.max(np.abs(el.elasticity - z / force)) <= 1e-12 * np.max(z / force)
    assert (el.slack.max() == 1) == slack


def _stitched_and_plain(name):
    c = load_scenario(SCEN / f"{name}.toml").catenary
    c = replace(c, span_lengths=c.span_lengths[:5], dropper_positions=c.dropper_positions[:5],
                contact_presag=c.contact_presag[:5], element_length=0.5)
    # [likely] Re 330-like stitch wire, 18 m at 3 kN, 0.31 kg/m (docs/physics.md, stitch wires)
    sw = replace(c, stitch_wire=StitchWire(18.0, 3000.0, 0.31))
    return [elasticity(s, span_points(s, 2)) for s in (discretise(c), discretise(sw))]


@pytest.mark.parametrize("name", ["en50318_300", "bench55_320"])
def test_stitch_wire_lowers_the_non_uniformity(name):
    plain, stitched = _stitched_and_plain(name)
    print(f"\n{name}: non-uniformity {plain.uniformity_percent:.1f} % plain, {stitched.uniformity_percent:.1f} % "
          f"stitched; e_min {plain.e_min * 1e3:.3f} -> {stitched.e_min * 1e3:.3f} mm/N")
    assert stitched.uniformity_percent < plain.uniformity_percent - 10.0
    assert stitched.e_min > plain.e_min              # the stiff spot near the support is softened


# ----------------------------------------------------------------------------- the command

def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "scenarios", "elasticity", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def test_command_json_and_out_folder(tmp_path):
    out = tmp_path / "el"
    r = _cli("en50318_300", "--span", "3", "--json", "--out", str(out))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for key in ("x_m", "elasticity_mm_per_N", "e_max_mm_per_N", "e_min_mm_per_N", "uniformity_percent"):
        assert key in d
    e = np.asarray(d["elasticity_mm_per_N"])
    assert d["span"] == 3 and d["x_m"][0] == 120.0 and d["x_m"][-1] == 180.0
    assert d["e_max_mm_per_N"] == e.max() and d["e_min_mm_per_N"] == e.min()
    u = 100 * (e.max() - e.min()) / (e.max() + e.min())
    assert d["uniformity_percent"] == pytest.approx(u, rel=1e-12)
    assert 0.1 < e.min() < e.max() < 1.0                 # mm/N, the range of real catenaries
    # (runner.write_folder may add its own hidden marker of the folder's ownership)
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == \
        ["elasticity.csv", "elasticity.json", "elasticity.png"]
    assert (out / "elasticity.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "elasticity.json").read_text()) == d


def test_command_table_with_step():
    r = _cli("bench55_320", "--step", "1.0", "--force", "150")
    assert r.returncode == 0, r.stderr
    assert "non-uniformity" in r.stdout and "force 150 N" in r.stdout


@pytest.mark.parametrize("args, words", [
    (("en50318_300", "--span", "0"), ("--span", "'0'", "1 to 10")),
    (("en50318_300", "--span", "two"), ("--span", "'two'")),
    (("en50318_300", "--force", "-5"), ("--force", "'-5'", "> 0")),
    (("en50318_300", "--force", "nan"), ("--force", "'nan'")),
    (("en50318_300", "--step", "0"), ("--step", "'0'")),
    (("no_such_scenario",), ("no_such_scenario",)),
])
def test_command_refuses_bad_options(args, words):
    r = _cli(*args, timeout=30)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_command_refuses_an_out_that_is_a_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    r = _cli("en50318_300", "--out", str(f), timeout=30)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and "a_file" in lines[0]
    assert f.read_text() == "x"
