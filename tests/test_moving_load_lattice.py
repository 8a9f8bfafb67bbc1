"""scripts/moving_load_lattice.py: the moving-frame Fourier formula for the receptance under a
moving contact, against what is exact (the static local deflection) and against an independent
time-domain run of the same lattice (docs/verification.md §7.1)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def lattice():
    spec = importlib.util.spec_from_file_location("moving_load_lattice", ROOT / "scripts/moving_load_lattice.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_static_missing_compliance_is_the_mean_local_deflection(lattice):
    # at rest the nodal solution of a string is exact, so what the interpolation misses under the
    # load is the mean of a b/(T l) over the element, l/(6T); the foundation (a regulariser)
    # perturbs it by O(k_f l²/T) relative: 1 % is ≈ 2× that at 0.25 m
    for el in (0.5, 0.25):
        m = lattice.missing_compliance(0.0, 0.0, el)
        assert abs(m.imag) < 1e-9
        assert m.real == pytest.approx(1.0 / 6.0, rel=0.015 if el == 0.5 else 0.01)


def test_formula_matches_a_time_domain_run_of_the_lattice(lattice):
    # a moving constant force at v/c = 0.68 on meshes 0.5 and 0.25 m, Newmark in the time domain:
    # the change of the mean displacement under the load between the meshes (the part the study is
    # about) agrees with the formula to 2 %; the absolute values also carry the slowly decaying
    # start-up transient of the run (≈ 0.3 % here), which cancels in the difference
    alpha, h = 0.68, 1e-4
    td = {el: lattice.time_domain(el, alpha, h, t_end=2.0, t_avg=0.8) for el in (0.5, 0.25)}
    fo = {el: lattice.receptance(alpha, 0.0, el).real for el in (0.5, 0.25)}
    assert td[0.25] - td[0.5] == pytest.approx(fo[0.25] - fo[0.5], rel=0.02)
    for el in td:
        assert td[el] == pytest.approx(fo[el], rel=0.01)
    # and both approach the continuum from below (the lattice is too stiff under the load)
    hc = lattice.receptance(alpha, 0.0, 0.0).real
    assert fo[0.5] < fo[0.25] < hc


def test_correction_kernel_reproduces_the_missing_compliance(lattice):
    # the causal FIR the 'kernel' diagnostic convolves with (0.5 m, 2 ms, 300 km/h) against the
    # missing compliance evaluated directly: with the force linear between steps the FIR's
    # response is N(Ω) sinc²(f h) (the hat's transfer), measured within 3e-4 l/T from 10 to 60 Hz,
    # 1.6e-3 at 120 Hz and 4e-3 at 0 Hz (where the regularising foundation moves N by ±2 %);
    # 0.006 l/T (≈ 2.5 % of the static value) is the bound.  The impulse response at negative
    # times (the ringing of the spectrum's cut at 8 kHz) stays below 5 % of its rms.
    import numpy as np
    alpha, el, h = (300 / 3.6) / lattice.C_WAVE, 0.5, 2e-3
    taps, negative = lattice.correction_kernel(alpha, el, h)
    assert 0.0 <= negative < 0.05
    k = np.arange(len(taps))
    for f in (0.0, 10.0, 30.0, 60.0, 120.0):
        om = 2 * np.pi * f
        fir = (taps * np.exp(-1j * om * k * h)).sum() / (el / lattice.T)
        need = lattice.missing_compliance(alpha, om, el) * np.sinc(f * h) ** 2
        assert abs(fir - need) < 0.006, (f, fir, need)


def test_continuum_closed_form_equals_the_quadrature(lattice):
    # the continuum receptance by residues against the same integral on the wavenumber grid,
    # at rest and moving, from 0 to 200 Hz: measured ≤ 1e-8 relative (the grid's error); 1e-6
    import numpy as np
    for alpha in (0.0, 0.68):
        for f in (0.0, 5.0, 30.0, 200.0):
            exact = lattice.continuum_receptance(alpha, 2 * np.pi * f)
            quad = lattice.continuum_quadrature(alpha, 2 * np.pi * f)
            assert abs(quad - exact) <= 1e-6 * abs(exact), (alpha, f, quad, exact)
