"""Stitch wires (issue 22): where they are and which droppers hang from them.

A stitch wire (design.StitchWire) hangs at every interior support from two clamps on the
messenger, ``length``/2 either side of the mast, and passes under the mast free; the droppers
strictly between its clamps hang from it.  Its statics (sag, the dropper lengths under it)
are in ``statics.form_find``, its dynamics (a tensioned string with its own DOFs between the
two clamps) in ``discretise``; this module only holds the geometry both use and the checks of
the gate (``geometry_problem``).
"""
from __future__ import annotations

import numpy as np

from .design import CatenaryDesign


def clamp_positions(design: CatenaryDesign) -> list[tuple[float, float, float]]:
    """(left clamp, support, right clamp) abscissae of the stitch wire at every interior support."""
    sw = design.stitch_wire
    if sw is None:
        return []
    half = 0.5 * sw.length
    xs = design.support_positions()
    return [(x - half, x, x + half) for x in xs[1:-1]]


def dropper_hangers(design: CatenaryDesign) -> np.ndarray:
    """For every dropper (in order along the section) the stitch wire it hangs from (index of
    the interior support, 0 = the first one), or -1 where it hangs from the messenger."""
    out = []
    xs = design.support_positions()
    clamps = clamp_positions(design)
    for i, positions in enumerate(design.dropper_positions):
        for p in positions:
            x = xs[i] + p
            hang = -1
            for k, (xl, _s, xr) in enumerate(clamps):
                if xl < x < xr:
                    hang = k
            out.append(hang)
    return np.asarray(out, dtype=int)


def geometry_problem(design: CatenaryDesign):
    """The first reason the stitch wires do not fit the section, as (field, value, allowed),
    or None.  Spans must be longer than the reach of the stitch wires at their ends (two
    stitch wires never meet: each node carries at most one), no dropper may sit on a clamp
    (it would hang from neither wire), and the messenger between the clamps must stay in
    tension."""
    sw = design.stitch_wire
    if sw is None:
        return None
    f = "catenary.stitch_wire"
    if design.n_spans < 2:
        return (f, "(table)", "a section of two or more spans (a stitch wire sits at an interior support)")
    if not sw.tension < design.messenger.tension:
        return (f + ".tension", sw.tension, f"less than the messenger tension {design.messenger.tension:g} N "
                "(between its clamps the messenger carries the difference)")
    n = design.n_spans
    for i, L in enumerate(design.span_lengths):
        ends = (i > 0) + (i < n - 1)           # stitch wires reaching into this span
        if not L > ends * 0.5 * sw.length + 1e-9:
            return (f + ".length", sw.length,
                    f"shorter than span {i + 1} ({L:g} m) allows: the stitch wires reach {sw.length / 2:g} m "
                    f"into it from {'each of its two supports' if ends == 2 else 'its interior support'}")
    xs = design.support_positions()
    for k, (xl, _s, xr) in enumerate(clamp_positions(design)):
        for i, positions in enumerate(design.dropper_positions):
            for p in positions:
                if min(abs(xs[i] + p - xl), abs(xs[i] + p - xr)) <= 1e-6:
                    return (f + ".length", sw.length,
                            f"a length whose clamps miss the droppers: a clamp at x = {xs[i] + p:g} m "
                            f"(support {k + 2}) is on the dropper at {p:g} m in span {i + 1}")
    return None
