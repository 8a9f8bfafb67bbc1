"""Form-finding: the static equilibrium under gravity of the designed geometry.

The design fixes the contact wire at its design height at every dropper (minus the
pre-sag) and at every support, and the messenger at the encumbrance at every mast.  Then
1. the contact wire, a string (plus optional EI) between those points under its own weight
   and the contact-side clamps, gives the dropper tensions R0 and the steady-arm loads as
   the reactions of those points (not just m·g·d: end droppers next to a support and any
   pre-sag change them);
2. the messenger, a string under its horizontal tension carrying its weight, its clamps and
   the dropper loads R0 + dropper weight, gives its profile, sag per span and support
   reactions;
3. dropper lengths are the messenger height minus the contact-wire height at each clamp.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .design import CatenaryDesign
from .mesh import Mesh, build_mesh
from .wires import bending_matrix, gravity_loads, string_matrices


@dataclass(frozen=True)
class StaticState:
    mesh: Mesh
    messenger_height: np.ndarray        # [m] per node, above contact-wire design level
    contact_height: np.ndarray          # [m] per node (-presag at droppers, 0 at held supports)
    dropper_x: np.ndarray               # [m]
    dropper_force: np.ndarray           # R0 [N]: dropper tension at its contact-wire clamp
    dropper_length: np.ndarray          # [m]
    steady_arm_force: np.ndarray        # [N] vertical load on each interior steady arm
    messenger_support_force: np.ndarray  # [N] vertical reaction at every mast (ends included)
    contact_anchor_force: np.ndarray    # [N] vertical reaction of the contact wire at both ends
    messenger_sag: np.ndarray           # [m] largest sag below the chord, per span
    total_weight: float                 # [N] everything the masts carry


def _node_matrix(n, rows, cols, vals):
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def _constrained_string(K: sp.csr_matrix, w: np.ndarray, fixed: np.ndarray, y_fixed: np.ndarray):
    """Heights of a wire with prescribed heights at ``fixed`` nodes under downward loads w.

    Returns (y, reactions at fixed nodes, upward positive)."""
    n = K.shape[0]
    y = np.zeros(n)
    y[fixed] = y_fixed
    free = np.setdiff1d(np.arange(n), fixed)
    Kff = K[free][:, free].tocsc()
    Kfc = K[free][:, fixed]
    y[free] = spla.spsolve(Kff, -w[free] - Kfc @ y_fixed)
    reactions = (K @ y + w)[fixed]
    return y, reactions


def form_find(design: CatenaryDesign, mesh: Mesh | None = None) -> StaticState:
    mesh = mesh or build_mesh(design)
    g = design.gravity
    n = mesh.n_nodes
    x = mesh.x
    dr = design.droppers

    # 1. contact wire held at supports and dropper clamps
    cw = design.contact_wire
    r, c, kv, _ = string_matrices(x, cw.linear_mass, cw.tension)
    rb, cb, kb = bending_matrix(x, cw.bending_stiffness)
    Kc = _node_matrix(n, np.concatenate([r, rb]), np.concatenate([c, cb]), np.concatenate([kv, kb]))
    wc = gravity_loads(x, cw.linear_mass, g)
    wc[mesh.dropper_nodes] += dr.clamp_mass_contact * g
    presag = np.concatenate([np.asarray(p, dtype=float) for p in design.contact_presag]) \
        if mesh.dropper_nodes.size else np.zeros(0)
    sa = design.steady_arm
    interior = mesh.support_nodes[1:-1]
    held = mesh.support_nodes if sa.holds_design_height else mesh.support_nodes[[0, -1]]
    if not sa.holds_design_height:
        wc[interior] += sa.mass * g          # the arm's weight hangs on the wire
    fixed_c = np.concatenate([held, mesh.dropper_nodes])
    yfix_c = np.concatenate([np.zeros(len(held)), -presag])
    yc, reac_c = _constrained_string(Kc, wc, fixed_c, yfix_c)
    nh = len(held)
    R0 = reac_c[nh:]
    ns = len(mesh.support_nodes)
    if np.any(R0 <= 0.0):
        j = int(np.argmin(R0))
        raise ValueError(
            f"dropper {j + 1} (span {mesh.dropper_span[j] + 1}) at x = {x[mesh.dropper_nodes[j]]:.3f} m "
            f"would be in compression in the "
            f"design state (R0 = {R0[j]:.3g} N): the pre-sag profile cannot be hung from droppers")
    if sa.holds_design_height:
        steady_arm_force = reac_c[1:nh - 1] + sa.mass * g
    else:
        steady_arm_force = np.zeros(len(interior))
    contact_anchor_force = reac_c[[0, nh - 1]]

    # 2. messenger held at the masts, carrying the droppers
    mw = design.messenger
    r, c, kv, _ = string_matrices(x, mw.linear_mass, mw.tension)
    Km = _node_matrix(n, r, c, kv)
    wm = gravity_loads(x, mw.linear_mass, g)
    wm[mesh.dropper_nodes] += R0 + (dr.mass + dr.clamp_mass_messenger) * g
    ym, reac_m = _constrained_string(Km, wm, mesh.support_nodes,
                                     np.full(ns, design.encumbrance))

    lengths = ym[mesh.dropper_nodes] - yc[mesh.dropper_nodes]
    if np.any(lengths <= 0.0):
        j = int(np.argmin(lengths))
        raise ValueError(f"dropper {j + 1} (span {mesh.dropper_span[j] + 1}) has non-positive length "
                         f"{lengths[j]:.3g} m: "
                         f"encumbrance {design.encumbrance} m is too small for the messenger sag")
    sag = np.zeros(design.n_spans)
    for i in range(design.n_spans):
        a, b = mesh.support_nodes[i], mesh.support_nodes[i + 1]
        sag[i] = float(np.max(design.encumbrance - ym[a:b + 1]))
    total = float(reac_m.sum() + steady_arm_force.sum() + contact_anchor_force.sum())
    return StaticState(mesh=mesh, messenger_height=ym, contact_height=yc,
                       dropper_x=x[mesh.dropper_nodes], dropper_force=R0,
                       dropper_length=lengths, steady_arm_force=steady_arm_force,
                       messenger_support_force=reac_m, contact_anchor_force=contact_anchor_force,
                       messenger_sag=sag, total_weight=total)


def total_weight(design: CatenaryDesign) -> float:
    """Weight of everything in the section, computed from the design alone (for checks)."""
    L = design.length
    n_d = sum(len(p) for p in design.dropper_positions)
    dr = design.droppers
    return design.gravity * (
        (design.messenger.linear_mass + design.contact_wire.linear_mass) * L
        + n_d * (dr.mass + dr.clamp_mass_messenger + dr.clamp_mass_contact)
        + (design.n_spans - 1) * design.steady_arm.mass)


def dropper_schedule(state: StaticState) -> str:
    """The dropper schedule a catenary designer uses: position, length, static force."""
    lines = [f"{'#':>3} {'span':>4} {'x [m]':>9} {'length [m]':>11} {'R0 [N]':>9}"]
    for j, (xj, lj, rj) in enumerate(zip(state.dropper_x, state.dropper_length, state.dropper_force)):
        lines.append(f"{j + 1:>3} {int(state.mesh.dropper_span[j]) + 1:>4} {xj:9.3f} {lj:11.4f} {rj:9.2f}")
    return "\n".join(lines)
