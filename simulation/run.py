"""Run a scenario in either mode and get one ``RunResult``:

* ``monolithic`` — the Python reference: catenary and pantographs in one Newmark step
  (``catenary_model.monolithic``);
* ``cosim`` — the FMUs (built on first use, cached) coupled by the fmpy master
  (``cosim.master``).

Both run from t = 0 to ``case.end_time``.  ``progress(t, t_end, wall)`` is called now and
then; ``run`` is the one entry point the runner, the sweeps and the Python API use.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from numerics.defaults import MODES
from numerics.run_result import RunResult

from .case import (Scenario, end_time, has_overlaps, is_line, kernel_speeds, line_design, line_fmu_source,
                   pantograph_runs, section_system, solver_options, with_kernel)
from .parameters import catenary_parameters, pantograph_parameters
from .schema import check_scenario

if TYPE_CHECKING:
    from catenary_model.discretise import CatenarySystem

# The models, the FMU builder and the master are imported where they are used: a warm
# co-simulation run needs neither the discretisation (scipy.sparse) nor the Python solver.


def run_monolithic(sc: Scenario, progress=None, system: "CatenarySystem | None" = None,
                   **solver_overrides) -> RunResult:
    if is_line(sc) and system is None:
        return run_line_monolithic(sc, progress, **solver_overrides)
    from catenary_model.monolithic import simulate
    options = solver_options(sc, **solver_overrides)
    system = section_system(sc, options) if system is None else with_kernel(sc, system, options)
    return simulate(system, pantograph_runs(sc), options, t_end=end_time(sc), progress=progress)


def run_line_monolithic(sc: Scenario, progress=None, **solver_overrides) -> RunResult:
    """A line of sections and/or a moving window (issue 12): ``catenary_model.window``; a line
    with overlaps (issue 22): its whole system, ``catenary_model.overlap_system``."""
    from catenary_model.window import WindowSettings, simulate_line, uplift_maxima
    if has_overlaps(sc):
        from catenary_model.monolithic import simulate
        from catenary_model.overlap_system import overlap_line_system
        r = simulate(overlap_line_system(line_design(sc)), pantograph_runs(sc), solver_options(sc, **solver_overrides),
                     t_end=end_time(sc), progress=progress)
        r.uplift_max = uplift_maxima(r)
        r.details["window"] = None
        return r
    return simulate_line(line_design(sc), pantograph_runs(sc), solver_options(sc, **solver_overrides),
                         sc.moving_window or WindowSettings(), t_end=end_time(sc), progress=progress,
                         full=sc.moving_window is None)


def run_cosim(sc: Scenario, coupling: str | None = None, fmi_version: int | None = None,
              communication_step: float | None = None, progress=None, system=None, fmus=None) -> RunResult:
    if is_line(sc) and system is None and fmus is None:
        return run_line_cosim(sc, coupling, fmi_version, communication_step, progress)
    from cosim.master import PantographSpec, run_cosim_fmus
    from fmu_builder.cache import cached_fmus, cached_fmus_for_design
    coupling = coupling or sc.cosim.coupling
    fmi_version = fmi_version or sc.cosim.fmi_version
    H = communication_step or sc.cosim.communication_step
    _checked_step(sc, system)
    if system is None and fmus is None:     # warm cache: no form-finding, no discretisation
        cat_fmu, pan_fmu, meta = cached_fmus_for_design(sc.catenary, solver_options(sc), fmi_version,
                                                        kernel_speeds=kernel_speeds(sc))
        section, support_x = tuple(meta["section"]), meta["support_x"]
    else:
        system = section_system(sc) if system is None else with_kernel(sc, system, solver_options(sc))
        cat_fmu, pan_fmu = fmus or cached_fmus(system, solver_options(sc), fmi_version)
        section, support_x = (float(system.wire_x[0]), float(system.wire_x[-1])), system.support_x
    pans = [PantographSpec(p.design.name, p.start_position, sc.run.speed, pantograph_parameters(sc, p),
                           sc.run.speed_profile) for p in sc.pantographs]
    r = run_cosim_fmus(cat_fmu, pan_fmu, pans, catenary_parameters(sc), end_time(sc), H, coupling,
                       section=section, support_x=support_x, tolerance=sc.cosim.coupling_tolerance,
                       max_iterations=sc.cosim.max_coupling_iterations, progress=progress)
    r.details.update(fmi_version=fmi_version, system=system)
    return r


def _checked_step(sc: Scenario, system=None):
    """A system given to a run instead of the scenario's own (the gate,
    ``schema.check_stable_step``, checked the scenario's) is checked against a conditionally
    stable Newmark step too (``solver.check_stability``); returns it."""
    if system is not None:
        from catenary_model.solver import check_stability
        check_stability(system, solver_options(sc))
    return system


def run_line_cosim(sc: Scenario, coupling: str | None = None, fmi_version: int | None = None,
                   communication_step: float | None = None, progress=None) -> RunResult:
    """A line (issue 12) through the FMUs: with a ``[moving_window]`` the catenary FMU built
    for the line's window (fmu_builder.cache.cached_line_fmus; x_J over the whole line, the
    uplift outputs of the masts around each pantograph), without one the whole line as one
    system (as ``run_line_monolithic``'s full model).  A window that covers the line is the
    full model, as in the reference."""
    import numpy as np
    from catenary_model.window import uplift_maxima
    from cosim.master import PantographSpec, run_cosim_fmus
    from fmu_builder.cache import cached_fmus, cached_line_fmus
    coupling = coupling or sc.cosim.coupling
    fmi_version = fmi_version or sc.cosim.fmi_version
    H = communication_step or sc.cosim.communication_step
    line = line_design(sc)
    options = solver_options(sc)
    win, system = line_fmu_source(sc)
    pans = [PantographSpec(p.design.name, p.start_position, sc.run.speed, pantograph_parameters(sc, p),
                           sc.run.speed_profile) for p in sc.pantographs]
    kw = dict(tolerance=sc.cosim.coupling_tolerance, max_iterations=sc.cosim.max_coupling_iterations,
              progress=progress)
    if system is not None:
        cat_fmu, pan_fmu = cached_fmus(system, options, fmi_version)
        r = run_cosim_fmus(cat_fmu, pan_fmu, pans, catenary_parameters(sc), end_time(sc), H, coupling,
                           section=(float(system.wire_x[0]), float(system.wire_x[-1])),
                           support_x=system.support_x, **kw)
        r.uplift_max = uplift_maxima(r)
        r.details.update(fmi_version=fmi_version, system=system, window=None)
        return r
    ws = win.settings
    cat_fmu, pan_fmu, meta = cached_line_fmus(win, options, fmi_version)
    r = run_cosim_fmus(cat_fmu, pan_fmu, pans, catenary_parameters(sc), end_time(sc), H, coupling,
                       section=tuple(meta["section"]), support_x=np.asarray(meta["support_x"]), line=True, **kw)
    # the window's facts, as simulate_line gives them: the placement of every step from the
    # trailing pantograph (the FMU's own rule, the resource's table)
    rows = np.asarray(meta["placements"])

    def placements(x):                     # (k, 5) the placement rows of the steps with positions x (P, k)
        trail = np.clip(np.min(x, axis=0), 0.0, line.length)
        span = np.clip(np.searchsorted(line.support_positions_array, trail, side="right") - 1, 0, line.n_spans - 1)
        return rows[span]
    if r.store is None:
        pl = placements(r.x)
        shifts = int(np.sum(np.any(pl[1:, :4] != pl[:-1, :4], axis=1)))
        first_span, last = pl[:, 2].astype(np.int32), pl[-1]
    else:                                  # a long run on disk: chunk by chunk, the same counts
        st = r.store
        st.add("first_span", 1, np.int32)
        shifts, last = 0, None
        for a, b in st.chunks():
            pl = placements(np.array([st.read("x", J, a, b) for J in range(len(pans))]))
            if last is not None:
                pl = np.concatenate((last[None], pl))
            shifts += int(np.sum(np.any(pl[1:, :4] != pl[:-1, :4], axis=1)))
            st.write("first_span", a, pl[-(b - a):, 2].astype(np.int32)[None])
            last = pl[-1]
        first_span = st.array("first_span")[0]
    r.details.update(fmi_version=fmi_version, system=None,
                     window={"spans": win.width, "settings": ws, "shifts": shifts,
                             "systems": len(meta["window_dofs"]), "first_span": first_span,
                             "dofs": int(meta["window_dofs"][last[4]]),
                             "window_spans_total": int(last[1] - last[0])})
    return r


def run(sc: Scenario, mode: str = "cosim", progress=None, checked: bool = False, **options) -> RunResult:
    """The scenario in ``mode`` (``cosim`` or ``monolithic``); options go to that mode's runner.
    A scenario made or changed in Python goes through the same gate as a file first
    (``simulation.schema.check_scenario``: ScenarioError before any work); ``checked=True``
    skips that for one that just came out of the gate."""
    if mode not in MODES:
        raise ValueError(f"mode {mode!r} is not one of {list(MODES)}")
    if not checked:
        check_scenario(sc, mode=mode)
    return (run_cosim if mode == "cosim" else run_monolithic)(sc, progress=progress, **options)
