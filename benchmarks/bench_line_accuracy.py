"""Is a line in the moving window as accurate as a section? (issue 23, item 2: benchmarks/README.md,
"A line's discretisation").

    python benchmarks/bench_line_accuracy.py [--sections 3] [--spans 5] [--speeds 300] [--workers 2]

The line: ``--sections`` sections of the first ``--spans`` spans of en50318_300 (its wires,
droppers, pantograph), joined at masts, in the default moving window, through the C FMUs (the
line's catenary FMU, ``compliance`` coupling at communication step = internal step), the
default evaluation window (the line's two central spans).  Its reference, the converged limit,
is bench_speeds.py's: two families extrapolated to l → 0 (without the local deflection at
0.125 and 0.0625 m, with it at 0.0625 and 0.03125 m, Fox–Goodwin at 0.25 / 0.125 ms), their
mean, half their spread its uncertainty.  The candidates: the section's default (the
moving-load local deflection at 0.35 m, Fox–Goodwin at 2 ms), which a line takes since the
kernel runs in the window, and the static local deflection at 0.25 m with the trapezoidal rule
at 1 ms, which lines ran before.  Each candidate's error against the reference is checked
against issue 23's bounds (σ 0.3 %, max and min 0.5 N, uplift 0.1 mm).

Results: benchmarks/results/discretisation/line_accuracy.json (``--json`` to change).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_discretisation import BOUNDS, QUANTITIES, accuracy, combined_limit, scenario_for  # noqa: E402
from bench_speeds import REFERENCES  # noqa: E402
from results_file import command, map_jobs, write_result  # noqa: E402

FG = {"beta": 1.0 / 12.0}
CANDIDATES = {
    "moving-load, FG, 0.35 m / 2 ms (the section's default)": (0.35, 2e-3, {"local_deflection": "moving-load"}, FG),
    "static local deflection, trapezoidal, 0.25 m / 1 ms (lines before)": (0.25, 1e-3, {"local_deflection": True},
                                                                           {"beta": 0.25}),
}


def line_scenario(el, h, sets, run_sets, speed_kmh, sections, spans):
    from catenary_model.window import WindowSettings
    from simulation.schema import check_scenario
    sc = scenario_for("en50318_300", el, h, spans, sets, run_sets)
    sc = replace(sc, name=f"line_{sections}x{spans}", line_sections=sections, moving_window=WindowSettings(),
                 run=replace(sc.run, speed=speed_kmh / 3.6), evaluation=replace(sc.evaluation, window=None))
    return check_scenario(sc, mode="cosim")


def one(job):
    label, el, h, sets, run_sets, v, sections, spans = job
    t0 = time.perf_counter()
    row = {"label": label, "element_m": el, "h_s": h, "speed_kmh": v,
           **accuracy(line_scenario(el, h, sets, run_sets, v, sections, spans))}
    row["wall_s"] = time.perf_counter() - t0
    print(f"  {v:g} km/h {label}: σ {row['std_force_N']:.4f}, max {row['max_force_N']:.3f}, "
          f"min {row['min_force_N']:.3f}, uplift {row['max_uplift_at_support_mm']:.4f} ({row['wall_s']:.0f} s)",
          flush=True)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sections", type=int, default=3)
    ap.add_argument("--spans", type=int, default=5)
    ap.add_argument("--speeds", type=float, nargs="+", default=[300.0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks/results/discretisation/line_accuracy.json")
    a = ap.parse_args(argv)
    jobs = [(lab, el, h, s, r, v, a.sections, a.spans) for v in a.speeds for runs in REFERENCES.values()
            for lab, el, h, s, r in runs]
    jobs += [(lab, el, h, s, r, v, a.sections, a.spans) for v in a.speeds for lab, (el, h, s, r) in CANDIDATES.items()]
    t0 = time.perf_counter()
    rows = map_jobs(one, jobs, a.workers)
    out = {"command": command("bench_line_accuracy.py", argv), "line": f"{a.sections} sections of {a.spans} spans of en50318_300, default moving "
           "window, FMUs (compliance coupling, H = h)", "bounds": BOUNDS, "speeds": {}}
    ok_all = True
    for v in a.speeds:
        mine = [r for r in rows if r["speed_kmh"] == v]
        fams = [[r for r in mine if r["label"] in {lab for lab, *_ in runs}] for runs in REFERENCES.values()]
        lim = combined_limit(fams)
        cands = {}
        print(f"\n{v:g} km/h: reference " + ", ".join(f"{q} {lim[q]['limit']:.4f} ± {lim[q]['uncertainty']:.4f}"
                                                    for q in QUANTITIES))
        for lab in CANDIDATES:
            r = next(x for x in mine if x["label"] == lab)
            err, inside = {}, True
            for q in QUANTITIES:
                kind, b = BOUNDS[q]
                e = r[q] - lim[q]["limit"]
                e_shown = 100.0 * e / lim[q]["limit"] if kind == "rel" else e
                ok = abs(e_shown) <= (100.0 * b if kind == "rel" else b)
                err[q] = {"error": e_shown, "unit": "%" if kind == "rel" else ("mm" if "mm" in q else "N"), "ok": ok}
                inside &= ok
            ok_all &= inside
            cands[lab] = {"run": r, "errors": err, "within_bounds": inside}
            print(f"  {lab}: " + ", ".join(f"{q} {e['error']:+.3f} {e['unit']}{'' if e['ok'] else ' (OUT)'}"
                                          for q, e in err.items()))
        out["speeds"][str(v)] = {"reference": lim, "reference_runs": [r for f in fams for r in f],
                                 "candidates": cands}
    out["wall_s"] = time.perf_counter() - t0
    write_result(a.json, out)
    print(a.json)
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
