"""Newmark time-integration coefficients (shared by the catenary and pantograph integrators).

The displacement form is used: the effective matrix is ``a0*M + a1*C + K`` and the history
terms are ``M(a0 q + a2 v + a3 a) + C(a1 q + a4 v + a5 a)``.  beta = 1/4, gamma = 1/2 is the
unconditionally stable average-acceleration (trapezoidal) rule, which conserves the energy of
an undamped linear system exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NewmarkCoefficients:
    h: float
    beta: float
    gamma: float
    a0: float
    a1: float
    a2: float
    a3: float
    a4: float
    a5: float


def coefficients(h: float, beta: float = 0.25, gamma: float = 0.5) -> NewmarkCoefficients:
    """Coefficients of the displacement-form Newmark scheme for step ``h``."""
    if not (h > 0.0):
        raise ValueError(f"Newmark step h must be > 0, got {h!r}")
    if not (0.0 < beta <= 0.5) or not (0.0 <= gamma <= 1.0):
        raise ValueError(f"Newmark beta in (0, 0.5], gamma in [0, 1] required, got {beta!r}, {gamma!r}")
    return NewmarkCoefficients(
        h=h, beta=beta, gamma=gamma,
        a0=1.0 / (beta * h * h),
        a1=gamma / (beta * h),
        a2=1.0 / (beta * h),
        a3=1.0 / (2.0 * beta) - 1.0,
        a4=gamma / beta - 1.0,
        a5=h * (gamma / (2.0 * beta) - 1.0),
    )


def update(c: NewmarkCoefficients, q_new, q, v, a):
    """Velocity and acceleration at the end of a step, from the new displacement."""
    a_new = c.a0 * (q_new - q) - c.a2 * v - c.a3 * a
    v_new = v + c.h * ((1.0 - c.gamma) * a + c.gamma * a_new)
    return v_new, a_new


def static_coefficients() -> NewmarkCoefficients:
    """Coefficients that turn the effective system into the static one (a0 = a1 = 0)."""
    return NewmarkCoefficients(h=np.inf, beta=0.25, gamma=0.5,
                               a0=0.0, a1=0.0, a2=0.0, a3=0.0, a4=0.0, a5=0.0)


def stable_step(options, omega_max: float) -> float:
    """The largest stable Newmark step on a mesh whose highest frequency is ``omega_max`` (any
    ``options`` with ``beta`` and ``gamma``, e.g. ``catenary_model.options.SolverOptions``): with
    β < γ/2 (e.g. Fox–Goodwin, β = 1/12) the scheme is only conditionally stable — undamped,
    ω h ≤ 1/√(γ/2 − β) (√6 for Fox–Goodwin; Rayleigh damping does not change the bound at
    γ = 1/2); β ≥ γ/2 ≥ 1/4 (the trapezoidal rule): inf.  Here, not in the solver, so that the
    scenario gate can check a step without importing the solver (scipy)."""
    import math
    if options.beta >= 0.5 * options.gamma:
        return math.inf
    return 1.0 / math.sqrt(0.5 * options.gamma - options.beta) / omega_max
