"""The receptance of a moving contact point on a uniform wire: continuum against the finite-element
lattice (docs/verification.md §7.1, "What the first-order σ error is").

    python scripts/moving_load_lattice.py                       # the tables, α = 0, 0.57, 0.68
    python scripts/moving_load_lattice.py --alphas 0.68 --fit   # + the first-order low-pass fit
    python scripts/moving_load_lattice.py --check               # + a time-domain check of the formula

A contact force F e^{iΩt} moves at v = α c along a taut string (tension T, mass ρ, the contact
wire of en50318_300) on a weak elastic foundation k_f (it only makes the static response finite;
the sub-element quantities below do not depend on it to first order), with the Rayleigh damping
of the scenario.  In the frame of the load both problems are stationary, so the wire
displacement under the load per unit force — the receptance the pantograph's contact spring is in
series with — is a Fourier integral:

* continuum: H_c(Ω) = (1/2π) ∫ dq / D_c(q), D_c = −ρ w² + T q² + k_f + i w (α_M ρ + β_K T q²),
  w = Ω − v q the frequency a material point sees (a cubic in q: in closed form by residues);
* linear elements of length l (averaged mass, fraction μ of the consistent one), the load and the
  read-out through the hat functions N: the nodal response is u_j = U(j l − v t) e^{iΩt}, and the
  mean over an element of Σ_j N_j(vt) u_j is H_l(Ω) = (1/2π l) ∫ N̂(q)² / D_l(q) dq with
  N̂ = l sinc²(q l / 2) and D_l the lattice's dynamic stiffness at wavenumber q and frequency w.

H_c − H_l is the compliance the nodal interpolation misses.  Statically (α = 0, Ω = 0) it is
l/(6T), the element mean of the local deflection a b/(T l) (physics.md §8) — a check of the
formula.  The tables give it, in units of l/T, over Ω and l.  ``--check`` runs the lattice in the
time domain (Newmark, banded solve) under a moving constant force and compares the mean
displacement under the load with H_l(0): the mesh-to-mesh differences agree to < 1 %.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from catenary_model import moving_contact as mc  # noqa: E402  (the analysis; this script is its front)
from scenarios.scenario import load_scenario, scenario_path  # noqa: E402

_DESIGN = load_scenario(scenario_path("en50318_300")).catenary   # the wire modelled: its contact wire
WIRE = mc.UniformWire.of_design(_DESIGN)
T, RHO = WIRE.tension, WIRE.linear_mass
RATIO, BAND = _DESIGN.damping.contact_ratio, tuple(_DESIGN.damping.band_hz)
MU = WIRE.mass_fraction
K_FOUNDATION = WIRE.foundation
C_WAVE = WIRE.wave_speed


def rayleigh():
    """(α_M, β_K) of the contact wire."""
    return WIRE.alpha_m, WIRE.beta_k


def receptance(alpha: float, omega: float, element: float, spread_power: int = 4) -> complex:
    """Mean receptance [m/N] under the load moving at α c: the continuum (element = 0) or the lattice."""
    if element == 0.0:
        return mc.continuum_receptance(WIRE, alpha * C_WAVE, omega)
    return mc.lattice_receptance(WIRE, alpha * C_WAVE, omega, element, spread_power)


def continuum_receptance(alpha, omega) -> complex:
    return mc.continuum_receptance(WIRE, alpha * C_WAVE, omega)


def continuum_quadrature(alpha, omega) -> complex:
    return mc.continuum_quadrature(WIRE, alpha * C_WAVE, omega)


def missing_compliance(alpha, omega, element, spread_power=4):
    """H_c − H_l in units of l/T."""
    return mc.missing_compliance(WIRE, alpha * C_WAVE, omega, element, spread_power) / (element / T)


def low_pass_fit(alpha, element, f_max=100.0, df=5.0):
    """C0/(1 + iΩτ) fitted (least squares, complex) to the missing compliance over 0 … f_max."""
    from scipy.optimize import least_squares
    fs = np.arange(0.0, f_max + 1e-9, df)
    need = np.array([missing_compliance(alpha, 2 * np.pi * f, element) for f in fs])

    def res(p):
        m = p[0] / (1 + 1j * 2 * np.pi * fs * p[1])
        return np.concatenate([(m - need).real, (m - need).imag])
    sol = least_squares(res, [0.2, 1 / (2 * np.pi * 40)])
    return sol.x[0], 1 / (2 * np.pi * sol.x[1]), float(np.sqrt(np.mean(sol.fun ** 2))), fs, need


def correction_kernel(alpha, element, h, f_max=8000.0, df=0.5, spread_power=4):
    """catenary_model.moving_contact.contact_kernel at v = α c: (taps [m/N], acausal rms fraction)."""
    return mc.contact_kernel(WIRE, alpha * C_WAVE, element, h, f_max, df, spread_power)


def time_domain(element, alpha, h, force=100.0, length=300.0, x0=40.0, t_end=2.5, t_avg=1.0):
    """Mean of Σ N_j(x_c) u_j over the last t_avg of a run of the lattice (trapezoidal Newmark)
    under a constant force moving at α c from x0, started from the static solution; per unit force."""
    from scipy.linalg import solveh_banded
    aM, bK = rayleigh()
    v = alpha * C_WAVE
    n = int(round(length / element)) + 1
    Md = RHO * element * ((1 - MU) + MU * 4 / 6) * np.ones(n)
    Mo = RHO * element * MU / 6 * np.ones(n - 1)
    Ks = 2 * T / element * np.ones(n)
    Ko = -T / element * np.ones(n - 1)
    Md[[0, -1]] /= 2
    Ks[[0, -1]] = T / element                    # free ends, far from the load and damped
    Kd = Ks + K_FOUNDATION * element
    Cd, Co = aM * Md + bK * Ks, aM * Mo + bK * Ko
    from numerics.newmark import coefficients, update
    c = coefficients(h)                          # trapezoidal (β = 1/4, γ = 1/2)
    S = np.zeros((2, n))
    S[0, 1:] = Ko + c.a0 * Mo + c.a1 * Co
    S[1] = Kd + c.a0 * Md + c.a1 * Cd

    def band_product(d, o, x):
        y = d * x
        y[:-1] += o * x[1:]
        y[1:] += o * x[:-1]
        return y

    def load(t):
        f = np.zeros(n)
        xc = x0 + v * t
        j = int(xc // element)
        s = xc / element - j
        f[j] += force * (1 - s)
        f[j + 1] += force * s
        return f, j, s
    K = np.zeros((2, n))
    K[0, 1:] = Ko
    K[1] = Kd
    u = solveh_banded(K, load(0.0)[0])
    ud = np.zeros(n)
    udd = np.zeros(n)
    seen = []
    steps = int(round(t_end / h))
    for k in range(1, steps + 1):
        t = k * h
        f, j, s = load(t)
        rhs = (f + band_product(Md, Mo, c.a0 * u + c.a2 * ud + c.a3 * udd)
               + band_product(Cd, Co, c.a1 * u + c.a4 * ud + c.a5 * udd))
        un = solveh_banded(S, rhs)
        ud, udd = update(c, un, u, ud, udd)
        u = un
        if t > t_end - t_avg:
            seen.append(u[j] * (1 - s) + u[j + 1] * s)
    return float(np.mean(seen)) / force


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--alphas", type=float, nargs="+", default=[0.0, 0.57, 0.68], help="v/c")
    ap.add_argument("--elements", type=float, nargs="+", default=[0.5, 0.25, 0.125])
    ap.add_argument("--frequencies", type=float, nargs="+", default=[0.0, 5.0, 13.0, 20.0, 30.0, 50.0, 80.0])
    ap.add_argument("--bspline", action="store_true", help="also the quadratic B-spline spread of the contact")
    ap.add_argument("--fit", action="store_true", help="the first-order low-pass fit of the missing compliance")
    ap.add_argument("--check", action="store_true", help="time-domain check of H_l(0) at the first α")
    a = ap.parse_args(argv)
    print(f"uniform wire T = {T:g} N, ρ = {RHO:g} kg/m (c = {C_WAVE:.1f} m/s), foundation {K_FOUNDATION:g} N/m², "
          f"Rayleigh {RATIO:g} over {BAND[0]:g}–{BAND[1]:g} Hz, μ = {MU:g}\n")
    print("missing compliance H_c − H_l under the moving load, in l/T (real / imaginary); the static "
          "local deflection supplies 1/6 = 0.1667 at every frequency\n")
    print("| v/c | f [Hz] | " + " | ".join(f"l = {e:g} m" for e in a.elements) + " |")
    print("|---|---|" + "---|" * len(a.elements))
    for al in a.alphas:
        for f in a.frequencies:
            cells = [missing_compliance(al, 2 * np.pi * f, e) for e in a.elements]
            print(f"| {al:g} | {f:g} | " + " | ".join(f"{c.real:+.3f} {c.imag:+.3f}i" for c in cells) + " |",
                  flush=True)
    if a.bspline:
        print("\nquadratic B-spline spread (load and read-out), Ω = 0, in l/T\n")
        print("| v/c | " + " | ".join(f"l = {e:g} m" for e in a.elements) + " |")
        print("|---|" + "---|" * len(a.elements))
        for al in a.alphas:
            print(f"| {al:g} | " + " | ".join(f"{missing_compliance(al, 0.0, e, 6).real:+.4f}" for e in a.elements)
                  + " |", flush=True)
    if a.fit:
        print("\nfirst-order low-pass C0 / (1 + iΩτ) fitted over 0–100 Hz\n")
        print("| v/c | l [m] | C0 [l/T] | corner [Hz] | rms misfit [l/T] |")
        print("|---|---|---|---|---|")
        for al in a.alphas:
            for e in a.elements:
                c0, fc, rms, _, _ = low_pass_fit(al, e)
                print(f"| {al:g} | {e:g} | {c0:.4f} | {fc:.1f} | {rms:.4f} |", flush=True)
    if a.check:
        al = a.alphas[-1]
        print(f"\ntime-domain check at v/c = {al:g} (trapezoidal, h = 50 µs, 2.5 s, mean of the last 1 s)\n")
        print("| l [m] | time domain [µm/N] | formula H_l(0) [µm/N] | continuum H_c(0) [µm/N] |")
        print("|---|---|---|---|")
        for e in a.elements:
            print(f"| {e:g} | {1e6 * time_domain(e, al, 5e-5):.4f} | {1e6 * receptance(al, 0.0, e).real:.4f} | "
                  f"{1e6 * receptance(al, 0.0, 0.0).real:.4f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
