"""Diagnostic of the local deflection under the load (docs/verification.md §7.1): the Python
monolithic solver on en50318_300 with the contact compliance under the load replaced by
variants, to see what the pantograph responds to.

    python scripts/local_deflection_diagnostic.py [--element 0.5] [--h 5e-4]

variants: 'exact' a b/(T l) (the default correction), 'none', 'mean' its element average
l/(6T) (constant along the element: the same mean compliance without the modulation at v/l).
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
    ap.add_argument("--element", type=float, default=0.5)
    ap.add_argument("--h", type=float, default=5e-4)
    ap.add_argument("--variants", nargs="+", default=["exact", "none", "mean"])
    a = ap.parse_args(argv)
    import numpy as np
    from catenary_model.discretise import CatenarySystem, discretise
    from scenarios.scenario import load_scenario, scenario_path
    from simulation.run import run_monolithic
    from simulation.summary import summarize
    sc = load_scenario(scenario_path("en50318_300"))
    sc = replace(sc, catenary=replace(sc.catenary, element_length=a.element))
    base = discretise(sc.catenary)
    T = base.contact_tension
    exact = CatenarySystem.local_compliance

    def mean(self, x):
        xs = self.wire_x
        e = min(int(np.searchsorted(xs, x, side="right")) - 1, len(xs) - 2)
        return (xs[e + 1] - xs[e]) / (6.0 * T)

    print(f"en50318_300, {a.element:g} m, h = {1e3 * a.h:g} ms, Fox-Goodwin, Python monolithic\n")
    print("| contact compliance under the load | σ [N] | max [N] | min [N] | uplift [mm] |")
    print("|---|---|---|---|---|")
    for v in a.variants:
        system = base if v != "none" else replace(base, contact_tension=0.0)
        CatenarySystem.local_compliance = {"exact": exact, "none": exact, "mean": mean}[v]
        try:
            r = run_monolithic(sc, system=system, h=a.h, beta=1.0 / 12.0)
        finally:
            CatenarySystem.local_compliance = exact
        s = summarize(sc, r)
        p = s["pantographs"][0]
        print(f"| {v} | {p['std_force_N']:.3f} | {p['max_force_N']:.2f} | {p['min_force_N']:.2f} | "
              f"{s['max_uplift_at_support_mm']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
