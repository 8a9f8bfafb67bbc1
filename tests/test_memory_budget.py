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


def _peak_and_estimate(scenario: Path, mode: str, out: Path, env=None) -> tuple[int, float]:
    from scenarios.scenario import load_scenario
    from simulation.budget import estimate
    env = {**os.environ, **(env or {})}
    # A child of an xdist worker at 440 MB would "peak" at 441.5 MiB (it inherits the worker's
    # RSS high-water mark): the benchmark's forking launcher reports the run's own peak.
    from benchmarks.bench_memory import peak_of_command
    peak, p = peak_of_command([sys.executable, "-m", "scenarios", "run", str(scenario), "--mode", mode,
                               "--out", str(out), "--json"], out.parent / f"{out.name}.maxrss",
                              cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    old = dict(os.environ)
    os.environ.update(env)
    try:
        e = estimate(load_scenario(scenario), mode)
    finally:
        os.environ.clear()
        os.environ.update(old)
    return peak, e["bytes"]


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
    from simulation.budget import LINE_CACHE_BYTES, WINDOW_INTEGRATORS_HELD, estimate
    h = (ROOT / "fmu_src" / "catenary" / "window.h").read_text()
    assert int(re.search(r"#define CAT_WINDOW_INTEGRATORS (\d+)", h).group(1)) == WINDOW_INTEGRATORS_HELD["cosim"]
    assert WINDOW_SYSTEMS_HELD + 1 == WINDOW_INTEGRATORS_HELD["monolithic"]
    line = load_scenario(SCEN / "en50318_300_line30km.toml")
    for mode in ("cosim", "monolithic"):
        e = estimate(line, mode)
        assert e["window_systems"] == 34 and e["systems_held"] == WINDOW_INTEGRATORS_HELD[mode]
        assert estimate(replace(line, line_sections=500), mode)["terms"]["systems"] == e["terms"]["systems"]
        assert estimate(replace(line, line_sections=500), mode)["terms"]["window_cache"] == \
            e["terms"]["window_cache"]
        # the catenary FMU's cache of parsed window systems: 31 systems beyond the 3 held,
        # more than the bound
        assert e["terms"]["window_cache"] == (LINE_CACHE_BYTES if mode == "cosim" else 0.0)
    m = re.search(r"#define CAT_LINE_CACHE_BYTES \(\(size_t\)(\d+) << 20\)", h)
    assert m and int(m.group(1)) << 20 == LINE_CACHE_BYTES


def test_no_room_for_a_long_runs_series_is_one_line_before_the_run(tmp_path):
    """A long run's series go to the temporary folder, their files reserved whole before the
    first step: a disk without room (here a file-size limit below one series, so that a test
    needs no small filesystem) ends the run at once with exit 1 and one line naming the folder
    and the cause; nothing is written to --out."""
    import resource

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))

    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "scenarios", "run", str(SCEN / "en50318_300.toml"), "--mode",
                        "monolithic", "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300,
                       preexec_fn=small_files, env={**os.environ, "CATENARY_COSIM_STREAM_STEPS": "100"})
    assert p.returncode == 1, p.stderr[-2000:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "reserving" in lines[0] and "catenary-cosim-series-" in lines[0] and "TMPDIR" in lines[0], lines[0]
    assert "no result was written" in lines[0] and not out.exists()


def test_a_line_runs_in_the_memory_of_a_section(tmp_path):
    """A line through the FMUs in its moving window (streamed, as every long run is) does not
    grow with its length, and needs at most 1.5 × the memory of a 10-span section run (the
    issue's 600 km line against en50318_300): the catenary FMU reads its window resource in
    pieces and holds only the window systems its integrators use, and the warm path imports
    none of the Python solver.  Here lines of coarse 5-span sections (cheap to build) of 11
    and 22 sections — beyond 50 interior masts, below which a line also records every mast's
    uplift series; benchmarks/README.md "Memory" has 20-span sections at 4, 8 and 50."""
    from benchmarks.bench_memory import peak_of_command, variant
    fields = {"catenary.n_spans": 5, "catenary.element_length": 2.0, "run.time_step": 2e-3,
              "cosim.communication_step": 2e-3, "cosim.coupling": '"compliance"'}
    base = (SCEN / "en50318_300_line30km.toml").read_text()
    env = {**os.environ, "CATENARY_COSIM_STREAM_STEPS": "1000"}
    peaks = {}
    for name, extra in (("section", None), ("line_11", {"line.sections": 11}), ("line_22", {"line.sections": 22})):
        scenario = SCEN / "en50318_300.toml"
        if extra is not None:
            scenario = tmp_path / f"{name}.toml"
            scenario.write_text(variant(base, {**fields, **extra}))
        # the FMU build is not the run (a fresh cache in the suite): built by a first run
        subprocess.run([sys.executable, "-m", "scenarios", "run", str(scenario), "--json"], cwd=ROOT,
                       capture_output=True, timeout=900, env=env, check=True)
        peak, p = peak_of_command([sys.executable, "-m", "scenarios", "run", str(scenario), "--out",
                                   str(tmp_path / f"out_{name}"), "--json"], tmp_path / f"{name}.maxrss", cwd=ROOT,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, timeout=900)
        assert p.returncode == 0, p.stderr[-2000:]
        peaks[name] = peak / 2 ** 20
    assert peaks["line_22"] <= 1.03 * peaks["line_11"] + 1.0, peaks       # flat in the line's length
    assert peaks["line_22"] <= 1.5 * peaks["section"], peaks
