"""Print the measured numbers behind the verification tests (docs/verification.md).

Uses the same helpers as the tests (tests/test_dynamics_verification.py, tests/test_solver.py)
so that the documented numbers are those the tests check.

    python scripts/verification_numbers.py
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.linalg as sl

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import test_dynamics_verification as tdv  # noqa: E402
import test_solver as tso  # noqa: E402
from catenary_model import banded  # noqa: E402
from catenary_model.design import Damping, SteadyArm  # noqa: E402
from catenary_model.discretise import discretise, with_droppers  # noqa: E402
from catenary_model.monolithic import PantographRun, simulate  # noqa: E402
from numerics.newmark import coefficients  # noqa: E402
from catenary_model.solver import CatenaryIntegrator, SolverOptions  # noqa: E402
from catenary_model.statics import form_find, total_weight  # noqa: E402
from pantograph_model.design import en50318_pantograph  # noqa: E402
from scenarios.scenario import load_scenario  # noqa: E402

from simulation.case import former_default  # noqa: E402

# the discretisation the tests of verification §§1-7 are of (the static local deflection,
# trapezoidal 1 ms: tests/test_dynamics_verification.py's scenario)
SC = former_default(load_scenario(ROOT / "scenarios" / "en50318_300.toml"), element_length=0.25)


def strings():
    print("## String frequencies (L = 60 m, T = 20 kN, m = 1.35 kg/m), relative error f_h/f − 1")
    print("| element [m] | EI [N m²] | n = 1 | n = 5 | n = 10 | −θ⁴/480 at n = 10 |")
    print("|---|---|---|---|---|---|")
    n = np.arange(1, 11)
    for el in (2.0, 1.0, 0.5):
        for EI in (0.0, 150.0):
            K, M = tdv._string_dense(el, EI)
            f = np.sqrt(sl.eigh(K, M, eigvals_only=True)[:10]) / (2 * np.pi)
            e = f / tdv._exact(n, EI) - 1
            th = 10 * np.pi * el / tdv.L
            print(f"| {el:g} | {EI:g} | {e[0]:.2e} | {e[4]:.2e} | {e[9]:.2e} | {-th ** 4 / 480:.2e} |")
    el, nn = 1.0, 10
    K, M = tdv._string_dense(el)
    N, ml = int(tdv.L / el), tdv.m * el
    cons = (np.diag(np.full(N + 1, 4 * ml / 6)) + np.diag(np.full(N, ml / 6), 1)
            + np.diag(np.full(N, ml / 6), -1))[1:-1, 1:-1]
    lump = np.diag(np.full(N - 1, ml))
    for name, MM in (("averaged", M), ("consistent", cons), ("lumped", lump)):
        f = np.sqrt(sl.eigh(K, MM, eigvals_only=True)[nn - 1]) / (2 * np.pi)
        print(f"mass matrix {name:>10}: n = 10 on 1 m elements, error {f / tdv._exact(nn) - 1:+.3e}")
    print()


def pulse():
    s = tdv._one_span(el=0.25)
    cat = CatenaryIntegrator(with_droppers(s, kappa=1.0), SolverOptions(h=1e-4))
    dofs, xs = s.wire_dof, s.wire_x
    inner = dofs >= 0
    c, sig, x0 = np.sqrt(tdv.T / tdv.m), 1.5, 15.0
    f = np.exp(-0.5 * ((xs[inner] - x0) / sig) ** 2) * 0.01
    q = np.zeros(s.n_dof); v = np.zeros(s.n_dof)
    q[dofs[inner]] = f
    v[dofs[inner]] = c * (xs[inner] - x0) / sig ** 2 * f
    cat.q, cat.v = q, v
    cat.a = sl.solveh_banded(s.M, -banded.matvec(s.K, q), lower=True)
    xi = xs[inner]
    ts, peaks = [], []
    for k in range(2500):
        cat.step(1e-4)
        if k % 250 == 249:
            w = cat.q[dofs[inner]]
            i = int(np.argmax(w))
            y0, y1, y2 = w[i - 1:i + 2]
            peaks.append(xi[i] + 0.5 * (xi[1] - xi[0]) * (y0 - y2) / (y0 - 2 * y1 + y2))
            ts.append(cat.t)
    speed = np.polyfit(ts, peaks, 1)[0]
    print(f"## Pulse: speed {speed:.4f} m/s vs c = {c:.4f} m/s (error {speed / c - 1:+.2e}); "
          f"peak height after 30 m {np.max(cat.q[dofs[inner]]) / 0.01:.5f} of the initial\n")


def statics():
    d = SC.catenary
    st = form_find(d)
    W = total_weight(d)
    carried = st.messenger_support_force.sum() + st.steady_arm_force.sum() + st.contact_anchor_force.sum()
    L = d.span_lengths[0]
    w = (d.messenger.linear_mass + d.contact_wire.linear_mass) * d.gravity
    par = w * L ** 2 / (8 * d.messenger.tension)
    print("## Statics (en50318_300)")
    print(f"total weight {W:.6f} N, reactions {carried:.6f} N, relative difference {carried / W - 1:.1e}")
    print(f"R0 next to a support {st.dropper_force[0]:.6f} N (1.35·9.81·5.4375 = "
          f"{1.35 * 9.81 * (4.5 + 6.375) / 2:.6f}), interior {st.dropper_force[1]:.6f} N (1.35·9.81·6.375 = "
          f"{1.35 * 9.81 * 6.375:.6f})")
    print(f"steady-arm load {st.steady_arm_force[0]:.4f} N, messenger sag {st.messenger_sag[4]:.6f} m vs "
          f"wL²/8H = {par:.6f} m ({st.messenger_sag[4] / par - 1:+.1e})")
    for holds in (False,):
        st2 = form_find(replace(d, steady_arm=SteadyArm(1.0, 0.0, holds)))
        print(f"holds_design_height = false: R0 next to a support {st2.dropper_force[0]:.4f} / "
              f"{st2.dropper_force[8]:.4f} N, wire at the support {1e3 * st2.contact_height[st2.mesh.support_nodes[1]]:.2f} mm")
    print()


def energy():
    print("## Energy (3 spans, 1 m elements, κ = 1, no damping, 5000 steps of 1 ms)")
    for beta, gamma in ((0.25, 0.5), (0.3025, 0.6)):
        d = tdv._section(SC, 3, element_length=1.0, damping=Damping(0.0, 0.0, (1.0, 20.0)),
                         steady_arm=SteadyArm(1.0, 500.0, True))
        s = discretise(d)
        cat = CatenaryIntegrator(with_droppers(s, kappa=1.0), SolverOptions(h=1e-3, beta=beta, gamma=gamma))
        cat.static(forces=[1000.0], positions=[75.0])
        q = cat.q
        cat.a = sl.solveh_banded(s.M, -(banded.matvec(s.K, q) + s.ea_coefficient * s.ea_vector * (s.ea_vector @ q)),
                                 lower=True)
        E0 = tdv._energy(s, cat.q, cat.v)
        E = []
        for _ in range(5000):
            cat.step(1e-3)
            E.append(tdv._energy(s, cat.q, cat.v))
        E = np.asarray(E)
        print(f"β = {beta:g}, γ = {gamma:g}: E0 = {E0:.4f} J, max |E/E0 − 1| = {np.max(np.abs(E / E0 - 1)):.2e}, "
              f"E_end/E0 = {E[-1] / E0:.6f}")
    # with a = 0 at release (what CatenaryIntegrator.static leaves) the first step is a load jump
    cat = CatenaryIntegrator(with_droppers(s, kappa=1.0), SolverOptions(h=1e-3))
    cat.static(forces=[1000.0], positions=[75.0])
    E0 = tdv._energy(s, cat.q, cat.v)
    cat.step(1e-3)
    print(f"(released with a = 0 instead of the consistent acceleration: first-step energy change "
          f"{tdv._energy(s, cat.q, cat.v) / E0 - 1:+.2e}, constant afterwards)\n")


def residual_and_mimk():
    s = discretise(tdv._section(SC, 3, element_length=1.0))
    print("## Residual of the step equation with the bilinear dropper forces (300 N at 300 km/h, 1.5 s)")
    print("| law | κ | algorithm | max |r|/|rhs| | same state, linear droppers | steps with slack droppers |")
    print("|---|---|---|---|---|---|")
    c = coefficients(1e-3)
    for law in ("continuous", "paper"):
        for kappa in (0.01, 0.0):
            for alg, tol in (("MK", 1e-9), ("MI", 1e-10)):
                cat = CatenaryIntegrator(with_droppers(s, kappa=kappa, law=law), SolverOptions(algorithm=alg, tol=tol, max_iterations=200))
                w = wl = 0.0
                ns = 0
                for k in range(1, 1500):
                    x = 300 / 3.6 * k * 1e-3
                    rhs = cat.load_vector([300.0], [x]) + cat.history(c)
                    cat.step(1e-3, [300.0], [x])
                    sc_ = np.max(np.abs(rhs))
                    w = max(w, np.max(np.abs(tso._residual(s, cat.droppers, c, cat.q, rhs))) / sc_)
                    if cat.slack.any():
                        ns += 1
                        wl = max(wl, np.max(np.abs(tso._residual(s, cat.droppers, c, cat.q, rhs, False))) / sc_)
                print(f"| {law} | {kappa:g} | {alg} (tol {tol:g}) | {w:.1e} | {wl:.1e} | {ns} |")
    print()
    print("## MI vs MK, tol 1e-12, 3 spans, 1 m elements, EN 50318 pantograph at 300 km/h")
    print("| law | κ | max ΔF [N] | max Δuplift [m] | MK mean/max iterations | MI mean/max iterations | MK wall [s] | MI wall [s] |")
    print("|---|---|---|---|---|---|---|---|")
    runs = [PantographRun(en50318_pantograph(), 0.0, 300 / 3.6)]
    for law in ("continuous", "paper"):
        for kappa in (0.01, 0.0):
            r = {}
            for alg in ("MK", "MI"):
                t0 = time.perf_counter()
                r[alg] = simulate(with_droppers(s, kappa=kappa, law=law), runs, SolverOptions(algorithm=alg, tol=1e-12, max_iterations=500))
                r[alg].details["wall"] = time.perf_counter() - t0
            dF = np.nanmax(np.abs(r["MK"].force - r["MI"].force))
            dU = np.max(np.abs(r["MK"].uplift - r["MI"].uplift))
            print(f"| {law} | {kappa:g} | {dF:.1e} | {dU:.1e} | {r['MK'].mean_iterations:.2f} / "
                  f"{r['MK'].iterations.max()} | {r['MI'].mean_iterations:.2f} / {r['MI'].iterations.max()} "
                  f"| {r['MK'].details['wall']:.2f} | {r['MI'].details['wall']:.2f} |")
    print()


def pantograph_statics():
    s = discretise(tdv._section(SC, 3, element_length=1.0))
    pan = en50318_pantograph()
    k_eq = 1 / (1 / pan.stiffnesses[0] + 1 / pan.stiffnesses[1])
    print("## Static equilibrium with the pantograph pressing (3 spans, 1 m elements)")
    for x0 in (0.0, 90.0, 100.0):
        r = simulate(s, [PantographRun(pan, x0, 300 / 3.6)], SolverOptions(), t_end=0.0)
        F, zh, zw = r.force[0, 0], r.z_head[0, 0], r.z_wire[0, 0]
        print(f"x = {x0:5.1f} m: F = {F:.4f} N, wire uplift {1e3 * zw:.3f} mm, head {1e3 * zh:.3f} mm, "
              f"F_s − k_eq z_head = {pan.static_force - k_eq * zh:.4f} N, slack droppers {int(r.slack_count[0])}")
    print()


def convergence_short():
    print("## Convergence on the shortened section used by the test (4 spans, window spans 2–3)")
    for key in [(0.25, 1e-3), (0.125, 1e-3), (0.25, 5e-4), (0.125, 5e-4)]:
        sg, up = tdv._stats(SC, 4, *key)
        print(f"element {key[0]:g} m, h {1e3 * key[1]:g} ms: σ = {sg:.3f} N, uplift = {up:.3f} mm")
    print()


if __name__ == "__main__":
    for f in (strings, pulse, statics, energy, pantograph_statics, residual_and_mimk, convergence_short):
        f()
