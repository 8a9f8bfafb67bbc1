"""Is a discretisation accurate at every running speed, not only at the one it was studied at?
(issue 11, item 2: benchmarks/README.md, "Discretisation across speeds").

    python benchmarks/bench_speeds.py                          # 150 … 350 km/h, ≈ 6 min on 2 workers
    python benchmarks/bench_speeds.py --speeds 250 300 --workers 1

For every speed the scenario (default en50318_300, its pantograph, κ, law) runs through the C
FMUs with the ``compliance`` coupling at communication step = internal step (as
bench_discretisation.py).  Its reference (the converged limit at that speed) comes from two
independent families, each extrapolated to l → 0 at order 1 from two fine meshes with
Fox–Goodwin (β = 1/12, whose time error is ≤ 0.01 % at these steps; docs/verification.md
§7.1): *without* the local deflection at 0.125 and 0.0625 m (h = 0.25 ms), *with* it at 0.0625
m (0.25 ms) and 0.03125 m (0.125 ms).  The two approach the limit from opposite sides (the
local deflection is the static compliance under the load, first order in l); the reference is
their mean, and half their difference is its uncertainty (at 300 km/h the study's limit is
σ 35.570 ± 0.026 N).  Each candidate's error is its value minus the reference, checked
against issue 11's bounds (σ 0.3 %, max and min 0.5 N, uplift 0.1 mm).

Why speeds: without the local deflection the contact stiffness varies at the element-passing
frequency v/l; when the load advances a simple fraction of an element per step (v h / l ≈ 1/2,
1/3, …) a harmonic of v/l aliases to low frequency and the statistics move (0.25 m, 1.5 ms at
300 km/h: σ −1 %).  The column ``v h / l`` shows where each candidate sits.

Results: benchmarks/results/discretisation/speeds.json (``--json`` to change).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_discretisation import BOUNDS, QUANTITIES, accuracy, scenario_for  # noqa: E402
from results_file import command, map_jobs, write_result  # noqa: E402

# every family names its local deflection and β: the scenario file's own (since 2026-12-18 the EN 50318
# files say "moving-load" and β = 1/12) must not change what a family is
FG = {"beta": 1.0 / 12.0}
TRAPEZOIDAL = {"beta": 0.25}
NO_LOCAL = {"local_deflection": False}
LOCAL = {"local_deflection": True}
# (label, element, step, design fields, [run] fields): per family the coarse run, then the fine one
REFERENCES = {"no local deflection": (("ref no local 0.125 m", 0.125, 2.5e-4, NO_LOCAL, FG),
                                      ("ref no local 0.0625 m", 0.0625, 2.5e-4, NO_LOCAL, FG)),
              "local deflection": (("ref local 0.0625 m", 0.0625, 2.5e-4, LOCAL, FG),
                                   ("ref local 0.03125 m", 0.03125, 1.25e-4, LOCAL, FG))}
CANDIDATES = {     # label: (element, step, design fields, [run] fields)
    "trapezoidal, local deflection, 0.25 m / 1 ms (the default)": (0.25, 1e-3, LOCAL, TRAPEZOIDAL),
    "FG, no local deflection, 0.2 m / 1 ms": (0.2, 1e-3, NO_LOCAL, FG),
    "FG, no local deflection, 0.25 m / 1 ms": (0.25, 1e-3, NO_LOCAL, FG),
    "FG, no local deflection, 0.25 m / 1.25 ms": (0.25, 1.25e-3, NO_LOCAL, FG),
    "FG, no local deflection, 0.2 m / 1.25 ms": (0.2, 1.25e-3, NO_LOCAL, FG),
}
FINER = {          # --finer: what it takes above 300 km/h
    "trapezoidal, local deflection, 0.125 m / 0.5 ms": (0.125, 5e-4, LOCAL, TRAPEZOIDAL),
    "FG, local deflection, 0.125 m / 0.5 ms": (0.125, 5e-4, LOCAL, FG),
    "FG, local deflection, 0.0625 m / 0.25 ms": (0.0625, 2.5e-4, LOCAL, FG),
    "FG, no local deflection, 0.125 m / 0.5 ms": (0.125, 5e-4, NO_LOCAL, FG),
}


def one(job):
    scenario, label, el, h, sets, run_sets, kmh = job
    sc = scenario_for(scenario, el, h, None, sets, {**run_sets, "speed": kmh / 3.6})
    try:
        return {"label": label, "speed_kmh": kmh, "element_m": el, "h_s": h, **accuracy(sc)}
    except Exception as e:                  # refused by the gate (unstable step) or failed: say so
        return {"label": label, "speed_kmh": kmh, "element_m": el, "h_s": h, "refused": str(e)}


def per_pantograph(row: dict) -> list[dict]:
    """A run's statistics per pantograph (one pantograph: the row's own keys)."""
    return row.get("pantographs") or [{q: row[q] for q in QUANTITIES}]


def one_error(row: dict, ref: dict) -> dict:
    out = {}
    for q in QUANTITIES:
        e = row[q] - ref[q]
        kind, bound = BOUNDS[q]
        out[q] = 100.0 * e / ref[q] if kind == "rel" else e
        out[q + "_ok"] = abs(e / ref[q] if kind == "rel" else e) <= bound
    return out


def errors(row: dict, refs: list[dict]) -> dict:
    """The error of each quantity against the reference; with several pantographs the worst of
    them quantity by quantity (against its bound), each pantograph's own in ``pantographs``."""
    each = [one_error(r, ref) for r, ref in zip(per_pantograph(row), refs)]
    if len(each) == 1:
        return each[0]
    out = {}
    for q in QUANTITIES:
        kind, bound = BOUNDS[q]
        worst = max(each, key=lambda e: abs(e[q]) / (100.0 * bound if kind == "rel" else bound))
        out[q], out[q + "_ok"] = worst[q], worst[q + "_ok"]
    out["pantographs"] = each
    return out


def reference(rows: list[dict]) -> tuple[list[dict], list[dict], dict]:
    """(reference, its uncertainty — one dict per pantograph —, each family's limits): per family
    the order-1 Richardson 2 f(l/2) − f(l) of its two runs; the reference is the families' mean,
    ± half their spread."""
    fam = {}
    for name, runs in REFERENCES.items():
        coarse, fine = (per_pantograph(next(r for r in rows if r["label"] == lab)) for lab, *_ in runs)
        fam[name] = [{q: 2.0 * f[q] - c[q] for q in QUANTITIES} for c, f in zip(coarse, fine)]
    n = len(next(iter(fam.values())))
    ref = [{q: sum(f[J][q] for f in fam.values()) / len(fam) for q in QUANTITIES} for J in range(n)]
    unc = [{q: (max(f[J][q] for f in fam.values()) - min(f[J][q] for f in fam.values())) / 2 for q in QUANTITIES}
           for J in range(n)]
    return ref, unc, fam


FAMILIES = {"trapezoidal-local": ("trapezoidal, local deflection", LOCAL, TRAPEZOIDAL),
            "fg-local": ("FG, local deflection", LOCAL, FG),
            "fg-nolocal": ("FG, no local deflection", NO_LOCAL, FG),
            "fg-moving": ("FG, moving-load local deflection", {"local_deflection": "moving-load"}, FG)}


def parse_candidate(text: str):
    """'0.25,1.7e-3,fg-nolocal' → (label, (element, step, design fields, [run] fields))."""
    parts = text.split(",")
    try:
        if len(parts) != 3 or parts[2] not in FAMILIES:
            raise ValueError
        el, h = float(parts[0]), float(parts[1])
        if not (el > 0 and h > 0):
            raise ValueError
    except ValueError:
        raise SystemExit(f"--candidate {text!r}: expected ELEMENT,STEP,FAMILY with ELEMENT and STEP > 0 "
                         f"(m, s) and FAMILY one of {', '.join(FAMILIES)}") from None
    name, fields, run = FAMILIES[parts[2]]
    return f"{name}, {el:g} m / {1e3 * h:g} ms", (el, h, fields, run)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="en50318_300")
    ap.add_argument("--speeds", type=float, nargs="+", default=[150 + 10 * k for k in range(21)],
                    help="km/h (default 150, 160, …, 350)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--finer", action="store_true", help="the finer candidates (FINER) instead of CANDIDATES")
    ap.add_argument("--candidate", action="append", default=[], metavar="ELEMENT,STEP,FAMILY",
                    help="a discretisation instead of CANDIDATES (repeatable): element [m], step [s] and "
                         "FAMILY one of " + ", ".join(FAMILIES) + ", e.g. 0.25,1.7e-3,fg-nolocal")
    ap.add_argument("--reference-from", metavar="RESULT.json",
                    help="take the reference runs of these speeds from an earlier result (no reference runs)")
    ap.add_argument("--json", default=None,
                    help="default benchmarks/results/discretisation/speeds.json (speeds_finer.json with --finer, "
                         "speeds_candidates.json with --candidate)")
    ap.add_argument("--table-from", nargs="+", metavar="RESULT.json",
                    help="run nothing: print the tables of these results merged by speed (the candidates "
                         "they share), e.g. the 61-speed table of the default from its three runs")
    ap.add_argument("--parts", action="store_true",
                    help=f"also run every candidate at h/{PART_REFINE} on its mesh: its time part f(l, h) − f(l, h/"
                         f"{PART_REFINE}) and mesh part f(l, h/{PART_REFINE}) − the limit, each against the bounds")
    a = ap.parse_args(argv)
    if a.table_from:
        print_tables(merged(a.table_from))
        return 0
    candidates = FINER if a.finer else CANDIDATES
    if a.candidate:
        candidates = dict(parse_candidate(c) for c in a.candidate)
    default_name = "speeds_candidates.json" if a.candidate else "speeds_finer.json" if a.finer else "speeds.json"
    out = Path(a.json or ROOT / "benchmarks/results/discretisation" / default_name)
    earlier = {}
    if a.reference_from:
        old = json.loads(Path(a.reference_from).read_text())["speeds"]
        earlier = {float(v): s["reference_runs"] for v, s in old.items()}
        missing = [v for v in a.speeds if v not in earlier]
        if missing:
            raise SystemExit(f"--reference-from {a.reference_from}: no reference runs at {missing} km/h")
    jobs = [] if earlier else [(a.scenario, lab, el, h, s, r, v) for v in a.speeds for runs in REFERENCES.values()
                               for lab, el, h, s, r in runs]
    jobs += [(a.scenario, lab, el, h, s, r, v) for v in a.speeds for lab, (el, h, s, r) in candidates.items()]
    if a.parts:                             # the same mesh, its time error gone (to ≲ 1/64 of it: FG is 2nd order)
        jobs += [(a.scenario, part_label(lab), el, h / PART_REFINE, s, r, v) for v in a.speeds
                 for lab, (el, h, s, r) in candidates.items()]
    t0 = time.perf_counter()
    rows = map_jobs(one, jobs, a.workers)
    for v in a.speeds:
        rows += earlier.get(v, [])
    by_speed = {}
    for v in a.speeds:
        mine = [r for r in rows if r["speed_kmh"] == v]
        ref, unc, fam = reference(mine)
        cands = []
        for lab, (el, h, _, _) in candidates.items():
            r = next(x for x in mine if x["label"] == lab)
            entry = {"label": lab, "v_h_over_l": v / 3.6 * h / el, **r}
            if "refused" not in r:
                entry["errors"] = errors(r, ref)
                fine = next((x for x in mine if x["label"] == part_label(lab)), None)
                if fine is not None and "refused" not in fine:
                    entry["parts"] = {"time": errors(r, per_pantograph(fine)), "mesh": errors(fine, ref),
                                      "fine_run": fine}
            cands.append(entry)
        by_speed[v] = {"reference": ref[0], "uncertainty": unc[0],
                       "families": {k: f[0] for k, f in fam.items()},
                       "reference_runs": [r for r in mine if r["label"].startswith("ref")], "candidates": cands}
        if len(ref) > 1:                    # several pantographs: the first's above, every one's here
            by_speed[v].update(reference_pantographs=ref, uncertainty_pantographs=unc, families_pantographs=fam)
    info = {"command": command("bench_speeds.py", argv),
            "date": time.strftime("%Y-%m-%d %H:%M"), "scenario": a.scenario, "bounds": BOUNDS,
            "wall_s": time.perf_counter() - t0, "speeds": by_speed}
    write_result(out, info)
    print_tables(info)
    print(f"\nwritten {out}")
    return 0


PART_REFINE = 8


def part_label(label: str) -> str:
    return f"{label} [h/{PART_REFINE}]"


def merged(paths: list[str]) -> dict:
    """The results of several runs as one, speeds in order; a speed in two files: the later file's."""
    runs = [json.loads(Path(p).read_text()) for p in paths]
    scenarios = {r["scenario"] for r in runs}
    if len(scenarios) != 1:
        raise SystemExit(f"--table-from: the results are of different scenarios ({', '.join(sorted(scenarios))})")
    speeds = {}
    for r in runs:
        speeds.update({float(v): s for v, s in r["speeds"].items()})
    shared = set.intersection(*({c["label"] for c in s["candidates"]} for s in speeds.values()))
    if not shared:
        raise SystemExit("--table-from: no candidate is in every result")
    ordered = {}
    for v in sorted(speeds):
        s = speeds[v]
        ordered[v] = {**s, "candidates": [c for c in s["candidates"] if c["label"] in shared]}
    return {"scenario": scenarios.pop(), "speeds": ordered}


def cell(c: dict) -> str:
    if "refused" in c:
        return "refused"
    e = c["errors"]
    mark = "" if all(e[q + "_ok"] for q in QUANTITIES) else " ✗"
    return (f"{e['std_force_N']:+.2f} % / {e['max_force_N']:+.2f} / {e['min_force_N']:+.2f} / "
            f"{e['max_uplift_at_support_mm']:+.3f}{mark}")


def print_tables(info: dict) -> None:
    speeds = info["speeds"]
    labels = [c["label"] for c in next(iter(speeds.values()))["candidates"]]
    print(f"\n{info['scenario']}: error against the reference per speed — σ / max [N] / min [N] / uplift [mm]"
          " (✗: a bound exceeded)\n")
    print("| speed [km/h] | reference σ / max / min [N] / uplift [mm] (± half the families' spread) | "
          + " | ".join(labels) + " |")
    print("|---|---|" + "---|" * len(labels))
    for v, s in speeds.items():
        r, u = s["reference"], s["uncertainty"]
        ref = " / ".join(f"{r[q]:.3f} ± {u[q]:.3f}" for q in QUANTITIES)
        cells = [f"{cell(c)} (v h/l {c['v_h_over_l']:.3f})" for c in s["candidates"]]
        print(f"| {float(v):.0f} | {ref} | " + " | ".join(cells) + " |")
    if any("parts" in c for s in speeds.values() for c in s["candidates"]):
        print_parts(speeds, labels)
    print("\nwithin every bound at every speed:")
    for k, lab in enumerate(labels):
        ok = [("refused" not in s["candidates"][k]) and all(s["candidates"][k]["errors"][q + "_ok"] for q in QUANTITIES)
              for s in speeds.values()]
        bad = [f"{float(v):.0f}" for v, o in zip(speeds, ok) if not o]
        print(f"  {lab}: {sum(ok)}/{len(ok)}" + (f" (not at {', '.join(bad)} km/h)" if bad else ""))


def print_parts(speeds: dict, labels: list[str]) -> None:
    """Each candidate's time part and mesh part per speed, and where both are within the bounds."""
    print(f"\neach error part — time: f(l, h) − f(l, h/{PART_REFINE}); mesh: f(l, h/{PART_REFINE}) − the limit\n")
    print("| speed [km/h] | " + " | ".join(f"{lab}: time part | mesh part" for lab in labels) + " |")
    print("|---|" + "---|---|" * len(labels))
    held = {lab: [] for lab in labels}
    for v, s in speeds.items():
        cells = []
        for lab, c in zip(labels, s["candidates"]):
            p = c.get("parts")
            if p is None:
                cells += ["—", "—"]
                continue
            cells += [cell({"errors": p["time"]}), cell({"errors": p["mesh"]})]
            held[lab].append(all(p[k][q + "_ok"] for k in ("time", "mesh") for q in QUANTITIES))
        print(f"| {float(v):.0f} | " + " | ".join(cells) + " |")
    print("\neach part within every bound:")
    for lab, ok in held.items():
        print(f"  {lab}: {sum(ok)}/{len(ok)}")


if __name__ == "__main__":
    sys.exit(main())
