"""Make simulation/verified_accuracy.json, the tables a run's ``discretisation`` block is
looked up in (simulation.discretisation), from the benchmark results of bench_speeds.py.

    python scripts/verified_accuracy.py            # write it
    python scripts/verified_accuracy.py --check    # exit 1 if the file differs from what the results give
    python scripts/verified_accuracy.py --bundled  # each bundled scenario's verdict (no run needed)
    python scripts/verified_accuracy.py --choices en50318_300   # the choice at 100, 105, …, 400 km/h

Each result file names its scenario; the design is that bundled scenario as it is now (its
fingerprint: everything but the name, speed and discretisation), so a changed design no longer
finds its old rows.  Each candidate row becomes (discretisation, speed) → its errors against the
converged limit of that speed (σ in %, max and min in N, uplift in mm).  A discretisation found
in several files keeps the later file's row at a speed both hold (SOURCES is in that order).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

RESULTS = ROOT / "benchmarks/results/discretisation"
# the results of bench_speeds.py (their "command" key says how each was made), oldest first
SOURCES = ("speeds.json", "speeds_finer.json", "speeds_bench55_320.json", "speeds_moving.json",
           "speeds_moving_ends.json", "speeds_moving_odd.json", "speeds_moving_alternatives.json",
           "speeds_alternatives_ends.json", "speeds_alternatives_static.json", "speeds_alternatives.json",
           "speeds_alternatives_odd.json", "speeds_dual.json", "parts.json", "parts_odd.json", "parts_ends.json",
           "parts_more.json", "parts_more_odd.json", "parts_more_ends.json")


def family_fields(label: str) -> tuple[float, object]:
    """(beta, local_deflection) of a bench_speeds candidate label ("FG, no local deflection, 0.2 m / 1 ms")."""
    from bench_speeds import FAMILIES
    name = label.rsplit(", ", 1)[0]
    for fam, fields, run in FAMILIES.values():
        if fam == name:
            return run["beta"], fields["local_deflection"]
    raise SystemExit(f"{label!r}: not a family of bench_speeds.FAMILIES")


def build() -> dict:
    from scenarios.scenario import load_scenario, scenario_path
    from simulation.discretisation import BOUNDS, QUANTITIES, design_fingerprint, discretisation_key
    designs: dict = {}
    for name in SOURCES:
        f = RESULTS / name
        if not f.exists():
            continue
        data = json.loads(f.read_text())
        sc = load_scenario(scenario_path(data["scenario"]))
        design = designs.setdefault(design_fingerprint(sc), {"scenario": data["scenario"], "discretisations": {}})
        for speed, s in data["speeds"].items():
            for c in s["candidates"]:
                if "errors" not in c:            # refused (an unstable step): no row
                    continue
                beta, local = family_fields(c["label"])
                key = discretisation_key(c["element_m"], c["h_s"], beta, local)
                rows = design["discretisations"].setdefault(key, {
                    "fields": {"element_length": c["element_m"], "time_step": c["h_s"], "beta": beta,
                               "local_deflection": local, "communication_step": c["h_s"]},
                    "speeds": {}})
                cell = {**{q: c["errors"][q] for q in QUANTITIES}, "source": f"benchmarks/results/discretisation/{name}"}
                if "parts" in c:                # --parts: the time part and the mesh part on their own
                    cell["parts"] = {k: {q: c["parts"][k][q] for q in QUANTITIES} for k in ("time", "mesh")}
                rows["speeds"][f"{float(speed):g}"] = cell
    for d in designs.values():
        for rows in d["discretisations"].values():
            rows["speeds"] = dict(sorted(rows["speeds"].items(), key=lambda kv: float(kv[0])))
    return {"made_by": "python scripts/verified_accuracy.py", "bounds": BOUNDS,
            "errors": "candidate minus the converged limit of its speed: std_force_N in %, the others in N and mm",
            "designs": designs}


def bundled() -> int:
    """The ``discretisation`` block's verdict of each bundled scenario as its file stands: the
    block needs the scenario only, not its results."""
    from scenarios.scenario import load_scenario
    from simulation.discretisation import accuracy_block
    print("| scenario | discretisation | estimated error σ / max / min / uplift | within the verified bounds |")
    print("|---|---|---|---|")
    for f in sorted((ROOT / "scenarios").glob("*.toml")):
        b = accuracy_block(load_scenario(f), "monolithic")
        e = b["estimated_error"]
        est = ("—" if e is None else f"{e['std_force_percent']:+.2f} % / {e['max_force_N']:+.2f} N / "
               f"{e['min_force_N']:+.2f} N / {e['max_uplift_at_support_mm']:+.3f} mm")
        verdict = "yes" if b["within_verified_bounds"] else f"no: {b['why_not']}"
        print(f"| {f.stem} | {b['element_length_m']:g} m, {1e3 * b['time_step_s']:g} ms, beta {b['beta']:.4g}, "
              f"{b['local_deflection']} | {est} | {verdict} |")
    return 0


def choice_table(name: str) -> int:
    """What a scenario that leaves the discretisation out gets at each speed, and how accurate
    the tables say it is: the basis of issue 23 item 1's count."""
    import tomllib
    from scenarios.scenario import scenario_path
    from simulation.discretisation import FIELDS, accuracy_block, work_ratio
    from simulation.schema import scenario_from_data
    raw = tomllib.loads(scenario_path(name).read_text())
    for table, field in FIELDS:
        raw.get(table, {}).pop(field, None)
    print(f"{name} with its five discretisation fields left out:\n")
    print("| speed [km/h] | chosen | work × default | estimated error σ / max / min / uplift | within | rows |")
    print("|---|---|---|---|---|---|")
    n_ok = n = 0
    for v in range(100, 401, 5):
        raw["run"]["speed_kmh"] = float(v)
        b = accuracy_block(scenario_from_data(raw, f"{name} at {v} km/h"), "monolithic")
        e = b["estimated_error"]
        est = ("—" if e is None else f"{e['std_force_percent']:+.2f} % / {e['max_force_N']:+.2f} / "
               f"{e['min_force_N']:+.2f} / {e['max_uplift_at_support_mm']:+.3f}")
        w = work_ratio({"element_length": b["element_length_m"], "time_step": b["time_step_s"]})
        rows = (b["verified_by"] or b.get("why_not", "")).replace("benchmarks/results/discretisation/", "")
        print(f"| {v} | {b['element_length_m']:g} m / {1e3 * b['time_step_s']:g} ms, beta {b['beta']:.4g}, "
              f"{b['local_deflection']} | {w:.2f} | {est} | {'yes' if b['within_verified_bounds'] else 'no'} | {rows} |")
        n += 1
        n_ok += b["within_verified_bounds"]
    print(f"\nwithin the verified bounds at {n_ok} of {n} speeds")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--bundled", action="store_true",
                    help="print the discretisation verdict of every bundled scenario (monolithic mode) and stop")
    ap.add_argument("--choices", metavar="SCENARIO",
                    help="print the discretisation chosen for SCENARIO with its five fields left out, and its "
                         "verdict, at every speed from 100 to 400 km/h in 5 km/h steps, and stop")
    a = ap.parse_args(argv)
    if a.bundled:
        return bundled()
    if a.choices:
        return choice_table(a.choices)
    from simulation.discretisation import TABLE
    text = json.dumps(build(), indent=1) + "\n"
    if a.check:
        same = TABLE.exists() and TABLE.read_text() == text
        print(f"{TABLE}: {'as the results give' if same else 'DIFFERS from the results (run without --check)'}")
        return 0 if same else 1
    TABLE.write_text(text)
    print(f"written {TABLE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
