"""The memory budget is honest and a long run's recording does not grow with simulated time
(issue 25, item 3).

* The streamed path (a long run's series on disk, numerics.run_result) gives the in-memory
  results bit for bit: the zero-phase filter streamed by chunks equals
  evaluation.filters.zero_phase, and a whole run's summary.json and timeseries.csv are the
  same bytes (the threshold lowered by CATENARY_COSIM_STREAM_STEPS so that a short run streams,
  with chunk edges inside it).
* Whole ``scenarios run --out`` processes stay within 1.2 × the estimate of
  simulation.budget and the estimate is not more than 3 × what they use (peak resident set
  of the child, os.wait4).  The ≥ 10-case calibration is benchmarks/bench_memory.py.
* Field values too large for the estimate's arithmetic are one line, exit 2.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
sys.path.insert(0, str(ROOT))


def _run(args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "scenarios", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, **(env or {})})


@pytest.mark.parametrize("chunk", [7, 64, 1000, 5000])
@pytest.mark.parametrize("kind", ["butter4-zero-phase", "butter2-zero-phase", "butter4-causal"])
def test_streamed_filter_equals_in_memory_bit_for_bit(monkeypatch, chunk, kind):
    """The streamed filter (forward pass with its state carried across chunks, backward over
    the forward output read back in reverse chunks) against filtered_force in memory: equal
    to the bit, NaN off the line included."""
    from evaluation.statistics import filtered_force
    from numerics.run_result import RunResult, SeriesStore
    from simulation.summary import streamed_filtered_force
    monkeypatch.setenv("CATENARY_COSIM_STREAM_CHUNK", str(chunk))
    rng = np.random.default_rng(3)
    nt = 4321
    t = np.arange(nt) * 1e-3
    F = 120 + np.cumsum(rng.normal(0, 3, (2, nt)), axis=1)
    F[0, :500] = np.nan            # enters later
    F[1, 4000:] = np.nan           # has left
    F[1, 2000:2010] = np.nan       # a gap inside the segment: 0 as in memory
    st = SeriesStore(nt)
    for name, rows in (("t", 1), ("force", 2), ("x", 2), ("uplift", 0)):
        st.add(name, rows)
    st.write("uplift", 0, np.zeros((0, 100)))          # a long line keeps no uplift series
    assert st.array("uplift").shape == (0, nt) and st.row_max("uplift").shape == (0,)
    st.write("t", 0, t[None])
    st.write("force", 0, F)
    r = RunResult(mode="x", t=t, x=F, force=F, z_head=F, z_wire=F, uplift=np.zeros((0, nt)),
                  support_x=np.zeros(0), iterations=np.zeros(nt, int), wall_time=0.0, store=st)
    for J in range(2):
        name = streamed_filtered_force(r, J, 20.0, kind)
        got = st.read(name, J)
        want = filtered_force(t, F[J], 20.0, kind)
        assert np.array_equal(got, want, equal_nan=True)


def _summary(folder: Path) -> dict:
    d = json.loads((folder / "summary.json").read_text())
    d.pop("wall_time_s")
    return d


@pytest.mark.parametrize("scenario,mode", [("en50318_300_dual", "cosim"), ("en50318_300_4spans", "monolithic")])
def test_streamed_run_gives_the_in_memory_results(tmp_path, scenario, mode):
    """A whole run streamed to disk in chunks of 700 steps (edges inside the evaluation
    window and inside the filter's padding) against the same run in memory: summary.json
    and timeseries.csv identical (two pantographs through the FMUs; the Python solver on 4
    spans, which needs no FMU build)."""
    if scenario.endswith("_4spans"):
        text = (SCEN / "en50318_300.toml").read_text()
        assert "n_spans = 10 " in text
        scenario = tmp_path / "four.toml"
        scenario.write_text(text.replace("n_spans = 10 ", "n_spans = 4 ").replace('"en50318_300"', '"four"'))
        scenario = str(scenario)
    a, b = tmp_path / "memory", tmp_path / "streamed"
    ra = _run(["run", scenario, "--mode", mode, "--out", str(a), "--json"])
    assert ra.returncode == 0, ra.stderr
    rb = _run(["run", scenario, "--mode", mode, "--out", str(b), "--json"],
              env={"CATENARY_COSIM_STREAM_STEPS": "100", "CATENARY_COSIM_STREAM_CHUNK": "700"})
    assert rb.returncode == 0, rb.stderr
    assert _summary(a) == _summary(b)
    assert (a / "timeseries.csv").read_bytes() == (b / "timeseries.csv").read_bytes()
    assert {p.name for p in a.iterdir()} == {p.name for p in b.iterdir()}


_LAUNCH = """
import os, sys
pid = os.fork()
if pid == 0:
    os.execv(sys.argv[2], sys.argv[2:])
_, status, ru = os.wait4(pid, 0)
open(sys.argv[1], "w").write(str(ru.ru_maxrss))
sys.exit(os.waitstatus_to_exitcode(status))
"""


def _peak_and_estimate(scenario: Path, mode: str, out: Path, env=None) -> tuple[int, float]:
    from scenarios.scenario import load_scenario
    from simulation.budget import estimate
    env = {**os.environ, **(env or {})}
    # A process forked (or vforked) from this one starts with this process's RSS high-water mark
    # (Linux keeps the pre-exec mark in ru_maxrss): an xdist worker at 440 MB made every child
    # "peak" at 441.5 MiB.  So a small launcher forks the run and reports the run's own peak.
    report = out.parent / f"{out.name}.maxrss"
    p = subprocess.run([sys.executable, "-c", _LAUNCH, str(report), sys.executable, "-m", "scenarios", "run",
                        str(scenario), "--mode", mode, "--out", str(out), "--json"],
                       cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    maxrss_kib = int(report.read_text())
    old = dict(os.environ)
    os.environ.update(env)
    try:
        e = estimate(load_scenario(scenario), mode)
    finally:
        os.environ.clear()
        os.environ.update(old)
    return maxrss_kib * 1024, e["bytes"]


@pytest.mark.parametrize("case", ["section_cosim", "streamed_cosim"])
def test_peak_memory_within_the_estimate(tmp_path, case):
    """Peak RSS of the whole process ≤ 1.2 × the estimate (the headroom asked of an honest
    budget) and the estimate ≤ 3 × the peak (not so high that it refuses what fits)."""
    scenario, env = {"section_cosim": ("en50318_300.toml", None),
                     "streamed_cosim": ("en50318_300.toml", {"CATENARY_COSIM_STREAM_STEPS": "100",
                                                             "CATENARY_COSIM_STREAM_CHUNK": "1000"})}[case]
    peak, est = _peak_and_estimate(SCEN / scenario, "cosim", tmp_path / "out", env)
    assert peak <= 1.2 * est, f"peak {peak / 2**20:.1f} MiB > 1.2 × estimate {est / 2**20:.1f} MiB"
    assert est <= 3.0 * peak, f"estimate {est / 2**20:.1f} MiB > 3 × peak {peak / 2**20:.1f} MiB"


@pytest.mark.parametrize("field,value", [("span_length", "1e307"), ("element_length", "1e-300"),
                                         ("n_spans", "100000000")])
def test_huge_values_are_one_line_before_work(tmp_path, field, value):
    text = (SCEN / "en50318_300.toml").read_text()
    import re
    text = re.sub(rf"(?m)^{field} = .*$", f"{field} = {value}", text, count=1)
    f = tmp_path / "huge.toml"
    f.write_text(text)
    r = _run(["run", str(f), "--mode", "cosim"], timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), r.stderr
    assert "Traceback" not in r.stderr


def _huge_variants():
    from dataclasses import replace
    from scenarios.scenario import load_scenario
    sc = load_scenario(SCEN / "en50318_300.toml")
    line = load_scenario(SCEN / "en50318_300_line30km.toml")
    c = sc.catenary
    p0 = sc.pantographs[0]
    return {
        "span_length 1e307": replace(sc, catenary=replace(c, span_lengths=(1e307,) * c.n_spans)),
        "element_length 1e-300": replace(sc, catenary=replace(c, element_length=1e-300)),
        "time_step 1e-300": replace(sc, run=replace(sc.run, time_step=1e-300),
                                    cosim=replace(sc.cosim, communication_step=1e-300)),
        "start_position -1e308": replace(sc, pantographs=(replace(p0, start_position=-1e308),)),
        "sections 1e9 (window)": replace(line, line_sections=10 ** 9),
        "sections 1e5, element_length 1e-300 (window)": replace(line, line_sections=10 ** 5, catenary=replace(line.catenary, element_length=1e-300)),
    }


@pytest.mark.parametrize("name", list(_huge_variants()))
def test_budget_arithmetic_never_overflows(name):
    """simulation.budget.check on values no gate lets through (the Python API, a future
    field): a ScenarioError of one line, never OverflowError, in well under a second."""
    import time
    from simulation import budget
    from simulation.schema import ScenarioError
    sc = _huge_variants()[name]
    t0 = time.perf_counter()
    for mode in ("cosim", "monolithic", None):
        with pytest.raises(ScenarioError) as e:
            budget.check(sc, "api", mode)
        assert "\n" not in str(e.value)
    assert time.perf_counter() - t0 < 5.0


def test_window_integrators_held_are_the_estimates():
    """The estimate holds as many window integrators as the catenary FMU (CAT_WINDOW_INTEGRATORS
    of fmu_src/catenary/window.h) and MovingWindow (WINDOW_SYSTEMS_HELD, plus the one it builds
    before it drops the least recently used) do, and a line's estimate does not grow with the
    keys a window meets beyond them."""
    import re
    from dataclasses import replace

    from catenary_model.window import WINDOW_SYSTEMS_HELD
    from scenarios.scenario import load_scenario
    from simulation.budget import WINDOW_INTEGRATORS_HELD, estimate
    h = (ROOT / "fmu_src" / "catenary" / "window.h").read_text()
    assert int(re.search(r"#define CAT_WINDOW_INTEGRATORS (\d+)", h).group(1)) == WINDOW_INTEGRATORS_HELD["cosim"]
    assert WINDOW_SYSTEMS_HELD + 1 == WINDOW_INTEGRATORS_HELD["monolithic"]
    line = load_scenario(SCEN / "en50318_300_line30km.toml")
    for mode in ("cosim", "monolithic"):
        e = estimate(line, mode)
        assert e["window_systems"] == 34 and e["systems_held"] == WINDOW_INTEGRATORS_HELD[mode]
        assert estimate(replace(line, line_sections=500), mode)["terms"]["systems"] == e["terms"]["systems"]
