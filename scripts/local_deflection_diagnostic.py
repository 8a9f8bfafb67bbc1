"""Diagnostic of the local deflection under the load (docs/verification.md §7.1): the Python
monolithic solver on en50318_300 with the contact compliance under the load replaced by
variants, to see what the pantograph responds to.

    python scripts/local_deflection_diagnostic.py [--element 0.5] [--h 5e-4]

variants: 'exact' a b/(T l) (the default correction), 'none', 'mean' its element average
l/(6T) (constant along the element: the same mean compliance without the modulation at v/l);
'bspline' the contact spread over three nodes by the quadratic B-spline (load and read-out:
the same weights, which reproduce constants and linears) with its static shortfall 7l/(30T)
as a constant compliance, 'bspline-none' the same without it (scripts/moving_load_lattice.py
gives the shortfalls); 'lowpass' the local deflection as a first-order low-pass of the contact
force, τ dz/dt + z = C0 F (trapezoidal in time), z added to the wire displacement the contact
spring sees — C0 = ``--c0`` l/T (1/6: the static mean), corner ``--corner`` Hz (one per run; the
low-pass fitted to the lattice's missing compliance comes from
``scripts/moving_load_lattice.py --fit``); 'kernel' the missing compliance of the lattice under
the moving contact (``moving_load_lattice.correction_kernel``: H_c − H_l of the uniform wire at this
speed, element and step) as a causal convolution of the contact force, z_{n} = Σ_k g_k F_{n-k} —
no parameter chosen; 'bspline-kernel' the same with the B-spline contact (its own lattice);
'kernel-ripple' the kernel plus the zero-mean part of the static correction, a b/(T l) − l/(6T),
so that the static contact stiffness does not vary along an element.

    python scripts/local_deflection_diagnostic.py --variants lowpass --corner 20 30 50 100
    python scripts/local_deflection_diagnostic.py --element 0.25 --variants lowpass --c0 0.1840 --corner 57.4
    python scripts/local_deflection_diagnostic.py --element 0.35 --h 2e-3 --variants kernel none --speed 250 \
        --reference-from benchmarks/results/discretisation/speeds.json

Fox–Goodwin (β = 1/12) so the time error is negligible at h = 0.5 ms.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="en50318_300", help="a bundled scenario on the EN 50318 catenary")
    ap.add_argument("--speed", type=float, default=None, help="km/h (default: the scenario's)")
    ap.add_argument("--element", type=float, default=0.5)
    ap.add_argument("--h", type=float, default=5e-4)
    ap.add_argument("--variants", nargs="+", default=["exact", "none", "mean"],
                    choices=["exact", "none", "mean", "bspline", "bspline-none", "lowpass", "kernel", "bspline-kernel",
                             "kernel-ripple"])
    ap.add_argument("--reference-from", metavar="RESULT.json",
                    help="a bench_speeds.py result: print each variant's errors against its converged "
                         "reference at this speed, ✗ where an issue-11 bound is exceeded")
    ap.add_argument("--c0", type=float, default=1.0 / 6.0, help="lowpass: static compliance in l/T")
    ap.add_argument("--corner", type=float, nargs="+", default=[50.0], help="lowpass: corner frequencies [Hz]")
    a = ap.parse_args(argv)
    import numpy as np
    import catenary_model.monolithic as monolithic
    from catenary_model.discretise import CatenarySystem, discretise
    from scenarios.scenario import load_scenario, scenario_path
    from simulation.run import run_monolithic
    from simulation.summary import summarize
    sc = load_scenario(scenario_path(a.scenario))
    # the static correction's design: every variant replaces the compliance under the load itself
    # (the product's moving-load option is the 'kernel' variant, tapered at the anchors)
    sc = replace(sc, catenary=replace(sc.catenary, element_length=a.element, local_deflection=True))
    if a.speed is not None:
        sc = replace(sc, run=replace(sc.run, speed=a.speed / 3.6))
    base = discretise(sc.catenary)
    T = base.contact_tension
    if "lowpass" in a.variants and len(sc.pantographs) != 1:
        raise SystemExit(f"--variants lowpass: one pantograph only ({a.scenario} has {len(sc.pantographs)})")
    ref = None
    if a.reference_from and len(sc.pantographs) != 1:
        raise SystemExit(f"--reference-from: {a.scenario} has {len(sc.pantographs)} pantographs; the speed "
                         f"study's references are for one")
    if a.reference_from:
        import json
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from bench_speeds import errors
        kmh = round(sc.run.speed * 3.6, 6)
        speeds = json.loads(Path(a.reference_from).read_text())["speeds"]
        key = next((k for k in speeds if abs(float(k) - kmh) < 1e-6), None)
        if key is None:
            raise SystemExit(f"--reference-from {a.reference_from}: no reference at {kmh:g} km/h "
                             f"(it has {', '.join(speeds)})")
        ref = speeds[key]["reference"]
    exact = CatenarySystem.local_compliance

    linear = CatenarySystem.wire_interpolation

    def element_length(self, x):
        xs = self.wire_x
        e = min(int(np.searchsorted(xs, x, side="right")) - 1, len(xs) - 2)
        return xs[e + 1] - xs[e]

    def mean(self, x):
        return element_length(self, x) / (6.0 * T)

    def bspline_shortfall(self, x):
        return 7.0 * element_length(self, x) / (30.0 * T)

    def bspline(self, x):
        """Quadratic B-spline weights of the nearest node k and its neighbours (uniform-spacing
        form with the local spacing; at the section ends the linear element)."""
        xs = self.wire_x
        k = int(np.argmin(np.abs(xs - x)))
        if k == 0 or k == len(xs) - 1:
            return linear(self, x)
        el = 0.5 * (xs[k + 1] - xs[k - 1])
        u = (x - xs[k]) / el
        dofs = (int(self.wire_dof[k - 1]), int(self.wire_dof[k]), int(self.wire_dof[k + 1]))
        return dofs, (0.5 * (0.5 - u) ** 2, 0.75 - u * u, 0.5 * (0.5 + u) ** 2)

    contact_step = monolithic.contact_step

    def lowpass_contact(c0, corner):
        """monolithic.contact_step with the local deflection z: τ dz/dt + z = C0 F (one pantograph)."""
        C0 = c0 * a.element / T
        tau_h = 1.0 / (2 * np.pi * corner * a.h)
        A, B = (tau_h - 0.5) / (tau_h + 0.5), 0.5 / (tau_h + 0.5)
        state = {"z": None, "F": 0.0}

        def step(system, cat, pan, runs, on, x_on, c, rhs, opts):
            if state["z"] is None:                       # the static equilibrium: the static compliance
                CatenarySystem.local_compliance = lambda self, x: C0
                q, info, parts = contact_step(system, cat, pan, runs, on, x_on, c, rhs, opts)
                state["F"] = float(info.forces[0])
                state["z"] = C0 * state["F"]
                return q, info, parts
            r = A * state["z"] + B * C0 * state["F"]     # z_{n+1} = r + B C0 F_{n+1}
            CatenarySystem.local_compliance = lambda self, x: B * C0
            q, info, parts = contact_step(system, cat, pan, runs, on, x_on, c, rhs, opts,
                                          wire_offset=np.array([r]))
            state["F"] = float(info.forces[0])
            state["z"] = r + B * C0 * state["F"]
            return q, info, parts
        return step

    def convolved_contact(taps, ripple=False):
        """monolithic.contact_step with the local deflection z_n = Σ_k g_k F_{n-k} under each
        pantograph (at the static equilibrium the kernel's sum, and the force history starts
        there; a pantograph off the line has no force in its history)."""
        state = {"past": None}                           # per pantograph: F_{n}, F_{n-1}, …

        def step(system, cat, pan, runs, on, x_on, c, rhs, opts):
            if state["past"] is None:
                total = float(taps.sum())
                CatenarySystem.local_compliance = lambda self, x: total
                q, info, parts = contact_step(system, cat, pan, runs, on, x_on, c, rhs, opts)
                state["past"] = np.zeros((len(runs), len(taps)))
                state["past"][on, :] = np.asarray(info.forces, float)[:, None]
                return q, info, parts
            past = state["past"]
            r = past[on, :-1] @ taps[1:]
            if ripple:      # + the static correction's zero-mean part a b/(T l) − l/(6T): no stiffness ripple
                CatenarySystem.local_compliance = lambda self, x: (float(taps[0]) + exact(self, x)
                                                                   - mean(self, x))
            else:
                CatenarySystem.local_compliance = lambda self, x: float(taps[0])
            q, info, parts = contact_step(system, cat, pan, runs, on, x_on, c, rhs, opts, wire_offset=r)
            past[:, 1:] = past[:, :-1].copy()
            past[:, 0] = 0.0
            past[on, 0] = np.asarray(info.forces, float)
            return q, info, parts
        return step

    if any("kernel" in v for v in a.variants):   # the lattice's wire must be this scenario's: checked first
        import importlib.util
        spec = importlib.util.spec_from_file_location("moving_load_lattice", ROOT / "scripts/moving_load_lattice.py")
        lattice = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(lattice)
        cw, dm = sc.catenary.contact_wire, sc.catenary.damping
        if (cw.tension, cw.linear_mass, dm.contact_ratio, tuple(dm.band_hz)) != (
                lattice.T, lattice.RHO, lattice.RATIO, lattice.BAND):
            raise SystemExit(f"--variants kernel: {a.scenario}'s contact wire (T = {cw.tension:g} N, "
                             f"{cw.linear_mass:g} kg/m, damping {dm.contact_ratio:g} over {dm.band_hz}) is not "
                             f"the one scripts/moving_load_lattice.py models (T = {lattice.T:g} N, "
                             f"{lattice.RHO:g} kg/m, {lattice.RATIO:g} over {lattice.BAND})")
    print(f"{a.scenario}, {a.element:g} m, h = {1e3 * a.h:g} ms, Fox-Goodwin, Python monolithic\n")
    print(f"at {3.6 * sc.run.speed:g} km/h" + (f"; reference σ {ref['std_force_N']:.3f}, max "
          f"{ref['max_force_N']:.2f}, min {ref['min_force_N']:.2f} N, uplift {ref['max_uplift_at_support_mm']:.3f} mm "
          f"({a.reference_from})" if ref else "") + "\n")
    print("| contact compliance under the load | σ [N] | max [N] | min [N] | uplift [mm] |"
          + (" error σ / max / min / uplift |" if ref else ""))
    print("|---|---|---|---|---|" + ("---|" if ref else ""))
    kernels = {}
    runs = [(v, None) for v in a.variants if v != "lowpass"]
    runs += [("lowpass", f) for f in a.corner] if "lowpass" in a.variants else []
    for v, corner in runs:
        system = base if v not in ("none", "bspline-none") else replace(base, contact_tension=0.0)
        CatenarySystem.local_compliance = {"exact": exact, "none": exact, "mean": mean, "lowpass": exact, "kernel": exact, "bspline-kernel": exact, "kernel-ripple": exact,
                                           "bspline": bspline_shortfall, "bspline-none": exact}[v]
        if v.startswith("bspline"):
            CatenarySystem.wire_interpolation = bspline
        if v == "lowpass":
            monolithic.contact_step = lowpass_contact(a.c0, corner)
        if v in ("kernel", "bspline-kernel", "kernel-ripple"):
            power = 6 if v == "bspline-kernel" else 4
            if power not in kernels:                 # 'kernel' and 'kernel-ripple' share theirs
                kernels[power] = lattice.correction_kernel(sc.run.speed / lattice.C_WAVE, a.element, a.h,
                                                           spread_power=power)
            taps, acausal = kernels[power]
            print(f"(kernel: {len(taps)} taps, sum {taps.sum() * T / a.element:.4f} l/T, "
                  f"rms at negative times {100 * acausal:.1f} %, dropped)", flush=True)
            monolithic.contact_step = convolved_contact(taps, ripple=v == "kernel-ripple")
        try:
            r = run_monolithic(sc, system=system, h=a.h, beta=1.0 / 12.0)
        finally:
            CatenarySystem.local_compliance = exact
            CatenarySystem.wire_interpolation = linear
            monolithic.contact_step = contact_step
        s = summarize(sc, r)
        for J, p in enumerate(s["pantographs"]):
            name = v if corner is None else f"lowpass C0 = {a.c0:.4f} l/T, corner {corner:g} Hz"
            if len(s["pantographs"]) > 1:
                name += f" ({p.get('name', J)})"
            cell = ""
            if ref:
                e = errors({**p, "max_uplift_at_support_mm": s["max_uplift_at_support_mm"]}, [ref])
                ok = all(e[q + "_ok"] for q in ("std_force_N", "max_force_N", "min_force_N", "max_uplift_at_support_mm"))
                cell = (f" {e['std_force_N']:+.2f} % / {e['max_force_N']:+.2f} / {e['min_force_N']:+.2f} / "
                        f"{e['max_uplift_at_support_mm']:+.3f}{'' if ok else ' ✗'} |")
            print(f"| {name} | {p['std_force_N']:.3f} | {p['max_force_N']:.2f} | {p['min_force_N']:.2f} | "
                  f"{s['max_uplift_at_support_mm']:.3f} |{cell}", flush=True)

if __name__ == "__main__":
    main()
