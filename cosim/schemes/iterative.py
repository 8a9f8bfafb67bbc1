"""Iterative: per step, roll all FMUs back with get/setFMUstate and iterate on the contact
forces, F ↦ Pan(Cat(F)), by secant (quasi-Newton) steps per pantograph — the slope is measured
once by a finite difference and then updated from every iterate and carried over from step to
step — until |F_out − F| ≤ tolerance.  With H equal to the FMUs' internal step this is the
monolithic Newmark solution."""
from __future__ import annotations

import numpy as np

from ..host import CosimError


class Iterative:
    name = "iterative"
    speed_at_step_end = True

    def __init__(self, tolerance: float, max_iterations: int):
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.slope = None          # dR_J/dF_J, carried over steps
        self.on_slope = None       # the on-line set it was measured for

    def step(self, fmus, s) -> int:
        fmus.save(s.t0)
        on = np.array(fmus.on_line(s.x1))
        fresh = True

        def G(Fg):
            """One coupled step from the saved states with contact forces Fg."""
            nonlocal fresh
            if not fresh:
                fmus.restore(s.t0)
            fresh = False
            fmus.set_catenary_inputs(Fg, s.x1, s.t0)
            fmus.step_catenary(s.t0, s.H, rollback=True)
            z, v = fmus.wire(s.t1)
            fmus.set_pantograph_inputs(z, v, s.x1, s.t0)
            fmus.step_pantographs(s.t0, s.H, rollback=True)
            return np.where(on, fmus.pantograph_forces(s.t1), 0.0)

        # first guess: the forces extrapolated linearly from the last two steps
        Fg = np.where(on, 2.0 * np.asarray(s.F_now) - np.asarray(s.F_prev), 0.0)
        R = G(Fg) - Fg
        iters = 1
        while np.max(np.abs(R), initial=0.0) > self.tolerance:
            if iters >= self.max_iterations:
                raise CosimError(f"iterative coupling did not converge at t = {s.t1:.6g} s: "
                                 f"|F_out − F| = {np.max(np.abs(R)):.3g} N after {iters} iterations")
            if self.slope is None or not np.array_equal(on, self.on_slope):
                # dR_J/dF_J by one finite difference (all pantographs perturbed at once: they
                # are far apart, their cross-coupling within a step is negligible)
                d = np.where(on, 1e-3 * np.maximum(1.0, np.abs(Fg)), 0.0)
                R_d = G(Fg + d) - (Fg + d)
                iters += 1
                self.slope = np.where(on, (R_d - R) / np.where(on, d, 1.0), -1.0)
                self.on_slope = on
            F_try = Fg - R / self.slope
            R_try = G(F_try) - F_try
            iters += 1
            # secant update per pantograph: the slope drifts as the head moves along the wire
            # and jumps when a dropper or the contact changes state
            dF = F_try - Fg
            ok = np.abs(dF) > 1e-12 * np.maximum(1.0, np.abs(Fg))
            self.slope = np.where(ok, (R_try - R) / np.where(ok, dF, 1.0), self.slope)
            Fg, R = F_try, R_try
        return iters
