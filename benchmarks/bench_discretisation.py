"""Accuracy and cost of the catenary discretisation (issue 11, item 2): the refinement study of
en50318_300 in element length × time step, the converged limit, each discretisation's errors
and its cost (benchmarks/README.md, "Discretisation: accuracy against cost").

    python benchmarks/bench_discretisation.py                   # the full grid, ≈ 10 min
    python benchmarks/bench_discretisation.py --spans 4 --elements 0.5 0.25 --steps 1e-3
    python benchmarks/bench_discretisation.py --set local_deflection=false   # a design variant

For every (element length l, time step h) the scenario runs through the C FMUs coupled by the
fmpy master with the ``compliance`` scheme at communication step = internal step = h (equal to
the monolithic Python solution to ≈ 1e-9 N, docs/coupling.md), and the scenario's summary gives
σ, max, min of the 20 Hz filtered contact force in the EN 50318 window and the maximum uplift
at the supports.

The converged limit (l, h → 0) is a Richardson extrapolation of the two finest levels of each
direction, with the observed orders:

* time: at each l, σ(h) for the finest three steps gives the order p_h from the ratio of the
  successive differences and σ(l, 0) = σ(l, h_min) + (σ(l, h_min) − σ(l, 2 h_min)) / (2^p_h − 1);
* space: the same on σ(l, 0) over the finest three element lengths gives σ(0, 0).
The uncertainty quoted is the size of the last extrapolation step (|σ(0,0) − σ(l_min, 0)|),
i.e. the correction is assumed good to 100 % of itself (conservative for a clean asymptotic
sequence).  The same is done for max, min, uplift.  The error of a discretisation is then its
value minus the limit, and it is split into the mesh part σ(l, 0) − σ(0, 0) and the time part
σ(l, h) − σ(l, 0).

Cost: the catenary FMU alone through fmpy's raw calls (``cosim.host.FmuInstance``: set
F_contact_1, x_1; doStep; get z_wire_1 — the master's fast path) under a prescribed moving
load F(t) = 120 + 30 sin(2π·5 t) N at 83.3 m/s over the whole section, best of ``--repeat``
runs: µs per simulated ms (so steps of different h compare) of the whole loop and of doStep
alone; real-time factor = simulated / wall of the loop.  Also the wall time of the coupled run.

Results: benchmarks/results/discretisation.json (``--json`` to change).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SPEED = 83.3
QUANTITIES = ("std_force_N", "max_force_N", "min_force_N", "max_uplift_at_support_mm")
BOUNDS = {"std_force_N": ("rel", 0.003), "max_force_N": ("abs", 0.5), "min_force_N": ("abs", 0.5),
          "max_uplift_at_support_mm": ("abs", 0.1)}      # issue 11 item 2


def _value(s: str):
    low = s.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def scenario_for(name: str, el: float, h: float, n_spans: int | None, sets: dict, run_sets: dict | None = None):
    from scenarios.scenario import load_scenario, scenario_path
    sc = load_scenario(scenario_path(name))
    cat = replace(sc.catenary, element_length=el)
    for key, v in sets.items():             # "field=value" or "part.field=value" (e.g. damping.contact_ratio)
        if "." in key:
            part, field = key.split(".", 1)
            cat = replace(cat, **{part: replace(getattr(cat, part), **{field: v})})
        else:
            cat = replace(cat, **{key: v})
    if n_spans:
        cat = replace(cat, span_lengths=cat.span_lengths[:n_spans],
                      dropper_positions=cat.dropper_positions[:n_spans],
                      contact_presag=cat.contact_presag[:n_spans])
    pan_sets = dict((run_sets or {}).get("_pantograph", {}))
    pans = tuple(replace(p, design=replace(p.design, **pan_sets)) for p in sc.pantographs) if pan_sets else sc.pantographs
    run_sets = {k: v for k, v in (run_sets or {}).items() if k != "_pantograph"}
    return replace(sc, catenary=cat, pantographs=pans, run=replace(sc.run, time_step=h, **run_sets),
                   cosim=replace(sc.cosim, communication_step=h))


def accuracy(sc) -> dict:
    from simulation.run import run
    from simulation.summary import summarize
    t0 = time.perf_counter()
    r = run(sc, mode="cosim")
    wall = time.perf_counter() - t0
    s = summarize(sc, r)
    p = s["pantographs"][0]
    out = {k: p[k] for k in ("mean_force_N", "std_force_N", "max_force_N", "min_force_N")}
    out["max_uplift_at_support_mm"] = s["max_uplift_at_support_mm"]
    if len(s["pantographs"]) > 1:           # every pantograph's own (the first's are the keys above)
        out["pantographs"] = [{**{k: q[k] for k in ("mean_force_N", "std_force_N", "max_force_N", "min_force_N")},
                               "max_uplift_at_support_mm": s["max_uplift_at_support_mm"]} for q in s["pantographs"]]
    out["cosim_wall_s"] = wall
    return out


def fmu_cost(sc, repeat: int, driver: Path | None = None) -> dict:
    """The catenary FMU alone under the prescribed moving load, raw fmpy calls, best of repeat."""
    from catenary_model.discretise import discretise
    from fmu_builder.cache import cached_fmus
    from simulation.case import solver_options, with_kernel
    from simulation.parameters import catenary_parameters
    from catenary_model.solver import check_stability
    system = with_kernel(sc, discretise(sc.catenary), solver_options(sc))   # a moving-load kernel is in the cost
    check_stability(system, solver_options(sc))     # the gate of a run: an unstable step is refused, not timed
    fmu, _ = cached_fmus(system, solver_options(sc))
    h = sc.run.time_step
    length = float(system.wire_x[-1])
    n = int(math.floor(length / SPEED / h + 1e-9))
    rows = [(k * h, 120.0 + 30.0 * math.sin(2 * math.pi * 5.0 * k * h), min(SPEED * k * h, length))
            for k in range(n + 1)]
    params = catenary_parameters(sc)
    import bench_catenary_fmu as bcf        # the master's raw-call loop over the FMU, written once there
    best = None
    for r in range(repeat):
        with tempfile.TemporaryDirectory(prefix="bench_disc_") as tmp:
            out = bcf.run_fmu(fmu, rows, params, Path(tmp) / f"u{r}")
        run = (out["wall_s"], out["dostep_s"])
        if best is None or run[0] < best[0]:
            best = run
    sim = rows[-1][0]
    drv = {}
    if driver is not None:                  # the same load history through the C kernel alone
        with tempfile.TemporaryDirectory(prefix="bench_disc_drv_") as tmp:
            d = bcf.run_driver(driver, system, solver_options(sc), rows, Path(tmp), repeat, sc.run.algorithm)
        drv = {"kernel_us_per_step": d["us_per_step"], "kernel_us_per_ms": 1e3 * d["compute_s"] / d["simulated_s"],
               "kernel_rtf": d["rtf"], "kernel_ns_per_dof_step": d["ns_per_dof_step"]}
    return {**drv, "n_dof": system.n_dof, "steps": len(rows) - 1, "simulated_s": sim, "loop_wall_s": best[0],
            "dostep_s": best[1], "us_per_ms_loop": 1e3 * best[0] / sim, "us_per_ms_dostep": 1e3 * best[1] / sim,
            "rtf_loop": sim / best[0], "rtf_dostep": sim / best[1]}


def one(job):
    name, el, h, n_spans, sets, run_sets, repeat = job
    from catenary_model.solver import SolverError
    from simulation.schema import ScenarioError
    sc = scenario_for(name, el, h, n_spans, sets, run_sets)
    try:
        row = {"element_m": el, "h_s": h, **accuracy(sc)}
    except (SolverError, ScenarioError) as e:   # e.g. Fox-Goodwin above its stable step (the gate, before any work)
        return {"element_m": el, "h_s": h, "refused": str(e), "cosim_wall_s": float("nan"),
                **{k: float("nan") for k in ("mean_force_N", *QUANTITIES)}}
    if repeat > 0:
        row.update(fmu_cost(sc, repeat))
    return row


def richardson(values: list[tuple[float, float]]):
    """(limit, order, step) from [(size, value)] with sizes halving (at least two; three for an
    observed order, else order 2 is assumed and said)."""
    values = sorted(values, key=lambda p: -p[0])
    if len(values) < 2:
        return values[-1][1], None, None
    (s2, f2), (s1, f1) = values[-2], values[-1]
    r = s2 / s1
    p = None
    if len(values) >= 3:
        s3, f3 = values[-3]
        d_coarse, d_fine = f2 - f3, f1 - f2
        if d_fine != 0 and d_coarse / d_fine > 1.0:
            p = math.log(d_coarse / d_fine) / math.log(r)
    p_used = p if (p is not None and 0.5 <= p <= 4.0) else 2.0
    corr = (f1 - f2) / (r ** p_used - 1.0)
    return f1 + corr, p, corr


def limits(rows: list[dict]) -> dict:
    els = sorted({r["element_m"] for r in rows}, reverse=True)
    out = {}
    for q in QUANTITIES:
        per_l = {}
        for el in els:
            pts = [(r["h_s"], r[q]) for r in rows if r["element_m"] == el and "refused" not in r]
            if len(pts) >= 2:
                lim, p, corr = richardson(pts)
                per_l[el] = {"limit": lim, "order": p, "correction": corr}
        pts = [(el, v["limit"]) for el, v in per_l.items()]
        lim, p, corr = richardson(pts) if len(pts) >= 2 else (None, None, None)
        out[q] = {"h_to_0": {str(k): v for k, v in per_l.items()}, "limit": lim, "mesh_order": p,
                  "uncertainty": abs(corr) if corr is not None else None}
    return out


def h_limits(rows: list[dict]) -> dict:
    """{element: {quantity: value at h → 0}} of one family (Richardson in h as in ``limits``;
    a single step: that value)."""
    out = {}
    for el in sorted({r["element_m"] for r in rows}, reverse=True):
        mine = [r for r in rows if r["element_m"] == el and "refused" not in r]
        if not mine:
            continue
        out[el] = {q: (richardson([(r["h_s"], r[q]) for r in mine])[0] if len(mine) >= 2 else mine[0][q])
                   for q in QUANTITIES}
    return out


def combined_limit(families: list[list[dict]]) -> dict:
    """The limit l, h → 0 from several families of discretisations that share it (e.g. with and
    without the local deflection under the load, which vanishes as l → 0): each family's values
    at h → 0 on its two finest meshes, extrapolated in l with order 1 and with order 2 (the
    observed orders lie between); the limit is the mean of the order-1 estimates and the
    uncertainty the half-width of the range of all estimates (both orders, all families)."""
    out = {}
    for q in QUANTITIES:
        p1, allv = [], []
        for rows in families:
            hl = h_limits(rows)
            els = sorted(hl)
            if len(els) < 2:
                continue
            (l1, f1), (l2, f2) = (els[0], hl[els[0]][q]), (els[1], hl[els[1]][q])
            r = l2 / l1
            for p in (1, 2):
                est = f1 + (f1 - f2) / (r ** p - 1.0)
                allv.append(est)
                if p == 1:
                    p1.append(est)
        if p1:
            out[q] = {"limit": sum(p1) / len(p1), "uncertainty": 0.5 * (max(allv) - min(allv)),
                      "estimates_order1": p1, "estimates_all": allv}
    return out


def print_errors(families: list[tuple[str, list[dict]]], lim: dict, costs: dict | None = None,
                 not_in_limit=()) -> None:
    """Errors of every discretisation against the common limit, split into the mesh part
    (its family's value at h → 0 on that mesh, minus the limit) and the time part."""
    print("\nCommon limit (l, h → 0) from the families "
          + ", ".join(f"'{n}'" for n, rows in families
                      if len({r['element_m'] for r in rows}) >= 2 and n not in not_in_limit)
          + " (those with two meshes or more):\n")
    print("| quantity | limit | ± | order-1 estimates per family | all estimates (orders 1, 2) |")
    print("|---|---|---|---|---|")
    for q, L in lim.items():
        print(f"| {q} | {L['limit']:.3f} | {L['uncertainty']:.3f} | "
              + ", ".join(f"{v:.3f}" for v in L["estimates_order1"]) + " | "
              + ", ".join(f"{v:.3f}" for v in L["estimates_all"]) + " |")
    print("\nErrors against it (σ relative, the others absolute; bounds: σ 0.3 %, max/min 0.5 N, "
          "uplift 0.1 mm): total / mesh part / time part\n")
    print("| discretisation | element [m] | h [ms] | σ | max [N] | min [N] | uplift [mm] "
          "| each part within bounds | C kernel µs per ms | FMU loop µs per ms | real-time factor (FMU loop) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    costs = costs or {}
    for name, rows in families:
        hl = h_limits(rows)
        for r in rows:
            if "refused" in r:
                print(f"| {name} | {r['element_m']:g} | {1e3 * r['h_s']:g} | refused: unstable step "
                      f"(solver.check_stability) | | | | no | – | – | – |")
                continue
            cells, ok = [], True
            for q in QUANTITIES:
                ref = lim[q]["limit"]
                scale = ref if BOUNDS[q][0] == "rel" else 1.0
                parts = ((r[q] - ref) / scale, (hl[r["element_m"]][q] - ref) / scale,
                         (r[q] - hl[r["element_m"]][q]) / scale)
                cells.append(" / ".join(_fmt_err(q, e) for e in parts))
                ok &= all(abs(e) <= BOUNDS[q][1] for e in parts)
            c = costs.get(name, {}).get((r["element_m"], r["h_s"]), {})
            cost = (f"{c['kernel_us_per_ms']:.1f} | {c['us_per_ms_loop']:.1f} | {c['rtf_loop']:.0f}"
                    if "kernel_us_per_ms" in c else "– | – | –")
            print(f"| {name} | {r['element_m']:g} | {1e3 * r['h_s']:g} | " + " | ".join(cells)
                  + f" | {'yes' if ok else 'no'} | {cost} |")


def _fmt_err(q, err):
    kind, bound = BOUNDS[q]
    return f"{err:+.2f}" if kind == "abs" else f"{100 * err:+.2f} %"


def print_tables(info: dict) -> None:
    rows, lim = info["rows"], info["limits"]
    print(f"\n{info['title']}\n")
    print("| element [m] | h [ms] | DOFs | σ [N] | max [N] | min [N] | uplift [mm] | co-sim wall [s] "
          "| FMU loop µs per ms | doStep µs per ms | real-time factor (loop) | C kernel µs per ms |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "refused" in r:
            print(f"| {r['element_m']:g} | {1e3 * r['h_s']:g} | – | refused: {r['refused']} | | | | | | | | |")
            continue
        cost = (f"| {r['us_per_ms_loop']:.1f} | {r['us_per_ms_dostep']:.1f} | {r['rtf_loop']:.0f} |"
                if "us_per_ms_loop" in r else "| – | – | – |")
        cost += f" {r['kernel_us_per_ms']:.1f} |" if "kernel_us_per_ms" in r else " – |"
        print(f"| {r['element_m']:g} | {1e3 * r['h_s']:g} | {r.get('n_dof', '–')} | {r['std_force_N']:.3f} "
              f"| {r['max_force_N']:.2f} | {r['min_force_N']:.2f} | {r['max_uplift_at_support_mm']:.3f} "
              f"| {r['cosim_wall_s']:.1f} {cost}")
    print("\nConverged limit (Richardson, observed orders; ± = the last extrapolation step):\n")
    print("| quantity | limit | ± | mesh order | time orders per l |")
    print("|---|---|---|---|---|")
    for q in QUANTITIES:
        L = lim[q]
        if L["limit"] is None:
            continue
        po = ", ".join(f"{k} m: {v['order']:.2f}" if v["order"] is not None else f"{k} m: –"
                       for k, v in L["h_to_0"].items())
        mo = f"{L['mesh_order']:.2f}" if L["mesh_order"] is not None else "– (2 assumed)"
        print(f"| {q} | {L['limit']:.3f} | {L['uncertainty']:.3f} | {mo} | {po} |")
    if lim["std_force_N"]["limit"] is None:
        return
    print("\nErrors against the limit (σ relative, the others absolute; bounds: σ 0.3 %, max/min 0.5 N, "
          "uplift 0.1 mm) — total, and split into the mesh part (σ(l, h→0) − limit) and the time part "
          "(σ(l, h) − σ(l, h→0)):\n")
    print("| element [m] | h [ms] | σ total / mesh / time | max total / mesh / time | min total / mesh / time "
          "| uplift total / mesh / time [mm] | meets all bounds, each part | real-time factor (loop) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in [r for r in rows if "refused" not in r]:
        cells, ok = [], True
        for q in QUANTITIES:
            L = lim[q]
            ref = L["limit"]
            per = L["h_to_0"].get(str(r["element_m"]))
            scale = ref if BOUNDS[q][0] == "rel" else 1.0
            tot = (r[q] - ref) / scale
            if per is None:
                cells.append(_fmt_err(q, tot) + " / – / –")
                ok = False
                continue
            mesh = (per["limit"] - ref) / scale
            tim = (r[q] - per["limit"]) / scale
            cells.append(" / ".join(_fmt_err(q, e) for e in (tot, mesh, tim)))
            ok &= all(abs(e) <= BOUNDS[q][1] for e in (tot, mesh, tim))
        rtf = f"{r['rtf_loop']:.0f}" if "rtf_loop" in r else "–"
        print(f"| {r['element_m']:g} | {1e3 * r['h_s']:g} | " + " | ".join(cells) + f" | {'yes' if ok else 'no'} | {rtf} |")


def moving_force(a) -> int:
    """z_wire under a prescribed moving force (no pantograph): isolates what the wire under the
    load does from the pantograph's response.  Every mesh with and without the local deflection
    at the first --steps value; the reference is the finest mesh's two variants (they agree as
    the correction vanishes with l)."""
    import numpy as np
    from catenary_model.discretise import discretise
    from cosim.host import FmuInstance
    from fmu_builder.cache import cached_fmus
    from simulation.case import solver_options
    from simulation.parameters import catenary_parameters
    run_sets = run_sets_of(a)
    h = a.steps[0]
    res = {}
    for el in a.elements:
        for ld in (True, False):
            sc = scenario_for(a.scenario, el, h, a.spans, {"local_deflection": ld}, run_sets)
            system = discretise(sc.catenary)
            fmu, _ = cached_fmus(system, solver_options(sc))
            length = float(system.wire_x[-1])
            n = int(math.floor(length / SPEED / h + 1e-9))
            work = Path(tempfile.mkdtemp(prefix="bench_disc_mf_"))
            inst = FmuInstance(fmu, "catenary", work)
            z = np.zeros(n + 1)
            try:
                inst.set({"n_pantographs": 1, **catenary_parameters(sc)})
                inst.enter_initialization(0.0)
                F1, fz = a.oscillation or (0.0, 0.0)
                force = lambda t: a.moving_force + F1 * math.sin(2 * math.pi * fz * t)
                inst.set({"F_contact_1": force(0.0), "x_1": 0.0})
                inst.exit_initialization()
                port_in, port_out = inst.real_port(["F_contact_1", "x_1"]), inst.real_port(["z_wire_1"])
                z[0] = port_out.get()[0]
                for k in range(1, n + 1):
                    port_in.set((force(k * h), min(SPEED * k * h, length)))
                    inst.fast_step((k - 1) * h, h, False)
                    z[k] = port_out.get()[0]
            finally:
                inst.close()
                shutil.rmtree(work, ignore_errors=True)
            x = SPEED * h * np.arange(n + 1)
            L = sc.catenary.span_lengths[0]
            ns = len(sc.catenary.span_lengths)
            win = (x >= L * (ns // 2 - 1)) & (x <= L * (ns // 2 + 1))   # the two central spans
            res[(el, ld)] = 1e3 * z[win]
            tw = h * np.arange(n + 1)[win]
    ref = 0.5 * (res[(min(a.elements), True)] + res[(min(a.elements), False)])
    print(f"\nContact-wire displacement under a force {a.moving_force:g} N{f' + {a.oscillation[0]:g} N sin(2π {a.oscillation[1]:g} Hz t)' if a.oscillation else ''} moving at {SPEED} m/s "
          f"(no pantograph), two central spans, h = {1e3 * h:g} ms{', ' + ', '.join(a.run_set) if a.run_set else ''}; "
          f"reference: mean of the two {min(a.elements):g} m runs (they differ by "
          f"{np.max(np.abs(res[(min(a.elements), True)] - res[(min(a.elements), False)])):.4f} mm at most)\n")
    def harmonic(z):
        if not a.oscillation:
            return float("nan"), float("nan")
        w = 2 * math.pi * a.oscillation[1]
        B = np.column_stack([np.ones_like(tw), tw, np.sin(w * tw), np.cos(w * tw)])
        c = np.linalg.lstsq(B, z, rcond=None)[0]
        return float(math.hypot(c[2], c[3])), float(math.degrees(math.atan2(c[3], c[2])))
    A_ref, ph_ref = harmonic(ref)
    if a.oscillation:
        print(f"amplitude of z at {a.oscillation[1]:g} Hz, reference: {A_ref:.4f} mm, phase {ph_ref:.2f}°\n")
    print("| element [m] | local deflection | mean z [mm] | std z [mm] | mean error [mm] | rms error [mm] | max error [mm] "
          "| amplitude at the oscillation / reference − 1 | phase − reference [°] |")
    print("|---|---|---|---|---|---|---|---|---|")
    out = []
    for (el, ld), z in res.items():
        A, ph = harmonic(z)
        e = z - ref
        row = {"element_m": el, "local_deflection": ld, "mean_mm": float(z.mean()), "std_mm": float(z.std()),
               "mean_error_mm": float(e.mean()), "rms_error_mm": float(np.sqrt(np.mean(e ** 2))),
               "max_error_mm": float(np.max(np.abs(e))), "amplitude_mm": A, "phase_deg": ph}
        out.append(row)
        print(f"| {el:g} | {'yes' if ld else 'no'} | {row['mean_mm']:.3f} | {row['std_mm']:.3f} | "
              f"{row['mean_error_mm']:+.4f} | {row['rms_error_mm']:.4f} | {row['max_error_mm']:.4f} | "
              f"{100 * (A / A_ref - 1):+.2f} % | {ph - ph_ref:+.2f} |")
    if a.json:
        Path(a.json).write_text(json.dumps({"command": " ".join(["python benchmarks/bench_discretisation.py",
                                                                  *sys.argv[1:]]), "rows": out}, indent=2))
    return 0


def run_sets_of(a) -> dict:
    out = dict((kv.split("=", 1)[0], _value(kv.split("=", 1)[1])) for kv in a.run_set)
    if getattr(a, "pantograph_set", None):
        out["_pantograph"] = dict((kv.split("=", 1)[0], _value(kv.split("=", 1)[1])) for kv in a.pantograph_set)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="en50318_300")
    ap.add_argument("--elements", type=float, nargs="+", default=[0.5, 0.25, 0.125, 0.0625])
    ap.add_argument("--steps", type=float, nargs="+", default=[2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4])
    ap.add_argument("--spans", type=int, default=None, help="shorten the section (default: as in the file)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a catenary design field (catenary_model.design.CatenaryDesign) for every run")
    ap.add_argument("--run-set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a [run] field for every run (e.g. beta=0.08333333333333333: Fox-Goodwin)")
    ap.add_argument("--pantograph-set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a pantograph design field for every pantograph (e.g. contact_stiffness=41379.3)")
    ap.add_argument("--repeat", type=int, default=2, help="cost runs per discretisation (0: no cost)")
    ap.add_argument("--cost-max-h", type=float, default=None,
                    help="measure the cost only for h >= this (the fine steps are for the limit)")
    ap.add_argument("--workers", type=int, default=1, help="processes for the accuracy runs (cost runs: 1)")
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/discretisation.json"))
    ap.add_argument("--combine", nargs="+", metavar="NAME=RESULT.json",
                    help="no runs: the common limit and the errors of the families in these result files "
                         "(several files may share a NAME: their rows are one family)")
    ap.add_argument("--cost-only", action="store_true",
                    help="no accuracy runs: only the cost of every (element, step), for a cost table")
    ap.add_argument("--not-in-limit", nargs="+", default=[], metavar="NAME",
                    help="with --combine: families whose errors are shown but which do not enter the "
                         "common limit (their meshes are too coarse to extrapolate from)")
    ap.add_argument("--cost", nargs="+", metavar="NAME=RESULT.json",
                    help="with --combine: take a family's cost columns from these result files")
    ap.add_argument("--stability", action="store_true",
                    help="no runs: ω_max of each mesh and the largest stable step of the [run] beta, gamma")
    ap.add_argument("--oscillation", type=float, nargs=2, default=None, metavar=("F1", "HZ"),
                    help="with --moving-force: add F1 sin(2π HZ t); the table then also gives the amplitude "
                         "and phase of z at HZ (least squares over the window) against the reference")
    ap.add_argument("--moving-force", type=float, default=None, metavar="F",
                    help="no co-simulation: the catenary FMU under a constant force F [N] moving at 83.3 m/s, "
                         "the contact-wire displacement under it over the evaluation spans, per mesh and "
                         "with/without the local deflection, against the finest mesh")
    a = ap.parse_args(argv)
    if a.moving_force is not None:
        return moving_force(a)
    if a.stability:
        from catenary_model.discretise import discretise
        from catenary_model.solver import largest_frequency
        from simulation.case import solver_options
        for el in a.elements:
            sc = scenario_for(a.scenario, el, a.steps[0], a.spans,
                              dict((kv.split("=", 1)[0], _value(kv.split("=", 1)[1])) for kv in a.set), run_sets_of(a))
            o = solver_options(sc)
            w = largest_frequency(discretise(sc.catenary))
            crit = "unconditionally stable" if o.beta >= 0.5 * o.gamma else \
                f"largest stable step {1e3 / (w * math.sqrt(0.5 * o.gamma - o.beta)):.3f} ms"
            print(f"{el:g} m: omega_max = {w:.1f} rad/s; beta = {o.beta:g}, gamma = {o.gamma:g}: {crit}")
        return 0
    if a.combine:
        fams: dict[str, list[dict]] = {}
        for spec in a.combine:
            name, path = spec.split("=", 1)
            fams.setdefault(name, []).extend(json.loads(Path(path).read_text())["rows"])
        families = list(fams.items())
        for name, rows in families:
            rows.sort(key=lambda r: (-r["element_m"], -r["h_s"]))
        unknown = set(a.not_in_limit) - set(fams)
        if unknown:
            raise SystemExit(f"--not-in-limit {sorted(unknown)}: not a family of --combine ({sorted(fams)})")
        lim = combined_limit([rows for name, rows in families if name not in a.not_in_limit])
        costs: dict[str, dict] = {}
        for spec in a.cost or []:
            name, path = spec.split("=", 1)
            for r in json.loads(Path(path).read_text())["rows"]:
                if "kernel_us_per_ms" in r:
                    costs.setdefault(name, {})[(r["element_m"], r["h_s"])] = r
        print_errors(families, lim, costs, a.not_in_limit)
        if a.json:
            Path(a.json).write_text(json.dumps({"command": " ".join(["python benchmarks/bench_discretisation.py",
                                                                      *(argv or sys.argv[1:])]),
                                                "limit": lim, "families": fams,
                                                "costs": {n: list(c.values()) for n, c in costs.items()}}, indent=2))
        return 0
    sets = dict((kv.split("=", 1)[0], _value(kv.split("=", 1)[1])) for kv in a.set)
    run_sets = run_sets_of(a)
    jobs = [(a.scenario, el, h, a.spans, sets, run_sets, 0) for el in a.elements for h in a.steps]
    t0 = time.perf_counter()
    if a.cost_only:
        from catenary_model.solver import SolverError
        sys.path.insert(0, str(ROOT / "benchmarks"))
        import bench_catenary_fmu as bcf
        drv_dir = Path(tempfile.mkdtemp(prefix="bench_disc_exe_"))
        driver = bcf.compile_driver(drv_dir)
        rows = []
        for el in a.elements:
            for h in a.steps:
                load0 = list(os.getloadavg())
                try:
                    cost = fmu_cost(scenario_for(a.scenario, el, h, a.spans, sets, run_sets), max(a.repeat, 1), driver)
                except SolverError as e:
                    rows.append({"element_m": el, "h_s": h, "refused": str(e)})
                    print(f"{el:g} m, {1e3 * h:g} ms: refused ({e})", flush=True)
                    continue
                r = {"element_m": el, "h_s": h, **cost, "load_average_before": load0}
                rows.append(r)
                print(f"{el:g} m, {1e3 * h:g} ms: C kernel {r['kernel_us_per_ms']:.1f} µs per ms, FMU loop "
                      f"{r['us_per_ms_loop']:.1f} µs per ms (doStep {r['us_per_ms_dostep']:.1f}), real-time factor "
                      f"{r['rtf_loop']:.0f} (load {load0[0]:.2f})", flush=True)
        shutil.rmtree(drv_dir, ignore_errors=True)
        if a.json:
            Path(a.json).write_text(json.dumps({"command": " ".join(["python benchmarks/bench_discretisation.py",
                                                                      *(argv or sys.argv[1:])]), "rows": rows}, indent=2))
        return 0
    from results_file import map_jobs
    rows = map_jobs(one, jobs, a.workers)
    if a.repeat > 0:                        # timings one at a time, after the accuracy runs
        sys.path.insert(0, str(ROOT / "benchmarks"))
        import bench_catenary_fmu as bcf
        drv_dir = Path(tempfile.mkdtemp(prefix="bench_disc_exe_"))
        driver = bcf.compile_driver(drv_dir)
        for r in rows:
            if "refused" not in r and (a.cost_max_h is None or r["h_s"] >= a.cost_max_h * (1 - 1e-9)):
                r.update(fmu_cost(scenario_for(a.scenario, r["element_m"], r["h_s"], a.spans, sets, run_sets),
                                  a.repeat, driver))
        shutil.rmtree(drv_dir, ignore_errors=True)
    title = (f"{a.scenario}{f', {a.spans} spans' if a.spans else ''}, MK, compliance co-simulation at H = h"
             f"{', ' + ', '.join(a.set + a.run_set + a.pantograph_set) if a.set or a.run_set or a.pantograph_set else ''}")
    info = {"title": title, "command": " ".join(["python benchmarks/bench_discretisation.py", *(argv or sys.argv[1:])]),
            "load_average": list(os.getloadavg()), "wall_s": time.perf_counter() - t0,
            "rows": rows, "limits": limits(rows)}
    print_tables(info)
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(info, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
