"""The discretised catenary as the catenary FMU's resource file
(``resources/catenary_system.txt``, format version 1, docs/architecture.md).

The FMU's C kernel reads exactly what the Python solver uses — the assembled banded M, C, K,
the EA rank-1 term, the droppers, the contact-wire nodes and the supports — so the two
cannot drift apart in the discretisation; only the step algorithm exists twice, on purpose.
"""
from __future__ import annotations


import numpy as np

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from catenary_model.discretise import CatenarySystem
    from catenary_model.options import SolverOptions

FORMAT_VERSION = 1


def _num(v) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return "%.17g" % float(v)



class _Records:
    """The lines of a resource file and the running checksum of their numbers, as the loader
    checks it (fmu_src/catenary/loader.c: a plain sequential sum of |value| over every numeric
    token, in file order)."""

    def __init__(self):
        self.lines: list[str] = []
        self.total = 0.0

    def rec(self, words, *values):
        toks = []
        for v in values:
            s = _num(v)
            self.total += abs(float(s))
            toks.append(s)
        self.lines.append(" ".join(([words] if words else []) + toks))


def system_text(system: "CatenarySystem", options: "SolverOptions | None" = None) -> str:
    """The resource file as text.  The checksum is the plain sequential sum of |value| of
    every numeric token after the version (fmu_src/catenary/loader.c documents the rule)."""
    if options is None:
        from catenary_model.options import SolverOptions
        options = SolverOptions()
    out = _Records()
    lines, rec = out.lines, out.rec

    multi = np.ndim(system.ea_coefficient) > 0       # a window over several sections: k EA terms
    lines.append(f"CATENARY_SYSTEM {2 if multi else FORMAT_VERSION}")
    lines.append(f"# {system.design.n_spans} spans, {system.n_dof} DOFs, written by fmu_builder.resource")
    rec("n_dof", int(system.n_dof))
    rec("bandwidth", int(system.bandwidth))
    for name, ab in (("M", system.M), ("C", system.C), ("K", system.K)):
        lines.append(f"matrix {name}")
        for d in range(system.bandwidth + 1):
            rec("", *ab[d, : system.n_dof - d])
    if multi:          # version 2: `ea_terms k`, then k pairs (one term per tensioning section)
        cs = np.asarray(system.ea_coefficient, float)
        gs = np.asarray(system.ea_vector, float).reshape(system.n_dof, len(cs))
        rec("ea_terms", len(cs))
        for i in range(len(cs)):
            rec("ea_coefficient", cs[i])
            rec("ea_vector", *gs[:, i])
    else:
        rec("ea_coefficient", system.ea_coefficient)
        rec("ea_vector", *system.ea_vector)
    rec("n_droppers", len(system.dropper_k))
    for m, c, k, R0, x in zip(system.dropper_dof_m, system.dropper_dof_c, system.dropper_k,
                              system.dropper_R0, system.dropper_x):
        rec("dropper", int(m), int(c), k, R0, x)
    rec("n_wire_nodes", len(system.wire_x))
    for x, d in zip(system.wire_x, system.wire_dof):
        rec("wire_node", x, int(d))
    rec("contact_tension", system.contact_tension)
    if system.contact_kernel is not None:   # the moving-load local deflection (catenary_model.moving_contact)
        g = np.atleast_2d(np.asarray(system.contact_kernel, float))
        rec("contact_kernel", int(g.shape[0]), int(g.shape[1]), system.contact_kernel_step)
        for row in g:
            rec("kernel_taps", *row)
    if system.wire_height is not None:      # a contact-wire irregularity (catenary_model.irregularity):
        rec("wire_height", *system.wire_height)   # per wire node; absent: the file as before, byte for byte
    rec("n_supports", len(system.support_x))
    for x, dc, dm in zip(system.support_x, system.support_dof_c, system.support_dof_m):
        rec("support", x, int(dc), int(dm))
    # defaults: kappa law algorithm h beta gamma tol max_iter (the two words are not summed)
    dr = system.design.droppers
    rec("defaults", dr.kappa)
    lines[-1] += f" {dr.law} {options.algorithm}"
    head = lines.pop()
    rec(head, options.h, options.beta, options.gamma, options.tol, int(options.max_iterations))
    lines.append("checksum " + "%.17g" % out.total)
    lines.append("END")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------
WINDOWS_RESOURCE = "catenary_windows.txt"
WINDOWS_VERSION = 1
WINDOWS_VERSION_STITCHED = 2        # ... with a stitch_dof record per window


def window_placements(window) -> tuple[list[tuple[int, int, int, int, int]], list]:
    """Every placement of a ``catenary_model.window.MovingWindow`` over its line, one per span
    of the trailing pantograph (``placement`` depends on x only through ``line.span_of(x)``),
    as (e0, e1, f0, f1, key index), and one placement per key (first appearance)."""
    ln = window.line
    sup = ln.support_positions_array
    keys: dict = {}
    rows, reps = [], []
    for s in range(ln.n_spans):
        pl = window.placement(float(sup[s]))
        k = window.key(pl)
        if k not in keys:
            keys[k] = len(keys)
            reps.append(pl)
        rows.append((*pl, keys[k]))
    return rows, reps


def windows_text(window, options: "SolverOptions | None" = None) -> str:
    """The moving window of a line as the catenary FMU's second resource
    (``resources/catenary_windows.txt``, docs/architecture.md, "Window resource format"):
    the line's masts, the placement of the window for every span of the trailing pantograph,
    and one system per window key (a version 1 or 2 ``catenary_system.txt`` text embedded
    by its byte length, followed by its messenger DOF per wire node, and with stitch wires
    its stitch-wire DOF per node: version 2)."""
    rows, reps = window_placements(window)
    sup = window.line.support_positions_array
    out = _Records()
    lines, rec = out.lines, out.rec

    # version 2: the windows carry stitch wires, each followed by its stitch-wire DOF per node
    # too (the re-basing moves the stitch wires' state as the wires'); without, version 1
    stitched = window.line.section.stitch_wire is not None
    lines.append(f"CATENARY_WINDOWS {WINDOWS_VERSION_STITCHED if stitched else WINDOWS_VERSION}")
    lines.append(f"# {window.line.n_spans} spans, {len(reps)} window systems, written by fmu_builder.resource")
    rec("n_spans", len(sup) - 1)
    rec("supports", *sup)
    rec("n_windows", len(reps))
    for s, r in enumerate(rows):
        rec("placement", s, *r)
    lines.append("checksum " + "%.17g" % out.total)
    out = "\n".join(lines) + "\n"
    for k, pl in enumerate(reps):
        sys = window.system(pl)
        body = system_text(sys, options).encode("ascii")
        out += f"window {k} {len(body)}\n" + body.decode("ascii")
        out += "messenger_dof " + " ".join(str(int(d)) for d in sys.messenger_dof) + "\n"
        if stitched:
            out += "stitch_dof " + " ".join(str(int(d)) for d in sys.stitch_dof) + "\n"
    return out + "END\n"
