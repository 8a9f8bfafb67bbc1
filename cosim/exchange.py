"""The exchange of one co-simulation step, written once: the catenary FMU and the pantograph
FMUs of a run, their ports, and the operations every coupling scheme is made of — set the
inputs, step, read the outputs, save and restore the FMU states.

Per pantograph J the catenary gets the contact force ``F_contact_J`` and the head position
``x_J`` and gives the wire displacement and velocity ``z_wire_J``/``v_wire_J`` under it.  A
pantograph off the line (``numerics.kinematics.on_line``) gets z_wire = v_wire = 0 (the
anchored wire end) and the catenary gets no force from it.

Optionally a vehicle FMU per pantograph (``VehicleSpec``, e.g. the car body of
examples/vehicle/): it gives ``z_base``, ``v_base`` and ``speed`` to its pantograph and takes
the pantograph's ``F_base`` (``couple_vehicles``), Jacobi-coupled: every step starts from both
sides' outputs at t_n and the vehicles step after the scheme (``step_vehicles``).  Without
vehicles nothing changes.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmu_builder.cache import unzipped_in_cache
from numerics.kinematics import Motion

from .host import FmuInstance


@dataclass
class PantographSpec:
    name: str
    x0: float
    speed: float
    parameters: dict         # FMU parameter name → value
    speed_profile: tuple[tuple[float, float], ...] | None = None   # (t [s], v [m/s]) pairs

    @property
    def motion(self) -> Motion:
        return Motion(self.x0, self.speed, self.speed_profile)


@dataclass
class VehicleSpec:
    """A vehicle FMU under one pantograph: outputs z_base, v_base, speed; input F_base."""
    fmu: Path
    parameters: dict         # FMU parameter name → value


VEHICLE_OUTPUTS = ("z_base", "v_base", "speed")   # vehicle output → pantograph input of the same name


class CoupledFmus:
    """One catenary instance and one pantograph instance per ``PantographSpec``."""

    def __init__(self, catenary_fmu: Path, pantograph_fmu: Path, pantographs: list[PantographSpec],
                 catenary_parameters: dict, section: tuple[float, float] | None, n_supports: int,
                 vehicles: list[VehicleSpec | None] | None = None, around_masts: int = 0):
        self.specs = pantographs
        self.P = P = len(pantographs)
        self.instances: list[FmuInstance] = []
        self.catenary = self._add(catenary_fmu, "catenary")
        self.pantographs = [self._add(pantograph_fmu, f"pantograph_{J + 1}_{p.name}")
                            for J, p in enumerate(pantographs)]
        self.catenary.checked("set parameters",
                              lambda: self.catenary.set({"n_pantographs": P, **catenary_parameters}))
        for inst, p in zip(self.pantographs, pantographs):
            inst.checked("set parameters", lambda: inst.set(p.parameters))
            inst.checked("set speed", lambda: inst.set({"speed": p.motion.speed_at(0.0)}))
        self.lo, self.hi = section if section is not None else (-np.inf, np.inf)
        self.x_top = float(np.nextafter(self.hi, self.lo))   # the last position on the line
        self.n_sup = n_supports
        # a line (moving window): no output per support but ``around_masts`` masts around each
        # pantograph, uplift_J_k and their abscissae uplift_x_J_k (after z and v in the buffer)
        self.around_masts = around_masts
        cat = self.catenary
        self._cat_in = cat.real_port([f"F_contact_{J + 1}" for J in range(P)] + [f"x_{J + 1}" for J in range(P)])
        uplift = ([f"uplift_{J + 1}_{k}" for J in range(P) for k in range(around_masts)]
                  + [f"uplift_x_{J + 1}_{k}" for J in range(P) for k in range(around_masts)]) if around_masts \
            else [f"uplift_support_{K + 1}" for K in range(n_supports)]
        self._cat_out = cat.real_port([f"z_wire_{J + 1}" for J in range(P)] + [f"v_wire_{J + 1}" for J in range(P)]
                                      + uplift)
        self._cat_iters = cat.real_port(["iterations"], integer=True)
        self._pan_in = [pi.real_port(["z_wire", "v_wire"]) for pi in self.pantographs]
        self._pan_out = [pi.real_port(["F_contact", "z_head", "x"]) for pi in self.pantographs]
        self._pan_speed = [pi.value_references(["speed"]) for pi in self.pantographs]
        # optional vehicles (not in self.instances: the schemes never save, restore or step them)
        self.vehicles: list[tuple[int, FmuInstance]] = []
        self._veh_ports = []
        if vehicles is not None and len(vehicles) != P:
            raise ValueError(f"{len(vehicles)} vehicle entries for {P} pantographs")
        for J, vs in enumerate(vehicles or []):
            if vs is None:
                continue
            vi = FmuInstance(vs.fmu, f"vehicle_{J + 1}_{pantographs[J].name}", unzip_dir=unzipped_in_cache(vs.fmu))
            self.vehicles.append((J, vi))
            vi.checked("set parameters", lambda: vi.set(vs.parameters))
            pan = self.pantographs[J]
            self._veh_ports.append((J, vi.real_port(list(VEHICLE_OUTPUTS)), vi.real_port(["F_base"]),
                                    pan.real_port(list(VEHICLE_OUTPUTS)), pan.real_port(["F_base"])))

    def _add(self, fmu: Path, name: str) -> FmuInstance:
        inst = FmuInstance(fmu, name, unzip_dir=unzipped_in_cache(fmu))
        self.instances.append(inst)
        return inst

    # -- which pantographs are on the line --------------------------------------------
    def on_line(self, xs) -> list[bool]:
        return [self.lo <= x < self.hi for x in xs]

    # -- inputs and outputs -------------------------------------------------------------
    def set_catenary_inputs(self, F, xs, t) -> None:
        lo, hi = self.lo, self.hi
        self._cat_in.set([F[J] if lo <= xs[J] < hi else 0.0 for J in range(self.P)]
                         + [min(max(x, lo), self.x_top) for x in xs], t)

    def wire(self, t):
        """(z_wire, v_wire) at the pantographs, as the catenary gives them now."""
        b = self._cat_out.get(t)
        return b[:self.P], b[self.P:2 * self.P]

    def set_pantograph_inputs(self, z, v, xs, t) -> None:
        for J in range(self.P):
            if self.lo <= xs[J] < self.hi:
                self._pan_in[J].set((z[J], v[J]), t)
            else:
                self._pan_in[J].set((0.0, 0.0), t)

    def pantograph_forces(self, t) -> list[float]:
        """The contact forces of all pantographs."""
        return [port.get(t)[0] for port in self._pan_out]

    def pantograph_positions(self, t) -> list[float]:
        return [port.get(t)[2] for port in self._pan_out]

    def set_speed(self, J: int, speed: float, t) -> None:
        self.pantographs[J].checked("set speed", lambda: self.pantographs[J].fmu.setReal(
            self._pan_speed[J], [speed]) if self.pantographs[J].version == 2
            else self.pantographs[J].fmu.setFloat64(self._pan_speed[J], [speed]), t)

    # -- vehicles -------------------------------------------------------------------------
    def couple_vehicles(self, t) -> None:
        """Each vehicle's z_base, v_base, speed to its pantograph, the pantograph's F_base to
        the vehicle — all read before any is set (F_base feeds through from z_base, v_base)."""
        values = [(list(veh_out.get(t)), list(pan_fb.get(t))) for _, veh_out, _, _, pan_fb in self._veh_ports]
        for (J, _, veh_in, pan_in, _), (roof, fb) in zip(self._veh_ports, values):
            pan_in.set(roof, t)
            veh_in.set(fb, t)

    def base_forces(self, t):
        """F_base of the pantographs that have a vehicle: {J: F_base}."""
        return {J: pan_fb.get(t)[0] for J, _, _, _, pan_fb in self._veh_ports}

    def roof_displacements(self, t):
        return {J: veh_out.get(t)[0] for J, veh_out, _, _, _ in self._veh_ports}

    def step_vehicles(self, t, H) -> None:
        for _, vi in self.vehicles:
            vi.fast_step(t, H, False)

    # -- stepping and FMU states ------------------------------------------------------------
    def step_catenary(self, t, H, rollback: bool = False) -> None:
        self.catenary.fast_step(t, H, rollback)

    def step_pantographs(self, t, H, rollback: bool = False) -> None:
        for pi in self.pantographs:
            pi.fast_step(t, H, rollback)

    def save(self, t) -> None:
        for inst in self.instances:
            inst.save_state(t)

    def restore(self, t) -> None:
        for inst in self.instances:
            inst.restore_state(t)

    # -- life cycle ---------------------------------------------------------------------------
    @property
    def all_instances(self) -> list[FmuInstance]:
        return self.instances + [vi for _, vi in self.vehicles]

    def enter_initialization(self, t0: float) -> None:
        for inst in self.all_instances:
            inst.checked("enterInitializationMode", lambda: inst.enter_initialization(t0))

    def exit_initialization(self) -> None:
        for inst in self.all_instances:
            inst.checked("exitInitializationMode", inst.exit_initialization)

    def terminate(self) -> None:
        for inst in self.all_instances:
            inst.release_state()
            inst.checked("terminate", inst.terminate)

    @property
    def fmu_time(self) -> float:
        return sum(inst.step_time for inst in self.all_instances)

    def close(self) -> None:
        for inst in self.all_instances:
            try:
                inst.free()
            except Exception:
                pass
