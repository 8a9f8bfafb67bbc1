"""Gauss–Seidel: the pantographs first (wire state at t_n), then the catenary with their new
forces and positions at t_{n+1}."""
from __future__ import annotations


class GaussSeidel:
    name = "gauss-seidel"
    speed_at_step_end = True

    def __init__(self, tolerance: float = 0.0, max_iterations: int = 1):
        pass

    def step(self, fmus, s) -> int:
        z, v = fmus.wire(s.t0)
        fmus.set_pantograph_inputs(z, v, s.x0, s.t0)
        fmus.step_pantographs(s.t0, s.H)
        F_new = fmus.pantograph_forces(s.t1)
        fmus.set_catenary_inputs(F_new, s.x1, s.t0)
        fmus.step_catenary(s.t0, s.H)
        return 1
