"""The fmpy master: the iterative scheme reproduces the monolithic solver; every scheme
runs both FMI versions; errors come back as CosimError with the FMU log and the time, and
no instance or temporary folder is left behind."""
from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model.discretise import discretise
from cosim.master import CosimError
from simulation.run import run_cosim, run_monolithic
from simulation.summary import summarize
from scenarios.scenario import load_scenario

SCEN = Path(__file__).resolve().parent.parent / "scenarios"
KEYS = ("mean_force_N", "std_force_N", "max_force_N", "min_force_N")


def _compare(name):
    sc = load_scenario(SCEN / f"{name}.toml")
    system = discretise(sc.catenary)
    mono = summarize(sc, run_monolithic(sc, system=system))
    co = summarize(sc, run_cosim(sc, coupling="iterative", communication_step=sc.run.time_step, system=system))
    return mono, co


@pytest.mark.parametrize("name", ["en50318_300", "en50318_300_dual"])
def test_iterative_reproduces_monolithic(name):
    # Converged iterative coupling at H = h is the monolithic Newmark step (same discrete
    # equations); the issue asks for 0.1 N / 0.1 mm, we get round-off of the coupling
    # tolerance (1e-10 N), so 1e-6 N / 1e-6 mm is already a loose bound.
    mono, co = _compare(name)
    assert len(co["pantographs"]) == len(mono["pantographs"])
    for pm, pc in zip(mono["pantographs"], co["pantographs"]):
        for k in KEYS:
            assert abs(pc[k] - pm[k]) < 1e-6, (name, pm["name"], k, pc[k], pm[k])
    assert abs(co["max_uplift_at_support_mm"] - mono["max_uplift_at_support_mm"]) < 1e-6
    assert co["mean_coupling_iterations"] >= 1.0


def _short(sc, t_end_spans=2):
    """A 3-span version of the scenario (fast)."""
    cat = replace(sc.catenary, span_lengths=sc.catenary.span_lengths[:3],
                  dropper_positions=sc.catenary.dropper_positions[:3],
                  contact_presag=sc.catenary.contact_presag[:3], element_length=0.5)
    return replace(sc, catenary=cat, evaluation=replace(sc.evaluation, window=(60.0, 120.0)))


@pytest.fixture(scope="module")
def short_scenario():
    return _short(load_scenario(SCEN / "en50318_300.toml"))


@pytest.mark.parametrize("coupling", ["jacobi", "gauss-seidel", "iterative"])
def test_schemes_fmi2_equals_fmi3(short_scenario, coupling):
    # Same C code behind both FMI layers: the histories agree to round-off (1e-12 N).
    r2 = run_cosim(short_scenario, coupling=coupling, fmi_version=2)
    r3 = run_cosim(short_scenario, coupling=coupling, fmi_version=3)
    f2, f3 = r2.force[0], r3.force[0]
    on = np.isfinite(f2)
    assert np.array_equal(on, np.isfinite(f3))
    assert np.max(np.abs(f2[on] - f3[on])) <= 1e-12


def test_explicit_schemes_are_close_but_not_exact(short_scenario):
    # Jacobi / Gauss–Seidel delay the interface by one step: an O(H) error, visible but small.
    mono = summarize(short_scenario, run_monolithic(short_scenario))
    for coupling in ("jacobi", "gauss-seidel"):
        s = summarize(short_scenario, run_cosim(short_scenario, coupling=coupling))
        d = abs(s["pantographs"][0]["std_force_N"] - mono["pantographs"][0]["std_force_N"])
        # Measured (σ = 42.98 N monolithic): Jacobi +0.186 N, Gauss–Seidel −0.301 N.  The window
        # [0.1, 0.45] N is half the smaller and 1.5× the larger: a scheme whose delay vanished
        # (d → 0, it would be exact) or grew to two steps (≈ 2×) fails.
        assert 0.1 < d < 0.45, (coupling, d)


def test_fmu_error_becomes_cosim_error_and_cleans_up(short_scenario, monkeypatch):
    # One dropper iteration allowed: the first step with a slack dropper cannot converge;
    # the master must report the FMU's reason and the time, and leave nothing behind.
    made = []
    real = tempfile.mkdtemp

    def spy(*a, **k):
        d = real(*a, **k)
        made.append(Path(d))
        return d

    monkeypatch.setattr("cosim.host.tempfile.mkdtemp", spy)
    # every instance unzips into a temporary folder (as with a read-only FMU cache), whether or
    # not the cache already holds the FMUs unzipped
    monkeypatch.setattr("cosim.exchange.unzipped_in_cache", lambda fmu: None)
    bad = replace(short_scenario, run=replace(short_scenario.run, max_iterations=1))
    with pytest.raises(CosimError) as e:
        run_cosim(bad, coupling="jacobi")
    msg = str(e.value)
    assert "catenary" in msg and "t = " in msg and "FMU log" in msg
    assert made and all(not d.exists() for d in made)
