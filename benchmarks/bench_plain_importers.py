"""Issue 23, item 4: the exported SSP in plain fixed-step importers at the FMUs' own step,
against the monolithic solution, at every speed — and what the implicit connections cost.

    python benchmarks/bench_plain_importers.py [--scenarios en50318_300 en50318_250]
        [--speeds 100:400:5] [--workers 2] [--cost-speed 300] [--json PATH]
    python benchmarks/bench_plain_importers.py --variants --speeds 250,300,350 \
        --json benchmarks/results/plain_importers_variants.json

Per scenario and speed (the scenario file as it is, its speed replaced): the monolithic Python
run (simulation.run.run_monolithic: no FMU in it) is the reference; the package
(simulation.ssp_export.export_ssp) with the implicit connections (the default) and with the
explicit ones runs in libcosim, the implicit one in Ecos too (cosim.importers), each at the
package's step.  Errors are the importer's EN 50318 statistics minus the reference's (the
scenario's evaluation window, the same samples): σ [%], max and min [N], loss of contact
[percentage points], largest uplift at a support [mm]; each against issue 23's bounds (σ 0.3 %,
max and min 0.5 N, uplift 0.1 mm, the exact loss of contact).  This is the coupling's error
alone: importer and reference share the discretisation (its own error: bench_speeds.py).

Cost (--cost-speed): the FMU pair's simulated time over wall time in a plain Jacobi loop over
the package's connections through fmpy's raw calls (cosim.host: doStep and one get/set of all
linked values per FMU and step), and the time inside those calls per step, implicit against
explicit: 6 runs each, alternated, the best.

Results: benchmarks/results/plain_importers.json (``--json`` to change).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from results_file import command, map_jobs, write_result  # noqa: E402

BOUNDS = {"std_force_percent": 0.3, "max_force_N": 0.5, "min_force_N": 0.5, "max_uplift_at_support_mm": 0.1,
          "loss_of_contact_points": 0.0}


def speeds_arg(text: str) -> list[float]:
    if ":" in text:
        a, b, s = (float(v) for v in text.split(":"))
        return [float(v) for v in np.arange(a, b + s / 2, s)]
    return [float(v) for v in text.split(",")]


def scenario_at(name: str, speed_kmh: float, variant: str | None = None):
    """The bundled scenario at a speed; with `variant` (bench_variants.VARIANTS: damping,
    tensions, spans, a 3-mass pantograph, κ) that design change on the scenario's own
    discretisation."""
    from scenarios.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    if variant is not None:
        from bench_discretisation import scenario_for
        from bench_variants import VARIANTS
        design, pantograph, _ = VARIANTS[variant]
        sc = scenario_for(name, sc.catenary.element_length, sc.run.time_step, None, design,
                          {"_pantograph": pantograph} if pantograph else None)
    return replace(sc, run=replace(sc.run, speed=speed_kmh / 3.6))


def statistics(t, x, F, uplift, support_x, window) -> dict:
    from evaluation.statistics import contact_statistics, max_uplift_at_supports
    s = contact_statistics("p", t, x, F, window)
    return {"std_force_N": s.std_force_N, "max_force_N": s.max_force_N, "min_force_N": s.min_force_N,
            "loss_of_contact_percent": s.loss_of_contact_percent,
            "max_uplift_at_support_mm": 1e3 * max_uplift_at_supports(support_x, uplift, window)}


def errors(ref: dict, got: dict) -> dict:
    e = {"std_force_percent": 100.0 * (got["std_force_N"] / ref["std_force_N"] - 1.0),
         "max_force_N": got["max_force_N"] - ref["max_force_N"],
         "min_force_N": got["min_force_N"] - ref["min_force_N"],
         "max_uplift_at_support_mm": got["max_uplift_at_support_mm"] - ref["max_uplift_at_support_mm"],
         "loss_of_contact_points": got["loss_of_contact_percent"] - ref["loss_of_contact_percent"]}
    e["within_bounds"] = all(abs(e[k]) <= b + 1e-12 for k, b in BOUNDS.items())
    return e


def one(job) -> dict:
    from cosim.importers import ecos_run, libcosim_run
    from simulation.case import end_time, section_system
    from simulation.run import run_monolithic
    from simulation.ssp_export import export_ssp
    from simulation.summary import summarize
    name, v, variant = job
    sc = scenario_at(name, v, variant)
    H, T = sc.cosim.communication_step, end_time(sc)
    t0 = time.perf_counter()
    mono = run_monolithic(sc)
    wall_mono = time.perf_counter() - t0
    window = tuple(summarize(sc, mono)["evaluation_window_m"])
    support_x = np.asarray(section_system(sc).support_x)
    K = len(support_x)
    n = int(round(T / H))
    t, x, ref_F = mono.t[1:n + 1], mono.x[0, 1:n + 1], mono.force[0, 1:n + 1]
    on = np.isfinite(ref_F)
    ref = statistics(t, x, ref_F, mono.uplift[:, 1:n + 1], support_x, window)
    row = {"scenario": name, "variant": variant, "speed_kmh": v, "step_s": H, "reference": ref,
           "monolithic_wall_s": wall_mono}
    observe = {"pantograph": ["F_contact", "x"], "catenary": [f"uplift_support_{k}" for k in range(1, K + 1)]}
    with tempfile.TemporaryDirectory(prefix="plain_importers_") as tmp:
        for connections in ("implicit", "explicit"):
            ssp = export_ssp(sc, Path(tmp) / f"{connections}.ssp", 2, connections=connections, warn=lambda m: None)
            runs = [("libcosim", libcosim_run)] + ([("ecos", ecos_run)] if connections == "implicit" else [])
            for importer, run in runs:
                out, wall = (run(ssp, T, observe, H=H) if importer == "libcosim" else run(ssp, T, observe, H))
                F = np.where(on, out[("pantograph", "F_contact")][:n], np.nan)
                up = np.vstack([out[("catenary", f"uplift_support_{k}")][:n] for k in range(1, K + 1)])
                got = statistics(t, x, F, up, support_x, window)
                row[f"{importer}_{connections}"] = {**errors(ref, got), "wall_s": wall,
                                                     "max_force_sample_error_N": float(np.nanmax(np.abs(F - ref_F)))}
    cells = " ".join(f"{k} σ {row[k]['std_force_percent']:+.3g} % max {row[k]['max_force_N']:+.3g} "
                     f"min {row[k]['min_force_N']:+.3g}" for k in ("libcosim_implicit", "libcosim_explicit"))
    print(f"  {name}{'/' + variant if variant else ''} {v:g} km/h: {cells}", flush=True)
    return row


# ----------------------------------------------------------------- cost of the FMU pair

def jacobi_cost(ssp: Path, T: float, H: float, repeat: int = 3) -> tuple[float, float]:
    """Simulated time over wall time of the pair in a plain Jacobi loop through raw calls, and
    the time inside the FMUs' calls (doStep, the get and the set of the linked values) per
    step [µs]: the FMUs' own cost, without the loop's Python."""
    from time import perf_counter
    from cosim.host import FmuInstance
    from cosim.ssp import read_connections
    links = read_connections(ssp)
    best = None
    with tempfile.TemporaryDirectory(prefix="plain_cost_") as tmp:
        with zipfile.ZipFile(ssp) as zf:
            zf.extractall(tmp)
        for _ in range(repeat):
            names = sorted({e for link in links for e in (link[0], link[2])})
            inst = {n: FmuInstance(Path(tmp) / "resources" / f"{n}.fmu", n, logging_on=False) for n in names}
            outs = {n: inst[n].real_port([sc_ for se, sc_, _, _ in links if se == n]) for n in names}
            ins = {n: inst[n].real_port([ec for _, _, ee, ec in links if ee == n]) for n in names}
            # where each input's value sits among its source's outputs
            where = {n: [(se, [s for a, s, _, _ in links if a == se].index(sc_))
                         for se, sc_, ee, ec in links if ee == n] for n in names}
            for i in inst.values():
                i.enter_initialization()
            for _ in range(2):                      # two propagation rounds, as libcosim
                vals = {n: list(outs[n].get()) for n in names}
                for n in names:
                    ins[n].set([vals[se][k] for se, k in where[n]])
            for i in inst.values():
                i.exit_initialization()
            steps = int(round(T / H))
            inside = 0.0
            t0 = perf_counter()
            for k in range(steps):
                for i in inst.values():
                    i.fast_step(k * H, H, False)
                a = perf_counter()
                vals = {n: outs[n].get()[:] for n in names}
                inside += perf_counter() - a
                new = {n: [vals[se][j] for se, j in where[n]] for n in names}
                a = perf_counter()
                for n in names:
                    ins[n].set(new[n])
                inside += perf_counter() - a
            wall = perf_counter() - t0
            inside += sum(i.step_time for i in inst.values())
            for i in inst.values():
                i.free()
            if best is None or wall < best[0]:
                best = (wall, inside)
    return T / best[0], 1e6 * best[1] / steps


def cost(name: str, v: float) -> dict:
    from simulation.case import end_time
    from simulation.ssp_export import export_ssp
    sc = scenario_at(name, v)
    H, T = sc.cosim.communication_step, end_time(sc)
    out = {"scenario": name, "speed_kmh": v}
    with tempfile.TemporaryDirectory(prefix="plain_cost_ssp_") as tmp:
        ssp = {c: export_ssp(sc, Path(tmp) / f"{c}.ssp", 2, connections=c, warn=lambda m: None)
               for c in ("implicit", "explicit")}
        runs = {c: [] for c in ssp}
        for k in range(6):          # alternated, the order reversed every other round
            for c in (("implicit", "explicit") if k % 2 == 0 else ("explicit", "implicit")):
                runs[c].append(jacobi_cost(ssp[c], T, H, repeat=1))
    for c, r in runs.items():
        out[f"real_time_factor_{c}"] = max(f for f, _ in r)
        out[f"fmu_us_per_step_{c}"] = min(u for _, u in r)
    out["implicit_over_explicit_fmu_time"] = out["fmu_us_per_step_implicit"] / out["fmu_us_per_step_explicit"]
    return out


def table(info: dict, scenario: str, every: float = 25.0, extra=(320.0, 335.0, 350.0)) -> str:
    """The markdown table of a result file: per speed (every `every` km/h and `extra`), the
    largest |error| of the implicit set over libcosim and Ecos, and the explicit set's
    errors in libcosim."""
    lines = ["| speed [km/h] | implicit, libcosim and Ecos: largest \\|Δσ\\| [%] / \\|Δmax\\|, \\|Δmin\\| [N] | "
             "explicit, libcosim: Δσ [%] | Δmax [N] | Δmin [N] | Δloss of contact [points] | Δuplift [mm] |",
             "|---|---|---|---|---|---|---|"]
    for r in info["rows"]:
        v = r["speed_kmh"]
        if r["scenario"] != scenario or not (v % every == 0 or v in extra):
            continue
        imp = [r[k] for k in ("libcosim_implicit", "ecos_implicit")]
        e = r["libcosim_explicit"]
        worst = (max(abs(i["std_force_percent"]) for i in imp), max(abs(i["max_force_N"]) for i in imp),
                 max(abs(i["min_force_N"]) for i in imp))
        lines.append(f"| {v:g} | {worst[0]:.1e} / {worst[1]:.1e}, {worst[2]:.1e} | {e['std_force_percent']:+.2f} | "
                     f"{e['max_force_N']:+.2f} | {e['min_force_N']:+.2f} | {e['loss_of_contact_points']:+.2f} | "
                     f"{e['max_uplift_at_support_mm']:+.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["en50318_300", "en50318_250"],
                    help="bundled scenarios (default: both EN 50318 files; they share the design, so at one "
                         "speed they are the same run)")
    ap.add_argument("--speeds", type=speeds_arg, default=speeds_arg("100:400:5"),
                    help="km/h: a:b:step or a comma list (default 100:400:5, the 61 speeds of issue 23)")
    ap.add_argument("--variants", nargs="*", default=None, metavar="VARIANT",
                    help="bench_variants.py's design variants of the first scenario instead of the scenarios "
                         "as bundled (no name: all of them)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--cost-speed", type=float, default=300.0, help="speed of the cost measurement [km/h]")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "plain_importers.json")
    ap.add_argument("--table-from", type=Path, default=None, metavar="JSON",
                    help="print the markdown table of a result file (its first scenario) and exit")
    args = ap.parse_args(argv)
    if args.table_from is not None:
        import json
        info = json.loads(args.table_from.read_text())
        print(table(info, info["rows"][0]["scenario"]))
        return 0
    if args.variants is not None:
        from bench_variants import VARIANTS
        variants = args.variants or list(VARIANTS)
        unknown = sorted(set(variants) - set(VARIANTS))
        if unknown:
            ap.error(f"--variants: {unknown[0]!r} is not one of {', '.join(VARIANTS)}")
        jobs = [(args.scenarios[0], v, var) for var in variants for v in args.speeds]
    else:
        jobs = [(name, v, None) for name in args.scenarios for v in args.speeds]
    t0 = time.perf_counter()
    rows = map_jobs(one, jobs, args.workers)
    costs = [cost(name, args.cost_speed) for name in args.scenarios] if args.variants is None else []
    for c in costs:
        print(f"  cost {c['scenario']} {c['speed_kmh']:g} km/h: implicit {c['real_time_factor_implicit']:.0f}x, "
              f"explicit {c['real_time_factor_explicit']:.0f}x real time; inside the FMUs "
              f"{c['fmu_us_per_step_implicit']:.1f} against {c['fmu_us_per_step_explicit']:.1f} µs a step")
    summary = {}
    for key in sorted({(r["scenario"], r["variant"]) for r in rows}, key=str):
        mine = [r for r in rows if (r["scenario"], r["variant"]) == key]
        label = key[0] + (f"/{key[1]}" if key[1] else "")
        summary[label] = {k: sum(r[k]["within_bounds"] for r in mine)
                          for k in ("libcosim_implicit", "ecos_implicit", "libcosim_explicit")}
        summary[label]["runs"] = len(mine)
        summary[label]["largest_abs_error_implicit"] = {
            k: max(abs(r[imp][k]) for r in mine for imp in ("libcosim_implicit", "ecos_implicit")) for k in BOUNDS}
        print(f"  {label}: within the bounds at {summary[label]}")
    write_result(args.json, {"command": command("bench_plain_importers.py", argv), "bounds": BOUNDS,
                             "rows": rows, "cost": costs, "summary": summary,
                             "wall_s": time.perf_counter() - t0})
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
