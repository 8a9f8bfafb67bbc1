"""The coupling schemes of the master, one file each, all on ``cosim.exchange.CoupledFmus``.

A scheme is a class with a ``name``, ``speed_at_step_end`` (whether a profiled speed input
is set at the end of the step or at its start) and ``step(fmus, s) -> evaluations``: it
advances every FMU from ``s.t0`` to ``s.t1``.  A new scheme is a new file registered here.
"""
from __future__ import annotations

from dataclasses import dataclass

from numerics.defaults import COUPLINGS


@dataclass(slots=True)
class StepContext:
    t0: float
    t1: float
    H: float                 # this step's size (t1 − t0 on libcosim's ns clock)
    x0: list[float]          # pantograph positions at t0 and t1
    x1: list[float]
    F_now: list[float]       # contact forces at t0 and at the step before
    F_prev: list[float]


def make_scheme(name: str, tolerance: float, max_iterations: int):
    from .compliance import Compliance
    from .gauss_seidel import GaussSeidel
    from .iterative import Iterative
    from .jacobi import Jacobi
    schemes = {"jacobi": Jacobi, "gauss-seidel": GaussSeidel, "iterative": Iterative,
               "compliance": Compliance}
    assert set(schemes) == set(COUPLINGS)
    if name not in schemes:
        raise ValueError(f"coupling {name!r} is not one of {list(COUPLINGS)}")
    return schemes[name](tolerance, max_iterations)
