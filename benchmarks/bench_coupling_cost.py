"""Cost of each coupling scheme, measured in one run: wall time of the time loop per scheme
(jacobi, gauss-seidel, iterative, compliance) on en50318_300 and en50318_300_dual, and the
ratio to Gauss–Seidel; plus the error of the exact schemes against the monolithic solution
on every EN 50318 statistic.

    python benchmarks/bench_coupling_cost.py [--repeat N] [--fmi 2|3] [--no-error]
    python benchmarks/bench_coupling_cost.py --calls      # CPU time per FMU call (states, steps)

The schemes run alternately (round robin, N rounds, the order reversed every other round) and
the minimum per scheme is kept, so a load change on the (shared) machine hits all of them
alike; the load average before and after is recorded.  Wall time = ``RunResult.wall_time``
(the master's time loop; FMUs built and cached before).  Also reported: the median over the
rounds of the ratio to the Gauss–Seidel run of the same round (pairs measured seconds apart),
and the CPU time of the process over the whole run_cosim call (instantiation and release
included, the same for every scheme) — less sensitive to other jobs than wall time.
Writes benchmarks/results/coupling_cost.json (coupling_cost_fmi3.json with --fmi 3).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from catenary_model.discretise import discretise  # noqa: E402
from simulation.run import run_cosim, run_monolithic  # noqa: E402
from simulation.summary import summarize  # noqa: E402
from scenarios.scenario import load_scenario  # noqa: E402

HERE = Path(__file__).resolve().parent
SCHEMES = ("jacobi", "gauss-seidel", "iterative", "compliance")
KEYS = ("mean_force_N", "std_force_N", "max_force_N", "min_force_N")


def stat_errors(sc, mono_summary, r):
    """Largest |cosim − monolithic| over the pantographs' force statistics [N] and the
    support uplift [mm]."""
    s = summarize(sc, r)
    dF = max(abs(pc[k] - pm[k]) for pm, pc in zip(mono_summary["pantographs"], s["pantographs"]) for k in KEYS)
    dU = abs(s["max_uplift_at_support_mm"] - mono_summary["max_uplift_at_support_mm"])
    return dF, dU


def call_costs(name="en50318_300", n=3000):
    """CPU time per FMU call through the raw fast path (min of 3 batches of n): the catenary's
    FMU-state save and restore and doStep, the look-ahead path of one step (set F, read,
    set F, read, doStep), the pantograph's save, restore and step — what an exact scheme by
    re-stepping would pay against the look-ahead."""
    from cosim.exchange import CoupledFmus, PantographSpec
    from fmu_builder.cache import cached_fmus
    from simulation.case import solver_options
    from simulation.parameters import catenary_parameters, pantograph_parameters
    sc = load_scenario(HERE.parent / "scenarios" / f"{name}.toml")
    system = discretise(sc.catenary)
    cat_fmu, pan_fmu = cached_fmus(system, solver_options(sc), 2)
    pans = [PantographSpec(p.design.name, p.start_position, sc.run.speed, pantograph_parameters(sc, p))
            for p in sc.pantographs]
    fm = CoupledFmus(cat_fmu, pan_fmu, pans, catenary_parameters(sc),
                     (float(system.wire_x[0]), float(system.wire_x[-1])), len(system.support_x))
    out = {}
    try:
        fm.enter_initialization(0.0)
        fm.set_catenary_inputs(np.array([170.0]), np.array([200.0]), 0.0)
        fm.exit_initialization()
        cat, pi = fm.catenary, fm.pantographs[0]
        la = cat.real_port(["z_wire_next_1", "v_wire_next_1", "compliance_1_1", "velocity_compliance_1_1"])
        Fp = cat.real_port(["F_contact_1"])
        cat.save_state(0.0)
        pi.save_state(0.0)

        def T(label, fn):
            best = 1e9
            for _ in range(3):
                t = time.process_time()
                for _ in range(n):
                    fn()
                best = min(best, (time.process_time() - t) / n * 1e6)
            out[label] = best

        def lookahead_step():
            cat.restore_state(0.0)
            Fp.set([170.0]); la.get(); Fp.set([171.0]); la.get()
            fm.step_catenary(0.0, 1e-3)
        T("catenary getFMUstate", lambda: cat.save_state(0.0))
        T("catenary setFMUstate", lambda: cat.restore_state(0.0))
        T("catenary setFMUstate + doStep", lambda: (cat.restore_state(0.0), fm.step_catenary(0.0, 1e-3)))
        T("catenary setFMUstate + look-ahead + correction + doStep", lookahead_step)
        T("pantograph getFMUstate", lambda: pi.save_state(0.0))
        T("pantograph setFMUstate", lambda: pi.restore_state(0.0))
        T("pantograph setFMUstate + doStep", lambda: (pi.restore_state(0.0), pi.fast_step(0.0, 1e-3, True)))
        fm.terminate()
    finally:
        fm.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5, help="rounds of all schemes (minimum kept)")
    ap.add_argument("--fmi", type=int, default=2, choices=(2, 3))
    ap.add_argument("--no-error", action="store_true", help="skip the monolithic comparison")
    ap.add_argument("--scenarios", nargs="*", default=["en50318_300", "en50318_300_dual"])
    ap.add_argument("--calls", action="store_true", help="only the CPU cost per FMU call (FMU states, steps)")
    ap.add_argument("--json", default=None, help="result file (default benchmarks/results/coupling_cost.json, "
                                                 "coupling_cost_fmi3.json with --fmi 3)")
    args = ap.parse_args(argv)
    if args.calls:
        print(f"load average {os.getloadavg()[0]:.2f}; CPU time per call, en50318_300, FMI 2:")
        for k, v in call_costs().items():
            print(f"  {k:58s} {v:7.2f} µs")
        return 0
    load0 = os.getloadavg()
    out = {"machine": platform.platform(), "cpus": os.cpu_count(), "fmi_version": args.fmi,
           "repeat": args.repeat, "load_avg_start": load0, "scenarios": {}}
    for name in args.scenarios:
        sc = load_scenario(HERE.parent / "scenarios" / f"{name}.toml")
        system = discretise(sc.catenary)
        run_cosim(sc, coupling="jacobi", system=system, fmi_version=args.fmi)   # build / cache the FMUs
        walls = {c: [] for c in SCHEMES}
        cpus = {c: [] for c in SCHEMES}
        iters = {}
        last = {}
        for k in range(args.repeat):
            order = SCHEMES if k % 2 == 0 else SCHEMES[::-1]
            for c in order:
                c0 = time.process_time()
                r = run_cosim(sc, coupling=c, system=system, fmi_version=args.fmi)
                cpus[c].append(time.process_time() - c0)
                walls[c].append(r.wall_time)
                iters[c] = float(r.mean_coupling_iterations)
                last[c] = r
            print(name, k, {c: round(walls[c][-1], 3) for c in SCHEMES}, os.getloadavg(), flush=True)
        gs = min(walls["gauss-seidel"])
        rows = {c: {"wall_min_s": min(walls[c]), "walls_s": walls[c], "ratio_to_gs": min(walls[c]) / gs,
                    "ratio_to_gs_paired_median": float(np.median([a / g for a, g in zip(walls[c],
                                                                                       walls["gauss-seidel"])])),
                    "cpu_min_s": min(cpus[c]), "cpus_s": cpus[c],
                    "cpu_ratio_to_gs": min(cpus[c]) / min(cpus["gauss-seidel"]),
                    "coupling_iterations_per_step": iters[c]} for c in SCHEMES}
        if not args.no_error:
            t0 = time.perf_counter()
            mono = summarize(sc, run_monolithic(sc, system=system))
            for c in SCHEMES:
                dF, dU = stat_errors(sc, mono, last[c])
                rows[c].update(max_stat_error_N=dF, uplift_error_mm=dU)
            out.setdefault("monolithic_wall_s", {})[name] = time.perf_counter() - t0
        out["scenarios"][name] = rows
    out["load_avg_end"] = os.getloadavg()
    print()
    print(f"FMI {args.fmi}, min of {args.repeat} alternating rounds; load average "
          f"{load0[0]:.2f} at start, {out['load_avg_end'][0]:.2f} at end ({os.cpu_count()} CPUs)")
    print()
    print("| scenario | coupling | wall [s] (min) | ratio to Gauss–Seidel (min / paired median) | "
          "CPU ratio | coupling it./step | max stat. error vs monolithic [N] | uplift error [mm] |")
    print("|---|---|---|---|---|---|---|---|")
    for name, rows in out["scenarios"].items():
        for c, r in rows.items():
            e = f"{r['max_stat_error_N']:.1e}" if "max_stat_error_N" in r else "–"
            u = f"{r['uplift_error_mm']:.1e}" if "uplift_error_mm" in r else "–"
            print(f"| {name} | {c} | {r['wall_min_s']:.3f} | {r['ratio_to_gs']:.2f} / "
                  f"{r['ratio_to_gs_paired_median']:.2f} | {r['cpu_ratio_to_gs']:.2f} | "
                  f"{r['coupling_iterations_per_step']:.2f} | {e} | {u} |")
    (HERE / "results").mkdir(exist_ok=True)
    name = "coupling_cost.json" if args.fmi == 2 else "coupling_cost_fmi3.json"
    Path(args.json or HERE / "results" / name).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
