"""Moving window (issue 12): accuracy against the full model and cost on long lines.

    python3 -m benchmarks.bench_moving_window accuracy [--spans-ahead N --spans-behind N ...]
    python3 -m benchmarks.bench_moving_window cost [--steps 2000]
    python3 -m benchmarks.bench_moving_window profile      # 0 -> 300 km/h along a line

accuracy: a 30-span single section of the EN 50318 catenary at 300 km/h, one pantograph and
two 200 m apart; the moving window against the full model over every two-span window of the
middle third (spans 11-20): σ, max and min of the 20 Hz filtered contact force and the
largest uplift at the supports of the two spans.  Criteria (issue 12): |Δσ| ≤ 0.5 %,
|Δmax|, |Δmin| ≤ 1 N, |Δuplift| ≤ 0.5 mm.  The full runs are cached in
benchmarks/results/moving_window_full_*.npz (delete them to re-run).

cost: wall time per step and peak memory (tracemalloc peak of the run + the process's
maximum RSS) of the monolithic solver for the 10-span EN 50318 section (full model, today's
path) and for lines of 10, 100 and 1000 spans (sections of 10 spans) in the moving window,
over the same number of steps.  Each case runs in its own process so that the RSS is its own.

Run them with ``nice``: they take minutes on the shared 2-core machine.
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from catenary_model.line import LineDesign                       # noqa: E402
from catenary_model.window import WindowSettings, simulate_line   # noqa: E402
from evaluation.statistics import filtered_force, max_uplift_at_supports  # noqa: E402
from scenarios.scenario import load_scenario
from simulation.case import former_default                     # noqa: E402
from simulation.case import pantograph_runs, solver_options      # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"


def section_design(n_spans: int, element_length: float | None = None, scenario="en50318_300"):
    # a line takes the static local deflection (the moving-load kernel is for one section), on
    # the steps this benchmark's results were measured with
    sc = former_default(load_scenario(ROOT / "scenarios" / f"{scenario}.toml"))
    cat = sc.catenary
    d = replace(cat, span_lengths=(cat.span_lengths[0],) * n_spans,
                dropper_positions=(cat.dropper_positions[0],) * n_spans,
                contact_presag=(cat.contact_presag[0],) * n_spans)
    if element_length:
        d = replace(d, element_length=element_length)
    return sc, d


def two_span_stats(r, support_x, uplift_max, first_span: int, last_span: int, L: float):
    """Per two-span window [60 k, 60 (k + 2)] for k = first_span .. last_span - 2: per
    pantograph (σ, max, min) of the filtered force, and the largest support uplift."""
    rows = []
    filt = [filtered_force(r.t, r.force[J]) for J in range(r.force.shape[0])]
    for k in range(first_span, last_span - 1):
        w = (k * L, (k + 2) * L)
        pans = []
        for J in range(r.force.shape[0]):
            sel = np.isfinite(r.force[J]) & (r.x[J] >= w[0]) & (r.x[J] <= w[1])
            f = filt[J][sel]
            pans.append((float(f.std()), float(f.max()), float(f.min())))
        up = max_uplift_at_supports(support_x, uplift_max[:, None], w)
        rows.append((w, pans, up))
    return rows


def _full_run(kind: str, runs, opts, line, element_length, tag: str = ""):
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"moving_window_full_{kind}{tag}_{element_length:g}.npz"
    if path.exists():
        z = np.load(path)
        return z["t"], z["x"], z["force"], z["support_x"], z["uplift_max"], float(z["wall"])
    r = simulate_line(line, runs, opts, full=True)
    np.savez(path, t=r.t, x=r.x, force=r.force, support_x=r.support_x, uplift_max=r.uplift_max,
             wall=r.wall_time)
    return r.t, r.x, r.force, r.support_x, r.uplift_max, r.wall_time


class _R:
    def __init__(self, t, x, force):
        self.t, self.x, self.force = t, x, force


def accuracy(settings: WindowSettings, n_spans=30, element_length=None, kinds=("single", "dual"),
             speed_kmh: float = 300.0):
    out = {}
    for kind in kinds:
        sc, design = section_design(n_spans, element_length,
                                    "en50318_300" if kind == "single" else "en50318_300_dual")
        line = LineDesign(design, 1)
        runs = [replace(p, speed=speed_kmh / 3.6) for p in pantograph_runs(sc)]
        opts = solver_options(sc)
        tag = "" if speed_kmh == 300.0 else f"_{speed_kmh:g}kmh"
        t, x, F, sx, umax, wall_full = _full_run(kind, runs, opts, line, design.element_length, tag)
        L = design.span_lengths[0]
        a, b = n_spans // 3, 2 * n_spans // 3
        # the window run stops one span after the last pantograph has left the middle third
        # (the zero-phase filter's end effect has died out long before it)
        t_stop = max(r.motion.time_to_reach((b + 1) * L) for r in runs)
        rw = simulate_line(line, runs, opts, settings, t_end=round(t_stop / opts.h) * opts.h)
        ref = two_span_stats(_R(t, x, F), sx, umax, a, b, L)
        win = two_span_stats(rw, rw.support_x, rw.uplift_max, a, b, L)
        worst = {"sigma_rel": 0.0, "max_N": 0.0, "min_N": 0.0, "uplift_mm": 0.0}
        for (w, p_ref, u_ref), (_, p_win, u_win) in zip(ref, win):
            for (s0, m0, n0), (s1, m1, n1) in zip(p_ref, p_win):
                worst["sigma_rel"] = max(worst["sigma_rel"], abs(s1 - s0) / s0)
                worst["max_N"] = max(worst["max_N"], abs(m1 - m0))
                worst["min_N"] = max(worst["min_N"], abs(n1 - n0))
            worst["uplift_mm"] = max(worst["uplift_mm"], 1e3 * abs(u_win - u_ref))
        wd = rw.details["window"]
        ok = (worst["sigma_rel"] <= 0.005 and worst["max_N"] <= 1.0 and worst["min_N"] <= 1.0
              and worst["uplift_mm"] <= 0.5)
        out[kind] = dict(worst, ok=ok, window_spans=None if wd is None else wd["spans"],
                         settings=None if wd is None else vars(wd["settings"]) if hasattr(wd["settings"], "__dict__") else str(wd["settings"]),
                         wall_full_s=wall_full, wall_window_s=rw.wall_time,
                         sigma_ref=[p[0][0] for _, p, _ in ref])
        print(kind, json.dumps({k: (round(v, 5) if isinstance(v, float) else v)
                                for k, v in out[kind].items() if k != "sigma_ref"}), flush=True)
    return out


# ----------------------------------------------------------------------------- cost
def _cost_case(spans: int, steps: int, mode: str) -> dict:
    sc, design = section_design(10)
    runs = pantograph_runs(sc)
    opts = solver_options(sc)
    t_end = steps * opts.h

    def once():
        if mode == "full":
            return simulate_line(LineDesign(design, 1), runs, opts, full=True, t_end=t_end)
        line = LineDesign(design, spans // 10)
        # start the pantograph in the middle of the line so the window moves (not pinned at an end)
        x0 = 0.5 * line.length if spans > 10 else 0.0
        return simulate_line(line, [replace(p, x0=x0) for p in runs], opts, WindowSettings(), t_end=t_end)

    r = once()                    # timed without tracemalloc (it slows every allocation)
    tracemalloc.start()
    once()                        # the same run again for the peak of traced memory
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    wd = r.details.get("window")
    build = 0.0 if wd is None else wd["build_time_s"]
    return {"spans": spans, "mode": mode, "steps": steps, "us_per_step": 1e6 * r.wall_time / steps,
            "us_per_step_steady": 1e6 * (r.wall_time - build) / steps, "build_s": build,
            "tracemalloc_peak_MB": peak / 2 ** 20,
            "max_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "window_spans": None if wd is None else wd["spans"],
            "window_dofs": None if wd is None else wd["dofs"]}


def cost(steps: int, repeat: int = 3):
    """Each case ``repeat`` times, the cases interleaved (the machine is shared: the load
    changes from minute to minute), the fastest run of each case reported."""
    cases = ((10, "full"), (10, "window"), (100, "window"), (1000, "window"))
    best = {}
    for _ in range(repeat):
        for spans, mode in cases:
            p = subprocess.run([sys.executable, __file__, "_cost_case", str(spans), str(steps), mode],
                               capture_output=True, text=True, cwd=ROOT)
            if p.returncode != 0:
                print(p.stderr, file=sys.stderr)
                raise SystemExit(1)
            row = json.loads(p.stdout.strip().splitlines()[-1])
            print(json.dumps(row), flush=True)
            k = (spans, mode)
            if k not in best or row["us_per_step"] < best[k]["us_per_step"]:
                best[k] = row
    rows = [best[k] for k in cases]
    base = rows[0]["us_per_step"]
    print("\n| line | model | steps | µs/step | ×(10-span full) | µs/step without window builds | "
          "tracemalloc peak MB | max RSS MB | window spans / DOFs |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['spans']} spans | {r['mode']} | {r['steps']} | {r['us_per_step']:.0f} | "
              f"{r['us_per_step'] / base:.2f} | {r['us_per_step_steady']:.0f} | "
              f"{r['tracemalloc_peak_MB']:.1f} | {r['max_rss_MB']:.0f} | "
              f"{r['window_spans'] or '-'} / {r['window_dofs'] or '-'} |")
    return rows


def profile_run(sections: int = 10):
    """A train accelerating from 0 to 300 km/h along a line of ``sections`` × 10 spans."""
    sc, design = section_design(10)
    line = LineDesign(design, sections)
    opts = solver_options(sc)
    v = 300 / 3.6
    # constant acceleration reaching 300 km/h at the line's end: v² = 2 a L
    acc = v * v / (2 * line.length)
    prof = ((0.0, 0.5), (v / acc, v))
    runs = [replace(p, speed_profile=prof) for p in pantograph_runs(sc)]
    r = simulate_line(line, runs, opts, WindowSettings())
    wd = r.details["window"]
    print(json.dumps({"line_m": line.length, "simulated_s": float(r.t[-1]), "wall_s": r.wall_time,
                      "steps": len(r.t) - 1, "window_spans": wd["spans"], "shifts": wd["shifts"],
                      "final_speed_kmh": 3.6 * runs[0].motion.speed_at(float(r.t[-1])),
                      "mean_force_N": float(np.nanmean(r.force[0])),
                      "max_uplift_mm": 1e3 * float(r.uplift_max.max())}))
    return r


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=["accuracy", "cost", "profile", "_cost_case"])
    ap.add_argument("args", nargs="*")
    ap.add_argument("--spans-ahead", type=int)
    ap.add_argument("--spans-behind", type=int)
    ap.add_argument("--layer-spans", type=int)
    ap.add_argument("--layer-damping", type=float)
    ap.add_argument("--element-length", type=float)
    ap.add_argument("--kinds", default="single,dual")
    ap.add_argument("--speed-kmh", type=float, default=300.0)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--sections", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    if a.what == "_cost_case":
        print(json.dumps(_cost_case(int(a.args[0]), int(a.args[1]), a.args[2])))
    elif a.what == "accuracy":
        accuracy(WindowSettings(a.spans_ahead, a.spans_behind, a.layer_spans, a.layer_damping),
                 element_length=a.element_length, kinds=tuple(a.kinds.split(",")), speed_kmh=a.speed_kmh)
    elif a.what == "cost":
        cost(a.steps, a.repeat)
    else:
        profile_run(a.sections)


if __name__ == "__main__":
    main()
