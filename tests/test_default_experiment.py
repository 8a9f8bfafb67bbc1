"""The catenary FMU runs in an importer at its own DefaultExperiment: its stepSize is the
design's internal step (a 2 ms Fox-Goodwin design with the moving-load kernel refuses any step
that is not a whole number of 2 ms; the former fixed 1 ms was refused at the first doStep of
fmusim-like default runs, issue 23's table).  fmpy's simulate_fmu with no step given uses it."""
from __future__ import annotations

import fmpy
import pytest

from fmu_builder.cache import cached_fmus
from scenarios.scenario import load_scenario, scenario_path
from simulation.case import section_system, solver_options


@pytest.mark.parametrize("fmi", [2, 3])
def test_catenary_fmu_runs_at_its_own_default_experiment(fmi):
    sc = load_scenario(scenario_path("en50318_300"))
    opts = solver_options(sc)
    cat, _ = cached_fmus(section_system(sc), opts, fmi)
    md = fmpy.read_model_description(str(cat))
    assert float(md.defaultExperiment.stepSize) == opts.h == 2e-3
    r = fmpy.simulate_fmu(str(cat), stop_time=0.1)           # the FMU's own step, inputs at their start
    assert len(r) >= 2 and r["time"][-1] == pytest.approx(0.1)
