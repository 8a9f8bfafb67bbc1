"""The catenary FMU's moving window (issue 12): cost per step and memory on long lines.

    python3 -m benchmarks.bench_window_fmu [--steps 2000] [--spans 10 100 1000]

Each case drives one catenary FMU (FMI 2, fmpy, this machine's compiler) with a moving load
(120 ± 30 N at 5 Hz, 300 km/h, h = 1 ms = the communication step) for ``--steps`` steps, in
its own process: wall time per doStep (the step alone, inputs set before it) and the
process's peak RSS.  Cases: the 10-span EN 50318 section (today's FMU, the full model) and
lines of 10, 100 and 1000 spans of that section's spans (sections of 10 spans) in the
default moving window (scenarios/en50318_300_line30km.toml's settings).  The load starts
mid-line (in the 10-span cases at 30 m) so that the window re-bases during the run.
Build times (window systems, compile) are reported apart; the FMUs are cached as the
runner's (fmu_builder.cache).
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _case(kind: str, spans: int, steps: int) -> dict:
    from catenary_model.line import LineDesign
    from catenary_model.window import MovingWindow, WindowSettings, resolve_settings
    from cosim.host import FmuInstance
    from fmu_builder.cache import cached_fmus_for_design, cached_line_fmus
    from scenarios.scenario import load_scenario
    from simulation.case import solver_options
    from benchmarks.bench_moving_window import section_design
    from simulation.case import former_default
    sc = former_default(load_scenario(ROOT / "scenarios" / "en50318_300.toml"))   # a line: the static deflection
    opts = solver_options(sc)
    speed = sc.run.speed
    t0 = time.perf_counter()
    if kind == "section":
        cat, _, meta = cached_fmus_for_design(sc.catenary, opts, 2)
        x0 = 30.0
        info = {}
    else:
        _, sec = section_design(10)
        line = LineDesign(sec, spans // 10)
        win = MovingWindow(line, resolve_settings(WindowSettings(), sec, speed), 0.0)
        cat, _, meta = cached_line_fmus(win, opts, 2)
        x0 = 30.0 if spans <= 10 else 0.5 * line.length
        info = {"window_systems": len(meta["window_dofs"]), "window_dofs_max": max(meta["window_dofs"]),
                "resource_MB": round(Path(cat).stat().st_size / 1e6, 1)}
    build = time.perf_counter() - t0
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    h = 1e-3
    with FmuInstance(cat) as inst:
        t1 = time.perf_counter()
        inst.initialize(parameters={"n_pantographs": 1}, inputs={"F_contact_1": 120.0, "x_1": x0})
        init = time.perf_counter() - t1
        durations = []
        t = 0.0
        for n in range(steps):
            inst.set({"F_contact_1": 120.0 + 30.0 * math.sin(2 * math.pi * 5.0 * (t + h)), "x_1": x0 + speed * (t + h)})
            a = time.perf_counter()
            inst.do_step(t, h)
            durations.append(time.perf_counter() - a)
            t += h
    wall = sum(durations)
    # the steps that make a window's integrator (its first use: factorisation, dropper-space
    # columns) stand out by orders of magnitude; reported apart
    med = sorted(durations)[len(durations) // 2]
    slow = [d for d in durations if d > 20.0 * med]
    rest = [d for d in durations if d <= 20.0 * med]
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"case": kind, "spans": spans, "steps": steps, "us_per_step": 1e6 * wall / steps,
            "us_per_step_without_builds": 1e6 * sum(rest) / max(len(rest), 1),
            "build_steps": len(slow), "build_steps_ms": round(1e3 * sum(slow), 1),
            "instantiate_init_s": round(init, 2), "build_or_cache_s": round(build, 1),
            "peak_rss_MB": round(rss / 1024, 1), "rss_before_instance_MB": round(rss0 / 1024, 1), **info}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--spans", type=int, nargs="+", default=[10, 100, 1000])
    ap.add_argument("--one", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(_case(a.one[0], int(a.one[1]), a.steps)))
        return 0
    rows = []
    for kind, spans in [("section", 10)] + [("line", s) for s in a.spans]:
        # once to build (or find) the FMU, then measured in a fresh process: its RSS is the run's
        subprocess.run([sys.executable, "-m", "benchmarks.bench_window_fmu", "--one", kind, str(spans),
                        "--steps", "1"], cwd=ROOT, capture_output=True, text=True, check=True)
        out = subprocess.run([sys.executable, "-m", "benchmarks.bench_window_fmu", "--one", kind, str(spans),
                              "--steps", str(a.steps)], cwd=ROOT, capture_output=True, text=True)
        if out.returncode:
            print(out.stderr, file=sys.stderr)
            return 1
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), flush=True)
    ref = rows[0]["us_per_step"]
    ref_rest = rows[0]["us_per_step_without_builds"]
    print("\n| case | spans | µs per step | × 10-span section | without window builds: µs / × | window builds: steps, ms "
          "| peak RSS [MB] | window systems | largest window [DOFs] | resource (zipped FMU) [MB] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {'EN 50318 section, full model' if r['case'] == 'section' else 'line, moving window'} | {r['spans']} | "
              f"{r['us_per_step']:.0f} | {r['us_per_step'] / ref:.2f} | "
              f"{r['us_per_step_without_builds']:.0f} / {r['us_per_step_without_builds'] / ref_rest:.2f} | "
              f"{r['build_steps']}, {r['build_steps_ms']:.0f} | {r['peak_rss_MB']:.0f} | "
              f"{r.get('window_systems', '–')} | {r.get('window_dofs_max', '–')} | {r.get('resource_MB', '–')} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
