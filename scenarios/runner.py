"""Scenario runner: scenario → system → solver (monolithic) or FMUs (co-simulation) →
results → EN 50318 statistics, summary.json, timeseries.csv and plots."""
from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from catenary_model.discretise import CatenarySystem, discretise
from catenary_model.evaluation import (EN50318_RANGES, PAPER_TABLE2, central_window,
                                       contact_statistics, max_uplift_at_supports)
from catenary_model.monolithic import PantographRun, SimulationResult, simulate
from catenary_model.solver import SolverOptions

from .scenario import Scenario


def solver_options(sc: Scenario, **overrides) -> SolverOptions:
    d = sc.catenary.droppers
    base = SolverOptions(kappa=d.kappa, law=d.law, algorithm=sc.run.algorithm, h=sc.run.time_step,
                         beta=sc.run.beta, gamma=sc.run.gamma, tol=sc.run.tolerance,
                         max_iterations=sc.run.max_iterations)
    return replace(base, **{k: v for k, v in overrides.items() if v is not None})


def with_overrides(sc: Scenario, kappa=None, law=None, **catenary) -> Scenario:
    """The scenario with dropper (κ, law) or other catenary design fields replaced."""
    dr = sc.catenary.droppers
    dr = replace(dr, **{k: v for k, v in (("kappa", kappa), ("law", law)) if v is not None})
    return replace(sc, catenary=replace(sc.catenary, droppers=dr, **catenary))


def pantograph_runs(sc: Scenario) -> list[PantographRun]:
    return [PantographRun(p.design, p.start_position, sc.run.speed, sc.run.speed_profile)
            for p in sc.pantographs]


def evaluation_window(sc: Scenario) -> tuple[float, float]:
    return sc.evaluation.window or central_window(sc.catenary.support_positions())


def _progress_bar(total: float, label: str):
    """tqdm on stderr: simulated time and real-time factor."""
    from tqdm import tqdm
    bar = tqdm(total=round(total, 3), unit="s sim", desc=label, file=sys.stderr, leave=False,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s {postfix}",
               disable=None)
    def update(t, t_end, wall):
        bar.n = round(t, 3)
        bar.set_postfix_str(f"RTF {t / max(wall, 1e-9):.1f}x", refresh=False)
        bar.refresh()
    return bar, update


def run_monolithic(sc: Scenario, progress: bool = False, system: CatenarySystem | None = None,
                   **overrides) -> SimulationResult:
    system = system or discretise(sc.catenary)
    opts = solver_options(sc, **overrides)
    bar, cb = (None, None)
    runs = pantograph_runs(sc)
    if progress:
        t_end = max(r.motion.time_to_reach(sc.catenary.length) for r in runs) + sc.run.extra_time
        bar, cb = _progress_bar(t_end, sc.name)
    try:
        return simulate(system, runs, opts, extra_time=sc.run.extra_time, progress=cb)
    finally:
        if bar is not None:
            bar.close()


def summarize(sc: Scenario, t, x, force, uplift, support_x, mode: str, wall_time: float,
              mean_iterations: float, names=None, **extra) -> dict:
    """summary.json content (key names are stable, see README)."""
    win = evaluation_window(sc)
    names = names or [p.design.name for p in sc.pantographs]
    pans = [contact_statistics(names[J], t, x[J], force[J], win, sc.evaluation.cutoff_hz,
                               sc.evaluation.filter).as_dict() for J in range(len(names))]
    out = {"scenario": sc.name, "mode": mode, "pantographs": pans,
           "max_uplift_at_support_mm": 1e3 * max_uplift_at_supports(support_x, uplift, win),
           "simulated_time_s": float(t[-1]), "wall_time_s": float(wall_time),
           "mean_iterations_per_step": float(mean_iterations),
           "evaluation_window_m": list(win), "speed_kmh": sc.run.speed * 3.6,
           "kappa": sc.catenary.droppers.kappa, "dropper_law": sc.catenary.droppers.law}
    out.update(extra)
    return out


def summarize_result(sc: Scenario, r: SimulationResult) -> dict:
    return summarize(sc, r.t, r.x, r.force, r.uplift, r.system.support_x, "monolithic",
                     r.wall_time, r.mean_iterations, algorithm=r.options.algorithm,
                     time_step_s=r.options.h, max_slack_droppers=int(r.slack_count.max()))


QUANTITIES = [("mean_force_N", "Mean contact force Fm [N]"), ("std_force_N", "Standard deviation σ [N]"),
              ("stat_max_N", "Statistical max Fm+3σ [N]"), ("stat_min_N", "Statistical min Fm−3σ [N]"),
              ("max_force_N", "Actual maximum [N]"), ("min_force_N", "Actual minimum [N]"),
              ("loss_of_contact_percent", "Loss of contact [%]"),
              ("max_uplift_at_support_mm", "Max uplift at support [mm]")]


def quantity(summary: dict, key: str, J: int = 0) -> float:
    return summary[key] if key == "max_uplift_at_support_mm" else summary["pantographs"][J][key]


def statistics_table(summary: dict) -> str:
    lines = [f"Scenario {summary['scenario']} ({summary['mode']}), window "
             f"{summary['evaluation_window_m'][0]:g}–{summary['evaluation_window_m'][1]:g} m"]
    names = [p["name"] for p in summary["pantographs"]]
    lines.append(f"{'quantity':<32}" + "".join(f"{n:>14}" for n in names))
    for key, label in QUANTITIES:
        if key == "max_uplift_at_support_mm":
            lines.append(f"{label:<32}{summary[key]:>14.2f}")
        else:
            lines.append(f"{label:<32}" + "".join(f"{p[key]:>14.2f}" for p in summary["pantographs"]))
    lines.append(f"simulated {summary['simulated_time_s']:.2f} s in {summary['wall_time_s']:.2f} s wall "
                 f"(real-time factor {summary['simulated_time_s'] / max(summary['wall_time_s'], 1e-9):.1f}), "
                 f"{summary['mean_iterations_per_step']:.2f} iterations/step")
    return "\n".join(lines)


def validation_rows(summary: dict, speed_class: int, summary_kappa0: dict | None = None):
    """(label, ours, lo, hi, paper, ok, ours at κ=0) per EN 50318 quantity."""
    rows = []
    for key, label in QUANTITIES:
        v = quantity(summary, key)
        lo, hi = EN50318_RANGES[key][speed_class]
        ok = lo - 1e-9 <= v <= hi + 1e-9
        paper = PAPER_TABLE2[key] if speed_class == 300 else None
        k0 = quantity(summary_kappa0, key) if summary_kappa0 else None
        rows.append((label, v, lo, hi, paper, ok, k0))
    return rows


def validation_table(rows, speed_class: int, kappa: float) -> str:
    head = (f"EN 50318 validation at {speed_class} km/h (κ = {100 * kappa:g} %)\n"
            f"{'quantity':<32}{'ours':>9}{'EN range':>16}{'paper T2':>10}{'':>5}{'κ = 0':>9}")
    out = [head]
    for label, v, lo, hi, paper, ok, k0 in rows:
        p = f"{paper:10.1f}" if paper is not None else f"{'–':>10}"
        k = f"{k0:9.1f}" if k0 is not None else f"{'':>9}"
        out.append(f"{label:<32}{v:9.1f}{f'{lo:g} – {hi:g}':>16}{p}{'  ok ' if ok else ' OUT '}{k}")
    return "\n".join(out)


def write_outputs(out_dir: Path, summary: dict, columns: dict[str, np.ndarray], plots=None):
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], float) for n in names])
    with open(out_dir / "timeseries.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in data:
            w.writerow([f"{v:.9g}" for v in row])
    if plots is not None:
        plots(out_dir)


def timeseries_columns(sc: Scenario, t, x, force, z_head, z_wire, uplift, names=None) -> dict:
    names = names or [p.design.name for p in sc.pantographs]
    cols = {"time_s": t}
    for J, n in enumerate(names):
        cols[f"{n}_x_m"] = x[J]
        cols[f"{n}_contact_force_N"] = force[J]
        cols[f"{n}_z_head_m"] = z_head[J]
        cols[f"{n}_z_wire_m"] = z_wire[J]
    for k in range(uplift.shape[0]):
        cols[f"uplift_support_{k + 1}_m"] = uplift[k]
    return cols
