"""Monolithic pantograph–catenary simulation: catenary and pantographs in one Newmark step.

Each step, for the current dropper state (MI or MK iteration, ``solver.solve_step``), the
catenary response is ``u = u0 + A F`` (A: responses to unit forces at the contact points)
and each pantograph's head is ``z_J = p_J − w_J F_J``.  The unilateral contact
``F_J = max(0, F_static + k_s (z_J − N_Jᵀu) + c_s (ż_J − N_Jᵀu̇))`` is then a small linear
complementarity problem in the P contact forces, solved exactly by an active-set loop.
So the coupling is exact (no splitting error) and the pantograph DOFs never enter the
banded catenary matrix.

The simulation starts from the static equilibrium with the pantographs on the section
pressing (droppers may already be slack there), so the only start-up transient is the
pantograph beginning to move; a pantograph that is not yet on the section waits in its
reference equilibrium and enters at the anchored end, where the wire cannot move.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from pantograph_model.design import PantographDesign
from pantograph_model.model import matrices as pantograph_matrices

from numerics import defaults as D
from .discretise import CatenarySystem
from numerics.kinematics import Motion, end_time, on_line
from numerics.run_result import Recording, RunResult
from numerics.newmark import NewmarkCoefficients, coefficients, static_coefficients, update
from .solver import CatenaryIntegrator, SolverError, SolverOptions, solve_step


@dataclass(frozen=True)
class PantographRun:
    """A pantograph on the line: x(t) = x0 + speed·t, or along a speed profile ((t, v) pairs,
    see ``kinematics.Motion``); x0 < 0: it enters later."""
    design: PantographDesign
    x0: float
    speed: float
    speed_profile: tuple[tuple[float, float], ...] | None = None

    @property
    def motion(self) -> Motion:
        return Motion(self.x0, self.speed, self.speed_profile)


def _contact_lcp(g0: np.ndarray, Kw: np.ndarray) -> np.ndarray:
    """F ≥ 0 with F_J = max(0, g_J(F)), g(F) = g0 − Kw F (Kw: contact stiffness × compliance)."""
    P = len(g0)
    if P == 1:                      # one pantograph: the closed form of the same problem
        return np.array([g0[0] / (1.0 + Kw[0, 0]) if g0[0] > 0.0 else 0.0])
    active = g0 > 0.0
    for _ in range(2 ** P + 4):
        F = np.zeros(P)
        if active.any():
            idx = np.flatnonzero(active)
            F[idx] = np.linalg.solve(np.eye(len(idx)) + Kw[np.ix_(idx, idx)], g0[idx])
        g = g0 - Kw @ F
        new = np.where(active, F > 0.0, g > 0.0)
        if np.array_equal(new, active):
            return np.maximum(F, 0.0)
        active = new
    raise SolverError("contact active set did not settle")


class _Pantographs:
    """Newmark state of all pantographs (dense, a few DOFs each)."""

    def __init__(self, runs):
        self.runs = runs
        self.mats = [pantograph_matrices(r.design) for r in runs]
        self.z = [np.zeros(len(r.design.masses)) for r in runs]
        self.v = [np.zeros_like(z) for z in self.z]
        self.a = [np.zeros_like(z) for z in self.z]
        self._inv = {}
        self.speeds = [r.speed for r in runs]      # at the current step (aerodynamic force)

    def inverse(self, J, c: NewmarkCoefficients):
        key = (J, c.a0, c.a1)
        if key not in self._inv:
            M, C, K = self.mats[J]
            self._inv[key] = np.linalg.inv(c.a0 * M + c.a1 * C + K)
        return self._inv[key]

    def prediction(self, J, c: NewmarkCoefficients):
        """(z without contact force, z per unit contact force) for the step."""
        d = self.runs[J].design
        M, C, K = self.mats[J]
        r = (M @ (c.a0 * self.z[J] + c.a2 * self.v[J] + c.a3 * self.a[J])
             + C @ (c.a1 * self.z[J] + c.a4 * self.v[J] + c.a5 * self.a[J]))
        r[0] += d.static_force + d.aero_coefficient * self.speeds[J] ** 2
        Si = self.inverse(J, c)
        return Si @ r, -Si[:, 0]   # the contact force acts downward on the head (DOF 0)

    def reset(self, J):
        self.z[J][:] = 0.0; self.v[J][:] = 0.0; self.a[J][:] = 0.0

    def advance(self, c: NewmarkCoefficients, on, parts, static: bool = False):
        """The heads of the pantographs ``on`` the line after a step: z = z0 + zF·F_J (the
        step's prediction and compliance, the contact force found), v and a by Newmark."""
        for J in on:
            (z0, zF), F = parts[J]
            z_new = z0 + zF * F
            if static:
                self.z[J] = z_new
            else:
                self.v[J], self.a[J] = update(c, z_new, self.z[J], self.v[J], self.a[J])
                self.z[J] = z_new


def contact_step(system: CatenarySystem, cat: CatenaryIntegrator, pan: "_Pantographs", runs, on: list[int],
                 x_on: list[float], c: NewmarkCoefficients, rhs: np.ndarray, opts: SolverOptions,
                 wire_offset: np.ndarray | None = None, local_compliance: np.ndarray | None = None):
    """One Newmark step of the catenary with the pantographs ``on`` the line in contact at
    ``x_on`` (the system's abscissae): each head's prediction and compliance, the contact
    spring-damper with its history term, the unilateral contact solved exactly inside every
    dropper iteration.  A contact is a pantograph and one contact wire under it
    (``system.wires_at``: one, or two in an overlap, each with a contact spring of its own; the
    head carries their sum).  ``wire_offset`` (per pantograph on the line, m) is added to the wire
    displacement the contact spring sees and ``local_compliance`` (per pantograph on the line, m/N)
    replaces the system's static local compliance: the moving-load kernel's history part and its
    first tap (``_LocalDeflection``), taken like the static local deflection — its rate enters the
    contact damping only through the step's own compliance.  Returns (q, StepInfo, {J: ((z0, zF), F_J)});
    ``StepInfo.forces`` are per pantograph on the line, ``StepInfo.wire_forces`` per contact
    (``contacts``: (i, wire) pairs, i the index in ``on``)."""
    contacts = [(i, w) for i, x in enumerate(x_on) for w in system.wires_at(x)]
    ci = np.array([i for i, _ in contacts], int)
    single = len(contacts) == len(on)           # one wire under every head: as without overlaps
    Nmat = np.column_stack([system.wire_vector(x_on[i], w) for i, w in contacts])
    preds = {J: pan.prediction(J, c) for J in on}
    ks = np.array([runs[J].design.contact_stiffness for J in on])[ci]
    cs = np.array([runs[J].design.contact_damping for J in on])[ci]
    keff = ks + c.a1 * cs
    Fs = np.array([runs[J].design.static_force for J in on])[ci]
    p = np.array([preds[J][0][0] for J in on])[ci]
    wp = np.array([-preds[J][1][0] for J in on])[ci]       # head compliance (> 0)
    cb = (np.array([system.local_compliance(x_on[i], w) for i, w in contacts]) if local_compliance is None
          else np.asarray(local_compliance, float)[ci])
    # history part of the relative velocity for contact damping
    w_n = Nmat.T @ cat.q; wv_n = Nmat.T @ cat.v; wa_n = Nmat.T @ cat.a
    zh_n = np.array([pan.z[J][0] for J in on])[ci]; vh_n = np.array([pan.v[J][0] for J in on])[ci]
    ah_n = np.array([pan.a[J][0] for J in on])[ci]
    hist = -c.a1 * (zh_n - w_n) - c.a4 * (vh_n - wv_n) - c.a5 * (ah_n - wa_n)
    # a contact-wire irregularity (or a wire rising out of running in an overlap): the wire under
    # the head is higher by h(x) than its displacement from the static state (docs/physics.md §14)
    h_built = None if system.wire_height is None else np.array([system.height_at(x_on[i], w) for i, w in contacts])
    head = np.diag(wp + cb)
    if not single:                  # two springs on one head: each sees the other's force on it
        head = head + wp[:, None] * ((ci[:, None] == ci[None, :]) & ~np.eye(len(ci), dtype=bool))
    off = None if wire_offset is None else np.asarray(wire_offset, float)[ci]

    def interface(u0, A):
        w0 = Nmat.T @ u0
        G = Nmat.T @ A
        g0 = Fs + keff * (p - w0) + cs * hist
        if off is not None:
            g0 = g0 - keff * off
        if h_built is not None:          # the built height change under the head (no rate: the gate
            g0 = g0 - ks * h_built       # refuses contact damping with an irregularity)
        Kw = keff[:, None] * (head + G)
        return _contact_lcp(g0, Kw)

    q, info = solve_step(cat.factors(c), opts, rhs, Nmat, interface)
    info.wire_forces = info.forces
    if not single:                  # the head carries the sum of its contacts
        info.forces = np.bincount(ci, weights=info.wire_forces, minlength=len(on))
    info.contacts = contacts
    return q, info, {J: (preds[J], info.forces[i]) for i, J in enumerate(on)}


class _LocalDeflection:
    """The moving-load local deflection under each pantograph (``system.contact_kernel``):
    z_J,n = Σ_k g_J,k F_J,n−k.  ``past[J, m]`` is F_J at the step m before the last one (0 where
    the pantograph was off the line); the C kernel keeps the same history (fmu_src/catenary/
    contact_kernel.c); the two agree to round-off (the order of the sums differs)."""

    def __init__(self, system: CatenarySystem, P: int, h: float):
        g = system.contact_kernel
        if g is None:
            raise ValueError("local_deflection = 'moving-load' but the system has no kernel: make it with "
                             "catenary_model.moving_contact.with_contact_kernel(system, speeds, h)")
        if g.shape[0] != P:
            raise ValueError(f"the system's moving-load kernel is for {g.shape[0]} pantographs, the run has {P}")
        if system.contact_kernel_step != h:
            raise ValueError(f"the system's moving-load kernel is sampled at h = {system.contact_kernel_step!r} s; "
                             f"the run steps with h = {h!r} s (make the kernel for this step)")
        self.g = np.asarray(g, float)
        self.past = np.zeros_like(self.g)

    def coming(self, on, weights):
        """(the first taps, the history part) for the coming step of the pantographs ``on``, each
        times its ``CatenarySystem.kernel_weight`` at the step's position."""
        w = np.asarray(weights, float)
        return w * self.g[on, 0], w * np.einsum("jk,jk->j", self.g[on, 1:], self.past[on, :-1])

    def after(self, J, force, weight):
        """The local deflection of pantograph J after the step just recorded with ``force``."""
        return weight * float(self.g[J, 0] * force + self.g[J, 1:] @ self.past[J, 1:])

    def step_terms(self, system: CatenarySystem, on, x_on, static: bool = False) -> dict:
        """``contact_step``'s ``wire_offset`` and ``local_compliance`` for the coming step of the
        pantographs ``on`` at ``x_on`` (the system's abscissae); the static state: the kernel's
        sum, no history part."""
        w = [system.kernel_weight(x) for x in x_on]
        cb, r = (np.asarray(w) * self.g[on].sum(axis=1), np.zeros(len(on))) if static else self.coming(on, w)
        return {"wire_offset": r, "local_compliance": cb}

    def fill(self, on, forces):
        """The static state: the same force for ever before."""
        self.past[:] = 0.0
        self.past[on, :] = np.asarray(forces, float)[:, None]

    def push(self, on, forces):
        self.past[:, 1:] = self.past[:, :-1].copy()
        self.past[:, 0] = 0.0
        self.past[on, 0] = np.asarray(forces, float)


def wire_under_head(system: CatenarySystem, q: np.ndarray, x: float, i: int, info) -> tuple[float, float]:
    """(the contact-wire height under head ``i`` of the step's ``on`` — its displacement, local
    deflection and built height —, the force on the later section's wire) on a line with
    overlaps: where two wires run side by side, the wire that carries more of the force (the
    lower one when neither touches); elsewhere the one wire and 0 N."""
    mine = [(w, float(info.wire_forces[c])) for c, (ic, w) in enumerate(info.contacts or ()) if ic == i]
    best = None
    for w, F in mine:
        z = float(system.wire_vector(x, w) @ q) + system.local_compliance(x, w) * F + system.height_at(x, w)
        if best is None or F > best[0] or (F == best[0] and z < best[1]):
            best = (F, z)
    split = mine[-1][1] if len(mine) > 1 else 0.0      # contacts run in the order of the sections
    return (best[1] if best is not None else float("nan")), split


def simulate(system: CatenarySystem, pantographs, options: SolverOptions = SolverOptions(),
             t_end: float | None = None, extra_time: float = 0.0, progress=None) -> RunResult:
    """Run the pantographs over the section.  Default end (``numerics.kinematics.end_time``):
    the last pantograph reaches the end of the section; ``extra_time`` adds free vibration."""
    runs = tuple(pantographs)
    P = len(runs)
    x_lo, x_hi = system.x_range
    if t_end is None:
        t_end = end_time([r.motion for r in runs], x_hi, extra_time)
    h = options.h
    nt = int(round(t_end / h)) + 1
    cat = CatenaryIntegrator(system, options)
    pan = _Pantographs(runs)
    motions = [r.motion for r in runs]

    # a line with overlaps: the force on the later section's wire where two run side by side
    split = hasattr(system, "parts")
    rec = series_recording(nt, P, len(system.support_x), h,
                           extra={"force_split": (P, float, np.nan)} if split else None)
    b = rec.buf

    local = _LocalDeflection(system, P, h) if system.design.local_deflection == D.MOVING_LOAD else None

    def coupled(c: NewmarkCoefficients, t: float, rhs: np.ndarray, opts: SolverOptions, static: bool = False):
        xs = np.array([m.position(t) for m in motions])
        pan.speeds = [m.speed_at(t) for m in motions]
        on = [int(j) for j in np.flatnonzero(on_line(xs, x_lo, x_hi))]
        for J in range(P):
            if J not in on:
                pan.reset(J)
        if not on:
            q, info = solve_step(cat.factors(c), opts, rhs)
            return q, info, xs, on, {}
        extra = {} if local is None else local.step_terms(system, on, [xs[J] for J in on], static)
        q, info, parts = contact_step(system, cat, pan, runs, on, [xs[J] for J in on], c, rhs, opts, **extra)
        return q, info, xs, on, parts

    def record(n, xs, on, forces, iterations=0, info=None):
        k = rec.col(n)
        b["x"][:, k] = xs
        for i, J in enumerate(on):
            b["force"][J, k] = forces[i]
            b["z_head"][J, k] = pan.z[J][0]
            if split:
                b["z_wire"][J, k], b["force_split"][J, k] = wire_under_head(system, cat.q, xs[J], i, info)
                continue
            b["z_wire"][J, k] = float(system.wire_vector(xs[J]) @ cat.q) + (
                local.after(J, forces[i], system.kernel_weight(xs[J])) if local is not None
                else system.local_compliance(xs[J]) * forces[i])
            if system.wire_height is not None:
                b["z_wire"][J, k] += system.height_at(xs[J])
        b["uplift"][:, k] = cat.support_uplift()
        b["slack_count"][0, k] = int(cat.slack.sum())
        b["iterations"][0, k] = iterations

    wall0 = time.perf_counter()
    # static equilibrium at t = 0 with the pantographs on the section pressing
    sc = static_coefficients()
    q, info, xs, on, parts = coupled(sc, 0.0, np.zeros(system.n_dof), replace(options, algorithm="MK"), static=True)
    cat.q = q; cat.slack = info.slack
    pan.advance(sc, on, parts, static=True)
    if local is not None:
        local.fill(on, info.forces)
    record(0, xs, on, info.forces, info=info)

    c = coefficients(h, options.beta, options.gamma)
    for n in range(1, nt):
        t = n * h
        try:
            q, info, xs, on, parts = coupled(c, t, cat.history(c), options)
        except SolverError as e:
            raise SolverError(f"t = {t:.4f} s: {e}") from None
        cat.advance(c, q)
        cat.slack = info.slack
        pan.advance(c, on, parts)
        if local is not None:
            local.push(on, info.forces)
        record(n, xs, on, info.forces, info.iterations, info)
        if progress is not None and n % 100 == 0:
            progress(t, t_end, time.perf_counter() - wall0)
    wall = time.perf_counter() - wall0
    r = series_result(rec, nt, wall, support_x=system.support_x,
                      details={"options": options, "system": system, "pantographs": runs})
    if split:
        r.force_split = rec.store.array("force_split") if rec.store is not None else rec.buf["force_split"]
    return r


def series_recording(nt: int, P: int, S: int, h: float, extra: dict | None = None) -> Recording:
    """The monolithic runs' series (in memory, or streamed to disk for a long run:
    ``numerics.run_result``); the time t_n = n·h is added chunk by chunk when streamed."""
    fields = {"x": (P, float, 0.0), "force": (P, float, np.nan), "z_head": (P, float, 0.0),
              "z_wire": (P, float, np.nan), "uplift": (S, float, 0.0), "iterations": (1, int, 0),
              "slack_count": (1, int, 0), **(extra or {})}
    rec = Recording(nt, fields)
    if rec.store is not None:
        rec.store.add("t", 1, float)
        rec.on_flush = lambda n0, k, buf: rec.store.write("t", n0, (np.arange(n0, n0 + k) * h)[None])
    return rec


def series_result(rec: Recording, nt: int, wall: float, support_x, details: dict) -> RunResult:
    """The RunResult of a monolithic recording (the last step recorded: nt − 1)."""
    o = rec.finish(nt - 1)
    h = details["options"].h
    t = rec.store.array("t")[0] if rec.store is not None else np.arange(nt) * h
    return RunResult(mode="monolithic", t=t, x=o["x"], force=o["force"], z_head=o["z_head"],
                     z_wire=o["z_wire"], uplift=o["uplift"], support_x=support_x, iterations=o["iterations"][0],
                     wall_time=wall, slack_count=o["slack_count"][0], details=details, store=rec.store)
