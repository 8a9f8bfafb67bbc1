"""Static elasticity of a catenary: the contact wire's static uplift per unit upward force,
along a span (the catenary designer's first check; issue 22).

For each point x the static equilibrium under an upward force F at x is solved on the
model's own stiffness — the assembled K (wires, droppers, steady arms, supports, stitch
wires) with the messenger's EA term — by the MK iteration of ``solver.CatenaryIntegrator``:
droppers compressed beyond their static tension go slack (κk, the design's law), so the
elasticity at F is the secant one, e(x) = z(x)/F, where the droppers' non-linearity acts.
Between two nodes the string's exact local deflection a·b/(T·l) is added (the nodal values
of linear string elements are exact; the deflection between them is this term), whatever
the design's dynamic ``local_deflection`` is; at element nodes it is zero.

The non-uniformity is u = (e_max − e_min)/(e_max + e_min), in %.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .discretise import CatenarySystem
from .options import SolverOptions
from .solver import CatenaryIntegrator

DEFAULT_FORCE = 100.0      # N, the usual static test force of an elasticity curve


@dataclass(frozen=True)
class Elasticity:
    x: np.ndarray               # [m] points along the section
    elasticity: np.ndarray      # [m/N] static uplift per unit force at each point
    slack: np.ndarray           # number of slack droppers at each point
    force: float                # [N]

    @property
    def e_max(self) -> float:
        return float(np.max(self.elasticity))

    @property
    def e_min(self) -> float:
        return float(np.min(self.elasticity))

    @property
    def uniformity_percent(self) -> float:
        """(e_max − e_min)/(e_max + e_min) in % (0: uniform)."""
        s = self.e_max + self.e_min
        return float(100.0 * (self.e_max - self.e_min) / s) if s > 0 else 0.0


def span_points(system: CatenarySystem, span: int, step: float | None = None) -> np.ndarray:
    """The points of span ``span`` (0-based): every element node from support to support, or
    every ``step`` m from the left support (the right support included)."""
    sup = np.asarray(system.statics.mesh.x[system.statics.mesh.support_nodes], float)
    a, b = float(sup[span]), float(sup[span + 1])
    if step is None:
        xs = system.wire_x
        return xs[(xs >= a - 1e-9) & (xs <= b + 1e-9)].copy()
    n = int(np.floor((b - a) / step + 1e-9))
    pts = a + step * np.arange(n + 1)
    if b - pts[-1] > 1e-9:
        pts = np.append(pts, b)
    return pts


def local_string_compliance(system: CatenarySystem, x: float) -> float:
    """a·b/(T·l) of the contact-wire element holding x (zero at its nodes)."""
    xs = system.wire_x
    e = system._element(x)
    a, b = x - xs[e], xs[e + 1] - x
    if a <= 0.0 or b <= 0.0:
        return 0.0
    return a * b / (system.design.contact_wire.tension * (a + b))


def elasticity(system: CatenarySystem, points, force: float = DEFAULT_FORCE,
               options: SolverOptions | None = None) -> Elasticity:
    """The static elasticity at each of ``points`` under an upward ``force`` [N] there."""
    if not force > 0.0:
        raise ValueError(f"force must be > 0 N, got {force!r}")
    # the static solve uses neither the step nor β, γ (a0 = a1 = 0): the trapezoidal rule keeps
    # the integrator from checking a conditional stability that does not concern it
    opts = replace(options or SolverOptions(), algorithm="MK", beta=0.25, gamma=0.5)
    integ = CatenaryIntegrator(system, opts)
    pts = np.asarray(points, float)
    e = np.zeros(len(pts))
    slack = np.zeros(len(pts), int)
    for i, x in enumerate(pts):
        info = integ.static([force], [float(x)])
        dofs, w = system.wire_interpolation(float(x))
        z = sum(wi * integ.q[d] for d, wi in zip(dofs, w) if d >= 0)
        z += local_string_compliance(system, float(x)) * force
        e[i] = z / force
        slack[i] = int(np.count_nonzero(info.slack))
    return Elasticity(x=pts, elasticity=e, slack=slack, force=float(force))
