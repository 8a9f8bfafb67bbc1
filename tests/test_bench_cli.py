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


def test_cost_run_refuses_an_unstable_step_before_building():
    # Fox-Goodwin on 0.2 m is stable up to 1.49 ms: the cost run says so (SolverError, which the
    # --cost-only loop prints as "refused") instead of timing a diverging FMU
    import bench_discretisation as bd
    from catenary_model.solver import SolverError
    sc = bd.scenario_for("en50318_300", 0.2, 1.7e-3, 2, {"local_deflection": False}, {"beta": 1.0 / 12.0})
    with pytest.raises(SolverError, match="unstable at h = 0.0017"):
        bd.fmu_cost(sc, 1)
