"""Compliance: exact coupling (the monolithic Newmark step, as ``iterative``) at about the cost
of an explicit scheme, from the catenary FMU's look-ahead (docs/coupling.md, "compliance").

Per step the catenary is asked, through its look-ahead outputs, what the coming step would
give at the pantographs for the contact forces now set — ``z_wire_next_J``, ``v_wire_next_J``
— and their derivatives ``compliance_J_K`` = dz_J/dF_K, ``velocity_compliance_J_K`` =
dv_J/dF_K under the slack set of that step.  The look-ahead does not change the catenary's
state: the FMU keeps the step it computed, corrects it cheaply for other forces (re-running
its dropper iteration, so a slack set that changes with the forces is found) and takes it
at doStep.  The pantographs are re-stepped from their (small) saved states.  With the
pantographs' response dF_J = Dz_J dz_J + Dv_J dv_J (measured once by finite differences
and kept: the pantograph is linear while in contact) the contact condition
F = Pan(z(F), v(F)) is solved by Newton's method; each iteration is one look-ahead and one
pantograph step, converged when |Pan − F| ≤ tolerance — typically two iterations, i.e. one
catenary step per communication step.  If the catenary cannot look ahead (NaN: its
factorising path), the communication step is not one internal step of the catenary (the
look-ahead is for one), or Newton does not settle in ``max_iterations``, the step is done by
the ``iterative`` scheme instead (FMU states).
"""
from __future__ import annotations

from ..host import CosimError
from .iterative import Iterative


class Compliance:
    name = "compliance"
    speed_at_step_end = True

    def __init__(self, tolerance: float, max_iterations: int):
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.fallback = Iterative(tolerance, max_iterations)
        self._fmus = None
        self.Dz = None            # per pantograph: dF/dz_wire, dF/dv_wire in contact (None: unknown)
        self.Dv = None
        self.n_fallback = 0       # steps done by the iterative scheme
        self.n_measure = 0        # pantograph response measurements

    @staticmethod
    def guess(F_now: float, F_prev: float) -> float:
        """The contact force the first look-ahead of a step is made for: extrapolated from the
        last two steps (the result does not depend on it, only the iterations do)."""
        return 2.0 * F_now - F_prev

    def _setup(self, fmus):
        P = fmus.P
        cat = fmus.catenary
        names = ([f"z_wire_next_{j + 1}" for j in range(P)] + [f"v_wire_next_{j + 1}" for j in range(P)]
                 + [f"compliance_{j + 1}_{k + 1}" for j in range(P) for k in range(P)]
                 + [f"velocity_compliance_{j + 1}_{k + 1}" for j in range(P) for k in range(P)])
        if not all(n in cat.vr for n in names):
            raise CosimError(f"coupling 'compliance' needs the catenary FMU's look-ahead outputs "
                             f"({names[0]}, ...); {cat.path.name} has none: rebuild it")
        self._la = cat.real_port(names)
        self._F = cat.real_port([f"F_contact_{j + 1}" for j in range(P)])
        self._fmus = fmus
        self._h = float(cat.get("internal_step")[0])     # the look-ahead is for one step of it
        self._raw = [_raw_pantograph(pi, fmus._pan_in[J], fmus._pan_out[J])
                     for J, pi in enumerate(fmus.pantographs)]
        self._save = [_raw_save(pi) for pi in fmus.pantographs]
        self._cin_set = _raw_set(fmus._cat_in, cat)
        self._F_set = _raw_set(self._F, cat)
        self._la_get = _with_availability(_raw_get(self._la, cat), _raw_get(
            cat.real_port(["lookahead_available"], integer=True), cat), P)
        self.Dz = [None] * P
        self.Dv = [None] * P
        # _step1's pantograph, FMU calls and buffers, bound once
        self._one = (self._raw[0], self._save[0], fmus._cat_in.buf, self._cin_set, self._la_get, self._F_set,
                     self._F.buf)

    # -- the pantographs ------------------------------------------------------------------
    def _pan_eval(self, fmus, J, z, v, t0, H, restore):
        return self._raw[J](z, v, t0, H, restore)

    def _measure(self, fmus, J, z, v, F0, t0, H):
        """dF/dz_wire, dF/dv_wire of pantograph J by finite differences (it is affine in
        contact: the differences are exact to rounding)."""
        dz, dv = 1e-6, 1e-4
        Fz = self._pan_eval(fmus, J, z + dz, v, t0, H, True)
        Fv = self._pan_eval(fmus, J, z, v + dv, t0, H, True)
        self.n_measure += 1
        if Fz > 0.0 and Fv > 0.0:
            self.Dz[J] = (Fz - F0) / dz
            self.Dv[J] = (Fv - F0) / dv

    # -- one step ---------------------------------------------------------------------------
    def step(self, fmus, s) -> int:
        if self._fmus is not fmus:
            self._setup(fmus)
        P = fmus.P
        t0, H, tol = s.t0, s.H, self.tolerance
        h = self._h
        if int(H / h + 1e-9) != 1 or H - h > 1e-9 * h:
            self.n_fallback += 1                    # not one catenary step: no look-ahead for it
            return self.fallback.step(fmus, s)
        if P == 1:
            return self._step1(fmus, s)
        if P == 2:
            return self._step2(fmus, s)
        return self._stepP(fmus, s)

    def _stepP(self, fmus, s) -> int:
        """step() for any number of pantographs."""
        P = fmus.P
        t0, H, tol = s.t0, s.H, self.tolerance
        lo, hi, x_top = fmus.lo, fmus.hi, fmus.x_top
        x1, Fn, Fo = s.x1, s.F_now, s.F_prev
        raw, save = self._raw, self._save
        on = [lo <= x < hi for x in x1]
        # catenary inputs (as CoupledFmus.set_catenary_inputs): F extrapolated from the last two
        # steps (0 off the line), x clamped to the line
        Fc = [0.0] * P
        cbuf = fmus._cat_in.buf
        guess = self.guess
        for J in range(P):
            save[J](t0)
            if on[J]:
                g = guess(Fn[J], Fo[J])
                Fc[J] = g if g > 0.0 else 0.0
            x = x1[J]
            cbuf[P + J] = lo if x < lo else (x_top if x > x_top else x)
            cbuf[J] = Fc[J]
        self._cin_set(t0)
        la_get, F_set, Fbuf = self._la_get, self._F_set, self._F.buf
        PP2 = 2 * P + P * P
        Dz, Dv = self.Dz, self.Dv
        it = 0
        while True:
            it += 1
            b = la_get(t0)
            Fp = [0.0] * P
            r = [0.0] * P
            worst = 0.0
            for J in range(P):
                if on[J]:
                    zJ = b[J]
                    if zJ != zJ:                                         # NaN: no look-ahead
                        return self._fall_back(fmus, s, it)
                    f = raw[J](zJ, b[P + J], t0, H, it > 1)
                    Fp[J] = f
                    rJ = r[J] = f - Fc[J]
                    if rJ > worst or -rJ > worst:
                        worst = rJ if rJ > 0.0 else -rJ
                elif it == 1:
                    raw[J](0.0, 0.0, t0, H, False)      # off the line: z = v = 0, once
            if worst <= tol:
                break
            if it >= self.max_iterations:
                return self._fall_back(fmus, s, it)
            # the pantographs' response dF_J = dz_J dz_wire_J + dv_J dv_wire_J: measured in
            # contact (once: it is linear there), 0 out of contact
            dz = [0.0] * P
            dv = [0.0] * P
            for J in range(P):
                if on[J] and Fp[J] > 0.0:
                    if Dz[J] is None or it > 3:       # unknown, or Newton slow: measure (again)
                        self._measure(fmus, J, b[J], b[P + J], Fp[J], t0, H)
                    if Dz[J] is not None:
                        dz[J] = Dz[J]
                        dv[J] = Dv[J]
            # Newton: (I - Dz Cz - Dv Cv) dF = r   (Cz, Cv: the look-ahead's compliances)
            if P == 1:
                dF = (r[0] / (1.0 - dz[0] * b[2] - dv[0] * b[3]),)
            elif P == 2:
                a11 = 1.0 - dz[0] * b[4] - dv[0] * b[8]
                a12 = -dz[0] * b[5] - dv[0] * b[9]
                a21 = -dz[1] * b[6] - dv[1] * b[10]
                a22 = 1.0 - dz[1] * b[7] - dv[1] * b[11]
                det = a11 * a22 - a12 * a21
                dF = ((a22 * r[0] - a12 * r[1]) / det, (a11 * r[1] - a21 * r[0]) / det)
            else:
                A = [[(1.0 if J == K else 0.0) - dz[J] * b[2 * P + J * P + K] - dv[J] * b[PP2 + J * P + K]
                      for K in range(P)] for J in range(P)]
                dF = _solve(A, r)
            for J in range(P):
                if on[J]:
                    f = Fc[J] + dF[J]
                    Fbuf[J] = Fc[J] = f if f > 0.0 else 0.0
            F_set(t0)
        fmus.step_catenary(t0, H)
        return it

    def _step1(self, fmus, s) -> int:
        """step() for one pantograph, the same operations on scalars (the common case)."""
        t0, H, tol = s.t0, s.H, self.tolerance
        x = s.x1[0]
        lo, hi, x_top = fmus.lo, fmus.hi, fmus.x_top
        raw, save, buf, cin_set, la_get, F_set, Fbuf = self._one
        save(t0)
        buf[1] = lo if x < lo else (x_top if x > x_top else x)
        if not lo <= x < hi:                        # off the line: nothing to couple
            buf[0] = 0.0
            cin_set(t0)
            raw(0.0, 0.0, t0, H, False)
            fmus.step_catenary(t0, H)
            return 1
        Fc = self.guess(s.F_now[0], s.F_prev[0])
        if Fc < 0.0:
            Fc = 0.0
        buf[0] = Fc
        cin_set(t0)
        it = 1
        b = la_get(t0)
        while True:
            z = b[0]
            if z != z:                                  # NaN: no look-ahead
                return self._fall_back(fmus, s, it)
            f = raw(z, b[1], t0, H, it > 1)
            r = f - Fc
            if -tol <= r <= tol:
                break
            if it >= self.max_iterations:
                return self._fall_back(fmus, s, it)
            if f > 0.0:
                if self.Dz[0] is None or it > 3:
                    self._measure(fmus, 0, z, b[1], f, t0, H)
                dz = self.Dz[0] or 0.0
                dv = self.Dv[0] or 0.0
                Fc += r / (1.0 - dz * b[2] - dv * b[3])
            else:
                Fc = f                                  # no contact: no response, F = 0
            if Fc < 0.0:
                Fc = 0.0
            Fbuf[0] = Fc
            F_set(t0)
            b = la_get(t0)
            it += 1
        fmus.step_catenary(t0, H)
        return it

    def _step2(self, fmus, s) -> int:
        """step() for two pantographs, unrolled (the same operations)."""
        t0, H, tol = s.t0, s.H, self.tolerance
        x0, x1 = s.x1
        lo, hi, x_top = fmus.lo, fmus.hi, fmus.x_top
        on0, on1 = lo <= x0 < hi, lo <= x1 < hi
        raw0, raw1 = self._raw
        save0, save1 = self._save
        save0(t0)
        save1(t0)
        guess = self.guess
        Fn0, Fn1 = s.F_now
        Fo0, Fo1 = s.F_prev
        F0 = guess(Fn0, Fo0) if on0 else 0.0
        F1 = guess(Fn1, Fo1) if on1 else 0.0
        if F0 < 0.0:
            F0 = 0.0
        if F1 < 0.0:
            F1 = 0.0
        cbuf = fmus._cat_in.buf
        cbuf[0], cbuf[1] = F0, F1
        cbuf[2] = lo if x0 < lo else (x_top if x0 > x_top else x0)
        cbuf[3] = lo if x1 < lo else (x_top if x1 > x_top else x1)
        self._cin_set(t0)
        if not on0:                                 # off the line: z = v = 0, F = 0, once
            raw0(0.0, 0.0, t0, H, False)
        if not on1:
            raw1(0.0, 0.0, t0, H, False)
        la_get, F_set, Fbuf = self._la_get, self._F_set, self._F.buf
        Dz, Dv = self.Dz, self.Dv
        it = 1
        b = la_get(t0)
        while True:
            z0, z1 = b[0], b[1]
            if z0 != z0 or z1 != z1:                      # NaN: no look-ahead
                return self._fall_back(fmus, s, it)
            f0 = raw0(z0, b[2], t0, H, it > 1) if on0 else 0.0
            f1 = raw1(z1, b[3], t0, H, it > 1) if on1 else 0.0
            r0, r1 = f0 - F0, f1 - F1
            if -tol <= r0 <= tol and -tol <= r1 <= tol:
                break
            if it >= self.max_iterations:
                return self._fall_back(fmus, s, it)
            dz0 = dv0 = dz1 = dv1 = 0.0
            if f0 > 0.0:
                if Dz[0] is None or it > 3:
                    self._measure(fmus, 0, z0, b[2], f0, t0, H)
                dz0, dv0 = Dz[0] or 0.0, Dv[0] or 0.0
            if f1 > 0.0:
                if Dz[1] is None or it > 3:
                    self._measure(fmus, 1, z1, b[3], f1, t0, H)
                dz1, dv1 = Dz[1] or 0.0, Dv[1] or 0.0
            # Newton: (I - Dz Cz - Dv Cv) dF = r; b[4:8] = Cz, b[8:12] = Cv (row-major)
            a11 = 1.0 - dz0 * b[4] - dv0 * b[8]
            a12 = -dz0 * b[5] - dv0 * b[9]
            a21 = -dz1 * b[6] - dv1 * b[10]
            a22 = 1.0 - dz1 * b[7] - dv1 * b[11]
            det = a11 * a22 - a12 * a21
            F0 += (a22 * r0 - a12 * r1) / det
            F1 += (a11 * r1 - a21 * r0) / det
            if F0 < 0.0:
                F0 = 0.0
            if F1 < 0.0:
                F1 = 0.0
            Fbuf[0], Fbuf[1] = F0, F1
            F_set(t0)
            b = la_get(t0)
            it += 1
        fmus.step_catenary(t0, H)
        return it

    def _fall_back(self, fmus, s, it) -> int:
        """This step by the iterative scheme (FMU states); the catenary has not moved."""
        for pi in fmus.pantographs:
            pi.restore_state(s.t0)
        self.n_fallback += 1
        return it + self.fallback.step(fmus, s)


def _solve(A, r):
    """x = A^-1 r for a small dense A (lists), Gaussian elimination with partial pivoting."""
    n = len(r)
    if n == 2:
        (a, b), (c, d) = A
        det = a * d - b * c
        return ((d * r[0] - b * r[1]) / det, (a * r[1] - c * r[0]) / det)
    M = [row[:] + [r[i]] for i, row in enumerate(A)]
    for k in range(n):
        p = max(range(k, n), key=lambda i: abs(M[i][k]))
        M[k], M[p] = M[p], M[k]
        for i in range(k + 1, n):
            f = M[i][k] / M[k][k]
            if f:
                for j in range(k, n + 1):
                    M[i][j] -= f * M[k][j]
    x = [0.0] * n
    for k in range(n - 1, -1, -1):
        x[k] = (M[k][n] - sum(M[k][j] * x[j] for j in range(k + 1, n))) / M[k][k]
    return x


def _raw_pantograph(pi, pan_in, pan_out):
    """eval(z, v, t0, H, restore) -> F_contact of pantograph instance pi: optionally restore
    its saved state, set z_wire, v_wire, doStep, read F — raw FMI calls on the ports'
    preallocated buffers and the step's preallocated arguments (the scheme's inner loop;
    failures become CosimError)."""
    comp = pi.component
    set_state = pi._raw("fmi2SetFMUstate", "fmi3SetFMUState")
    do_step, t_c, H_c, step_args = pi.step_call(rollback_possible=True)
    state = pi._state
    set_in, in_args, in_buf = pan_in._set, pan_in._args, pan_in.buf
    get_out, out_args, out_buf = pan_out._get, pan_out._args, pan_out.buf

    def fail(st, what, t):
        pi._raise_status(st, what, t)

    def eval_(z, v, t0, H, restore):
        if restore:
            st = set_state(comp, state)
            if st > 1:
                fail(st, "setFMUstate", t0)
        in_buf[0] = z
        in_buf[1] = v
        st = set_in(*in_args)
        if st > 1:
            fail(st, "set inputs", t0)
        t_c.value = t0
        H_c.value = H
        st = do_step(*step_args)
        if st > 1:
            fail(st, "doStep", t0)
        st = get_out(*out_args)
        if st > 1:
            fail(st, "get outputs", t0)
        return out_buf[0]
    return eval_


def _raw_save(pi):
    """save(t) of pantograph instance pi into its one state slot (as FmuInstance.save_state)."""
    from ctypes import byref
    fn = pi._raw("fmi2GetFMUstate", "fmi3GetFMUState")
    comp, ref = pi.component, byref(pi._state)

    def save(t):
        st = fn(comp, ref)
        if st > 1:
            pi._raise_status(st, "getFMUstate", t)
    return save


def _raw_set(port, inst):
    """set(t): the port's buffer into the FMU (RealPort.set without the copy)."""
    fn, args = port._set, port._args

    def set_(t):
        st = fn(*args)
        if st > 1:
            inst._raise_status(st, "set inputs", t)
    return set_


def _with_availability(get_values, get_flag, P: int):
    """get(t) -> the look-ahead buffer, its z_wire_next values NaN when the FMU says the
    look-ahead does not hold (lookahead_available = 0): the scheme then falls back for this
    step.  (The FMU itself never outputs NaN.)"""
    nan = float("nan")

    def get(t):
        b = get_values(t)
        if not get_flag(t)[0]:
            for J in range(P):
                b[J] = nan
        return b
    return get


def _raw_get(port, inst):
    """get(t) -> the port's buffer, read from the FMU (RealPort.get)."""
    fn, args, buf = port._get, port._args, port.buf

    def get(t):
        st = fn(*args)
        if st > 1:
            inst._raise_status(st, "get outputs", t)
        return buf
    return get
