"""A scenario's co-simulation system as an SSP 1.0 package (``catenary-cosim export-ssp``):
the components (the catenary and one pantograph per scenario pantograph, with the scenario's
parameters), their connections and the default experiment over the run's end time."""
from __future__ import annotations

import re
from pathlib import Path

from cosim.ssp import SspComponent, SspSystem, write_ssp
from fmu_builder.cache import cached_fmus

from .case import end_time, is_line, line_fmu_source, line_length, motions, section_system, solver_options
from .parameters import catenary_parameters, pantograph_parameters

__all__ = ["CONNECTION_SETS", "component_names", "contact_connections", "scenario_system", "off_wire_warnings",
           "line_fmus", "export_ssp"]

# "implicit": each FMU solves the contact of every step with the other's law of that step
# (contact_solve = 1, docs/coupling.md "Implicit contact in a plain importer"): a plain
# fixed-step importer gets the monolithic step.  "explicit": force and displacement only,
# held over a step (the interface before contact_solve).
CONNECTION_SETS = ("implicit", "explicit")


def contact_connections(name: str, J: int, connections: str = "implicit") -> list[tuple[str, str, str, str]]:
    """The connections between pantograph component `name` and the catenary's port J."""
    if connections not in CONNECTION_SETS:
        raise ValueError(f"connections = {connections!r}: allowed {', '.join(CONNECTION_SETS)}")
    out = [(name, "x", "catenary", f"x_{J}"),
           (name, "F_contact", "catenary", f"F_contact_{J}"),
           ("catenary", f"z_wire_{J}", name, "z_wire"),
           ("catenary", f"v_wire_{J}", name, "v_wire")]
    if connections == "implicit":
        out += [(name, v, "catenary", f"{v}_{J}")
                for v in ("F_next_0", "F_next_dz", "F_next_dv", "law_time", "F_static_0", "F_static_dz")]
        out += [("catenary", f"{v}_{J}", name, v)
                for v in ("z_wire_free", "v_wire_free", "wire_compliance", "wire_velocity_compliance", "F_wire")]
        out.append(("catenary", "wire_law_time", name, "wire_law_time"))
    return out


def component_names(sc) -> list[str]:
    """SSP component names of the scenario's pantographs: their scenario names made into
    identifiers, ``pantograph_J`` where that is empty, taken or clashes with ``catenary``."""
    names: list[str] = []
    for J, p in enumerate(sc.pantographs):
        name = re.sub(r"[^A-Za-z0-9_]", "_", p.design.name.strip()) or f"pantograph_{J + 1}"
        if not re.match(r"[A-Za-z_]", name):
            name = "p_" + name
        if name in names or name == "catenary":
            name = f"pantograph_{J + 1}"
        names.append(name)
    return names


def contact_solve_parameters(sc, connections: str) -> tuple[dict, dict]:
    """The catenary's and each pantograph's extra parameter values of a connection set: the
    switch, and (implicit) the catenary's speed_J inputs at the pantographs' start speeds, and
    the start values of its x_J and F_contact_J at the pantographs' start positions and
    static forces — an importer that does not propagate values in initialization (the FMU
    container) then starts from the loaded static equilibrium too."""
    if connections != "implicit":
        return {}, {}
    cat = {"contact_solve": 1}
    for J, (m, entry) in enumerate(zip(motions(sc), sc.pantographs), start=1):
        cat[f"speed_{J}"] = m.speed_at(0.0)
        cat[f"x_{J}"] = entry.start_position
        cat[f"F_contact_{J}"] = entry.design.static_force
    return cat, {"contact_solve": 1}


def scenario_system(sc, catenary_fmu: Path, pantograph_fmu: Path, t_end: float | None = None,
                    communication_step: float | None = None, connections: str = "implicit") -> SspSystem:
    """The scenario's co-simulation system: components, connections, parameter values.
    `connections`: one of CONNECTION_SETS."""
    names = component_names(sc)
    P = len(names)
    cat_extra, pan_extra = contact_solve_parameters(sc, connections)
    cat = SspComponent("catenary", Path(catenary_fmu), {"n_pantographs": P, **catenary_parameters(sc), **cat_extra})
    comps = [cat]
    links = []
    for J, (name, entry) in enumerate(zip(names, sc.pantographs), start=1):
        params = dict(pantograph_parameters(sc, entry))
        params["speed"] = motions(sc)[J - 1].speed_at(0.0)   # input, held constant: not connected
        comps.append(SspComponent(name, Path(pantograph_fmu), {**params, **pan_extra}))
        links += contact_connections(name, J, connections)
    return SspSystem(sc.name, comps, links, 0.0,
                     float(t_end if t_end is not None else end_time(sc)),
                     float(communication_step or sc.cosim.communication_step),
                     sc.description)


def off_wire_warnings(sc, system, t_end: float, step: float) -> list[str]:
    """Pantographs whose position leaves the contact wire while a step is taken (at the
    start of the first to the last step).  The catenary FMU refuses such a position
    (exitInitializationMode fails, doStep discards): a master has to hold the pantograph
    off the catenary there (F_contact_J = 0, x_J on the wire, z_wire = v_wire = 0), which
    plain SSP connections cannot express.  ``system``: the catenary system, or the wire's
    (first, last) abscissae (a line's window FMU takes the whole line)."""
    lo, hi = ((float(system[0]), float(system[1])) if isinstance(system, tuple)
              else (float(system.wire_x[0]), float(system.wire_x[-1])))
    out = []
    for name, m in zip(component_names(sc), motions(sc)):
        first, last = m.position(0.0), m.position(t_end - step)
        if sc.run.speed_profile is not None:
            out.append(f"pantograph {name!r} follows a speed profile: the package holds its speed input "
                       f"at the start value {m.speed_at(0.0):g} m/s (an SSP connection cannot drive it)")
        if first < lo or last > hi:
            out.append(f"pantograph {name!r} runs from x = {first:g} m to {last:g} m, outside the contact wire "
                       f"[{lo:g}, {hi:g}] m: libcosim and other SSP importers will fail there "
                       f"(docs/using-the-fmus.md, limits)")
    return out


def line_fmus(sc, fmi_version: int) -> tuple[Path, Path]:
    """The catenary and pantograph FMUs a run of the line takes (built on first use): its moving
    window's, or without one (or one covering the line) the whole line as one system."""
    from fmu_builder.cache import cached_line_fmus
    win, system = line_fmu_source(sc)
    if system is not None:
        return cached_fmus(system, solver_options(sc), fmi_version)
    cat, pan, _ = cached_line_fmus(win, solver_options(sc), fmi_version)
    return cat, pan


def export_ssp(sc, out: str | Path, fmi_version: int = 2, t_end: float | None = None,
               communication_step: float | None = None, fmus: tuple[Path, Path] | None = None,
               warn=None, connections: str = "implicit") -> Path:
    """The scenario's system as an SSP package at `out` (FMUs built/cached on first use).
    warn(message) is called for every pantograph that leaves the wire during the default
    experiment (default: warnings.warn).  `connections`: one of CONNECTION_SETS (the
    default, implicit, is exact in a plain fixed-step importer)."""
    import warnings
    if is_line(sc):
        # the line's FMU: its moving window's (x_J over the whole line), or without
        # [moving_window] the whole line as one system, as a run through the FMUs takes it
        system = (0.0, float(line_length(sc)))
        if fmus is None:
            fmus = line_fmus(sc, fmi_version)
    else:
        system = section_system(sc)      # with the moving-load kernel its design may ask for
        if fmus is None:
            fmus = cached_fmus(system, solver_options(sc), fmi_version)
    cat, pan = fmus
    ssp_system = scenario_system(sc, cat, pan, t_end, communication_step, connections)
    for message in off_wire_warnings(sc, system, ssp_system.stop_time, ssp_system.step_size):
        (warn or (lambda m: warnings.warn(m, stacklevel=3)))(message)
    return write_ssp(ssp_system, out)
