"""The simulation case: the designs and the run, evaluation and co-simulation options of
one scenario, and what follows from them (solver options, pantograph motions, end time,
evaluation window).  Plain frozen dataclasses; the allowed values are checked once, by
``simulation.schema`` (every scenario file, override, sweep case and API call goes there).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from typing import TYPE_CHECKING

from catenary_model.design import CatenaryDesign
from evaluation.statistics import central_window
from numerics.kinematics import Motion, end_time as _end_time
from pantograph_model.design import PantographDesign
from numerics import defaults as D

if TYPE_CHECKING:       # imported where used: they bring the solvers (scipy) in
    from catenary_model.monolithic import PantographRun
    from catenary_model.options import SolverOptions


@dataclass(frozen=True)
class RunOptions:
    speed: float                 # m/s (nominal; the profile, if any, moves the pantographs)
    algorithm: str
    time_step: float
    beta: float
    gamma: float
    tolerance: float
    max_iterations: int
    extra_time: float
    speed_profile: tuple[tuple[float, float], ...] | None = None   # (t [s], v [m/s])


@dataclass(frozen=True)
class EvaluationOptions:
    window: tuple[float, float] | None
    cutoff_hz: float
    filter: str
    speed_class_kmh: int | None = None   # which EN 50318 range set the results are compared with


@dataclass(frozen=True)
class CosimOptions:
    coupling: str
    communication_step: float
    fmi_version: int
    coupling_tolerance: float
    max_coupling_iterations: int


@dataclass(frozen=True)
class PantographEntry:
    design: PantographDesign
    start_position: float


@dataclass(frozen=True)
class Scenario:
    path: Path                   # where it came from (a file, or a description such as a sweep case)
    name: str
    description: str
    catenary: CatenaryDesign
    pantographs: tuple[PantographEntry, ...]
    run: RunOptions
    evaluation: EvaluationOptions
    cosim: CosimOptions
    line_sections: int = 1                 # [line] sections: identical tensioning sections
    moving_window: object | None = None    # [moving_window]: catenary_model.window.WindowSettings
    line_joins: str = "mast"               # [line] joins: "mast" (continuous wires) or "overlap"
    line_overlap: object | None = None     # [line.overlap]: catenary_model.overlap.OverlapGeometry
    line_designs: tuple | None = None      # [[line.sections]]: each section's design (None: [catenary])
    discretisation_chosen: bool = False    # the five discretisation fields chosen for the run (simulation.discretisation)


def solver_options(sc: Scenario, **overrides) -> "SolverOptions":
    from catenary_model.options import SolverOptions
    r = sc.run
    base = SolverOptions(algorithm=r.algorithm, h=r.time_step, beta=r.beta, gamma=r.gamma,
                         tol=r.tolerance, max_iterations=r.max_iterations)
    return replace(base, **{k: v for k, v in overrides.items() if v is not None})


def with_overrides(sc: Scenario, kappa=None, law=None, **catenary) -> Scenario:
    """The scenario with dropper (κ, law) or other catenary design fields replaced."""
    dr = sc.catenary.droppers
    dr = replace(dr, **{k: v for k, v in (("kappa", kappa), ("law", law)) if v is not None})
    return replace(sc, catenary=replace(sc.catenary, droppers=dr, **catenary))


def motions(sc: Scenario) -> list[Motion]:
    return [Motion(p.start_position, sc.run.speed, sc.run.speed_profile) for p in sc.pantographs]


def pantograph_runs(sc: Scenario) -> "list[PantographRun]":
    from catenary_model.monolithic import PantographRun
    return [PantographRun(p.design, p.start_position, sc.run.speed, sc.run.speed_profile)
            for p in sc.pantographs]


def kernel_speeds(sc: Scenario) -> list[float] | None:
    """The speed [m/s] of each pantograph, for a design whose local deflection is the moving-load
    kernel (the gate, schema.check_combinations, has refused a speed profile); None otherwise."""
    if sc.catenary.local_deflection != D.MOVING_LOAD:
        return None
    return [sc.run.speed] * len(sc.pantographs)


def with_kernel(sc: Scenario, system, options) -> "object":
    """The discretised system with the moving-load kernel the scenario's design asks for (at the
    pantographs' speed and the options' step); other systems as they are."""
    speeds = kernel_speeds(sc)
    if speeds is None or system.contact_kernel is not None:
        return system
    from catenary_model.moving_contact import with_contact_kernel
    return with_contact_kernel(system, speeds, options.h)


def section_system(sc: Scenario, options=None):
    """The scenario's single section discretised, with the moving-load kernel its design may ask
    for (at ``options``' step, default the scenario's): what its FMUs are built from."""
    from catenary_model.discretise import discretise
    return with_kernel(sc, discretise(sc.catenary), options or solver_options(sc))


def former_default(sc: Scenario, element_length: float | None = None) -> Scenario:
    """The scenario on the discretisation the EN 50318 files used before the moving-load local
    deflection (docs/verification.md §7): the static local deflection a b/(T l), the trapezoidal
    rule (β = 1/4) at 1 ms, communication step 1 ms — for the tests and benchmarks written
    around those steps (the lines' bundled scenario among them)."""
    cat = replace(sc.catenary, local_deflection=True,
                  **({} if element_length is None else {"element_length": element_length}))
    return replace(sc, catenary=cat, run=replace(sc.run, time_step=1e-3, beta=0.25),
                   cosim=replace(sc.cosim, communication_step=1e-3))


def end_time(sc: Scenario) -> float:
    """The run's end: the last pantograph leaves the line, plus the scenario's extra time."""
    return _end_time(motions(sc), line_length(sc), sc.run.extra_time)


def evaluation_window(sc: Scenario) -> tuple[float, float]:
    return sc.evaluation.window or central_window(line_support_positions(sc))


# -- a line of sections (issue 12) --------------------------------------------------------
def is_line(sc: Scenario) -> bool:
    """True when the scenario has [line] sections > 1 or a [moving_window]: it runs through
    ``catenary_model.window.simulate_line`` (joined by overlaps: the whole line's system,
    ``catenary_model.overlap_system``); otherwise it is today's single section."""
    return sc.line_sections > 1 or sc.moving_window is not None


def has_overlaps(sc: Scenario) -> bool:
    return sc.line_joins == "overlap"


def line_design(sc: Scenario):
    """``catenary_model.line.LineDesign`` (identical sections joined at masts) or, joined by
    overlaps, ``catenary_model.overlap.OverlapLine``."""
    if has_overlaps(sc):
        from catenary_model.overlap import OverlapLine
        return OverlapLine(sc.line_designs or (sc.catenary,) * sc.line_sections, sc.line_overlap)
    from catenary_model.line import LineDesign
    return LineDesign(sc.catenary, sc.line_sections)


def line_window(sc: Scenario):
    """The moving window of a line scenario as ``simulate_line`` makes it (the settings
    resolved at the run's highest speed, the pantographs' separation)."""
    from catenary_model.window import MovingWindow, WindowSettings, resolve_settings
    # (from the scenario, not pantograph_runs: the placement needs none of the solver's imports)
    vmax = max(sc.run.speed, *(v for _, v in (sc.run.speed_profile or ((0.0, sc.run.speed),))))
    ws = resolve_settings(sc.moving_window or WindowSettings(), sc.catenary, vmax)
    x0 = [p.start_position for p in sc.pantographs]
    sep = max(x0) - min(x0)
    win = MovingWindow(line_design(sc), ws, sep)
    speeds = kernel_speeds(sc)
    if speeds is not None:          # the moving-load local deflection: the run's kernel on every window
        win.set_kernel(speeds, solver_options(sc).h)
    return win


def line_fmu_source(sc: Scenario):
    """What the FMUs of a line are built from: (its moving window, None), or without one (or
    with one that covers the line) (None, the whole line as one system); either with the
    moving-load kernel the design may ask for."""
    from catenary_model.window import full_line_system
    if sc.moving_window is not None:
        win = line_window(sc)
        if not win.covers_line:
            return win, None
    return None, with_kernel(sc, full_line_system(line_design(sc)), solver_options(sc))


def line_length(sc: Scenario) -> float:
    return sc.catenary.length if sc.line_sections == 1 else line_design(sc).length


def line_support_positions(sc: Scenario) -> list[float]:
    return sc.catenary.support_positions() if sc.line_sections == 1 else line_design(sc).support_positions()
