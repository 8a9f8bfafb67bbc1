"""The contact force through an overlap against a plain join of the same line, and how the
overlap's [open] geometry moves it (docs/validation.md, "Overlaps"; issue 22, item 8).

    python scripts/overlap_study.py [--json benchmarks/results/overlap_study.json]
                                    [--out docs/figures/overlap_vs_join.png]
    python scripts/overlap_study.py --cost [--json benchmarks/results/overlap_cost.json]
    python scripts/overlap_study.py --speed 250 --only default --json benchmarks/results/overlap_study_250.json \
                                    --out docs/figures/overlap_vs_join_250.png

The line: three sections of en50318_300 (10 spans of 60 m, its wires, droppers and pantograph),
once joined by overlaps of ``[line.overlap]`` (default 3 spans, crossing in the middle, rise
0.5 m) and once at ordinary masts (continuous wires, ``catenary_model.line``); the pantograph at
300 km/h over the whole line, monolithic, on the lines' discretisation (0.25 m elements, the
trapezoidal rule at 1 ms, the static local deflection: a line refuses the moving-load
kernel).  For each run, over the first overlap (its masts) and over the same stretch around the
plain line's first join: σ, max and min of the 20 Hz filtered force and the loss of contact;
over the section's two central spans away from any join, the same as the reference; and the
largest step-to-step change of the raw force in the overlap against the plain spans before it
(a jump at the crossing point would show there).  Then the sensitivity to each [open] value:
rise 0.3 / 0.5 / 0.8 m, crossing 0.4 / 0.5 / 0.6 of the overlap, 2 or 3 spans.

``--cost``: what an overlap costs per step of the monolithic reference — the default overlap
line against a plain line of the same length (three sections of 8 spans), each with the
pantograph from the overlap's first mast through it (2.2 s), best of 3 walls per step, the
DOFs and the mean dropper iterations (a ratio within one run; the machine is shared).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from catenary_model.line import LineDesign  # noqa: E402
from catenary_model.monolithic import simulate  # noqa: E402
from catenary_model.overlap import OverlapGeometry, line_of_sections  # noqa: E402
from catenary_model.overlap_system import overlap_line_system  # noqa: E402
from catenary_model.window import full_line_system  # noqa: E402
from evaluation.statistics import contact_statistics, filtered_force  # noqa: E402
from scenarios.scenario import load_scenario  # noqa: E402
from simulation.case import former_default, pantograph_runs, solver_options  # noqa: E402

SECTIONS = 3
VARIANTS = [("default", {}), ("rise 0.3 m", {"rise": 0.3}), ("rise 0.8 m", {"rise": 0.8}),
            ("crossing 0.4", {"crossing": 0.4}), ("crossing 0.6", {"crossing": 0.6}), ("2 spans", {"spans": 2})]


def stats(r, w, sc):
    s = contact_statistics("p", r.t, r.x[0], r.force[0], w, sc.evaluation.cutoff_hz, sc.evaluation.filter)
    return {"std_N": s.std_force_N, "max_N": s.max_force_N, "min_N": s.min_force_N,
            "mean_N": s.mean_force_N, "loss_percent": s.loss_of_contact_percent}


def largest_step(r, w):
    x, F = r.x[0], r.force[0]
    sel = (x[1:] >= w[0]) & (x[1:] <= w[1]) & np.isfinite(F[1:]) & np.isfinite(F[:-1])
    return float(np.max(np.abs(np.diff(F))[sel]))


def one_run(sc, system, t_end, runs=None):
    t0 = time.perf_counter()
    r = simulate(system, runs or pantograph_runs(sc), solver_options(sc), t_end=t_end)
    return r, time.perf_counter() - t0


def cost(sc, out: Path) -> int:
    import os
    from catenary_model.monolithic import PantographRun
    section = sc.catenary
    L = section.span_lengths[0]
    line = line_of_sections(section, SECTIONS, OverlapGeometry())
    o = line.overlaps()[0]
    short = replace(section, span_lengths=section.span_lengths[:8], dropper_positions=section.dropper_positions[:8],
                    contact_presag=section.contact_presag[:8])
    plain_line = LineDesign(short, SECTIONS)
    assert abs(plain_line.length - line.length) < 1e-9
    t_end = (o.end - o.start) / sc.run.speed
    pan = sc.pantographs[0].design
    rows = {}
    for name, system in (("overlaps", overlap_line_system(line)), ("plain joins", full_line_system(plain_line))):
        runs = [PantographRun(pan, o.start, sc.run.speed)]
        walls = []
        for _ in range(3):
            r, wall = one_run(sc, system, t_end, runs)
            walls.append(wall / (len(r.t) - 1))
        rows[name] = {"dofs": int(system.n_dof), "us_per_step": 1e6 * min(walls),
                      "iterations_per_step": float(r.mean_iterations), "load_average": os.getloadavg()[0]}
        print(f"{name:<12} {system.n_dof} DOFs: {1e6 * min(walls):.0f} µs/step, {r.mean_iterations:.2f} iterations/step")
    ratio = rows["overlaps"]["us_per_step"] / rows["plain joins"]["us_per_step"]
    print(f"overlaps / plain joins: {ratio:.2f} per step")
    result = {"command": "python scripts/overlap_study.py --cost", "rows": rows, "ratio_per_step": ratio,
              "through": [o.start, o.end]}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path, default=None, help="default benchmarks/results/overlap_study.json "
                    "(overlap_cost.json with --cost)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "overlap_vs_join.png")
    ap.add_argument("--cost", action="store_true", help="the cost per step instead of the study")
    ap.add_argument("--speed", type=float, default=None, help="km/h (default the scenario's, 300)")
    ap.add_argument("--only", action="append", default=[], metavar="VARIANT",
                    help=f"run only these variants (repeatable; of {[v for v, _ in VARIANTS]})")
    a = ap.parse_args(argv)
    sc = former_default(load_scenario(ROOT / "scenarios" / "en50318_300.toml"))
    if a.speed is not None:
        sc = replace(sc, run=replace(sc.run, speed=a.speed / 3.6))
    unknown = [v for v in a.only if v not in dict(VARIANTS)]
    if unknown:
        ap.error(f"--only {unknown[0]!r}: one of {[v for v, _ in VARIANTS]}")
    res = ROOT / "benchmarks" / "results"
    if a.cost:
        return cost(sc, a.json or res / "overlap_cost.json")
    a.json = a.json or res / "overlap_study.json"
    section = sc.catenary
    L = section.span_lengths[0]
    out = {"command": "python scripts/overlap_study.py", "line": f"{SECTIONS} sections of en50318_300 (10 x 60 m)",
           "speed_kmh": sc.run.speed * 3.6, "variants": []}

    plain_line = LineDesign(section, SECTIONS)
    join = float(plain_line.section_starts()[1])
    plain, wall = one_run(sc, full_line_system(plain_line), (plain_line.length - L) / sc.run.speed)
    print(f"plain joins: {wall:.0f} s wall")
    keep = {}
    for name, kw in VARIANTS:
        if a.only and name not in a.only:
            continue
        g = OverlapGeometry(**kw)
        line = line_of_sections(section, SECTIONS, g)
        o = line.overlaps()[0]
        r, wall = one_run(sc, overlap_line_system(line), (line.length - L) / sc.run.speed)
        # the same stretch around the plain line's first join: the overlap's length, centred on the join
        half = 0.5 * (o.end - o.start)
        ref = (o.start - 3 * L, o.start - L)             # two plain spans of section 1 before the overlap
        row = {"variant": name, "geometry": {"spans": g.spans, "crossing": g.crossing, "rise_m": g.rise},
               "overlap_m": [o.start, o.end], "crossing_m": o.crossing, "wall_s": wall,
               "through_overlap": stats(r, (o.start, o.end), sc), "plain_spans_before": stats(r, ref, sc),
               "largest_force_step_N": {"overlap": largest_step(r, (o.start, o.end)), "plain_spans_before":
                                        largest_step(r, ref)},
               "both_wires_m": None}
        x, F, S = r.x[0], r.force[0], r.force_split[0]
        both = (x >= o.start) & (x <= o.end) & (S > 0) & (F - S > 0)
        if both.any():
            row["both_wires_m"] = [float(x[both].min()), float(x[both].max())]
        if name == "default":
            row["plain_join_same_stretch"] = stats(plain, (join - half, join + half), sc)
            row["plain_join_largest_force_step_N"] = largest_step(plain, (join - half, join + half))
            keep = {"r": r, "o": o, "join": join, "half": half}
        out["variants"].append(row)
        t = row["through_overlap"]
        print(f"{name:<14} overlap {o.start:.0f}-{o.end:.0f} m: σ {t['std_N']:6.2f} max {t['max_N']:6.1f} "
              f"min {t['min_N']:6.1f} loss {t['loss_percent']:.2f} %  (plain spans before: σ "
              f"{row['plain_spans_before']['std_N']:.2f}); steps {row['largest_force_step_N']}; {wall:.0f} s wall",
              flush=True)
    d = next((v for v in out["variants"] if v["variant"] == "default"), None)
    if d is None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(out, indent=2) + "\n")
        return 0
    pj = d["plain_join_same_stretch"]
    print(f"plain join, the same stretch: σ {pj['std_N']:.2f} max {pj['max_N']:.1f} min {pj['min_N']:.1f} "
          f"loss {pj['loss_percent']:.2f} %; largest step {d['plain_join_largest_force_step_N']:.1f} N")
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=2) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    r, o, join, half = keep["r"], keep["o"], keep["join"], keep["half"]
    fig, ax = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    for axis, res, centre, title in ((ax[0], r, 0.5 * (o.start + o.end), "joined by a 3-span overlap"),
                                     (ax[1], plain, join, "joined at an ordinary mast (continuous wires)")):
        x, F = res.x[0], res.force[0]
        sel = (x >= centre - half - 2 * L) & (x <= centre + half + 2 * L) & np.isfinite(F)
        filt = filtered_force(res.t, F, sc.evaluation.cutoff_hz, sc.evaluation.filter)
        axis.plot(x[sel] - centre, F[sel], lw=0.5, color="0.6", label="raw")
        axis.plot(x[sel] - centre, filt[sel], lw=1.3, color="C0", label="low-pass 20 Hz")
        if res.force_split is not None:
            S = res.force_split[0]
            inside = (x >= o.start) & (x <= o.end)
            axis.plot(x[sel] - centre, np.where(inside, F - S, np.where(x < o.start, F, 0.0))[sel], lw=0.8,
                      color="C1", label="on section 1's wire")
            axis.plot(x[sel] - centre, np.where(inside, S, np.where(x > o.end, F, 0.0))[sel], lw=0.8,
                      color="C3", label="on section 2's wire")
            axis.axvline(o.crossing - centre, color="k", lw=0.6, ls="--")
        axis.axvspan(-half, half, color="C2", alpha=0.10)
        axis.set_title(f"en50318_300 sections at {sc.run.speed * 3.6:g} km/h, {title}", fontsize=10)
        axis.set_ylabel("contact force [N]")
        axis.grid(True, alpha=0.5)
        axis.legend(fontsize=7, loc="upper left")
    ax[1].set_xlabel("position from the middle of the overlap / from the join [m] (shaded: the overlap's 3 spans)")
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
