"""Co-simulation master on fmpy's low-level API: one catenary FMU, N pantograph FMUs.

Per communication step of size H the exchange of ``cosim.exchange.CoupledFmus`` is driven by
one of the coupling schemes in ``cosim.schemes`` (Jacobi, Gauss–Seidel, iterative, compliance); this
module owns the run around them: the initial coupled equilibrium, the time grid, the
pantographs' positions and speeds, the recording of the outputs.  FMU instances and unzip
folders are released on every exit path; an FMU error becomes a ``CosimError`` with the FMU's
log and the simulation time.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from numerics.defaults import COUPLING as D_COUPLING, COUPLING_TOLERANCE, COUPLINGS, MAX_COUPLING_ITERATIONS
from numerics.run_result import RunResult, chunk_steps, SeriesStore, streaming

from .exchange import CoupledFmus, PantographSpec, VehicleSpec
from .host import CosimError
from .schemes import StepContext, make_scheme

__all__ = ["run_cosim_fmus", "PantographSpec", "VehicleSpec", "CosimError"]


def _positions(motions, t) -> list[float]:
    return [m.position(t) for m in motions]


class _Recording:
    """The output series of a run.  Per step each FMU's output buffer is copied whole into a
    preallocated array (one row copy through a NumPy view of the buffer: no per-value
    conversion in the time loop); ``arrays`` cuts the result's series from them at the end.
    A long run (``numerics.run_result.streaming``) holds one chunk of steps: each full chunk is
    cut into the result's series, written to a ``SeriesStore`` and the buffers reused, so the
    recording does not grow with the simulated time."""

    def __init__(self, fmus: CoupledFmus, nt: int, support_x, line: bool, uplift_series: bool, t_of):
        self.fmus = fmus
        P = fmus.P
        self.nt, self.t_of = nt, t_of
        self.stream = streaming(nt)
        width = min(chunk_steps(), nt) if self.stream else nt
        self.width, self.n0 = width, 0
        # the exchange's output ports, read directly (fewer Python calls per step)
        self._cat, self._pans, self._iters = fmus._cat_out, fmus._pan_out, fmus._cat_iters
        # per step: the catenary's output buffer (z_wire_J, v_wire_J, then uplift_support_K or, on
        # a line, uplift_J_k and uplift_x_J_k) and each pantograph's (F_contact, z_head, x)
        self.cat = np.empty((width, self._cat.n))
        self.pan = np.empty((P, width, 3))
        self._copies = [(np.frombuffer(port.buf), rows)
                        for port, rows in zip([self._cat] + self._pans, [self.cat] + list(self.pan))]
        self.x = np.zeros((width, P))                 # the positions the steps were made for
        self.iterations = np.zeros(width, int)
        self.coupling_iterations = np.zeros(width, int)
        # a line: the uplift of the masts around the pantographs, found per step (FMU outputs
        # uplift_J_k, uplift_x_J_k), the largest per mast, the series if ``uplift_series``
        self.line = line
        self.support_x = np.asarray(support_x if support_x is not None else [], float)
        n_sup = len(self.support_x)
        self.uplift_max = np.zeros(n_sup) if line else None
        self.uplift_series = uplift_series
        self.uplift = np.zeros((n_sup if uplift_series else 0, width)) if line else None
        self.vehicles = bool(fmus.vehicles)
        if self.vehicles:
            self.F_base = np.full((P, width), np.nan)
            self.z_base = np.full((P, width), np.nan)
        self.store = None
        if self.stream:
            self.store = SeriesStore(nt)
            S = (n_sup if uplift_series else 0) if line else self._cat.n - 2 * P
            for name, rows, dt in (("t", 1, float), ("x", P, float), ("force", P, float), ("z_head", P, float),
                                   ("z_wire", P, float), ("uplift", S, float), ("iterations", 1, int),
                                   ("coupling_iterations", 1, int)) + ((("F_base", P, float), ("z_base", P, float))
                                                                      if self.vehicles else ()):
                self.store.add(name, rows, dt)

    def record(self, n: int, t: float, xs, coupling_iterations: int = 0) -> list[float]:
        """The outputs at step n (time t, the pantographs at xs); returns the contact forces."""
        fmus = self.fmus
        k = n - self.n0
        if k >= self.width:
            self._flush(k)
            self.n0, k = n, 0
        self._cat.get(t)
        F = [port.get(t)[0] for port in self._pans]
        for view, rows in self._copies:
            rows[k] = view
        self.x[k] = xs
        if n:
            self.iterations[k] = self._iters.get(t)[0]
            self.coupling_iterations[k] = coupling_iterations
        if self.line and len(self.support_x):
            self._masts(k)
        if self.vehicles:
            for J, fb in fmus.base_forces(t).items():
                self.F_base[J, k] = fb
            for J, zb in fmus.roof_displacements(t).items():
                self.z_base[J, k] = zb
        return F

    def _masts(self, k: int) -> None:
        P, sup = self.fmus.P, self.support_x
        n_sup, m = len(sup), 3 * P
        b = self.cat[k]
        u, ux = b[2 * P:2 * P + m], b[2 * P + m:2 * P + 2 * m]
        idx = np.searchsorted(sup, ux)
        ok = (idx < n_sup) & (sup[np.minimum(idx, n_sup - 1)] == ux)
        for i, v in zip(idx[ok], u[ok]):
            self.uplift_max[i] = max(self.uplift_max[i], v)
            if self.uplift_series:
                self.uplift[i, k] = v

    def _cut(self, k: int) -> dict:
        """The result's series of the first k buffered steps: (P, k) x, force and z_wire (NaN
        off the line), z_head; the uplift; the catenary's iterations; F_base, z_base with vehicles."""
        fmus, P = self.fmus, self.fmus.P
        x = self.x[:k].T
        on = (fmus.lo <= x) & (x < fmus.hi)
        out = {"x": x, "force": np.where(on, self.pan[:, :k, 0], np.nan), "z_head": self.pan[:, :k, 1],
               "z_wire": np.where(on, self.cat[:k, :P].T, np.nan),
               "uplift": self.uplift[:, :k] if self.line else self.cat[:k, 2 * P:].T,
               "iterations": self.iterations[:k], "coupling_iterations": self.coupling_iterations[:k]}
        if self.vehicles:
            out.update(F_base=self.F_base[:, :k], z_base=self.z_base[:, :k])
        return out

    def _flush(self, k: int) -> None:
        for name, v in self._cut(k).items():
            self.store.write(name, self.n0, v)
        self.store.write("t", self.n0, np.array([self.t_of(n) for n in range(self.n0, self.n0 + k)])[None])
        # buffers reused: what is written only at some steps starts again from its fill
        self.iterations[:] = 0
        self.coupling_iterations[:] = 0
        if self.line:
            self.uplift[:] = 0.0
        if self.vehicles:
            self.F_base[:] = np.nan
            self.z_base[:] = np.nan

    def arrays(self) -> dict:
        """The result's whole series (``_cut``), and the time t: in memory, or memory maps of
        the store."""
        if self.stream:
            self._flush(self.nt - self.n0)
            out = {name: self.store.array(name) for name in self.store.series}
            for name in ("t", "iterations", "coupling_iterations"):
                out[name] = out[name][0]
            return out
        out = {k: np.ascontiguousarray(v) for k, v in self._cut(self.nt).items()}
        out["t"] = np.array([self.t_of(n) for n in range(self.nt)])
        return out


def run_cosim_fmus(catenary_fmu: Path, pantograph_fmu: Path, pantographs: list[PantographSpec],
                   catenary_parameters: dict, t_end: float, communication_step: float,
                   coupling: str = D_COUPLING, section: tuple[float, float] | None = None,
                   support_x=None, tolerance: float = COUPLING_TOLERANCE,
                   max_iterations: int = MAX_COUPLING_ITERATIONS,
                   initial_equilibrium: bool = True, progress=None,
                   positions: str = "scenario", time_grid: str = "float",
                   vehicles: list[VehicleSpec | None] | None = None, line: bool = False,
                   uplift_series_masts: int = 50, init_rounds: int = 0) -> RunResult:
    """Run the coupled FMUs from t = 0 to t_end with communication step H.

    initial_equilibrium: True: iterate the coupled static equilibrium in initialization mode
        (catenary ↔ pantograph contact forces) before exitInitializationMode.  False: the
        initialisation of libcosim's fixed-step algorithm and of an FMU container — no
        coupling input is set in initialization mode, every input keeps its start value
        (F_contact_J = 0, z_wire = v_wire = 0, ...); each FMU leaves initialization from its own
        static state, and the first step gets the outputs after initialization (as every step).
    init_rounds: with initial_equilibrium=False, that many Jacobi transfers of every connection
        in initialization mode before exitInitializationMode (all outputs read, then all inputs
        set): libcosim's propagation of initial values, which makes as many rounds as the system
        has simulators (its fixed_step_algorithm); 0 (an FMU container, fmu-manipulation-toolbox)
        none.  It matters where an FMU's initial state depends on its inputs beyond the static
        contact at the anchor: the catenary's moving-load kernel fills its force history with
        the contact force it is initialized with.
    positions: "scenario": x_J = x0 + speed·t (the scenario's kinematics); "pantograph": x_J is
        the pantograph FMU's ``x`` output, as an SSP/libcosim system wires it (the FMU
        accumulates x += speed·H, which differs from x0 + speed·t by rounding).
    time_grid: "float": t_n = n·H, every step of size H.  "ns": libcosim's clock — times are
        integer nanoseconds, t_n = (n·H_ns)/1e9 as a double and each step has the size
        t_{n+1} − t_n, which differs from H by rounding (the pantograph FMU's Newmark
        coefficients and x see that difference; over a 7 s run it moves the contact force by
        ~1e-8 N against the float grid).
    vehicles: optional, one entry per pantograph (None: no vehicle): a vehicle FMU giving the
        pantograph's z_base, v_base and speed and taking its F_base (``cosim.exchange``),
        Jacobi-coupled whatever the scheme between catenary and pantographs: each step starts
        from both sides' outputs at t_n, the vehicles step after the scheme.  In
        initialization the pantographs get the vehicles' outputs before the equilibrium
        iteration and the vehicles the pantographs' F_base after it (initial_equilibrium=False:
        one exchange, as libcosim's propagation of initial values; the car body's initial
        state does not depend on F_base, so that is its fixed point).  A pantograph with a
        vehicle takes its speed input from the vehicle (at the start of each step, for every
        scheme); its PantographSpec still gives the positions of positions="scenario".  The
        result's details get "F_base" and "z_base" (P, nt; NaN for a pantograph without
        vehicle).  Without vehicles the run is unchanged.
    line: the catenary FMU is built for a line (moving window; ``support_x`` = the line's
        interior masts): it has the uplift outputs of the three masts around each pantograph
        (uplift_J_k, uplift_x_J_k) instead of one per support; the result's ``uplift_max``
        is the largest of them per mast over the run, ``uplift`` their time series (0 at a
        mast while no pantograph is near it) on a line of at most ``uplift_series_masts``
        interior masts, else 0 rows (as catenary_model.window.simulate_line).
    """
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling must be one of {list(COUPLINGS)}, got {coupling!r}")
    if positions not in ("scenario", "pantograph"):
        raise ValueError(f"positions must be scenario or pantograph, got {positions!r}")
    if init_rounds < 0:
        raise ValueError(f"init_rounds must be >= 0, got {init_rounds!r}")
    if time_grid not in ("float", "ns"):
        raise ValueError(f"time_grid must be float or ns, got {time_grid!r}")
    H = float(communication_step)
    nt = int(round(t_end / H)) + 1
    if time_grid == "float":
        def t_of(n):
            return n * H
    else:
        H_ns = int(round(H * 1e9))
        if H_ns < 1:
            raise ValueError(f"communication step {H!r} s is below 1 ns")

        def t_of(n):
            return float(n * H_ns) / 1e9
    scheme = make_scheme(coupling, tolerance, max_iterations)
    n_sup = len(support_x) if support_x is not None else 0
    fmus = None
    wall0 = time.perf_counter()
    try:
        fmus = CoupledFmus(catenary_fmu, pantograph_fmu, pantographs, catenary_parameters, section, n_sup,
                           vehicles, around_masts=3 if line else 0)
        has_vehicles = bool(fmus.vehicles)
        speeds = [float(p.speed) for p in pantographs]
        motions = [p.motion for p in pantographs]
        profiled = [J for J, p in enumerate(pantographs) if p.speed_profile is not None]

        # ---- initialisation: static equilibrium of the coupled system ------------------
        fmus.enter_initialization(0.0)
        xs0 = _positions(motions, 0.0)
        if initial_equilibrium and has_vehicles:
            fmus.couple_vehicles(0.0)       # roof state to the pantographs (F_base set again below)
        if initial_equilibrium:
            F = np.array([p.parameters.get("static_force", 0.0) for p in pantographs], float)
            for it in range(100):
                fmus.set_catenary_inputs(F, xs0, 0.0)
                z, v = fmus.wire(0.0)
                fmus.set_pantograph_inputs(z, v, xs0, 0.0)
                F_new = np.array(fmus.pantograph_forces(0.0))
                if np.max(np.abs(F_new - F), initial=0.0) <= tolerance:
                    F = F_new
                    break
                F = F_new
            fmus.set_catenary_inputs(F, xs0, 0.0)
            if has_vehicles:
                fmus.couple_vehicles(0.0)   # one pass: the vehicles get the equilibrium's F_base
        elif has_vehicles and not init_rounds:
            # libcosim propagates initial values through the connections in initialization;
            # the pantograph's static state then has the roof where the vehicle starts
            fmus.couple_vehicles(0.0)
        for _ in range(0 if initial_equilibrium else init_rounds):
            z, v = fmus.wire(0.0)                       # every output first, then every input
            F = np.array(fmus.pantograph_forces(0.0), float)
            xp = fmus.pantograph_positions(0.0) if positions == "pantograph" else xs0
            if has_vehicles:
                fmus.couple_vehicles(0.0)
            fmus.set_pantograph_inputs(z, v, xs0, 0.0)
            fmus.set_catenary_inputs(F, xp, 0.0)
        fmus.exit_initialization()
        if positions == "pantograph":
            xs0 = fmus.pantograph_positions(0.0)

        rec = _Recording(fmus, nt, support_x, line, uplift_series=not line or n_sup <= uplift_series_masts,
                         t_of=t_of)
        F_now = rec.record(0, 0.0, xs0)
        F_prev = F_now
        x_prev = xs0
        t1 = t_of(0)
        for n in range(1, nt):
            t0, t1 = t1, t_of(n)
            Hn = H if time_grid == "float" else t1 - t0
            x1s = (_positions(motions, t1) if positions == "scenario"     # the pantograph FMU's own update:
                   else [x + v * Hn for x, v in zip(x_prev, speeds)])      # x += speed * step
            if profiled:
                # the pantograph's speed input (aerodynamic force, its x): at the end of the step
                # for the schemes that use end-of-step interface values, at its start for Jacobi
                ts_ = t1 if scheme.speed_at_step_end else t0
                for J in profiled:
                    fmus.set_speed(J, motions[J].speed_at(ts_), t0)
            if has_vehicles:
                fmus.couple_vehicles(t0)
            c_it = scheme.step(fmus, StepContext(t0, t1, Hn, x_prev, x1s, F_now, F_prev))
            if has_vehicles:
                fmus.step_vehicles(t0, Hn)
            x_prev = x1s if positions == "scenario" else fmus.pantograph_positions(t1)
            F_prev, F_now = F_now, rec.record(n, t1, x_prev, c_it)
            if progress is not None and n % 100 == 0:
                progress(t1, t_end, time.perf_counter() - wall0)
        fmus.terminate()
        out = rec.arrays()
        wall = time.perf_counter() - wall0
        details = {"coupling": coupling, "communication_step": H}
        if has_vehicles:
            details.update(F_base=out["F_base"], z_base=out["z_base"])
        r = RunResult(mode="cosim", t=out["t"], x=out["x"], force=out["force"],
                      z_head=out["z_head"], z_wire=out["z_wire"], uplift=out["uplift"],
                      support_x=np.asarray(support_x if support_x is not None else []),
                      iterations=out["iterations"], wall_time=wall, coupling_iterations=out["coupling_iterations"],
                      fmu_time=fmus.fmu_time,
                      details=details, store=rec.store)
        if line:
            r.uplift_max = rec.uplift_max
        return r
    finally:
        if fmus is not None:
            fmus.close()
