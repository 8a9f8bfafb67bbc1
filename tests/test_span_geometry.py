"""A section given span by span (issue 22, item 1): span lengths, dropper positions and
pre-sag per span (lists per span), the system height per support (a list form of
``catenary.encumbrance``) and the steady arms per interior support (list forms of
``catenary.steady_arm.mass``/``stiffness``).

* the list forms with the scalar's values are the scalar form bit for bit (statics and
  matrices);
* the messenger under per-support heights is the equal-height messenger plus the chord
  between the support heights — exactly, by the linearity of the string statics (the loads
  do not depend on the messenger's heights) — and the dropper lengths follow it;
* the steady arm of support k is in K and M at that support's contact-wire DOF only;
* global equilibrium: the reactions carry the whole weight (statics.total_weight);
* the gate: a per-support list of the wrong length, a dropper outside its span, a span
  shorter than its droppers need, two droppers on one clamp: exit 2, one line.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model.design import SteadyArm
from catenary_model.discretise import discretise
from catenary_model.statics import dropper_schedule, form_find, total_weight
from scenarios.scenario import load_scenario
from sweeps.results import toml_dumps

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"


def _five(name="bench55_320"):
    c = load_scenario(SCEN / f"{name}.toml").catenary
    return replace(c, span_lengths=c.span_lengths[:5], dropper_positions=c.dropper_positions[:5],
                   contact_presag=c.contact_presag[:5], element_length=0.5)


def test_list_forms_with_the_scalar_values_are_the_scalar_form_bit_for_bit():
    d = _five()
    lists = replace(d, support_encumbrance=(d.encumbrance,) * (d.n_spans + 1),
                    steady_arms=(d.steady_arm,) * (d.n_spans - 1))
    a, b = form_find(d), form_find(lists)
    for f in ("messenger_height", "contact_height", "dropper_force", "dropper_length", "steady_arm_force",
              "messenger_support_force", "messenger_sag"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    sa, sb = discretise(d), discretise(lists)
    for f in ("M", "C", "K", "ea_vector"):
        assert np.array_equal(getattr(sa, f), getattr(sb, f)), f
    assert sa.ea_coefficient == sb.ea_coefficient


def test_per_support_heights_add_the_chord_between_them():
    d = _five()
    heights = (1.2, 1.6, 1.1, 1.4, 1.3, 1.25)
    base, var = form_find(d), form_find(replace(d, support_encumbrance=heights))
    x = base.mesh.x
    xs = x[base.mesh.support_nodes]
    chord = np.interp(x, xs, np.asarray(heights) - d.encumbrance)
    # string statics are linear in the prescribed heights: tolerance is rounding of ~1 m values
    assert np.max(np.abs(var.messenger_height - base.messenger_height - chord)) < 1e-12
    assert np.allclose(var.messenger_height[base.mesh.support_nodes], heights, atol=0, rtol=0)
    dn = base.mesh.dropper_nodes
    assert np.max(np.abs(var.dropper_length - (base.dropper_length + chord[dn]))) < 1e-12
    assert np.array_equal(var.dropper_force, base.dropper_force)       # the contact wire is the same
    assert np.allclose(var.messenger_sag, base.messenger_sag, rtol=0, atol=1e-12)   # sag below the chord
    assert abs(var.total_weight - total_weight(d)) < 1e-9 * total_weight(d)


def test_span_by_span_section_balances_and_schedules():
    d = _five()
    spans = (55.0, 48.0, 60.0, 52.0, 55.0)
    pos = tuple(tuple(p * L / 55.0 for p in d.dropper_positions[0]) for L in spans)
    presag = tuple(tuple(s * (L / 55.0) ** 2 for s in d.contact_presag[0]) for L in spans)
    arms = tuple(SteadyArm(m, k, True) for m, k in ((1.0, 2000.0), (1.5, 2600.0), (2.0, 3000.0), (0.8, 2673.58)))
    dd = replace(d, span_lengths=spans, dropper_positions=pos, contact_presag=presag,
                 support_encumbrance=(1.2, 1.3, 1.1, 1.25, 1.2, 1.2), steady_arms=arms)
    st = form_find(dd)
    assert abs(st.total_weight - total_weight(dd)) < 1e-9 * total_weight(dd)
    assert np.all(st.dropper_length > 0)
    # the contact wire hangs at its design height minus the pre-sag at every dropper
    assert np.max(np.abs(st.contact_height[st.mesh.dropper_nodes] + np.concatenate(presag))) < 1e-15
    text = dropper_schedule(st)
    assert len(text.splitlines()) == 1 + sum(len(p) for p in pos)


def test_steady_arm_of_each_support_sits_at_its_dof():
    d = _five()
    arms = tuple(SteadyArm(1.0 + k, 2000.0 + 500.0 * k, d.steady_arm.holds_design_height) for k in range(4))
    s0, s1 = discretise(d), discretise(replace(d, steady_arms=arms))
    dK, dM = s1.K - s0.K, s1.M - s0.M
    for k, dof in enumerate(s0.support_dof_c):
        assert dK[0, dof] == pytest.approx(arms[k].stiffness - d.steady_arm.stiffness, abs=1e-9)
        assert dM[0, dof] == pytest.approx(arms[k].mass - d.steady_arm.mass, abs=1e-12)
    mask = np.ones(s0.n_dof, bool)
    mask[s0.support_dof_c] = False
    assert np.all(dK[0, mask] == 0) and np.all(dK[1:] == 0) and np.all(dM[0, mask] == 0)


def test_hinged_arms_of_different_masses_load_the_wire():
    # hinged arms (holds_design_height = false): each arm's weight hangs on the contact wire,
    # so its heavier arm lowers the wire there more (and the total still balances)
    d = replace(_five(), steady_arm=SteadyArm(1.0, 0.0, False))
    arms = tuple(SteadyArm(m, 0.0, False) for m in (1.0, 3.0, 1.0, 1.0))
    st0, st1 = form_find(d), form_find(replace(d, steady_arms=arms))
    k = st0.mesh.support_nodes[2]
    assert st1.contact_height[k] < st0.contact_height[k]
    assert abs(st1.total_weight - total_weight(replace(d, steady_arms=arms))) < 1e-9 * st1.total_weight


# ----------------------------------------------------------------------------- the gate

def _scenario_file(tmp_path, edit) -> Path:
    raw = tomllib.loads((SCEN / "bench55_320.toml").read_text())
    raw["catenary"]["n_spans"] = 5
    edit(raw["catenary"])
    if "_line" in raw["catenary"]:                  # (the edit asks for a line of sections)
        raw["line"] = {"sections": raw["catenary"].pop("_line")}
    p = tmp_path / "case.toml"
    p.write_text(toml_dumps(raw))
    return p


def _refused(path, *words):
    r = subprocess.run([sys.executable, "-m", "scenarios", "schedule", str(path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def _spans(c, spans, positions=None):
    del c["n_spans"], c["span_length"]
    c["span_lengths"] = spans
    if positions is not None:
        c["dropper_positions"] = positions
        c["contact_presag"] = [[0.0] * len(p) for p in positions]


@pytest.mark.parametrize("edit, words", [
    (lambda c: c.update(encumbrance=[1.2, 1.3, 1.2]), ("catenary.encumbrance", "one per support (6")),
    (lambda c: c.update(encumbrance=[1.2, 1.3, 0.0, 1.2, 1.2, 1.2]), ("catenary.encumbrance[2]", "(0, 20]")),
    (lambda c: c["steady_arm"].update(mass=[1.0, 1.0]), ("catenary.steady_arm.mass", "one per interior support (4")),
    (lambda c: c["steady_arm"].update(stiffness=[1.0] * 6), ("catenary.steady_arm.stiffness", "(4 for 5 spans)")),
    (lambda c: _spans(c, [55.0, 55.0, 45.0, 55.0, 55.0]), ("catenary.span_lengths[2]", "45", "droppers need")),
    (lambda c: _spans(c, [55.0, 40.0], [[4.5, 27.5, 50.5], [4.5, 20.0, 41.0]]),
     ("catenary.dropper_positions", "41", "span 2")),
    (lambda c: _spans(c, [55.0, 40.0], [[4.5, 27.5, 50.5], [4.5, 20.0, 20.0, 35.0]]),
     ("catenary.dropper_positions[1]", "strictly ascending")),
    (lambda c: _spans(c, [55.0, 40.0], [[4.5, 27.5, 50.5]] * 3), ("catenary.dropper_positions", "one list per span")),
    # a line of sections: the join is one mast of both sections
    (lambda c: (c.update(encumbrance=[1.2, 1.3, 1.4, 1.3, 1.2, 1.3]), c.setdefault("_line", 3)),
     ("catenary.encumbrance", "same first and last value on a line", "1.2 m and 1.3 m")),
    (lambda c: (c["steady_arm"].update(mass=[1.0, 2.0, 1.0, 2.0]), c.setdefault("_line", 3)),
     ("catenary.steady_arm.mass", "one number on a line of sections", "the joins")),
])
def test_gate_refuses_bad_span_by_span_geometry(tmp_path, edit, words):
    _refused(_scenario_file(tmp_path, edit), *words)


def test_span_by_span_file_is_accepted_and_scheduled(tmp_path):
    def edit(c):
        _spans(c, [55.0, 48.0, 60.0], [[4.5, 16.0, 27.5, 39.0, 50.5], [4.0, 14.0, 24.0, 34.0, 44.0],
                                       [5.0, 17.5, 30.0, 42.5, 55.0]])
        c["contact_presag"] = [[0.0, 0.03, 0.04, 0.03, 0.0], [0.0, 0.02, 0.03, 0.02, 0.0], [0.0, 0.035, 0.05, 0.035, 0.0]]
        c["encumbrance"] = [1.2, 1.4, 1.1, 1.2]
        c["steady_arm"]["mass"] = [1.0, 2.0]
        c["steady_arm"]["stiffness"] = [2673.58, 3000.0]
    p = _scenario_file(tmp_path, edit)
    r = subprocess.run([sys.executable, "-m", "scenarios", "schedule", str(p)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert len([ln for ln in r.stdout.splitlines() if ln.strip()[:1].isdigit()]) == 15
    sc = load_scenario(p)
    assert sc.catenary.support_encumbrance == (1.2, 1.4, 1.1, 1.2)
    assert [a.stiffness for a in sc.catenary.steady_arms] == [2673.58, 3000.0]
    # the Python API form goes through the same gate (scenario_data is its inverse)
    from simulation.schema import check_scenario, scenario_data
    assert check_scenario(sc) is sc
    assert scenario_data(sc)["catenary"]["encumbrance"] == [1.2, 1.4, 1.1, 1.2]


def test_span_by_span_stitched_section_runs_the_same_in_both_modes(tmp_path):
    # the whole product on a section with per-support heights and steady arms and stitch
    # wires: `run --mode monolithic` (Python) and `--mode cosim` (the FMUs, compliance coupling)
    # give the same statistics to 1e-6 N (measured: 1.3e-9 N)
    def edit(c):
        c["n_spans"] = 4
        c["element_length"] = 0.5
        c["encumbrance"] = [1.2, 1.3, 1.2, 1.3, 1.2]
        c["steady_arm"]["mass"] = [1.0, 1.5, 1.0]
        c["stitch_wire"] = {"length": 18.0, "tension": 3000.0, "linear_mass": 0.31, "clamp_mass": 0.2}
    p = _scenario_file(tmp_path, edit)
    out = {}
    for mode in ("monolithic", "cosim"):
        r = subprocess.run([sys.executable, "-m", "scenarios", "run", str(p), "--mode", mode, "--json"], cwd=ROOT,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        out[mode] = json.loads(r.stdout)
    a, b = out["monolithic"]["pantographs"][0], out["cosim"]["pantographs"][0]
    for k in ("mean_force_N", "std_force_N", "max_force_N", "min_force_N"):
        assert abs(a[k] - b[k]) <= 1e-6, (k, a[k], b[k])
    assert abs(out["monolithic"]["max_uplift_at_support_mm"] - out["cosim"]["max_uplift_at_support_mm"]) <= 1e-6


def test_a_design_cut_to_fewer_spans_keeps_no_stale_per_support_list():
    d = _five()
    lists = replace(d, support_encumbrance=(1.2,) * 6)
    with pytest.raises(ValueError, match="support_encumbrance has 6 values for 3 spans"):
        replace(lists, span_lengths=d.span_lengths[:3], dropper_positions=d.dropper_positions[:3],
                contact_presag=d.contact_presag[:3])
    with pytest.raises(ValueError, match="steady_arms has 2 arms for 5 spans"):
        replace(d, steady_arms=(d.steady_arm,) * 2)
