"""A run's discretisation (issue 23, item 6; simulation.discretisation): chosen for the run when
the scenario leaves all five fields out, stated in summary.json's ``discretisation`` block with
its estimated error from the verification tables, and one stderr line when it is not within the
verified bounds.  The tables are what scripts/verified_accuracy.py makes of the benchmark
results, never typed in."""
import json
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest

from simulation import discretisation as disc
from simulation.case import solver_options
from simulation.run import run
from simulation.schema import scenario_from_data
from simulation.summary import summarize

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
from test_cli_abuse import toml_text  # noqa: E402


def raw_without_discretisation(name="en50318_300") -> dict:
    """A bundled scenario with the five discretisation fields taken out."""
    raw = tomllib.loads((ROOT / "scenarios" / f"{name}.toml").read_text())
    for table, field in disc.FIELDS:
        raw.get(table, {}).pop(field, None)
    assert disc.given_fields(raw) == []
    return raw


def test_the_verification_tables_are_what_the_benchmark_results_give():
    # computed, not typed: the packaged file is the script's output of benchmarks/results
    p = subprocess.run([sys.executable, "scripts/verified_accuracy.py", "--check"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr


def test_a_scenario_without_the_five_fields_gets_the_verified_default_and_the_same_results():
    # at 250 km/h the fast default is within the bounds in total and in each part (parts.json)
    raw = raw_without_discretisation("en50318_250")
    sc = scenario_from_data(raw, "no discretisation")
    assert sc.discretisation_chosen
    assert (sc.catenary.element_length, sc.catenary.local_deflection, sc.run.time_step, sc.run.beta,
            sc.cosim.communication_step) == (0.35, "moving-load", 2e-3, 1.0 / 12.0, 2e-3)
    # the bundled file fixes the same five values: the same run, to the bit
    from scenarios.scenario import load_scenario
    fixed = load_scenario(ROOT / "scenarios" / "en50318_250.toml")
    assert not fixed.discretisation_chosen
    a, b = summarize(sc, run(sc, "monolithic")), summarize(fixed, run(fixed, "monolithic"))
    for s in (a, b):
        s.pop("wall_time_s")
    da, db = a.pop("discretisation"), b.pop("discretisation")
    assert a == b
    assert (da["chosen"], db["chosen"]) == ("automatic", "scenario")
    da.pop("chosen"), db.pop("chosen")
    assert da == db
    assert da["within_verified_bounds"] is True and "why_not" not in da
    # the block's fields, written into a scenario, are that scenario's own choice
    again = dict(raw)
    again["catenary"] = {**raw["catenary"], "element_length": da["element_length_m"],
                         "local_deflection": da["local_deflection"]}
    again["run"] = {**raw["run"], "time_step": da["time_step_s"], "beta": da["beta"]}
    again["cosim"] = {**raw["cosim"], "communication_step": da["communication_step_s"]}
    sc2 = scenario_from_data(again, "the block written back")
    assert not sc2.discretisation_chosen and solver_options(sc2) == solver_options(sc)
    assert sc2.catenary == sc.catenary and sc2.cosim == sc.cosim


def test_a_speed_profile_gets_the_static_correction_the_kernel_cannot_follow():
    raw = raw_without_discretisation()
    raw["run"]["speed_profile_kmh"] = [[0.0, 280.0], [3.0, 300.0]]
    sc = scenario_from_data(raw, "a speed profile")
    assert sc.discretisation_chosen
    assert (sc.catenary.element_length, sc.catenary.local_deflection, sc.run.time_step, sc.run.beta) == \
        (0.25, True, 1e-3, 0.25)


def test_a_step_fox_goodwin_cannot_take_falls_back_to_the_unconditionally_stable_choice():
    # a stiff contact spring on a light head: ω h > √12 at 2 ms, refused for the moving-load
    # choice (check_pantograph_step), so the trapezoidal rule's choice is taken
    raw = raw_without_discretisation()
    raw["pantographs"][0]["contact_stiffness"] = 5e6
    sc = scenario_from_data(raw, "a stiff contact")
    assert sc.discretisation_chosen and sc.run.beta == 0.25 and sc.catenary.local_deflection is True


def test_a_scenario_that_gives_any_field_keeps_the_schema_defaults_for_the_rest():
    raw = raw_without_discretisation()
    raw["catenary"]["element_length"] = 0.5
    sc = scenario_from_data(raw, "one field")
    assert not sc.discretisation_chosen
    assert (sc.catenary.local_deflection, sc.run.time_step, sc.run.beta) == (True, 1e-3, 0.25)
    sections = {"line": {"sections": [{"element_length": 0.5}]}}
    assert disc.given_fields(sections) == ["line.sections[0].element_length"]


ZERO = {"std_force_N": 0.0, "max_force_N": 0.0, "min_force_N": 0.0, "max_uplift_at_support_mm": 0.0}
TABLE = {"designs": {"abc": {"scenario": "s", "discretisations": {"k": {"speeds": {
    "300": {"std_force_N": 0.1, "max_force_N": 0.2, "min_force_N": -0.1, "max_uplift_at_support_mm": 0.01,
            "source": "r.json", "parts": {"time": {**ZERO, "max_force_N": 0.1}, "mesh": {**ZERO, "max_force_N": 0.1}}},
    "305": {"std_force_N": -0.25, "max_force_N": 0.1, "min_force_N": -0.4, "max_uplift_at_support_mm": 0.0,
            "source": "q.json", "parts": {"time": {**ZERO, "std_force_N": -0.2}, "mesh": ZERO}},
    "315": {"std_force_N": 0.0, "max_force_N": 0.0, "min_force_N": 0.0, "max_uplift_at_support_mm": 0.0,
            "source": "q.json"}}}}}}}


def test_lookup_takes_the_row_the_worse_neighbour_or_says_why_not():
    e, where, why = disc.lookup("abc", "k", 300.0, TABLE)
    assert e["std_force_N"] == 0.1 and where == "r.json at 300 km/h" and why is None
    e, where, _ = disc.lookup("abc", "k", 302.5, TABLE)        # the worse of 300 and 305, each quantity
    parts = e.pop("parts")
    assert e == {"std_force_N": -0.25, "max_force_N": 0.2, "min_force_N": -0.4, "max_uplift_at_support_mm": 0.01}
    assert parts == {"time": {**ZERO, "std_force_N": -0.2, "max_force_N": 0.1}, "mesh": {**ZERO, "max_force_N": 0.1}}
    assert where == "r.json at 300 km/h and q.json at 305 km/h"
    for speed, text in ((310.0, "not near 310"), (290.0, "not near 290")):    # a 10 km/h gap; outside
        e, _, why = disc.lookup("abc", "k", speed, TABLE)
        assert e is None and text in why
    assert "not at other" in disc.lookup("abc", "other", 300.0, TABLE)[2]
    assert "do not hold this design" in disc.lookup("xyz", "k", 300.0, TABLE)[2]
    assert disc.within_bounds(disc.lookup("abc", "k", 302.5, TABLE)[0])
    cell = TABLE["designs"]["abc"]["discretisations"]["k"]["speeds"]["300"]
    assert not disc.within_bounds({**cell, "std_force_N": 0.31})
    # each part on its own (issue 23): a part outside is outside, whatever the total
    assert disc.outside({**cell, "parts": {"time": ZERO, "mesh": {**ZERO, "std_force_N": 0.32}}}) == \
        ["the mesh part's std_force_percent"]
    # the total alone is not enough: 310–315 km/h holds no parts
    assert not disc.within_bounds(disc.lookup("abc", "k", 315.0, TABLE)[0])


@pytest.fixture(scope="module")
def en50318_300():
    from scenarios.scenario import load_scenario
    return load_scenario(ROOT / "scenarios" / "en50318_300.toml")


def test_what_the_tables_do_not_cover_is_not_within_the_bounds(en50318_300):
    sc = en50318_300
    b = disc.accuracy_block(replace(sc, run=replace(sc.run, speed=250 / 3.6)), "cosim", coupling="compliance",
                            communication_step=2e-3)
    assert b["within_verified_bounds"] and b["verified_by"].endswith("parts.json at 250 km/h")
    assert set(b["estimated_parts"]) == {"time", "mesh"}
    # at 300 km/h the fast default's total is within, its mesh part is not (σ +0.32 %)
    b = disc.accuracy_block(sc, "cosim", coupling="compliance", communication_step=2e-3)
    assert not b["within_verified_bounds"] and b["why_not"].endswith("the mesh part's std_force_percent")
    assert 0.3 < b["estimated_parts"]["mesh"]["std_force_percent"] < 0.35
    b = disc.accuracy_block(sc, "cosim", coupling="jacobi", communication_step=2e-3)
    assert not b["within_verified_bounds"] and "jacobi coupling" in b["why_not"] and b["estimated_error"] is None
    b = disc.accuracy_block(sc, "cosim", coupling="compliance", communication_step=4e-3)
    assert not b["within_verified_bounds"] and "communicates every 0.004 s" in b["why_not"]
    fast = replace(sc, run=replace(sc.run, speed=350 / 3.6))      # the table's error there is outside
    b = disc.accuracy_block(fast, "monolithic")
    assert not b["within_verified_bounds"] and "outside the bounds in std_force_percent" in b["why_not"]
    assert b["estimated_error"]["std_force_percent"] < -2.0
    other = replace(sc, catenary=replace(sc.catenary, droppers=replace(sc.catenary.droppers, kappa=0.05)))
    b = disc.accuracy_block(other, "monolithic")
    assert not b["within_verified_bounds"] and "do not hold this design" in b["why_not"]


def test_the_command_line_warns_once_when_a_run_is_not_within_the_bounds(tmp_path):
    raw = raw_without_discretisation()
    raw["run"]["speed_kmh"] = 345.0          # between 340 and 350 km/h, where the default is outside
    raw["scenario"]["name"] = "fast"
    f = tmp_path / "fast.toml"
    f.write_text(toml_text(raw))
    p = subprocess.run([sys.executable, "-m", "scenarios", "run", str(f), "--mode", "monolithic", "--json"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)["discretisation"]
    assert d["chosen"] == "automatic" and d["within_verified_bounds"] is False
    assert "at 34" in d["verified_by"] and d["verified_by"].endswith(" km/h")
    warnings = [ln for ln in p.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and "not within the verified bounds" in warnings[0], p.stderr


def test_a_sweep_counts_its_cases_outside_the_bounds():
    # results.csv gets the verdict per case; the closing line counts the cases outside
    from types import SimpleNamespace
    from sweeps import results
    cases = [SimpleNamespace(id=f"c{i}", index=i, inputs={"run.speed_kmh": v}) for i, v in enumerate((250, 300))]
    sweep = SimpleNamespace(varied=["run.speed_kmh"], cases=cases)
    records = {c.id: {"status": "ok", "summary": {"pantographs": [{"std_force_N": 1.0}],
                                                  "discretisation": {"within_verified_bounds": ok}}}
               for c, ok in zip(cases, (True, False))}
    cols, rows = results.rows(sweep, records)
    assert "within_verified_bounds" in cols
    assert [r["within_verified_bounds"] for r in rows] == ["yes", "no"]
    assert results.not_within_bounds(records) == 1


def test_where_the_default_is_outside_the_bounds_the_tables_cheapest_within_them_is_chosen():
    # issue 23 item 1: at 290 km/h the default (0.35 m / 2 ms) is off by max +2.09 N
    # (speeds_moving.json); the tables hold cheaper-than-2.4× discretisations within the bounds there
    raw = raw_without_discretisation()
    raw["run"]["speed_kmh"] = 290.0
    sc = scenario_from_data(raw, "290 km/h")
    b = disc.accuracy_block(sc, "monolithic")
    assert (b["element_length_m"], b["time_step_s"]) != (0.35, 2e-3)
    assert b["within_verified_bounds"] and b["chosen"] == "automatic"
    assert 1.0 < disc.work_ratio({"element_length": b["element_length_m"], "time_step": b["time_step_s"]}) \
        <= disc.MAX_WORK_RATIO
    # the cheapest of those within: nothing cheaper in the tables is within the bounds at 290 km/h
    options = disc.speed_choices(sc, kernel_allowed=True)
    assert options[0]["element_length"] == b["element_length_m"] and options[0]["time_step"] == b["time_step_s"]
    assert [disc.work_ratio(o) for o in options] == sorted(disc.work_ratio(o) for o in options)
    # where the fast default is within them (250 km/h) it is the cheapest; at 300 km/h its mesh
    # part is not (σ +0.32 %) and 0.3 m / 1.5 ms is taken; where nothing is
    # (350 km/h) the choice for an unverified design stays, and the block says it is outside
    for v, (el, h, within) in ((250.0, (0.35, 2e-3, True)), (300.0, (0.3, 1.5e-3, True)),
                               (350.0, (0.3, 1.5e-3, False))):
        raw["run"]["speed_kmh"] = v
        b = disc.accuracy_block(scenario_from_data(raw, f"{v} km/h"), "monolithic")
        assert (b["element_length_m"], b["time_step_s"], b["within_verified_bounds"]) == (el, h, within)


def test_a_design_the_tables_do_not_hold_gets_the_choice_robust_across_the_variants():
    # 0.3 m / 1.5 ms: within the bounds on 7 of 10 design variants where 0.35 m / 2 ms is on 5
    # (benchmarks/results/discretisation/variants.json); a tension the tables do not hold
    raw = raw_without_discretisation()
    raw["catenary"]["contact_wire"]["tension"] = 21000.0
    sc = scenario_from_data(raw, "another tension")
    assert (sc.catenary.element_length, sc.catenary.local_deflection, sc.run.time_step, sc.run.beta,
            sc.cosim.communication_step) == (0.3, "moving-load", 1.5e-3, 1.0 / 12.0, 1.5e-3)
    b = disc.accuracy_block(sc, "monolithic")
    assert not b["within_verified_bounds"] and "do not hold this design" in b["why_not"]
