"""Newmark integration of the catenary with bilinear droppers (MI or MK), the readable
reference of the C kernel (``fmu_src/catenary``): same system, same iteration, same
convergence tests (docs/architecture.md, "Step algorithm").

``CatenaryIntegrator`` advances the catenary alone under prescribed forces at given points
(what the catenary FMU does).  ``solve_step`` is also used by ``catenary_model.monolithic``,
which couples pantographs through an *interface*: an object that, given the catenary
response ``u0`` without contact forces and the responses ``A`` to unit forces at the contact
points, returns the contact forces.  The contact is then solved exactly inside every
dropper iteration, for MI and MK alike.
"""
from __future__ import annotations


from dataclasses import dataclass, replace

import numpy as np

from . import banded
from .discretise import CatenarySystem
from .droppers import DropperSet
from .options import SolverOptions
from numerics.newmark import NewmarkCoefficients, coefficients, stable_step, static_coefficients, update


class SolverError(RuntimeError):
    """The non-linear solution of a step failed (not converged, non-finite values)."""


class _Factors:
    """Factorisations of the effective matrix for one set of Newmark coefficients: the
    linear one, and the last slack-corrected one (cached by its slack set)."""

    def __init__(self, system: CatenarySystem, droppers: DropperSet, c: NewmarkCoefficients):
        self.system = system
        self.droppers = droppers
        self.S_lin = c.a0 * system.M + c.a1 * system.C + system.K
        self.lin = banded.BandedFactor(self.S_lin, system.ea_coefficient, system.ea_vector)
        self._key = None
        self._corr = None

    def corrected(self, mask: np.ndarray) -> banded.BandedFactor:
        if not mask.any():
            return self.lin
        key = mask.tobytes()
        if key != self._key:
            ab = self.droppers.corrected_band(self.S_lin, mask)
            self._corr = banded.BandedFactor(ab, self.system.ea_coefficient, self.system.ea_vector)
            self._key = key
        return self._corr


@dataclass
class StepInfo:
    iterations: int
    slack: np.ndarray
    forces: np.ndarray
    # a step with contact (monolithic.contact_step): the force of each contact (a pantograph
    # and one wire under it) and those (index in ``on``, wire) pairs
    wire_forces: np.ndarray | None = None
    contacts: list | None = None


def solve_step(factors: _Factors, options: SolverOptions, rhs: np.ndarray,
               unit_loads: np.ndarray | None = None, interface=None) -> tuple[np.ndarray, StepInfo]:
    """Solve the effective equation of one step for the new displacement.

    ``unit_loads`` (N × P) are the load vectors N(x_J) of unit contact forces and
    ``interface(u0, A) -> F`` gives the contact forces; without them ``rhs`` already holds
    every external load.
    """
    dr = factors.droppers
    n = len(rhs)
    P = 0 if unit_loads is None else unit_loads.shape[1]
    F = np.zeros(P)

    def with_contact(fac, r, A=None):
        if P == 0:
            return fac.solve(r), None
        if A is None:
            sol = fac.solve(np.column_stack([r, unit_loads]))
            u0, A = sol[:, 0], sol[:, 1:]
        else:
            u0 = fac.solve(r)
        return u0, A

    if options.algorithm == "MK":
        mask = np.zeros(len(dr.k), bool)     # first iteration: linearised (no slack dropper)
        for it in range(1, options.max_iterations + 1):
            fac = factors.corrected(mask)
            u0, A = with_contact(fac, rhs + dr.constant_load(mask, n))
            if P:
                F = interface(u0, A)
                q = u0 + A @ F
            else:
                q = u0
            new = dr.slack(q)
            if np.array_equal(new, mask):
                return q, StepInfo(it, mask, F)
            mask = new
        raise SolverError(f"MK: slack set not settled after {options.max_iterations} iterations "
                          f"({int(mask.sum())} slack droppers)")

    # MI: the linear factor only; compensating forces iterated on the right-hand side
    fac = factors.lin
    A = None
    f_nl = np.zeros(n)
    q_prev = None
    for it in range(1, options.max_iterations + 1):
        u0, A = with_contact(fac, rhs + f_nl, A)
        if P:
            F = interface(u0, A)
            q = u0 + A @ F
        else:
            q = u0
        f_nl, mask = dr.compensating_forces(q, n)
        if q_prev is None:
            if not mask.any():
                return q, StepInfo(it, mask, F)
        elif np.max(np.abs(q - q_prev)) <= options.tol:
            return q, StepInfo(it, mask, F)
        q_prev = q
    raise SolverError(f"MI: not converged to {options.tol:g} m after {options.max_iterations} iterations")


def largest_frequency(system: CatenarySystem) -> float:
    """ω_max [rad/s] of the assembled catenary (K with the EA rank-1 term, M; droppers at their
    tensile stiffness, the stiffest state): ARPACK's largest generalised eigenvalue."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    def full(ab):
        n, b = ab.shape[1], ab.shape[0] - 1
        L = sp.diags([ab[d, :n - d] for d in range(b + 1)], [-d for d in range(b + 1)], shape=(n, n))
        return (L + sp.triu(L.T, 1)).tocsc()

    K, M = full(system.K), full(system.M)
    n = system.n_dof
    c = np.atleast_1d(np.asarray(system.ea_coefficient, float))     # k terms on a window over k sections
    G = np.asarray(system.ea_vector, float).reshape(n, len(c))
    A = spl.LinearOperator((n, n), matvec=lambda x: K @ x + G @ (c * (G.T @ x)), dtype=float)
    Minv = spl.LinearOperator((n, n), matvec=spl.factorized(M), dtype=float)
    lam = spl.eigsh(A, k=1, M=M, Minv=Minv, which="LA", return_eigenvectors=False, tol=1e-6)[0]
    return float(np.sqrt(lam))


def check_stability(system: CatenarySystem, options: SolverOptions) -> None:
    """Raises ``SolverError`` with the largest stable step when h exceeds it (``stable_step``)."""
    if options.beta >= 0.5 * options.gamma:
        return
    w = largest_frequency(system)
    h_max = stable_step(options, w)
    if options.h > h_max:
        limit = w * h_max
        raise SolverError(f"Newmark beta = {options.beta:g}, gamma = {options.gamma:g} is unstable at h = "
                          f"{options.h:g} s on this mesh: omega_max h = {w * options.h:.3f} > {limit:.3f} "
                          f"(omega_max = {w:.1f} rad/s); use h <= {h_max:.4g} s or beta >= gamma/2")


class CatenaryIntegrator:
    """The catenary alone under prescribed contact forces F_J at points x_J (upward, N)."""

    def __init__(self, system: CatenarySystem, options: SolverOptions = SolverOptions()):
        check_stability(system, options)
        self.system = system
        self.options = options
        dr = system.design.droppers
        self.droppers = DropperSet(system.dropper_dof_m, system.dropper_dof_c, system.dropper_k,
                                   system.dropper_R0, dr.kappa, dr.law)
        self.coeffs = coefficients(options.h, options.beta, options.gamma)
        self._factors = {}
        n = system.n_dof
        self.q = np.zeros(n)
        self.v = np.zeros(n)
        self.a = np.zeros(n)
        self.t = 0.0
        self.last_iterations = 0
        self.slack = np.zeros(len(system.dropper_k), bool)

    def factors(self, c: NewmarkCoefficients) -> _Factors:
        key = (c.a0, c.a1)
        if key not in self._factors:
            self._factors[key] = _Factors(self.system, self.droppers, c)
        return self._factors[key]

    def load_vector(self, forces, positions) -> np.ndarray:
        f = np.zeros(self.system.n_dof)
        for F, x in zip(forces, positions):
            f += F * self.system.wire_vector(x)
        return f

    def static(self, forces=(), positions=()):
        """Static equilibrium under the given loads (the MK iteration with a0 = a1 = 0)."""
        opts = replace(self.options, algorithm="MK")
        q, info = solve_step(self.factors(static_coefficients()), opts, self.load_vector(forces, positions))
        self.q, self.v, self.a = q, np.zeros_like(q), np.zeros_like(q)
        self.slack = info.slack
        self.last_iterations = info.iterations
        return info

    def history(self, c: NewmarkCoefficients) -> np.ndarray:
        s = self.system
        return (banded.matvec(s.M, c.a0 * self.q + c.a2 * self.v + c.a3 * self.a)
                + banded.matvec(s.C, c.a1 * self.q + c.a4 * self.v + c.a5 * self.a))

    def advance(self, c: NewmarkCoefficients, q_new: np.ndarray):
        self.v, self.a = update(c, q_new, self.q, self.v, self.a)
        self.q = q_new
        self.t += c.h

    def step(self, dt: float, forces=(), positions=()) -> int:
        """Advance by dt in sub-steps of h (a shorter last one if dt is not a multiple)."""
        f = self.load_vector(forces, positions)
        h = self.options.h
        n_full = int(np.floor(dt / h + 1e-9))
        rest = dt - n_full * h
        steps = [self.coeffs] * n_full
        if rest > 1e-9 * h:
            steps.append(coefficients(rest, self.options.beta, self.options.gamma))
        worst = 0
        for c in steps:
            q, info = solve_step(self.factors(c), self.options, f + self.history(c))
            self.advance(c, q)
            self.slack = info.slack
            worst = max(worst, info.iterations)
        self.last_iterations = worst
        return worst

    def wire_displacement(self, x: float, force: float = 0.0) -> tuple[float, float]:
        """Contact-wire displacement and velocity at x; ``force`` is the load applied there
        (its local deflection, ``CatenarySystem.local_compliance``, is included)."""
        dofs, w = self.system.wire_interpolation(x)
        z = sum(wi * self.q[d] for d, wi in zip(dofs, w) if d >= 0) + self.system.local_compliance(x) * force
        v = sum(wi * self.v[d] for d, wi in zip(dofs, w) if d >= 0)
        return float(z), float(v)

    def support_uplift(self) -> np.ndarray:
        d = self.system.support_dof_c
        return np.where(d >= 0, self.q[np.maximum(d, 0)], 0.0)     # a fixed support does not move
