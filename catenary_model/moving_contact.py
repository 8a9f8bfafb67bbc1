"""The compliance under a moving contact that linear contact-wire elements miss, and the causal
kernel that restores it (docs/physics.md §8, docs/verification.md §7.1).

A contact force F e^{iΩt} moves at speed v along a taut uniform wire (tension T, mass ρ, the
wire's Rayleigh damping α_M, β_K) on a weak elastic foundation k_f (a regulariser: it only makes
the static response finite; the sub-element quantities below do not depend on it to first
order).  In the frame of the load both the continuum and the finite-element lattice are
stationary, so the wire displacement under the load per unit force — the receptance the
pantograph's contact spring is in series with — is a Fourier integral:

* continuum: H_c(Ω) = (1/2π) ∫ dq / D_c(q), D_c = −ρ w² + T q² + k_f + i w (α_M ρ + β_K T q²),
  w = Ω − v q the frequency a material point sees (a cubic in q: in closed form by residues);
* linear elements of length l (mass μ·consistent + (1 − μ)·lumped), the load and the read-out
  through the hat functions N: H_l(Ω) = (1/2π l) ∫ N̂(q)² / D_l(q) dq, N̂ = l sinc²(q l / 2),
  D_l the lattice's dynamic stiffness at wavenumber q and frequency w.

H_c − H_l is what the nodal interpolation misses.  At rest it is l/(6T), the element mean of the
static local deflection a b/(T l); moving, it falls with frequency (to ≈ 0.04 l/T at 50 Hz on
0.5 m at 300 km/h), which is why the static correction over-softens the contact at the
frequencies that set σ.  ``contact_kernel`` turns H_c − H_l into a causal FIR at the Newmark step:
the local deflection under the load is z_n = Σ_k g_k F_{n−k}.  Nothing in it is fitted.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

import numpy as np
from numerics import defaults as D

KERNEL_FORMAT = 1                  # bump when the computation changes: cached kernels are keyed by it
FOUNDATION = 1000.0                # N/m², the regulariser: decay length sqrt(T/k_f) ≈ 4.5 m on 20 kN


@dataclass(frozen=True)
class UniformWire:
    """The contact wire as the analysis sees it: uniform, tensioned, Rayleigh-damped."""
    tension: float                 # N
    linear_mass: float             # kg/m
    alpha_m: float                 # Rayleigh mass coefficient [1/s]
    beta_k: float                  # Rayleigh stiffness coefficient [s]
    mass_fraction: float           # μ of the element mass matrix (catenary_model.wires)
    foundation: float = FOUNDATION

    @property
    def wave_speed(self) -> float:
        return float(np.sqrt(self.tension / self.linear_mass))

    @classmethod
    def of_design(cls, design) -> "UniformWire":
        """The contact wire of a CatenaryDesign, with the Rayleigh fit the discretisation makes."""
        from .discretise import _rayleigh
        a_m, b_k = _rayleigh(design.damping.contact_ratio, design.damping.band_hz)
        cw = design.contact_wire
        return cls(float(cw.tension), float(cw.linear_mass), float(a_m), float(b_k),
                   float(design.consistent_mass_fraction))


def wavenumbers(q_fine=5.0, q_max=4e4, n=50_001):
    """A grid fine near q = 0 (the radiating poles of the continuum at Ω > 0) and geometric beyond
    (10× the points changes the missing compliance by < 4e-9 l/T at 0–200 Hz, 0.5 and 0.35 m)."""
    qa = np.linspace(0.0, q_fine, n)
    qb = np.geomspace(q_fine, q_max, n)[1:]
    qp = np.concatenate([qa, qb])
    return np.concatenate([-qp[::-1], qp[1:]]), q_max


Q, Q_MAX = wavenumbers()
_LATTICE: dict = {}                # the last lattice's Ω-independent terms (one kernel at a time)


def _lattice_terms(wire: UniformWire, element: float, spread_power: int):
    """The grid cut at 80π/l (beyond it the hat's sinc⁴ has fallen below 1e-9 of its peak) and
    the parts of the lattice integrand that do not depend on the frequency."""
    key = (wire, element, spread_power)
    if key not in _LATTICE:
        q = Q[np.abs(Q) <= 80 * np.pi / element]
        th = q * element
        mu = wire.mass_fraction
        m = (1.0 - mu) + mu * (2.0 + np.cos(th)) / 3.0
        K = (2.0 * wire.tension / element) * (1.0 - np.cos(th))
        N2 = element ** 2 * np.sinc(th / (2 * np.pi)) ** spread_power
        _LATTICE.clear()
        _LATTICE[key] = (q, wire.linear_mass * element * m, K + wire.foundation * element, K, N2)
    return _LATTICE[key]


def lattice_receptance(wire: UniformWire, speed: float, omega: float, element: float,
                       spread_power: int = 4) -> complex:
    """Mean receptance [m/N] of the lattice under the moving load; ``spread_power`` 4 is the hat
    (N̂² ∝ sinc⁴), 6 the quadratic B-spline (sinc⁶)."""
    q, mass, stiff, K, N2 = _lattice_terms(wire, element, spread_power)
    w = omega - speed * q
    D = -mass * w ** 2 + stiff + 1j * w * (wire.alpha_m * mass + wire.beta_k * K)
    return complex(np.trapezoid(N2 / D, q) / (2 * np.pi * element))


def continuum_coefficients(wire: UniformWire, speed: float, omega: float):
    """D_c(q) as a polynomial in q (highest power first): with w = Ω − v q,
    −ρ w² + T q² + k_f + i w (α_M ρ + β_K T q²) is cubic in q (quadratic at rest)."""
    T, rho, aM, bK, v = wire.tension, wire.linear_mass, wire.alpha_m, wire.beta_k, speed
    c = [-1j * v * bK * T, -rho * v * v + T + 1j * omega * bK * T, 2 * rho * omega * v - 1j * v * aM * rho,
         -rho * omega * omega + wire.foundation + 1j * omega * aM * rho]
    return c[1:] if v == 0.0 else c


def continuum_receptance(wire: UniformWire, speed: float, omega: float) -> complex:
    """H_c in closed form: (1/2π) ∫ dq / D_c(q) by residues, the roots of D_c above the real axis
    (D_c decays at least as q², so the arc vanishes): i Σ 1 / D_c'(r)."""
    c = continuum_coefficients(wire, speed, omega)
    d = np.polyder(np.poly1d(c))
    return complex(1j * sum(1.0 / d(r) for r in np.roots(c) if r.imag > 0))


def continuum_quadrature(wire: UniformWire, speed: float, omega: float) -> complex:
    """The same integral on the wavenumber grid — the check of the closed form.  Moving, D_c grows
    as q³ and the part beyond the grid is negligible; at rest it grows as c₂ q², and the part
    beyond is 2/(c₂ Q_max)."""
    c = continuum_coefficients(wire, speed, omega)
    D = np.polyval(c, Q)
    tail = 2.0 / (c[0] * Q_MAX) if len(c) == 3 else 0.0
    return complex((np.trapezoid(1.0 / D, Q) + tail) / (2 * np.pi))


def missing_compliance(wire: UniformWire, speed: float, omega: float, element: float,
                       spread_power: int = 4) -> complex:
    """H_c − H_l [m/N]."""
    return continuum_receptance(wire, speed, omega) - lattice_receptance(wire, speed, omega, element, spread_power)


def contact_kernel(wire: UniformWire, speed: float, element: float, h: float, f_max: float = 8000.0,
                   df: float = 0.5, spread_power: int = 4) -> tuple[np.ndarray, float]:
    """The missing compliance as a causal FIR at step h: taps g_k [m/N], z_n = Σ_k g_k F_{n−k}.

    The impulse response n(τ) of H_c − H_l comes from an inverse real FFT of the missing
    compliance up to f_max (every 0.5 Hz below 100 Hz, 5 Hz to 1 kHz, 25 Hz beyond, interpolated
    onto the df grid; the FFT's period is 1/df = 2 s, the kernel is its first half, 1 s).  With the
    contact force linear between steps (as Newmark takes it) z(t_n) = Σ_k F_{n−k} ∫ n(τ) Λ(τ/h − k) dτ,
    Λ the hat of width 2h, so each tap is the hat-weighted integral of n over [(k−1)h, (k+1)h]
    (n = 0 before τ = 0).  Returns (taps, the rms fraction of the computed n at negative times —
    a causal difference of two causal responses has none: what is there is the ringing of the
    spectrum's cut at f_max, within 1/f_max of τ = 0)."""
    fs = np.unique(np.concatenate([np.arange(0.0, 100.0, 0.5), np.arange(100.0, 1000.0, 5.0),
                                   np.arange(1000.0, f_max, 25.0), [f_max]]))
    need = np.array([missing_compliance(wire, speed, 2 * np.pi * f, element, spread_power) for f in fs])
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


def cached_contact_kernel(wire: UniformWire, speed: float, element: float, h: float,
                          cache_root=None) -> np.ndarray:
    """``contact_kernel``'s taps, kept in ``<cache>/contact_kernels`` (≈ 2 s to compute, read in
    milliseconds), with their size and SHA-256 beside them (``<file>.sha256``).  The key is every
    input and KERNEL_FORMAT; a kernel that does not match its checksum is reported on stderr and
    computed again, as is one that cannot be read; an unwritable cache computes it each time."""
    import io

    from numerics.defaults import cache_folder
    from numerics.files import read_cached, write_checked
    key = json.dumps({"format": KERNEL_FORMAT, "wire": asdict(wire), "speed": float(speed),
                      "element": float(element), "h": float(h)}, sort_keys=True)
    path = cache_folder(cache_root) / "contact_kernels" / (hashlib.sha256(key.encode()).hexdigest()[:32] + ".npy")
    data = read_cached(path, "moving-load kernel")   # None: absent, without its checksum, or damaged
    if data is not None:
        try:
            taps = np.load(io.BytesIO(data), allow_pickle=False)
            if taps.ndim == 1 and taps.size and np.all(np.isfinite(taps)):
                return taps
        except (OSError, ValueError):
            pass                             # whole, but not a kernel: computed again
    taps, _ = contact_kernel(wire, speed, element, h)
    try:
        buf = io.BytesIO()
        np.save(buf, taps, allow_pickle=False)
        write_checked(path, buf.getvalue())
    except OSError:
        pass
    return taps


def with_contact_kernel(system, speeds, h: float, cache_root=None):
    """The system with the moving-load kernel of each pantograph (its constant speed [m/s], the
    Newmark step h) when its design asks for one (``local_deflection = "moving-load"``); any other
    system is returned as it is.  A kernel is sampled at h, so the solver must step with h."""
    from dataclasses import replace
    if system.design.local_deflection != D.MOVING_LOAD:
        return system
    speeds = [float(v) for v in speeds]
    if not speeds or not all(np.isfinite(v) and v > 0.0 for v in speeds):
        raise ValueError(f"local_deflection = 'moving-load': the kernel needs each pantograph's constant speed "
                         f"> 0 m/s, got {speeds}")
    if not (np.isfinite(h) and h > 0.0):
        raise ValueError(f"local_deflection = 'moving-load': the kernel needs the Newmark step h > 0 s, got {h!r}")
    return replace(system, contact_kernel=kernel_taps(system.design, speeds, h, cache_root), contact_kernel_step=float(h))


def kernel_taps(design, speeds, h: float, cache_root=None) -> np.ndarray:
    """The kernel of each pantograph's speed (rows) for the design's contact wire and element
    length at the step h: what ``with_contact_kernel`` puts on a system — the same for every
    piece of a line (a moving window's systems: ``catenary_model.window.MovingWindow.set_kernel``)."""
    wire = UniformWire.of_design(design)
    speeds = [float(v) for v in speeds]
    by_speed = {v: cached_contact_kernel(wire, v, design.element_length, h, cache_root) for v in set(speeds)}
    return np.vstack([by_speed[v] for v in speeds])
