"""Verification of the discretised dynamics against closed-form results.

* taut string: natural frequencies (with and without EI) and the wave speed of a pulse;
* energy conservation of the trapezoidal rule (linear droppers, EA rank-1 term included);
* static equilibrium with the pantograph pressing (pantograph lower-spring relief);
* the contact law holds in the recorded monolithic outputs;
* mesh / time-step convergence of σ and uplift on a shortened EN 50318 section.

Measured numbers: docs/verification.md (``python scripts/verification_numbers.py``).
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.sparse as sp

from catenary_model import banded
from catenary_model.design import CatenaryDesign, Damping, Droppers, SteadyArm, Wire
from catenary_model.discretise import discretise, with_droppers
from catenary_model.monolithic import PantographRun, simulate
from catenary_model.solver import CatenaryIntegrator, SolverOptions
from catenary_model.wires import bending_matrix, string_matrices
from pantograph_model.design import en50318_pantograph
from simulation.run import run_monolithic
from simulation.summary import summarize
from scenarios.scenario import load_scenario
from simulation.case import former_default

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
L, T, m = 60.0, 20000.0, 1.35          # contact wire of the EN 50318 catenary, one span


def _string_dense(el, EI=0.0):
    """Dense K, M of a pinned string (+EI stencil) of length L with uniform elements el."""
    N = int(round(L / el))
    x = np.linspace(0.0, L, N + 1)
    r, c, kv, mv = string_matrices(x, m, T)
    rb, cb, kb = bending_matrix(x, EI)
    K = sp.coo_matrix((np.concatenate([kv, kb]), (np.concatenate([r, rb]), np.concatenate([c, cb]))),
                      shape=(N + 1, N + 1)).toarray()[1:-1, 1:-1]
    M = sp.coo_matrix((mv, (r, c)), shape=(N + 1, N + 1)).toarray()[1:-1, 1:-1]
    return K, M


def _exact(n, EI=0.0):
    return n / (2 * L) * np.sqrt(T / m) * np.sqrt(1 + (n * np.pi / L) ** 2 * EI / T)


@pytest.mark.parametrize("el", [2.0, 1.0, 0.5])
def test_string_frequencies_averaged_mass(el):
    K, M = _string_dense(el)
    f = np.sqrt(sl.eigh(K, M, eigvals_only=True)[:10]) / (2 * np.pi)
    n = np.arange(1, 11)
    theta = n * np.pi * el / L                       # k l
    # the discrete dispersion relation of the averaged mass m l/12 [[5,1],[1,5]] on a uniform
    # mesh, ω² = 6T(2 − 2cos θ)/(m l²(5 + cos θ)), holds to round-off (1e-10: eigh accuracy)
    f_disc = np.sqrt(6 * T * (2 - 2 * np.cos(theta)) / (m * el ** 2 * (5 + np.cos(theta)))) / (2 * np.pi)
    assert f == pytest.approx(f_disc, rel=1e-10)
    # and its error vs the continuum is −θ⁴/480 + O(θ⁶): bound with 10 % slack for the O(θ⁶) term
    err = f / _exact(n) - 1
    assert np.all(err < 0)
    assert np.all(np.abs(err) <= 1.1 * theta ** 4 / 480)
    assert np.all(np.abs(err) >= 0.9 * theta ** 4 / 480)


@pytest.mark.parametrize("mu", [0.0, 0.3, 0.737, 1.0])
def test_string_frequencies_mass_fraction(mu):
    """consistent_mass_fraction μ (μ·consistent + (1 − μ)·lumped): the uniform-mesh dispersion
    relation ω² = T(2 − 2cos θ)/(m l²(1 − μ(1 − cos θ)/3)) holds to round-off, and its
    leading error against the continuum is (μ/6 − 1/12)θ² in ω², i.e. (μ/12 − 1/24)θ² in ω."""
    el = 1.0
    N = int(round(L / el))
    x = np.linspace(0.0, L, N + 1)
    r, c, kv, mv = string_matrices(x, m, T, mu)
    K = sp.coo_matrix((kv, (r, c)), shape=(N + 1, N + 1)).toarray()[1:-1, 1:-1]
    M = sp.coo_matrix((mv, (r, c)), shape=(N + 1, N + 1)).toarray()[1:-1, 1:-1]
    f = np.sqrt(sl.eigh(K, M, eigvals_only=True)[:10]) / (2 * np.pi)
    n = np.arange(1, 11)
    theta = n * np.pi * el / L
    f_disc = np.sqrt(T * (2 - 2 * np.cos(theta)) / (m * el ** 2 * (1 - mu * (1 - np.cos(theta)) / 3))) / (2 * np.pi)
    assert f == pytest.approx(f_disc, rel=1e-10)
    if mu != 0.5:
        lead = (mu / 12 - 1 / 24) * theta ** 2
        err = f / _exact(n) - 1
        # the O(θ⁴) remainder is < 20 % of the leading term for θ ≤ 0.52 and these μ
        assert np.all(np.abs(err - lead) <= 0.2 * np.abs(lead))


def test_string_mass_fraction_half_is_the_averaged_mass_bit_for_bit():
    """The default μ = 1/2 is computed exactly as before (bundled results stay bit-identical)."""
    x = np.array([0.0, 0.25, 0.5, 0.875, 1.0])
    le = np.diff(x)
    _, _, _, mv = string_matrices(x, m, T)
    _, _, _, mv2 = string_matrices(x, m, T, 0.5)
    ref = np.concatenate([5 * (m * le / 12.0), m * le / 12.0, m * le / 12.0, 5 * (m * le / 12.0)])
    assert np.array_equal(mv, ref) and np.array_equal(mv2, ref)


def test_string_averaged_mass_beats_consistent_and_lumped():
    """Why the averaged mass: the consistent (θ²/24 high) and lumped (θ²/24 low) errors cancel."""
    el = 1.0
    K, M = _string_dense(el)
    n = 10
    N = int(L / el)
    ml = m * el
    cons = (np.diag(np.full(N + 1, 4 * ml / 6)) + np.diag(np.full(N, ml / 6), 1)
            + np.diag(np.full(N, ml / 6), -1))[1:-1, 1:-1]
    lump = np.diag(np.full(N - 1, ml))
    f = lambda MM: np.sqrt(sl.eigh(K, MM, eigvals_only=True)[n - 1]) / (2 * np.pi)
    e_avg, e_cons, e_lump = (abs(f(MM) / _exact(n) - 1) for MM in (M, cons, lump))
    theta = n * np.pi * el / L
    # consistent/lumped are O(θ²) = θ²/24 (±10 % for the next term); averaged 2 orders better
    assert e_cons == pytest.approx(theta ** 2 / 24, rel=0.1)
    assert e_lump == pytest.approx(theta ** 2 / 24, rel=0.1)
    assert e_avg < 0.02 * e_cons


@pytest.mark.parametrize("el", [1.0, 0.5])
def test_string_with_bending_pinned(el):
    """f_n = n/(2L) sqrt(T/m) sqrt(1 + (nπ/L)² EI/T); the curvature stencil is exact on sines."""
    EI = 150.0                                         # ~ a 120 mm² copper contact wire
    K, M = _string_dense(el, EI)
    f = np.sqrt(sl.eigh(K, M, eigvals_only=True)[:10]) / (2 * np.pi)
    n = np.arange(1, 11)
    th = n * np.pi * el / L
    s = 2 - 2 * np.cos(th)
    f_disc = np.sqrt((T * s / el + EI * s ** 2 / el ** 3) / (m * el * (5 + np.cos(th)) / 6)) / (2 * np.pi)
    assert f == pytest.approx(f_disc, rel=1e-10)       # round-off of eigh
    # vs the continuum: string part −θ⁴/480, bending part O(θ²)·(EI k²/T): bound both
    bound = th ** 4 / 480 + th ** 2 / 12 * (n * np.pi / L) ** 2 * EI / T * 1.1
    assert np.all(np.abs(f / _exact(n, EI) - 1) <= bound)
    # EI raises the frequencies by the expected factor (within the discretisation bound)
    f0 = np.sqrt(sl.eigh(*_string_dense(el), eigvals_only=True)[:10]) / (2 * np.pi)
    ratio = np.sqrt(1 + (n * np.pi / L) ** 2 * EI / T)
    assert f / f0 == pytest.approx(ratio, rel=2 * bound.max())


def _one_span(el=0.25, EI=0.0):
    """CatenarySystem of one span without droppers: contact wire and messenger decoupled."""
    return discretise(CatenaryDesign(
        span_lengths=(L,), encumbrance=1.2, dropper_positions=((),), contact_presag=((),),
        messenger=Wire(1.07, 16000.0, 12e6), contact_wire=Wire(m, T, 0.0, EI), droppers=Droppers(),
        steady_arm=SteadyArm(1.0, 0.0, True), damping=Damping(0.0, 0.0, (1.0, 20.0)),
        element_length=el, messenger_ea_coupling=False))


def test_assembled_system_contains_the_string():
    """The contact-wire block of the assembled CatenarySystem has the string's frequencies."""
    s = _one_span(el=1.0)
    K, M = banded.to_dense(s.K), banded.to_dense(s.M)
    cdof = s.wire_dof[s.wire_dof >= 0]
    # decoupled: no stiffness/mass between contact and messenger DOFs without droppers
    mdof = s.messenger_dof[s.messenger_dof >= 0]
    assert np.all(K[np.ix_(cdof, mdof)] == 0) and np.all(M[np.ix_(cdof, mdof)] == 0)
    f = np.sqrt(sl.eigh(K[np.ix_(cdof, cdof)], M[np.ix_(cdof, cdof)], eigvals_only=True)[:5]) / (2 * np.pi)
    Kd, Md = _string_dense(1.0)
    f_ref = np.sqrt(sl.eigh(Kd, Md, eigvals_only=True)[:5]) / (2 * np.pi)
    assert f == pytest.approx(f_ref, rel=1e-12)         # same matrices, round-off


def test_pulse_wave_speed():
    """A right-going Gaussian pulse on the string travels at c = sqrt(T/m)."""
    s = _one_span(el=0.25)
    cat = CatenaryIntegrator(with_droppers(s, kappa=1.0), SolverOptions(h=1e-4))
    dofs, xs = s.wire_dof, s.wire_x
    inner = dofs >= 0
    c, sig, x0 = np.sqrt(T / m), 1.5, 15.0
    f = np.exp(-0.5 * ((xs[inner] - x0) / sig) ** 2) * 0.01
    q = np.zeros(s.n_dof); v = np.zeros(s.n_dof)
    q[dofs[inner]] = f
    v[dofs[inner]] = c * (xs[inner] - x0) / sig ** 2 * f           # v = −c f'(x − ct)
    cat.q, cat.v = q, v
    cat.a = sl.solveh_banded(s.M, -banded.matvec(s.K, q), lower=True)   # consistent start
    xi = xs[inner]
    ts, peaks = [], []
    for n in range(2500):                                          # 0.25 s, 30 m of travel
        cat.step(1e-4)
        if n % 250 == 249:
            w = cat.q[dofs[inner]]
            i = int(np.argmax(w))
            y0, y1, y2 = w[i - 1:i + 2]
            peaks.append(xi[i] + 0.5 * (xi[1] - xi[0]) * (y0 - y2) / (y0 - 2 * y1 + y2))
            ts.append(cat.t)
    speed = np.polyfit(ts, peaks, 1)[0]
    # 1e-3: dispersion of a σ = 1.5 m pulse on 0.25 m elements is ~3e-5, peak fit ~1e-4
    assert speed == pytest.approx(c, rel=1e-3)
    # the pulse keeps its height (no numerical damping of the trapezoidal rule; 1 %: dispersion)
    assert np.max(cat.q[dofs[inner]]) == pytest.approx(0.01, rel=0.01)


# ---------------------------------------------------------------- EN 50318 short sections

@pytest.fixture(scope="module")
def scenario():
    # en50318_300 on the discretisation these studies are of: the static local deflection with
    # the trapezoidal rule at 1 ms (the bundled file now runs the moving-load one at 0.35 m / 2 ms
    # Fox-Goodwin; tests/test_moving_contact.py and docs/verification.md §7.1)
    return former_default(load_scenario(SCEN / "en50318_300.toml"), element_length=0.25)


def _section(sc, n_spans, **kw):
    d = sc.catenary
    return replace(d, span_lengths=d.span_lengths[:n_spans], dropper_positions=d.dropper_positions[:n_spans],
                   contact_presag=d.contact_presag[:n_spans], **kw)


def _energy(s, q, v):
    """½vᵀMv + ½qᵀ(K + c g gᵀ)q: the EA rank-1 term is part of the stiffness."""
    return (0.5 * v @ banded.matvec(s.M, v) + 0.5 * q @ banded.matvec(s.K, q)
            + 0.5 * s.ea_coefficient * (s.ea_vector @ q) ** 2)


@pytest.mark.parametrize("law", ["continuous", "paper"])
def test_energy_conservation_linear_droppers(scenario, law):
    """κ = 1 (linear droppers), no damping, β = 1/4, γ = 1/2: energy is conserved exactly."""
    d = _section(scenario, 3, element_length=1.0, damping=Damping(0.0, 0.0, (1.0, 20.0)),
                 steady_arm=SteadyArm(1.0, 500.0, True))
    s = discretise(d)
    assert s.ea_coefficient > 0                     # the rank-1 term is in play
    cat = CatenaryIntegrator(with_droppers(s, kappa=1.0, law=law), SolverOptions(h=1e-3))
    cat.static(forces=[1000.0], positions=[75.0])   # initial static deflection (some "slack")
    assert cat.slack.any()                          # κ = 1: slack droppers still act linearly
    q = cat.q
    # released at t = 0: consistent initial acceleration M a = −K_total q
    cat.a = sl.solveh_banded(s.M, -(banded.matvec(s.K, q) + s.ea_coefficient * s.ea_vector * (s.ea_vector @ q)),
                             lower=True)
    E0 = _energy(s, cat.q, cat.v)
    E = []
    for _ in range(5000):                           # 5 s ≈ 5 periods of the 1 Hz span mode, 50 of 10 Hz
        cat.step(1e-3)
        E.append(_energy(s, cat.q, cat.v))
    drift = np.max(np.abs(np.asarray(E) / E0 - 1))
    # 1e-10: the trapezoidal rule is exactly conservative; 5000 banded solves accumulate ~1e-12
    assert drift < 1e-10
    # and the motion is not trivial (the wire is still vibrating at the end)
    assert np.max(np.abs(cat.q)) > 1e-4


def test_energy_decays_with_numerical_dissipation(scenario):
    """Control: β = 0.3025, γ = 0.6 (numerically dissipative) loses energy — the test above has teeth."""
    d = _section(scenario, 3, element_length=1.0, damping=Damping(0.0, 0.0, (1.0, 20.0)))
    s = discretise(d)
    cat = CatenaryIntegrator(with_droppers(s, kappa=1.0), SolverOptions(h=1e-3, beta=0.3025, gamma=0.6))
    cat.static(forces=[300.0], positions=[75.0])
    q = cat.q
    cat.a = sl.solveh_banded(s.M, -(banded.matvec(s.K, q) + s.ea_coefficient * s.ea_vector * (s.ea_vector @ q)),
                             lower=True)
    E0 = _energy(s, cat.q, cat.v)
    for _ in range(2000):
        cat.step(1e-3)
    assert _energy(s, cat.q, cat.v) < 0.95 * E0       # ≥ 5 % lost: clearly not conservative


@pytest.mark.parametrize("beta", [0.25, 1.0 / 12.0], ids=["trapezoidal", "fox-goodwin"])
def test_newmark_phase_of_an_eigenmode(scenario, beta):
    """Free vibration of one eigenmode of the assembled catenary (κ = 1: linear droppers, no
    damping, EA term included) from rest.  Newmark with γ = 1/2 is time-symmetric, so the
    displacement is exactly q₀ cos(ω̄ t) with cos(ω̄h) = 1 − Ω²/(2(1 + βΩ²)), Ω = ωh: the
    integrator must follow it to round-off.  The phase error ω̄/ω − 1 is −Ω²/12 + O(Ω⁴) for the
    trapezoidal rule and +Ω⁴/480 + O(Ω⁶) for Fox–Goodwin (β = 1/12): two orders better, which
    is what removes the time-step error of docs/verification.md §7 (stable for Ω ≤ √6)."""
    d = _section(scenario, 3, element_length=1.0, damping=Damping(0.0, 0.0, (1.0, 20.0)),
                 steady_arm=SteadyArm(1.0, 500.0, True))
    s = discretise(d)
    Md = banded.to_dense(s.M)
    Kd = banded.to_dense(s.K) + s.ea_coefficient * np.outer(s.ea_vector, s.ea_vector)
    w2, phi = sl.eigh(Kd, Md)
    j = 40                                             # a mode of ≈ 30 Hz
    w = np.sqrt(w2[j])
    h = 1e-3
    cat = CatenaryIntegrator(with_droppers(s, kappa=1.0), SolverOptions(h=h, beta=beta))
    cat.q = 1e-3 * phi[:, j] / np.max(np.abs(phi[:, j]))
    cat.a = -w2[j] * cat.q
    q0 = cat.q.copy()
    Om = w * h
    wbar = np.arccos(1 - Om ** 2 / (2 * (1 + beta * Om ** 2))) / h
    steps = 1000
    for _ in range(steps):
        cat.step(h)
    modal = (phi[:, j] @ Md @ cat.q) / (phi[:, j] @ Md @ q0)
    # 1e-8: 1000 banded solves of a well-conditioned system (round-off ~1e-12 per step)
    assert modal == pytest.approx(np.cos(wbar * steps * h), abs=1e-8)
    err = wbar / w - 1
    lead = -Om ** 2 / 12 if beta == 0.25 else Om ** 4 / 480
    assert err == pytest.approx(lead, rel=0.05 if beta == 0.25 else 0.2)   # next-order term


@pytest.fixture(scope="module")
def three_span(scenario):
    return discretise(_section(scenario, 3, element_length=1.0))


@pytest.mark.parametrize("x0", [0.0, 90.0, 100.0])
def test_static_equilibrium_pantograph_pressing(three_span, x0):
    """t = 0: F = F_static − k_eq z_head (lower-spring relief), wire uplift positive; the wire
    position is the catenary's static response to F (local deflection included)."""
    s = three_span
    pan = en50318_pantograph()
    r = simulate(s, [PantographRun(pan, x0, 300 / 3.6)], SolverOptions(), t_end=0.0)
    F, zh, zw = r.force[0, 0], r.z_head[0, 0], r.z_wire[0, 0]
    k1, k2 = pan.stiffnesses
    k_eq = 1 / (1 / k1 + 1 / k2)                       # ≈ 49.4 N/m: the lower spring dominates
    if x0 == 0.0:                                      # at the anchor the wire cannot move
        assert F == pytest.approx(pan.static_force, abs=1e-9)
        assert zw == 0.0 and abs(zh) < 1e-12
        return
    assert zw > 0.0 and zh > 0.0
    # pantograph statics: head rises by (F_s − F)/k_eq; contact spring: F = F_s + k_s (z_h − z_w)
    assert F == pytest.approx(pan.static_force - k_eq * zh, rel=1e-12)     # round-off
    assert F == pytest.approx(pan.static_force + pan.contact_stiffness * (zh - zw), rel=1e-12)
    assert 0 < pan.static_force - F < 5.0              # a few N of relief for ~5 cm uplift
    # the catenary alone under the same F at the same point gives the same wire position
    cat = CatenaryIntegrator(s, SolverOptions())
    cat.static(forces=[F], positions=[x0])
    assert cat.wire_displacement(x0, F)[0] == pytest.approx(zw, rel=1e-10)   # round-off of 2 solves


def test_contact_law_holds_in_monolithic_outputs(three_span):
    """Recorded F = max(0, F_s + k_s (z_head − z_wire)) every step (c_s = 0 here)."""
    pan = en50318_pantograph()
    r = simulate(with_droppers(three_span, kappa=0.0), [PantographRun(pan, 0.0, 300 / 3.6)], SolverOptions())
    on = np.isfinite(r.force[0])
    g = pan.static_force + pan.contact_stiffness * (r.z_head[0, on] - r.z_wire[0, on])
    F = r.force[0, on]
    # 1e-7 N: F ~ 100 N and k_s z ~ 1e3 N, round-off of the recorded displacements
    assert np.max(np.abs(F - np.maximum(g, 0.0))) < 1e-7
    assert np.all(F >= 0.0)


# ---------------------------------------------------------------- convergence (short section)

def _stats(sc, n_spans, el, h):
    s2 = replace(sc, catenary=_section(sc, n_spans, element_length=el))
    summary = summarize(s2, run_monolithic(s2, h=h))
    return summary["pantographs"][0]["std_force_N"], summary["max_uplift_at_support_mm"]


@pytest.fixture(scope="module")
def convergence(scenario):
    """4 spans of en50318_300 (central spans 2-3 evaluated), MK, κ = 1 %; ~6 s in all.
    The full 10-span table: scripts/convergence_table.py (docs/verification.md)."""
    return {key: _stats(scenario, 4, *key) for key in [(0.25, 1e-3), (0.125, 1e-3), (0.25, 5e-4)]}


@pytest.mark.parametrize("finer", [(0.125, 1e-3), (0.25, 5e-4)], ids=["mesh/2", "h/2"])
def test_convergence_sigma_and_uplift(convergence, finer):
    s0, u0 = convergence[(0.25, 1e-3)]
    s1, u1 = convergence[finer]
    # 1 %: the accuracy the scenario defaults claim (element 0.25 m, h 1 ms); measured 0.8 % / 0.7 %
    assert abs(s1 / s0 - 1) < 0.01
    assert abs(u1 / u0 - 1) < 0.01


@pytest.fixture(scope="module")
def convergence_fg(scenario):
    """The same 4 spans with Fox–Goodwin (β = 1/12) and no local deflection under the load
    (docs/verification.md §7); ≈ 20 s in all.  FG is stable for ω_max h ≤ √6, i.e. roughly
    c h/l < 1 here: at 0.125 m it needs h ≤ 0.5 ms."""
    out = {}
    for el, h in [(0.25, 1e-3), (0.25, 5e-4), (0.125, 5e-4)]:
        s2 = replace(scenario, catenary=_section(scenario, 4, element_length=el, local_deflection=False))
        summary = summarize(s2, run_monolithic(s2, h=h, beta=1.0 / 12.0))
        out[(el, h)] = summary["pantographs"][0]["std_force_N"], summary["max_uplift_at_support_mm"]
    return out


@pytest.mark.parametrize("coarse, finer", [((0.25, 1e-3), (0.25, 5e-4)), ((0.25, 5e-4), (0.125, 5e-4))],
                         ids=["h/2", "mesh/2"])
def test_convergence_fox_goodwin_without_local_deflection(convergence_fg, coarse, finer):
    """Each refinement on its own moves σ by < 0.3 % and the uplift by < 0.1 mm (issue 11's
    bounds; measured on these 4 spans: σ +0.005 % (h/2), −0.23 % (mesh/2); uplift ≤ 0.03 mm),
    where the default discretisation moves σ by ≈ 0.8 % each way (test above)."""
    s0, u0 = convergence_fg[coarse]
    s1, u1 = convergence_fg[finer]
    assert abs(s1 / s0 - 1) < 0.003
    assert abs(u1 - u0) < 0.1


def test_fox_goodwin_stability_check(scenario):
    """ω_max (ARPACK) equals the dense generalised eigenvalue problem's; Fox–Goodwin (β = 1/12)
    is refused just above ω_max h = √6 and accepted just below; the trapezoidal rule is never
    checked.  On the 10-span mesh the bound is 1.8 ms at 0.25 m and 0.99 ms at 0.125 m, where
    h = 1 ms was measured unstable (docs/verification.md §7.1)."""
    from catenary_model.solver import SolverError, check_stability, largest_frequency
    s = discretise(_section(scenario, 3, element_length=1.0))
    Kd = banded.to_dense(s.K) + s.ea_coefficient * np.outer(s.ea_vector, s.ea_vector)
    w_dense = np.sqrt(sl.eigh(Kd, banded.to_dense(s.M), eigvals_only=True)[-1])
    w = largest_frequency(s)
    assert w == pytest.approx(w_dense, rel=1e-6)          # ARPACK tol 1e-6
    h_crit = np.sqrt(6.0) / w
    check_stability(s, SolverOptions(h=0.99 * h_crit, beta=1.0 / 12.0))
    with pytest.raises(SolverError, match="unstable"):
        check_stability(s, SolverOptions(h=1.01 * h_crit, beta=1.0 / 12.0))
    with pytest.raises(SolverError, match="unstable"):
        CatenaryIntegrator(s, SolverOptions(h=1.01 * h_crit, beta=1.0 / 12.0))
    check_stability(s, SolverOptions(h=10 * h_crit))      # β = 1/4: unconditionally stable
