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
from catenary_model.discretise import _rayleigh  # noqa: E402  (the scenario's Rayleigh fit, as the solvers make it)
from scenarios.scenario import load_scenario, scenario_path  # noqa: E402

_DESIGN = load_scenario(scenario_path("en50318_300")).catenary   # the wire modelled: its contact wire
T, RHO = _DESIGN.contact_wire.tension, _DESIGN.contact_wire.linear_mass
RATIO, BAND = _DESIGN.damping.contact_ratio, tuple(_DESIGN.damping.band_hz)
MU = _DESIGN.consistent_mass_fraction
K_FOUNDATION = 1000.0               # N/m², a regulariser: decay length sqrt(T/k_f) = 4.5 m
C_WAVE = float(np.sqrt(T / RHO))


def rayleigh():
    """(α_M, β_K) of the contact wire."""
    return _rayleigh(RATIO, BAND)


def wavenumbers(q_fine=5.0, q_max=4e4, n=50_001):
    """A grid fine near q = 0 (the radiating poles of the continuum at Ω > 0) and geometric beyond
    (10× the points changes the missing compliance by < 4e-9 l/T at 0–200 Hz, 0.5 and 0.35 m)."""
    qa = np.linspace(0.0, q_fine, n)
    qb = np.geomspace(q_fine, q_max, n)[1:]
    qp = np.concatenate([qa, qb])
    return np.concatenate([-qp[::-1], qp[1:]]), q_max


Q, Q_MAX = wavenumbers()


_LATTICE = {}     # (element, spread_power, grid) → the Ω-independent parts of the integrand


def _lattice_terms(element, spread_power):
    """The wavenumber grid cut at 80π/l (beyond it the hat's sinc⁴ has fallen below 1e-9 of its
    peak) and the parts of the lattice integrand that do not depend on the frequency."""
    key = (element, spread_power, id(Q))
    if key not in _LATTICE:
        q = Q[np.abs(Q) <= 80 * np.pi / element]
        th = q * element
        m = (1.0 - MU) + MU * (2.0 + np.cos(th)) / 3.0
        K = (2.0 * T / element) * (1.0 - np.cos(th))
        N2 = element ** 2 * np.sinc(th / (2 * np.pi)) ** spread_power
        _LATTICE.clear()
        _LATTICE[key] = (q, RHO * element * m, K + K_FOUNDATION * element, K, N2)
    return _LATTICE[key]


def receptance(alpha: float, omega: float, element: float, spread_power: int = 4) -> complex:
    """Mean receptance [m/N] under the moving load: the continuum (element = 0) or the lattice;
    ``spread_power`` 4 is the hat (N̂² ∝ sinc⁴), 6 the quadratic B-spline (sinc⁶)."""
    if element == 0.0:
        return continuum_receptance(alpha, omega)
    aM, bK = rayleigh()
    q, mass, stiff, K, N2 = _lattice_terms(element, spread_power)
    w = omega - alpha * C_WAVE * q
    D = -mass * w ** 2 + stiff + 1j * w * (aM * mass + bK * K)
    return complex(np.trapezoid(N2 / D, q) / (2 * np.pi * element))


def continuum_coefficients(alpha, omega):
    """D_c(q) as a polynomial in q (highest power first): with w = Ω − v q,
    −ρ w² + T q² + k_f + i w (α_M ρ + β_K T q²) is cubic in q (quadratic at rest)."""
    aM, bK = rayleigh()
    v = alpha * C_WAVE
    c = [-1j * v * bK * T, -RHO * v * v + T + 1j * omega * bK * T, 2 * RHO * omega * v - 1j * v * aM * RHO,
         -RHO * omega * omega + K_FOUNDATION + 1j * omega * aM * RHO]
    return c[1:] if v == 0.0 else c


def continuum_receptance(alpha, omega) -> complex:
    """H_c in closed form: (1/2π) ∫ dq / D_c(q) by residues, the roots of D_c above the real axis
    (D_c decays at least as q², so the arc vanishes): i Σ 1 / D_c'(r)."""
    c = continuum_coefficients(alpha, omega)
    d = np.polyder(np.poly1d(c))
    return complex(1j * sum(1.0 / d(r) for r in np.roots(c) if r.imag > 0))


def continuum_quadrature(alpha, omega) -> complex:
    """The same integral on the wavenumber grid — the check of the closed form.  Moving, D_c grows
    as q³ beyond q ≈ (1 − α²)/(β_K v) and the part beyond the grid is negligible; at rest it grows
    as c₂ q², and the part beyond is 2/(c₂ Q_max)."""
    c = continuum_coefficients(alpha, omega)
    D = np.polyval(c, Q)
    tail = 2.0 / (c[0] * Q_MAX) if len(c) == 3 else 0.0
    return complex((np.trapezoid(1.0 / D, Q) + tail) / (2 * np.pi))


def missing_compliance(alpha, omega, element, spread_power=4):
    """H_c − H_l in units of l/T."""
    return (receptance(alpha, omega, 0.0) - receptance(alpha, omega, element, spread_power)) / (element / T)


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
    """The missing compliance as a causal FIR at step h: taps g_k [m/N] with z_n = Σ_k g_k F_{n-k}.

    The impulse response n(τ) of H_c − H_l comes from an inverse real FFT of the missing
    compliance up to f_max (every 0.5 Hz below 100 Hz, 5 Hz to 1 kHz, 25 Hz beyond, interpolated
    onto the df grid; the FFT's period is 1/df = 2 s, the kernel is its first half, 1 s).  With the contact force linear between
    steps (as Newmark takes it) z(t_n) = Σ_k F_{n-k} ∫ n(τ) Λ(τ/h − k) dτ, Λ the hat of width 2h,
    so each tap is the hat-weighted integral of n over [(k-1)h, (k+1)h] (n = 0 before τ = 0).
    ``spread_power`` as in ``receptance`` (6: the quadratic B-spline contact).
    Returns (taps, the rms fraction of the computed n at negative times — a causal difference of
    two causal responses has none: what is there is the ringing of the spectrum's cut at f_max,
    within 1/f_max of τ = 0)."""
    fs = np.unique(np.concatenate([np.arange(0.0, 100.0, 0.5), np.arange(100.0, 1000.0, 5.0),
                                   np.arange(1000.0, f_max, 25.0), [f_max]]))
    need = np.array([receptance(alpha, 2 * np.pi * f, 0.0) - receptance(alpha, 2 * np.pi * f, element, spread_power)
                     for f in fs])
    n_half = int(round(f_max / df))
    grid = np.arange(n_half + 1) * df
    X = np.interp(grid, fs, need.real) + 1j * np.interp(grid, fs, need.imag)
    X[-1] = X[-1].real                       # the Nyquist bin of a real sequence
    fine = np.fft.irfft(X, n=2 * n_half)     # fine[i] ≈ dt n(i dt), dt = 1/(2 f_max)
    negative = float(np.sqrt((fine[n_half:] ** 2).sum() / (fine ** 2).sum()))
    dt = 0.5 / f_max
    tau = np.arange(n_half) * dt             # τ ≥ 0 only
    n_taps = int(np.floor(tau[-1] / h))
    u = tau / h
    taps = np.zeros(n_taps)
    k = np.floor(u).astype(int)              # τ in [k h, (k+1) h): weight 1 − frac to tap k, frac to k + 1
    frac = u - k
    ok = k < n_taps
    np.add.at(taps, k[ok], fine[:n_half][ok] * (1.0 - frac[ok]))
    ok1 = (k + 1) < n_taps
    np.add.at(taps, k[ok1] + 1, fine[:n_half][ok1] * frac[ok1])
    return taps, negative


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
