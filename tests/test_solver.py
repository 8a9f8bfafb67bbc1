"""Verification of the non-linear step solver (catenary_model.solver, droppers, banded).

* the two dropper laws, point by point;
* Sherman–Morrison for the EA rank-1 term against a dense solve;
* MK's converged state satisfies the non-linear step equation with the bilinear dropper
  forces (DropperSet.tension) to round-off; MI's to its tolerance;
* MI and MK give the same answer at tight tolerance on a moving-pantograph run, both laws,
  κ ∈ {1 %, 0}; MI needs more iterations.
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model import banded
from catenary_model.discretise import discretise, with_droppers
from catenary_model.droppers import DropperSet
from catenary_model.monolithic import PantographRun, simulate
from numerics.newmark import coefficients
from catenary_model.solver import CatenaryIntegrator, SolverError, SolverOptions
from pantograph_model.design import en50318_pantograph
from scenarios.scenario import load_scenario

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


# ---------------------------------------------------------------- dropper laws

@pytest.mark.parametrize("law", ["continuous", "paper"])
def test_dropper_laws_point_by_point(law):
    k, R0, kappa = 1e5, 80.0, 0.01
    ds = DropperSet([0], [1], [k], [R0], kappa, law)
    delta_s = -R0 / k
    def T(delta):
        return float(ds.tension(np.array([delta, 0.0]))[0])
    assert T(0.0) == pytest.approx(R0, rel=1e-15)                  # design state
    assert T(1e-3) == pytest.approx(R0 + 100.0, rel=1e-12)         # tension: k δ
    assert T(delta_s * 0.5) == pytest.approx(R0 / 2, rel=1e-12)
    d = 3 * delta_s                                                # well slack
    if law == "continuous":   # total tension 0 at the slack point, then κk (residual compression)
        assert T(delta_s * (1 - 1e-12)) == pytest.approx(0.0, abs=1e-9)
        assert T(d) == pytest.approx(kappa * k * (d - delta_s), rel=1e-12)
        assert T(d) < 0
    else:                     # eq. (5) literally: the increment is κkδ, a "slack" dropper keeps ≈R0
        assert T(d) == pytest.approx(R0 + kappa * k * d, rel=1e-12)
        assert T(delta_s * (1 + 1e-12)) == pytest.approx((1 - kappa) * R0, rel=1e-9)
    # MI compensating force + linear force = bilinear force; MK matrix/load do the same
    q = np.array([d, 0.0])
    f_nl, mask = ds.compensating_forces(q, 2)
    assert mask.all()
    lin = k * d
    assert lin - f_nl[0] == pytest.approx(T(d) - R0, rel=1e-12)
    ab = np.array([[k, k], [-k, 0.0]])                             # k b bᵀ in band storage
    A = banded.to_dense(ds.corrected_band(ab, mask))
    fK = A @ q - ds.constant_load(mask, 2)
    assert fK[0] == pytest.approx(T(d) - R0, rel=1e-12)
    assert fK[1] == pytest.approx(-(T(d) - R0), rel=1e-12)


def test_dropper_set_rejects_bad_input():
    with pytest.raises(ValueError, match="kappa"):
        DropperSet([0], [1], [1.0], [1.0], 1.5, "continuous")
    with pytest.raises(ValueError, match="law"):
        DropperSet([0], [1], [1.0], [1.0], 0.5, "bilinear")
    with pytest.raises(ValueError, match="algorithm"):
        SolverOptions(algorithm="Newton")


# ---------------------------------------------------------------- linear algebra

def test_sherman_morrison_matches_dense():
    rng = np.random.default_rng(1)
    n, b = 40, 2
    A = np.zeros((n, n))
    for d in range(b + 1):
        v = rng.normal(size=n - d)
        A += np.diag(v, -d) + (np.diag(v, d) if d else 0)
    A += n * np.eye(n)                               # banded, diagonally dominant: SPD
    ab = np.zeros((b + 1, n))
    for d in range(b + 1):
        ab[d, : n - d] = np.diag(A, -d)
    g = rng.normal(size=n)
    c = 3.7
    fac = banded.BandedFactor(ab, c, g)
    r = rng.normal(size=(n, 3))
    x = fac.solve(r)
    assert np.allclose((A + c * np.outer(g, g)) @ x, r, rtol=0, atol=1e-12)   # round-off
    assert np.allclose(fac.solve(r[:, 0]), x[:, 0], rtol=0, atol=1e-14)
    assert np.allclose(banded.matvec(ab, r[:, 0]), A @ r[:, 0], atol=1e-12)
    assert np.array_equal(banded.to_dense(ab), A)


# ---------------------------------------------------------------- residual of the step equation

@pytest.fixture(scope="module")
def three_span():
    sc = load_scenario(SCEN / "en50318_300.toml")
    d = sc.catenary
    return discretise(replace(d, span_lengths=d.span_lengths[:3], dropper_positions=d.dropper_positions[:3],
                              contact_presag=d.contact_presag[:3], element_length=1.0,
                              local_deflection=True))    # the static one: these runs make no kernel


def _residual(s, ds, c, q, rhs_total, bilinear=True):
    """(a0 M + a1 C + K_wires+arms + c g gᵀ) q + Σ_j (T_j(q) − R0_j) b_j − rhs."""
    S = c.a0 * s.M + c.a1 * s.C + s.K                   # K holds droppers at k: remove them ...
    r = banded.matvec(S, q) + s.ea_coefficient * s.ea_vector * (s.ea_vector @ q) - rhs_total
    if not bilinear:
        return r
    lin = ds.k * ds.delta(q)
    f = ds.tension(q) - (-ds.delta_s * ds.k) - lin       # ... and put the bilinear force back
    np.add.at(r, ds.m, f)
    np.add.at(r, ds.c, -f)
    return r


@pytest.mark.parametrize("law", ["continuous", "paper"])
@pytest.mark.parametrize("kappa", [0.01, 0.0])
def test_mk_state_satisfies_nonlinear_equilibrium(three_span, law, kappa):
    """A 300 N force moving at 300 km/h (slackens droppers); after every MK step the residual
    of the step equation with the bilinear dropper forces is round-off."""
    s = three_span
    cat = CatenaryIntegrator(with_droppers(s, kappa=kappa, law=law), SolverOptions(algorithm="MK"))
    c = coefficients(1e-3)
    v = 300 / 3.6
    worst, worst_lin, slack_steps = 0.0, 0.0, 0
    for n in range(1, 1500):
        x = v * n * 1e-3
        rhs = cat.load_vector([300.0], [x]) + cat.history(c)
        cat.step(1e-3, [300.0], [x])
        r = _residual(s, cat.droppers, c, cat.q, rhs)
        scale = np.max(np.abs(rhs))
        worst = max(worst, np.max(np.abs(r)) / scale)
        if cat.slack.any():
            slack_steps += 1
            # control: the same state with *linear* dropper forces is far from equilibrium
            rl = _residual(s, cat.droppers, c, cat.q, rhs, bilinear=False)
            worst_lin = max(worst_lin, np.max(np.abs(rl)) / scale)
    assert slack_steps > 100                   # the non-linearity is exercised
    # 1e-13 relative to |rhs|: round-off (measured 6e-16), with room for other BLAS/LAPACK builds
    assert worst < 1e-13
    assert worst_lin > 1e-4


def test_mi_state_satisfies_equilibrium_to_its_tolerance(three_span):
    s = three_span
    tol = 1e-10
    cat = CatenaryIntegrator(with_droppers(s, kappa=0.01), SolverOptions(algorithm="MI", tol=tol, max_iterations=200))
    c = coefficients(1e-3)
    worst = 0.0
    for n in range(1, 1000):
        x = 300 / 3.6 * n * 1e-3
        rhs = cat.load_vector([300.0], [x]) + cat.history(c)
        cat.step(1e-3, [300.0], [x])
        worst = max(worst, np.max(np.abs(_residual(s, cat.droppers, c, cat.q, rhs))))
    # the last MI update changes q by ≤ tol, the residual is ≤ (1−κ)k·2·tol per dropper DOF
    assert worst <= 2 * 1e5 * 2 * tol


def test_static_solve_is_an_equilibrium(three_span):
    s = three_span
    cat = CatenaryIntegrator(with_droppers(s, kappa=0.0), SolverOptions())
    cat.static(forces=[400.0, 150.0], positions=[75.0, 100.5])
    from numerics.newmark import static_coefficients
    rhs = cat.load_vector([400.0, 150.0], [75.0, 100.5])
    r = _residual(s, cat.droppers, static_coefficients(), cat.q, rhs)
    assert cat.slack.any()
    assert np.max(np.abs(r)) < 1e-9 * 400          # round-off (cond of K ~ 1e8)


def test_mi_not_converged_raises(three_span):
    cat = CatenaryIntegrator(with_droppers(three_span, kappa=0.0), SolverOptions(algorithm="MI", max_iterations=2, tol=1e-15))
    with pytest.raises(SolverError, match="MI: not converged"):
        for n in range(1, 500):
            cat.step(1e-3, [1000.0], [300 / 3.6 * n * 1e-3])


def test_step_with_partial_substep(three_span):
    """dt = 2.5 h: two steps of h and one of h/2 — equal to doing them one by one."""
    o = SolverOptions()                     # the design's κ = 1 %
    a, b = CatenaryIntegrator(three_span, o), CatenaryIntegrator(three_span, o)
    a.step(2.5e-3, [200.0], [70.0])
    b.step(1e-3, [200.0], [70.0]); b.step(1e-3, [200.0], [70.0]); b.step(0.5e-3, [200.0], [70.0])
    assert a.t == pytest.approx(2.5e-3) and np.allclose(a.q, b.q, rtol=0, atol=1e-15)


# ---------------------------------------------------------------- MI vs MK

@pytest.fixture(scope="module")
def mi_mk_runs(three_span):
    runs = [PantographRun(en50318_pantograph(), 0.0, 300 / 3.6)]
    out = {}
    for law in ("continuous", "paper"):
        for kappa in (0.01, 0.0):
            for alg in ("MK", "MI"):
                out[law, kappa, alg] = simulate(with_droppers(three_span, kappa=kappa, law=law), runs, SolverOptions(algorithm=alg, tol=1e-12, max_iterations=500))
    return out


@pytest.mark.parametrize("law", ["continuous", "paper"])
@pytest.mark.parametrize("kappa", [0.01, 0.0])
def test_mi_equals_mk_at_tight_tolerance(mi_mk_runs, law, kappa):
    mk, mi = mi_mk_runs[law, kappa, "MK"], mi_mk_runs[law, kappa, "MI"]
    assert mk.slack_count.max() > 0
    dF = np.nanmax(np.abs(mk.force - mi.force))
    dU = np.max(np.abs(mk.uplift - mi.uplift))
    # tol 1e-12 m on q: F differs by ≤ k_s·(amplified tol) ~ 1e-6 N, uplift ~1e-10 m (measured
    # 4e-7…7e-6 N, 2e-11…2e-9 m); bounds 1e-4 N and 1e-8 m keep two decades of margin
    assert dF < 1e-4
    assert dU < 1e-8
    assert np.array_equal(mk.slack_count, mi.slack_count)
    # MK settles the slack set in 1-2 solves, MI needs several right-hand-side iterations
    assert mi.mean_iterations > 2 * mk.mean_iterations
    assert mk.iterations.max() <= 3
