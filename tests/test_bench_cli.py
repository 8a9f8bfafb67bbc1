"""The benchmarks' own input handling: a discretisation named on the command line of the speed
study, and the cost runs' stability gate (benchmarks/README.md, "Discretisation")."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def test_speed_study_candidate_from_the_command_line():
    import bench_speeds
    label, (el, h, fields, run) = bench_speeds.parse_candidate("0.25,1.7e-3,fg-nolocal")
    assert (el, h) == (0.25, 1.7e-3)
    assert fields == {"local_deflection": False} and run == {"beta": 1.0 / 12.0}
    assert label == "FG, no local deflection, 0.25 m / 1.7 ms"
    for bad in ("0.25,1.7e-3", "0.25,x,fg-nolocal", "0,1e-3,fg-local", "0.25,1e-3,explicit"):
        with pytest.raises(SystemExit, match="expected ELEMENT,STEP,FAMILY"):
            bench_speeds.parse_candidate(bad)


def test_speed_study_reference_and_errors_per_pantograph():
    # two pantographs: each its own order-1 limit; the error is the worst pantograph's, quantity by
    # quantity against its bound (σ relative, the others absolute)
    import bench_speeds
    q = bench_speeds.QUANTITIES

    def run(label, a, b):
        pans = [dict(zip(q, a)), dict(zip(q, b))]
        return {"label": label, **pans[0], "pantographs": pans}
    (c1, f1), (c2, f2) = (runs for runs in bench_speeds.REFERENCES.values())
    rows = [run(c1[0], (10, 100, 50, 5), (20, 110, 40, 5)), run(f1[0], (10.5, 101, 50, 5), (20.5, 111, 40, 5)),
            run(c2[0], (11.5, 103, 50, 5), (21.5, 113, 40, 5)), run(f2[0], (11.25, 102.5, 50, 5), (21.25, 112.5, 40, 5))]
    ref, unc, _ = bench_speeds.reference(rows)
    assert ref[0] == {q[0]: 11.0, q[1]: 102.0, q[2]: 50.0, q[3]: 5.0}        # (11 + 11) / 2, (102 + 102) / 2
    assert ref[1] == {q[0]: 21.0, q[1]: 112.0, q[2]: 40.0, q[3]: 5.0}
    assert unc[0][q[0]] == 0.0
    cand = run("c", (11.0 * 1.002, 102.4, 50.0, 5.0), (21.0, 112.0, 40.6, 5.0))
    e = bench_speeds.errors(cand, ref)
    assert abs(e[q[0]] - 0.2) < 1e-9 and e[q[0] + "_ok"]                 # pantograph 0's σ
    assert abs(e[q[1]] - 0.4) < 1e-9 and e[q[1] + "_ok"]
    assert abs(e[q[2]] - 0.6) < 1e-9 and not e[q[2] + "_ok"]            # pantograph 1's min: outside
    assert [p[q[2] + "_ok"] for p in e["pantographs"]] == [True, False]


def test_cost_run_refuses_an_unstable_step_before_building():
    # Fox-Goodwin on 0.2 m is stable up to 1.49 ms: the cost run says so (SolverError, which the
    # --cost-only loop prints as "refused") instead of timing a diverging FMU
    import bench_discretisation as bd
    from catenary_model.solver import SolverError
    sc = bd.scenario_for("en50318_300", 0.2, 1.7e-3, 2, {"local_deflection": False}, {"beta": 1.0 / 12.0})
    with pytest.raises(SolverError, match="unstable at h = 0.0017"):
        bd.fmu_cost(sc, 1)


def test_design_variants_change_one_thing_each():
    # issue 23 item 3: each variant is the base with the one change its name says, every run of
    # it (references and candidates) on that changed design
    import bench_discretisation as bd
    import bench_variants as bv
    assert len([v for v in bv.VARIANTS if v != "base"]) >= 8
    candidates = dict(bv.parse_candidate(c) for c in bv.CANDIDATES)
    jobs = bv.jobs_of("spans-65", 300.0, candidates)
    assert len(jobs) == 4 + len(candidates)
    _, label, el, h, sets, run_sets, kmh = jobs[-1]
    sc = bd.scenario_for(bv.BASE, el, h, None, sets, {**run_sets, "speed": kmh / 3.6})
    assert set(sc.catenary.span_lengths) == {65.0}
    assert sc.catenary.dropper_positions[0][0] == 4.875 and sc.catenary.dropper_positions[0][-1] == 60.125
    assert sc.catenary.local_deflection == "moving-load" and (el, h) == (0.3, 1.5e-3)
    _, _, el, h, sets, run_sets, kmh = bv.jobs_of("tensions-0.8", 300.0, candidates)[0]
    sc = bd.scenario_for(bv.BASE, el, h, None, sets, {**run_sets, "speed": kmh / 3.6})
    assert (sc.catenary.messenger.tension, sc.catenary.contact_wire.tension) == (12800.0, 16000.0)
    assert sc.catenary.local_deflection is False          # the first reference family's own field
    _, _, el, h, sets, run_sets, kmh = bv.jobs_of("pantograph-3-mass", 300.0, candidates)[0]
    sc = bd.scenario_for(bv.BASE, el, h, None, sets, {**run_sets, "speed": kmh / 3.6})
    assert sc.pantographs[0].design.masses == (7.5, 9.0, 6.0) and sc.catenary.span_lengths[0] == 60.0
