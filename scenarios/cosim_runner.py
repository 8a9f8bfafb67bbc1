"""Scenario → FMUs (built on first use, cached) → fmpy master → the same summary as the
monolithic mode, plus the coupling keys."""
from __future__ import annotations

import sys

from catenary_model.discretise import discretise
from catenary_model.export import cached_fmus
from catenary_model.fmu_spec import ALGORITHMS, LAWS

from . import runner
from .master import PantographSpec, run_cosim_fmus
from .scenario import Scenario


def catenary_parameters(sc: Scenario) -> dict:
    o = runner.solver_options(sc)
    return {"kappa": o.kappa, "dropper_law": LAWS.index(o.law), "algorithm": ALGORITHMS.index(o.algorithm),
            "internal_step": o.h, "beta": o.beta, "gamma": o.gamma, "tolerance": o.tol,
            "max_iterations": o.max_iterations}


def pantograph_parameters(sc: Scenario, entry) -> dict:
    d = entry.design
    p = {"n_masses": len(d.masses), "static_force": d.static_force, "aero_coefficient": d.aero_coefficient,
         "contact_stiffness": d.contact_stiffness, "contact_damping": d.contact_damping,
         "internal_step": sc.run.time_step, "beta": sc.run.beta, "gamma": sc.run.gamma,
         "x0": entry.start_position}
    for i, (m, k, c) in enumerate(zip(d.masses, d.stiffnesses, d.dampings)):
        p[f"m_{i + 1}"], p[f"k_{i + 1}"], p[f"c_{i + 1}"] = m, k, c
    return p


def run_cosim(sc: Scenario, coupling: str | None = None, fmi_version: int | None = None,
              communication_step: float | None = None, progress: bool = False, system=None,
              fmus=None) -> dict:
    system = system or discretise(sc.catenary)
    coupling = coupling or sc.cosim.coupling
    fmi_version = fmi_version or sc.cosim.fmi_version
    H = communication_step or sc.cosim.communication_step
    cat_fmu, pan_fmu = fmus or cached_fmus(system, runner.solver_options(sc), fmi_version)
    pans = [PantographSpec(p.design.name, p.start_position, sc.run.speed, pantograph_parameters(sc, p),
                           sc.run.speed_profile) for p in sc.pantographs]
    t_end = max(r.motion.time_to_reach(sc.catenary.length) for r in runner.pantograph_runs(sc)) \
        + sc.run.extra_time
    bar = cb = None
    if progress:
        bar, cb = runner._progress_bar(t_end, f"{sc.name} [{coupling}]")
    try:
        r = run_cosim_fmus(cat_fmu, pan_fmu, pans, catenary_parameters(sc), t_end, H, coupling,
                           section=(float(system.wire_x[0]), float(system.wire_x[-1])),
                           support_x=system.support_x, tolerance=sc.cosim.coupling_tolerance,
                           max_iterations=sc.cosim.max_coupling_iterations, progress=cb)
    finally:
        if bar is not None:
            bar.close()
    summary = runner.summarize(
        sc, r.t, r.x, r.force, r.uplift, r.support_x, "cosim", r.wall_time,
        float(r.catenary_iterations[1:].mean()) if len(r.t) > 1 else 0.0,
        coupling=coupling, communication_step_s=H, fmi_version=fmi_version,
        mean_coupling_iterations=float(r.coupling_iterations[1:].mean()) if len(r.t) > 1 else 0.0)
    cols = runner.timeseries_columns(sc, r.t, r.x, r.force, r.z_head, r.z_wire, r.uplift)
    return {"summary": summary, "columns": cols, "t": r.t, "x": r.x, "force": r.force,
            "z_head": r.z_head, "uplift": r.uplift, "support_x": r.support_x, "result": r}
