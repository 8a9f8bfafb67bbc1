"""The two-way vehicle example: a car-body FMU (``fmu_builder/carbody_fmu.py``,
``fmu_src/carbody/``) under each pantograph of a scenario, run with the catenary in our
master (``run_with_vehicle``) or written as an SSP 1.0 package for libcosim
(``export_vehicle_ssp``).  examples/vehicle/ runs both; docs/using-the-fmus.md ("A vehicle
under the pantograph") describes the coupling.

    carbody.z_base, v_base, speed → pantograph.z_base, v_base, speed
    pantograph.F_base             → carbody.F_base
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.master import PantographSpec, VehicleSpec, run_cosim_fmus
from cosim.ssp import SspComponent, SspSystem, write_ssp
from fmu_builder.cache import cached_fmus, cached_model_fmu
from fmu_builder.carbody_fmu import MAX_PROFILE, MAX_SINES, STATIC_LOAD
from numerics.run_result import RunResult
from pantograph_model.model import base_force

from .case import Scenario, end_time, section_system, solver_options
from .parameters import catenary_parameters, pantograph_parameters
from .ssp_export import component_names, contact_connections, contact_solve_parameters, off_wire_warnings

__all__ = ["CarBody", "static_base_force", "carbody_parameters", "run_with_vehicle", "vehicle_system",
           "export_vehicle_ssp"]


@dataclass(frozen=True)
class CarBody:
    """The car body under a pantograph: mass on the secondary suspension, the track
    irregularity as sines (amplitude [m], wavelength [m], phase [rad]); ``rigid``: the body
    follows the track (with no sines: a motionless roof)."""
    mass: float = 30000.0
    stiffness: float = 1.2e6
    damping: float = 6.0e4
    rigid: bool = False
    sines: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self):
        if len(self.sines) > MAX_SINES:
            raise ValueError(f"at most {MAX_SINES} sines (the car-body FMU's compiled maximum), "
                             f"got {len(self.sines)}")


def static_base_force(entry) -> float:
    """The pantograph's F_base at its reference equilibrium (F_static + g·Σm), computed as the
    FMU computes it: the static roof load of the car body's equilibrium."""
    n = len(entry.design.masses)
    return base_force(entry.design, [0.0] * n, [0.0] * n, 0.0, 0.0)


def carbody_parameters(sc: Scenario, entry, body: CarBody) -> dict:
    p = {"mass": body.mass, "stiffness": body.stiffness, "damping": body.damping,
         "static_load": static_base_force(entry), "rigid": int(bool(body.rigid)),
         "train_speed": sc.run.speed, "x0": entry.start_position, "internal_step": sc.run.time_step,
         "beta": sc.run.beta, "gamma": sc.run.gamma}
    for i, (a, wavelength, phase) in enumerate(body.sines, start=1):
        p[f"amplitude_{i}"], p[f"wavelength_{i}"], p[f"phase_{i}"] = a, wavelength, phase
    profile = sc.run.speed_profile
    if profile is not None:
        p["n_profile"] = len(profile)
        for i, (t, v) in enumerate(profile, start=1):
            p[f"profile_t_{i}"], p[f"profile_v_{i}"] = t, v
    return p


def _check(sc: Scenario) -> None:
    profile = sc.run.speed_profile
    if profile is not None and len(profile) > MAX_PROFILE:
        raise ValueError(f"scenario {sc.name!r}: a speed profile of {len(profile)} points; the car-body FMU "
                         f"takes at most {MAX_PROFILE}")


def run_with_vehicle(sc: Scenario, body: CarBody, coupling: str | None = None, fmi_version: int | None = None,
                     communication_step: float | None = None, t_end: float | None = None, fmus=None,
                     carbody_fmu: Path | None = None, system=None, **master_options) -> RunResult:
    """The scenario in our master with a car body under every pantograph.  ``master_options``
    go to ``cosim.master.run_cosim_fmus`` (initial_equilibrium, positions, time_grid)."""
    _check(sc)
    system = system or section_system(sc)
    fmi_version = fmi_version or sc.cosim.fmi_version
    cat, pan = fmus or cached_fmus(system, solver_options(sc), fmi_version)
    carbody_fmu = carbody_fmu or cached_model_fmu("carbody", fmi_version)
    pans = [PantographSpec(p.design.name, p.start_position, sc.run.speed, pantograph_parameters(sc, p),
                           sc.run.speed_profile) for p in sc.pantographs]
    vehicles = [VehicleSpec(Path(carbody_fmu), carbody_parameters(sc, p, body)) for p in sc.pantographs]
    r = run_cosim_fmus(cat, pan, pans, catenary_parameters(sc), t_end if t_end is not None else end_time(sc),
                       communication_step or sc.cosim.communication_step, coupling or sc.cosim.coupling,
                       section=(float(system.wire_x[0]), float(system.wire_x[-1])), support_x=system.support_x,
                       tolerance=sc.cosim.coupling_tolerance, max_iterations=sc.cosim.max_coupling_iterations,
                       vehicles=vehicles, **master_options)
    r.details.update(fmi_version=fmi_version, system=system, car_body=body)
    return r


def vehicle_names(sc: Scenario) -> list[str]:
    names = component_names(sc)
    return ["carbody"] if len(names) == 1 else [f"carbody_{n}" for n in names]


def vehicle_system(sc: Scenario, catenary_fmu: Path, pantograph_fmu: Path, carbody_fmu: Path, body: CarBody,
                   t_end: float | None = None, communication_step: float | None = None,
                   connections: str = "implicit") -> SspSystem:
    """The three-FMU system: catenary, pantograph(s), a car body under each pantograph.
    `connections`: simulation.ssp_export.CONNECTION_SETS (implicit: the car body's speed drives
    the catenary's speed_J too)."""
    _check(sc)
    names = component_names(sc)
    cat_extra, pan_extra = contact_solve_parameters(sc, connections)
    comps = [SspComponent("catenary", Path(catenary_fmu),
                          {"n_pantographs": len(names), **catenary_parameters(sc), **cat_extra})]
    links = []
    for J, (name, vname, entry) in enumerate(zip(names, vehicle_names(sc), sc.pantographs), start=1):
        comps.append(SspComponent(name, Path(pantograph_fmu), {**pantograph_parameters(sc, entry), **pan_extra}))
        cb = carbody_parameters(sc, entry, body)
        if cb["static_load"] != STATIC_LOAD:
            cb["F_base"] = cb["static_load"]          # start value: the body starts in equilibrium
        comps.append(SspComponent(vname, Path(carbody_fmu), cb))
        links += contact_connections(name, J, connections)
        links += [(vname, "z_base", name, "z_base"),
                  (vname, "v_base", name, "v_base"),
                  (vname, "speed", name, "speed"),
                  (name, "F_base", vname, "F_base")]
        if connections == "implicit":
            links.append((vname, "speed", "catenary", f"speed_{J}"))
    return SspSystem(f"{sc.name}_vehicle", comps, links, 0.0,
                     float(t_end if t_end is not None else end_time(sc)),
                     float(communication_step or sc.cosim.communication_step),
                     f"{sc.description} (with a car body under each pantograph)")


def export_vehicle_ssp(sc: Scenario, body: CarBody, out: str | Path, fmus=None, carbody_fmu: Path | None = None,
                       t_end: float | None = None, communication_step: float | None = None, warn=None,
                       connections: str = "implicit") -> Path:
    """The three-FMU system as an SSP package (FMI 2.0: libcosim runs FMI 2 only).  warn(message)
    for a pantograph that leaves the wire during the experiment (default: warnings.warn).
    `connections`: simulation.ssp_export.CONNECTION_SETS."""
    import warnings
    system = section_system(sc)
    if fmus is None:
        fmus = cached_fmus(system, solver_options(sc), 2)
    carbody_fmu = carbody_fmu or cached_model_fmu("carbody", 2)
    ssp_system = vehicle_system(sc, *fmus, carbody_fmu, body, t_end, communication_step, connections)
    for message in off_wire_warnings(sc, system, ssp_system.stop_time, ssp_system.step_size):
        if "follows a speed profile" in message:
            continue                    # here the car body drives the speed (its profile)
        (warn or (lambda m: warnings.warn(m, stacklevel=3)))(message)
    return write_ssp(ssp_system, out)


def roof_response(body: CarBody, frequency_hz: float) -> complex:
    """The car body's transmissibility z/w at a frequency (constant roof load):
    (k + iωc) / (k − mω² + iωc); 1 for a rigid body."""
    if body.rigid:
        return 1.0 + 0.0j
    w = 2.0 * np.pi * frequency_hz
    return (body.stiffness + 1j * w * body.damping) / (body.stiffness - body.mass * w * w + 1j * w * body.damping)
