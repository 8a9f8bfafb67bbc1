"""Co-simulation master on fmpy's low-level API: one catenary FMU, N pantograph FMUs.

Per communication step of size H, pantograph J exchanges ``z_wire_J``/``v_wire_J`` (catenary
→ pantograph) and ``F_contact_J`` (pantograph → catenary) and the catenary gets the head
position ``x_J``.  Coupling schemes:

* ``jacobi``: every connection delayed one step (all FMUs step from the outputs at t_n) —
  the transfer order of libcosim's fixed-step algorithm, so the two compare exactly;
* ``gauss-seidel``: pantographs first (wire state at t_n), then the catenary with their new
  forces and positions at t_{n+1};
* ``iterative``: per step, roll both back with get/setFMUstate and iterate on the contact
  forces, F ↦ Pan(Cat(F)), by secant (quasi-Newton) steps per pantograph — the slope is
  measured once by a finite difference and then updated from every iterate and carried
  over from step to step — until |F_out − F| ≤ tolerance.  With H equal to
  the FMUs' internal step this is the monolithic Newmark solution.

A pantograph outside the section gets z_wire = v_wire = 0 (the anchored wire end) and the
catenary gets no force from it.  FMU instances and unzip folders are released on every exit
path; an FMU error becomes a ``CosimError`` with the FMU's log and the simulation time.
"""
from __future__ import annotations

import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from ctypes import byref, c_bool, c_double, c_int32, c_uint32, c_void_p

import numpy as np
from fmpy import extract, read_model_description

from catenary_model.kinematics import Motion


class CosimError(RuntimeError):
    pass


_LOGGER2 = []


def _process_logger2():
    """One FMI 2 logger callback for the whole process, never freed: fmpy's native proxy
    keeps a pointer to the last one registered, which must stay valid after our instances
    are gone (another importer in the same process may still log through it)."""
    if not _LOGGER2:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE
        _LOGGER2.append(fmi2CallbackLoggerTYPE(FmuInstance._dispatch2))
    return _LOGGER2[0]


class FmuInstance:
    """One FMU instance behind a version-independent, name-based interface."""

    def __init__(self, fmu_path: Path, instance_name: str, unzip_root: Path):
        base, k = instance_name, 1
        while instance_name in FmuInstance._by_name:      # unique while alive in this process
            k += 1
            instance_name = f"{base}#{k}"
        self.name = instance_name
        FmuInstance._by_name[instance_name] = self
        self.path = Path(fmu_path)
        self.md = read_model_description(str(self.path))
        self.version = 3 if self.md.fmiVersion.startswith("3") else 2
        self.unzipdir = extract(str(self.path), unzipdir=str(unzip_root / instance_name.replace("#", "_")))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: list[str] = []
        self._cb = None
        self._slave = None
        self.step_time = 0.0          # wall time inside doStep and FMU-state save/restore
        self._state = c_void_p()      # reusable FMU state slot (FMI: overwritten in place)
        self._b1, self._b2, self._b3, self._d1 = c_bool(), c_bool(), c_bool(), c_double()
        common = dict(unzipDirectory=self.unzipdir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                      instanceName=instance_name)
        if self.version == 2:
            from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                                   fmi2CallbackFunctions)
            from fmpy.fmi2 import calloc, free
            self._slave = FMU2Slave(guid=self.md.guid, **common)
            cb = fmi2CallbackFunctions()
            cb.logger = _process_logger2()
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            try:
                from fmpy.logging import addLoggerProxy
                from ctypes import byref
                addLoggerProxy(byref(cb))
            except Exception:  # pragma: no cover - fmpy without the proxy: raw messages
                pass
            self._cb = cb
            self._call("instantiate", lambda: self._slave.instantiate(callbacks=cb, loggingOn=True))
        else:
            from fmpy.fmi3 import FMU3Slave
            self._slave = FMU3Slave(guid=self.md.instantiationToken, **common)   # fmpy: the token is passed as guid
            self._call("instantiate", lambda: self._slave.instantiate(loggingOn=True, logMessage=self._log3))

    # -- logging -----------------------------------------------------------------------
    # fmpy's FMI 2 logger proxy (it formats the variadic message) keeps one callback per
    # process, so messages are routed to their instance by the instanceName they carry.
    _by_name: dict = {}

    @staticmethod
    def _dispatch2(env, instance, status, category, message):
        name = instance.decode(errors="replace") if instance else ""
        target = FmuInstance._by_name.get(name)
        if target is not None:
            target.log.append(f"[{status}] {category.decode(errors='replace') if category else ''}: "
                              f"{message.decode(errors='replace') if message else ''}")

    def _log3(self, env, status, category, message):
        self.log.append(f"[{status}] {category.decode(errors='replace') if category else ''}: "
                        f"{message.decode(errors='replace') if message else ''}")

    def _call(self, what: str, fn, t: float | None = None):
        try:
            return fn()
        except Exception as e:
            tail = "\n    ".join(self.log[-8:]) or "(no log message)"
            when = f" at t = {t:.6g} s" if t is not None else ""
            raise CosimError(f"FMU '{self.name}' ({self.path.name}) failed in {what}{when}: {e}\n"
                             f"  FMU log:\n    {tail}") from None

    # -- values by name ------------------------------------------------------------------
    def vr(self, names):
        try:
            return [self.vars[n].valueReference for n in names]
        except KeyError as e:
            raise CosimError(f"FMU '{self.name}' has no variable {e.args[0]!r}") from None

    def set(self, values: dict, t=None):
        """Set variables of any type by name."""
        groups: dict[str, tuple[list, list]] = {}
        for n, v in values.items():
            typ = self.vars[n].type if n in self.vars else None
            if typ is None:
                raise CosimError(f"FMU '{self.name}' has no variable {n!r}")
            groups.setdefault(typ, ([], []))
            groups[typ][0].append(self.vars[n].valueReference)
            groups[typ][1].append(v)
        s = self._slave
        for typ, (vrs, vals) in groups.items():
            if self.version == 2:
                fn = {"Real": s.setReal, "Integer": s.setInteger, "Enumeration": s.setInteger,
                      "Boolean": s.setBoolean, "String": s.setString}[typ]
            else:
                fn = {"Float64": s.setFloat64, "Int32": s.setInt32, "Enumeration": s.setInt64,
                      "Boolean": s.setBoolean, "String": s.setString}[typ]
            if typ == "String":
                vals = [v.encode() if isinstance(v, str) else v for v in vals]
            self._call(f"set {[n for n in values]}", lambda: fn(vrs, vals), t)

    def set_real(self, vrs, values, t=None):
        s = self._slave
        fn = s.setReal if self.version == 2 else s.setFloat64
        self._call("set inputs", lambda: fn(vrs, list(values)), t)

    # -- the per-step fast path: raw FMI calls on preallocated buffers ---------------------
    def _check(self, status: int, what: str, t):
        if status > 1:
            self._call(what, lambda: (_ for _ in ()).throw(
                RuntimeError(f"{what} returned status {status} "
                             f"({['OK', 'Warning', 'Discard', 'Error', 'Fatal'][min(status, 4)]})")), t)

    def real_port(self, names, integer: bool = False) -> "RealPort":
        return RealPort(self, self.vr(names), integer)

    def fast_step(self, t: float, H: float, rollback_possible: bool):
        """doStep without fmpy's per-call wrapping (its cost is the master's, not the FMU's)."""
        s = self._slave
        t_in = time.perf_counter()
        if self.version == 2:
            st = s._functions["fmi2DoStep"](s.component, t, H, 0 if rollback_possible else 1)
        else:
            st = s._functions["fmi3DoStep"](s.component, t, H, 0 if rollback_possible else 1,
                                            byref(self._b1), byref(self._b2), byref(self._b3), byref(self._d1))
        self.step_time += time.perf_counter() - t_in
        if st > 1:
            self._check(st, "doStep", t)

    def save_state(self, t):
        """Save the FMU state into this instance's one reusable state slot."""
        s = self._slave
        fn = s._functions["fmi2GetFMUstate" if self.version == 2 else "fmi3GetFMUState"]
        t_in = time.perf_counter()
        st = fn(s.component, byref(self._state))
        self.step_time += time.perf_counter() - t_in
        if st > 1:
            self._check(st, "getFMUstate", t)

    def restore_state(self, t):
        s = self._slave
        fn = s._functions["fmi2SetFMUstate" if self.version == 2 else "fmi3SetFMUState"]
        t_in = time.perf_counter()
        st = fn(s.component, self._state)
        self.step_time += time.perf_counter() - t_in
        if st > 1:
            self._check(st, "setFMUstate", t)

    def release_state(self):
        if self._state.value is not None and self._slave is not None:
            s = self._slave
            fn = s._functions["fmi2FreeFMUstate" if self.version == 2 else "fmi3FreeFMUState"]
            fn(s.component, byref(self._state))
            self._state = c_void_p()

    # -- life cycle ------------------------------------------------------------------------
    def enter_initialization(self, t0: float):
        s = self._slave
        if self.version == 2:
            self._call("setupExperiment", lambda: s.setupExperiment(startTime=t0))
            self._call("enterInitializationMode", s.enterInitializationMode)
        else:
            self._call("enterInitializationMode", lambda: s.enterInitializationMode(startTime=t0))

    def exit_initialization(self):
        self._call("exitInitializationMode", self._slave.exitInitializationMode)

    def do_step(self, t: float, H: float):
        self._call("doStep", lambda: self._slave.doStep(currentCommunicationPoint=t,
                                                        communicationStepSize=H), t)

    def get_state(self, t=None):
        s = self._slave
        return self._call("getFMUstate", s.getFMUstate if self.version == 2 else s.getFMUState, t)

    def set_state(self, state, t=None):
        s = self._slave
        fn = s.setFMUstate if self.version == 2 else s.setFMUState
        self._call("setFMUstate", lambda: fn(state), t)

    def free_state(self, state):
        s = self._slave
        fn = s.freeFMUstate if self.version == 2 else s.freeFMUState
        self._call("freeFMUstate", lambda: fn(state))

    def close(self):
        """Free the instance (and its saved state), whatever state it is in."""
        s = self._slave
        if s is not None:
            try:
                self.release_state()
            except Exception:
                pass
            try:
                s.freeInstance()
            except Exception:
                pass
            self._slave = None
        FmuInstance._by_name.pop(self.name, None)


class RealPort:
    """A fixed list of Real/Float64 (or Integer/Int32) variables read or written in one raw
    FMI call on preallocated buffers."""

    def __init__(self, inst: FmuInstance, vrs, integer: bool = False):
        self.inst = inst
        self.n = len(vrs)
        self.vr = (c_uint32 * self.n)(*vrs)
        self.buf = ((c_int32 if integer else c_double) * self.n)()
        s = inst._slave
        if inst.version == 2:
            kind = "Integer" if integer else "Real"
            self._get, self._set = s._functions[f"fmi2Get{kind}"], s._functions[f"fmi2Set{kind}"]
            self._args = (s.component, self.vr, self.n, self.buf)
        else:
            kind = "Int32" if integer else "Float64"
            self._get, self._set = s._functions[f"fmi3Get{kind}"], s._functions[f"fmi3Set{kind}"]
            self._args = (s.component, self.vr, self.n, self.buf, self.n)

    def get(self, t=None):
        st = self._get(*self._args)
        if st > 1:
            self.inst._check(st, "get outputs", t)
        return self.buf

    def set(self, values, t=None):
        self.buf[:] = values
        st = self._set(*self._args)
        if st > 1:
            self.inst._check(st, "set inputs", t)


@dataclass
class CosimResult:
    t: np.ndarray
    x: np.ndarray            # (P, nt)
    force: np.ndarray        # (P, nt) NaN off the section
    z_head: np.ndarray
    z_wire: np.ndarray
    uplift: np.ndarray       # (S, nt)
    support_x: np.ndarray
    coupling_iterations: np.ndarray
    catenary_iterations: np.ndarray
    wall_time: float
    fmu_time: float          # wall time inside the FMUs' doStep and state save/restore (the rest is the master's)
    coupling: str
    communication_step: float
    extra: dict = field(default_factory=dict)


@dataclass
class PantographSpec:
    name: str
    x0: float
    speed: float
    parameters: dict         # FMU parameter name → value
    speed_profile: tuple[tuple[float, float], ...] | None = None   # (t [s], v [m/s]) pairs


def _positions(pans, t):
    return np.array([Motion(p.x0, p.speed, p.speed_profile).position(t) for p in pans])


def run_cosim_fmus(catenary_fmu: Path, pantograph_fmu: Path, pantographs: list[PantographSpec],
                   catenary_parameters: dict, t_end: float, communication_step: float,
                   coupling: str = "iterative", section: tuple[float, float] | None = None,
                   support_x=None, tolerance: float = 1e-10, max_iterations: int = 20,
                   initial_equilibrium: bool = True, progress=None,
                   positions: str = "scenario", time_grid: str = "float") -> CosimResult:
    """Run the coupled FMUs from t = 0 to t_end with communication step H.

    initial_equilibrium: True: iterate the coupled static equilibrium in initialization mode
        (catenary ↔ pantograph contact forces) before exitInitializationMode.  False: the
        initialisation of libcosim's fixed-step algorithm and of an FMU container — no
        coupling input is set in initialization mode, every input keeps its start value
        (F_contact_J = 0, z_wire = v_wire = 0, ...); each FMU leaves initialization from its own
        static state, and the first step gets the outputs after initialization (as every step).
    positions: "scenario": x_J = x0 + speed·t (the scenario's kinematics); "pantograph": x_J is
        the pantograph FMU's ``x`` output, as an SSP/libcosim system wires it (the FMU
        accumulates x += speed·H, which differs from x0 + speed·t by rounding).
    time_grid: "float": t_n = n·H, every step of size H.  "ns": libcosim's clock — times are
        integer nanoseconds, t_n = (n·H_ns)/1e9 as a double and each step has the size
        t_{n+1} − t_n, which differs from H by rounding (the pantograph FMU's Newmark
        coefficients and x see that difference; over a 7 s run it moves the contact force by
        ~1e-8 N against the float grid).
    """
    if coupling not in ("jacobi", "gauss-seidel", "iterative"):
        raise ValueError(f"coupling must be jacobi, gauss-seidel or iterative, got {coupling!r}")
    if positions not in ("scenario", "pantograph"):
        raise ValueError(f"positions must be scenario or pantograph, got {positions!r}")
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
    P = len(pantographs)
    root = Path(tempfile.mkdtemp(prefix="catenary-cosim-"))
    instances: list[FmuInstance] = []
    wall0 = time.perf_counter()
    try:
        cat = FmuInstance(catenary_fmu, "catenary", root)
        instances.append(cat)
        pans = []
        for J, p in enumerate(pantographs):
            pans.append(FmuInstance(pantograph_fmu, f"pantograph_{J + 1}_{p.name}", root))
            instances.append(pans[-1])
        cat.set({"n_pantographs": P, **catenary_parameters})
        for inst, p in zip(pans, pantographs):
            inst.set(p.parameters)
        lo, hi = section if section is not None else (-np.inf, np.inf)
        n_sup = len(support_x) if support_x is not None else 0

        for pi, p in zip(pans, pantographs):
            pi.set({"speed": Motion(p.x0, p.speed, p.speed_profile).speed_at(0.0)})
        # raw, preallocated ports: the per-step exchange costs a few µs, not fmpy's wrapping
        cat_in = cat.real_port([f"F_contact_{J + 1}" for J in range(P)] + [f"x_{J + 1}" for J in range(P)])
        cat_out = cat.real_port([f"z_wire_{J + 1}" for J in range(P)] + [f"v_wire_{J + 1}" for J in range(P)]
                                + [f"uplift_support_{K + 1}" for K in range(n_sup)])
        cat_iters = cat.real_port(["iterations"], integer=True)
        pan_in = [pi.real_port(["z_wire", "v_wire"]) for pi in pans]
        pan_out = [pi.real_port(["F_contact", "z_head", "x"]) for pi in pans]
        x_top = float(np.nextafter(hi, lo))
        rng = range(P)

        def on_section(xs):
            return [lo <= x < hi for x in xs]

        def set_cat_inputs(F, xs, t):
            cat_in.set([F[J] if lo <= xs[J] < hi else 0.0 for J in rng]
                       + [min(max(x, lo), x_top) for x in xs], t)

        def wire(t):
            b = cat_out.get(t)
            return b[:P], b[P:2 * P]

        def set_pan_inputs(z, v, xs, t):
            for J in rng:
                if lo <= xs[J] < hi:
                    pan_in[J].set((z[J], v[J]), t)
                else:
                    pan_in[J].set((0.0, 0.0), t)

        def pan_outputs(t):
            out = [pan_out[J].get(t) for J in rng]
            return np.array([o[0] for o in out]), np.array([o[1] for o in out])

        speeds = np.array([p.speed for p in pantographs], float)
        motions = [Motion(p.x0, p.speed, p.speed_profile) for p in pantographs]
        profiled = [J for J, p in enumerate(pantographs) if p.speed_profile is not None]
        pvr_speed = [pi.vr(["speed"]) for pi in pans]
        if positions == "scenario":
            def xs_at(n, t):
                return _positions(pantographs, t)

            def xs_next(x_now, t1):
                return _positions(pantographs, t1)
        else:
            def xs_at(n, t):
                return np.array([pan_out[J].get(t)[2] for J in rng])

            def xs_next(x_now, t1):      # the pantograph FMU's own update: x += speed * step
                return x_now + speeds * step_box[0]
        step_box = [H]

        # ---- initialisation: static equilibrium of the coupled system ------------------
        for inst in instances:
            inst.enter_initialization(0.0)
        xs0 = _positions(pantographs, 0.0)
        if initial_equilibrium:
            F = np.array([p.parameters.get("static_force", 0.0) for p in pantographs], float)
            for it in range(100):
                set_cat_inputs(F, xs0, 0.0)
                z, v = wire(0.0)
                set_pan_inputs(z, v, xs0, 0.0)
                F_new, _ = pan_outputs(0.0)
                if np.max(np.abs(F_new - F), initial=0.0) <= tolerance:
                    F = F_new
                    break
                F = F_new
            set_cat_inputs(F, xs0, 0.0)
        for inst in instances:
            inst.exit_initialization()
        if positions == "pantograph":
            xs0 = xs_at(0, 0.0)

        out_F = np.full((P, nt), np.nan)
        out_zh = np.zeros((P, nt)); out_zw = np.full((P, nt), np.nan); out_x = np.zeros((P, nt))
        uplift = np.zeros((n_sup, nt)); c_it = np.zeros(nt, int); cat_it = np.zeros(nt, int)

        def record(n, t, xs):
            b = cat_out.get(t)
            F_o, zh = pan_outputs(t)
            for J in rng:
                on = lo <= xs[J] < hi
                out_x[J, n] = xs[J]
                out_F[J, n] = F_o[J] if on else np.nan
                out_zh[J, n] = zh[J]
                out_zw[J, n] = b[J] if on else np.nan
            if n_sup:
                uplift[:, n] = b[2 * P:]
            cat_it[n] = cat_iters.get(t)[0] if n else 0
            return F_o

        F_now = record(0, 0.0, xs0)
        x_prev = xs0
        slope = None                    # dR_J/dF_J of the iterative scheme, carried over steps
        on_slope = None
        F_prev = F_now
        for n in range(1, nt):
            t0 = t_of(n - 1)
            t1 = t_of(n)
            Hn = step_box[0] = H if time_grid == "float" else t1 - t0
            x0s = x_prev
            x1s = xs_next(x0s, t1)
            if profiled:
                # the pantograph's speed input (aerodynamic force, its x): at the end of the step
                # for the schemes that use end-of-step interface values, at its start for Jacobi
                ts_ = t0 if coupling == "jacobi" else t1
                for J in profiled:
                    pans[J].set_real(pvr_speed[J], [motions[J].speed_at(ts_)], t0)
            if coupling == "jacobi":
                z, v = wire(t0)
                set_cat_inputs(F_now, x0s, t0)
                set_pan_inputs(z, v, x0s, t0)
                cat.fast_step(t0, Hn, False)
                for pi in pans:
                    pi.fast_step(t0, Hn, False)
                iters = 1
            elif coupling == "gauss-seidel":
                z, v = wire(t0)
                set_pan_inputs(z, v, x0s, t0)
                for pi in pans:
                    pi.fast_step(t0, Hn, False)
                F_new, _ = pan_outputs(t1)
                set_cat_inputs(F_new, x1s, t0)
                cat.fast_step(t0, Hn, False)
                iters = 1
            else:
                for inst in instances:
                    inst.save_state(t0)
                on = np.array(on_section(x1s))
                fresh = [True]

                def G(Fg):
                    """One coupled step from the saved states with contact forces Fg."""
                    if not fresh[0]:
                        for inst in instances:
                            inst.restore_state(t0)
                    fresh[0] = False
                    set_cat_inputs(Fg, x1s, t0)
                    cat.fast_step(t0, Hn, True)
                    z, v = wire(t1)
                    set_pan_inputs(z, v, x1s, t0)
                    for pi in pans:
                        pi.fast_step(t0, Hn, True)
                    return np.where(on, pan_outputs(t1)[0], 0.0)

                # first guess: the forces extrapolated linearly from the last two steps
                Fg = np.where(on, 2.0 * F_now - F_prev, 0.0)
                R = G(Fg) - Fg
                iters = 1
                while np.max(np.abs(R), initial=0.0) > tolerance:
                    if iters >= max_iterations:
                        raise CosimError(f"iterative coupling did not converge at t = {t1:.6g} s: "
                                         f"|F_out − F| = {np.max(np.abs(R)):.3g} N after {iters} iterations")
                    if slope is None or not np.array_equal(on, on_slope):
                        # dR_J/dF_J by one finite difference (all pantographs perturbed at once:
                        # they are far apart, their cross-coupling within a step is negligible)
                        d = np.where(on, 1e-3 * np.maximum(1.0, np.abs(Fg)), 0.0)
                        R_d = G(Fg + d) - (Fg + d)
                        iters += 1
                        slope = np.where(on, (R_d - R) / np.where(on, d, 1.0), -1.0)
                        on_slope = on
                    F_try = Fg - R / slope
                    R_try = G(F_try) - F_try
                    iters += 1
                    # secant update per pantograph: the slope drifts as the head moves along the
                    # wire and jumps when a dropper or the contact changes state
                    dF = F_try - Fg
                    ok = np.abs(dF) > 1e-12 * np.maximum(1.0, np.abs(Fg))
                    slope = np.where(ok, (R_try - R) / np.where(ok, dF, 1.0), slope)
                    Fg, R = F_try, R_try
            c_it[n] = iters
            x_prev = xs_at(n, t1)
            F_prev, F_now = F_now, record(n, t1, x_prev)
            if progress is not None and n % 100 == 0:
                progress(t1, t_end, time.perf_counter() - wall0)
        for inst in instances:
            inst.release_state()
            inst._call("terminate", inst._slave.terminate)
        wall = time.perf_counter() - wall0
        fmu_time = sum(inst.step_time for inst in instances)
        return CosimResult(t=np.array([t_of(n) for n in range(nt)]), x=out_x, force=out_F, z_head=out_zh, z_wire=out_zw,
                           uplift=uplift, support_x=np.asarray(support_x if support_x is not None else []),
                           coupling_iterations=c_it, catenary_iterations=cat_it, wall_time=wall,
                           fmu_time=fmu_time, coupling=coupling, communication_step=H)
    finally:
        for inst in instances:
            inst.close()
        shutil.rmtree(root, ignore_errors=True)
