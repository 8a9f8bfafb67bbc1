"""Pantograph design data: a chain of lumped masses on springs and dampers.

Index convention (docs/architecture.md, "Pantograph model"): mass 0 is the head (top),
mass n-1 the lowest (frame).  Spring/damper i (i = 0 .. n-2) joins mass i and mass i+1;
spring/damper n-1 joins the lowest mass to the base (vehicle roof).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["PantographDesign", "en50318_pantograph"]


def _check_finite(field: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{field} = {value!r}: must be a finite number")


@dataclass(frozen=True)
class PantographDesign:
    """A lumped-mass pantograph.

    masses        [kg]    masses[0] = head, masses[-1] = lowest (frame)
    stiffnesses   [N/m]   stiffnesses[i] joins mass i and i+1; the last joins the frame to the base
    dampings      [N s/m] same layout as stiffnesses
    static_force  [N]     static uplift force (the preload pressing the head on the wire)
    aero_coefficient [N s^2/m^2]  F_aero = aero_coefficient * speed^2, applied at the head
    contact_stiffness [N/m], contact_damping [N s/m]: the unilateral contact spring/damper
    """

    name: str
    masses: tuple[float, ...]
    stiffnesses: tuple[float, ...]
    dampings: tuple[float, ...]
    static_force: float
    aero_coefficient: float = 0.0
    contact_stiffness: float = 50e3
    contact_damping: float = 0.0

    def __post_init__(self) -> None:
        # Accept lists etc. but store tuples of floats, so the design stays hashable/frozen.
        for field in ("masses", "stiffnesses", "dampings"):
            try:
                values = tuple(float(v) for v in getattr(self, field))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{field} = {getattr(self, field)!r}: must be a sequence of numbers") from exc
            object.__setattr__(self, field, values)
        n = len(self.masses)
        if n < 1:
            raise ValueError(f"masses = {self.masses!r}: at least one mass is required (allowed: length >= 1)")
        for field in ("stiffnesses", "dampings"):
            if len(getattr(self, field)) != n:
                raise ValueError(
                    f"{field} = {getattr(self, field)!r}: length {len(getattr(self, field))} "
                    f"must equal len(masses) = {n}")
        for i, m in enumerate(self.masses):
            _check_finite(f"masses[{i}]", m)
            if m <= 0.0:
                raise ValueError(f"masses[{i}] = {m!r}: must be > 0 kg")
        for field in ("stiffnesses", "dampings"):
            for i, value in enumerate(getattr(self, field)):
                _check_finite(f"{field}[{i}]", value)
                if value < 0.0:
                    raise ValueError(f"{field}[{i}] = {value!r}: must be >= 0")
        # The base spring is the only link to ground: without it K is singular and the
        # static equilibrium (and the no-contact step) has no unique solution.
        if self.stiffnesses[-1] <= 0.0:
            raise ValueError(
                f"stiffnesses[{n - 1}] = {self.stiffnesses[-1]!r}: the lowest (base) spring must be > 0 N/m "
                "so that the stiffness matrix is non-singular")
        for field in ("static_force", "aero_coefficient", "contact_stiffness", "contact_damping"):
            value = getattr(self, field)
            try:
                value = float(value)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{field} = {value!r}: must be a number") from exc
            object.__setattr__(self, field, value)
            _check_finite(field, value)
        if self.static_force < 0.0:
            raise ValueError(f"static_force = {self.static_force!r}: must be >= 0 N")
        if self.contact_stiffness <= 0.0:
            raise ValueError(f"contact_stiffness = {self.contact_stiffness!r}: must be > 0 N/m")
        if self.contact_damping < 0.0:
            raise ValueError(f"contact_damping = {self.contact_damping!r}: must be >= 0 N s/m")

    @property
    def n_masses(self) -> int:
        return len(self.masses)


def en50318_pantograph() -> PantographDesign:
    """The EN 50318 reference pantograph (2 masses), as in the droppers paper's Table 1."""
    return PantographDesign(
        name="EN 50318",
        masses=(7.2, 15.0),
        stiffnesses=(4200.0, 50.0),
        dampings=(10.0, 90.0),
        static_force=120.0,
        aero_coefficient=0.0,
        contact_stiffness=50e3,
        contact_damping=0.0,
    )
