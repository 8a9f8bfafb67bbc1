"""Variants of the bundled scenarios that tests share."""
from __future__ import annotations

from dataclasses import replace


def former_default(sc, element_length: float | None = None):
    """The scenario on the discretisation the EN 50318 files used before the moving-load local
    deflection (docs/verification.md §7): the static local deflection a b/(T l), the trapezoidal
    rule (β = 1/4) at 1 ms, communication step 1 ms — for tests written around those steps, and
    for a line or a moving window, which refuse the moving-load kernel."""
    cat = replace(sc.catenary, local_deflection=True,
                  **({} if element_length is None else {"element_length": element_length}))
    return replace(sc, catenary=cat, run=replace(sc.run, time_step=1e-3, beta=0.25),
                   cosim=replace(sc.cosim, communication_step=1e-3))
