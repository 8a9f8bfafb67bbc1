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
    # stitch wires (catenary_model.stitch_wire), one per interior support; empty without them
    dropper_hanger: np.ndarray | None = None   # per dropper: its stitch wire, -1 the messenger
    stitch_x: tuple = ()                # node abscissae of each stitch wire, clamp to clamp
    stitch_height: tuple = ()           # [m] its heights there (the clamps: the messenger's)
    stitch_sag: np.ndarray | None = None  # [m] largest sag of each below its clamps' chord
    # with a contact-wire irregularity (catenary_model.irregularity): per node the change of the
    # static contact-wire height it makes (dz at every held point, the wire's own statics
    # between them), which the contact law sees under the head; None without one
    contact_deviation: np.ndarray | None = None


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


def stitch_node_map(mesh: Mesh) -> list[np.ndarray]:
    """Per stitch wire its mesh nodes, clamp to clamp."""
    return [np.arange(a, b + 1) for a, b in mesh.clamp_nodes]


def messenger_tensions(design: CatenaryDesign, mesh: Mesh):
    """The messenger tension per element: the design's, or with stitch wires the design's less
    the stitch-wire tension between each wire's clamps (each clamp is in horizontal
    equilibrium; the messenger slides on its supports).  A scalar without stitch wires."""
    T = design.messenger.tension
    if design.stitch_wire is None:
        return T
    Te = np.full(mesh.n_nodes - 1, T)
    for a, b in mesh.clamp_nodes:
        Te[a:b] = T - design.stitch_wire.tension
    return Te


def _messenger_and_stitch_wires(design: CatenaryDesign, mesh: Mesh, R0: np.ndarray, heights: np.ndarray):
    """Messenger and stitch wires solved together: messenger nodes 0..n-1, then the inner
    nodes of each stitch wire; a stitch wire's end nodes are the messenger's clamp nodes.
    Returns (messenger heights, support reactions, hanger, stitch x, stitch heights)."""
    from .stitch_wire import dropper_hangers
    g = design.gravity
    n, x = mesh.n_nodes, mesh.x
    mw, sw, dr = design.messenger, design.stitch_wire, design.droppers
    maps = []
    k = n
    for nodes in stitch_node_map(mesh):
        inner = np.arange(k, k + len(nodes) - 2)
        k += len(inner)
        maps.append(np.concatenate([nodes[:1], inner, nodes[-1:]]))
    N = k
    r, c, kv, _ = string_matrices(x, mw.linear_mass, messenger_tensions(design, mesh))
    rows, cols, vals = [r], [c], [kv]
    w = np.zeros(N)
    w[:n] = gravity_loads(x, mw.linear_mass, g)
    for nodes, mp in zip(stitch_node_map(mesh), maps):
        r, c, kv, _ = string_matrices(x[nodes], sw.linear_mass, sw.tension)
        rows.append(mp[r]); cols.append(mp[c]); vals.append(kv)
        np.add.at(w, mp, gravity_loads(x[nodes], sw.linear_mass, g))
        w[mp[[0, -1]]] += sw.clamp_mass * g
    K = _node_matrix(N, np.concatenate(rows), np.concatenate(cols), np.concatenate(vals))
    hanger = dropper_hangers(design)
    top = mesh.dropper_nodes.copy()
    for j in np.flatnonzero(hanger >= 0):
        mp = maps[hanger[j]]
        top[j] = mp[mesh.dropper_nodes[j] - mesh.clamp_nodes[hanger[j], 0]]
    np.add.at(w, top, R0 + (dr.mass + dr.clamp_mass_messenger) * g)
    y, reac = _constrained_string(K, w, mesh.support_nodes, heights)
    return y[:n], reac, hanger, top, [x[nodes] for nodes in stitch_node_map(mesh)], [y[mp] for mp in maps]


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
    arms = design.interior_steady_arms()
    holds = np.asarray([a.holds_design_height for a in arms], dtype=bool)
    arm_mass = np.asarray([a.mass for a in arms], dtype=float)
    interior = mesh.support_nodes[1:-1]
    # the ends and every interior support whose arm holds the design height
    held = np.concatenate([mesh.support_nodes[:1], interior[holds], mesh.support_nodes[-1:]])
    wc[interior[~holds]] += arm_mass[~holds] * g          # a hinged arm's weight hangs on the wire
    fixed_c = np.concatenate([held, mesh.dropper_nodes])
    yfix_c = np.concatenate([np.zeros(len(held)), -presag])
    deviation = None
    if design.contact_irregularity is not None:
        # as built: every point that holds the wire (ends, held arms, dropper clamps) at design
        # height + dz there — the droppers are cut to it; between them the wire's own statics
        # (a string: straight between held points, plus its sag, which is the design's)
        dz_fixed = design.contact_irregularity.heights(x[fixed_c])
        yfix_c = yfix_c + dz_fixed
        deviation, _ = _constrained_string(Kc, np.zeros(n), fixed_c, dz_fixed)
    yc, reac_c = _constrained_string(Kc, wc, fixed_c, yfix_c)
    nh = len(held)
    R0 = reac_c[nh:]
    ns = len(mesh.support_nodes)
    if np.any(R0 <= 0.0):
        j = int(np.argmin(R0))
        raise ValueError(
            f"dropper {j + 1} (span {mesh.dropper_span[j] + 1}) at x = {x[mesh.dropper_nodes[j]]:.3f} m "
            f"would be in compression in the "
            f"design state (R0 = {R0[j]:.3g} N): the pre-sag profile "
            + ("with the contact-wire deviation " if design.contact_irregularity is not None else "")
            + "cannot be hung from droppers")
    steady_arm_force = np.zeros(len(interior))
    steady_arm_force[holds] = reac_c[1:nh - 1] + arm_mass[holds] * g
    contact_anchor_force = reac_c[[0, nh - 1]]

    # 2. messenger held at the masts, carrying the droppers (and the stitch wires, which
    #    carry the droppers within their reach)
    heights = np.asarray(design.encumbrances(), dtype=float)
    extra = {}
    if design.stitch_wire is None:
        mw = design.messenger
        r, c, kv, _ = string_matrices(x, mw.linear_mass, mw.tension)
        Km = _node_matrix(n, r, c, kv)
        wm = gravity_loads(x, mw.linear_mass, g)
        wm[mesh.dropper_nodes] += R0 + (dr.mass + dr.clamp_mass_messenger) * g
        ym, reac_m = _constrained_string(Km, wm, mesh.support_nodes, heights)
        top_height = ym[mesh.dropper_nodes]
    else:
        ym, reac_m, hanger, _top, sx, sy = _messenger_and_stitch_wires(design, mesh, R0, heights)
        top_height = ym[mesh.dropper_nodes].copy()
        for j in np.flatnonzero(hanger >= 0):
            k = hanger[j]
            top_height[j] = sy[k][mesh.dropper_nodes[j] - mesh.clamp_nodes[k, 0]]
        ssag = np.zeros(len(sx))
        for k, (xs_, ys_) in enumerate(zip(sx, sy)):
            chord = ys_[0] + (ys_[-1] - ys_[0]) * (xs_ - xs_[0]) / (xs_[-1] - xs_[0])
            ssag[k] = float(np.max(chord - ys_))
            s_node = interior[k] - mesh.clamp_nodes[k, 0]
            if not ys_[s_node] > yc[interior[k]]:
                raise ValueError(f"the stitch wire at support {k + 2} (x = {x[interior[k]]:.3f} m) hangs "
                                 f"{yc[interior[k]] - ys_[s_node]:.3g} m below the contact wire there: its "
                                 f"tension {design.stitch_wire.tension:g} N is too low for its length "
                                 f"{design.stitch_wire.length:g} m and this system height")
        extra = dict(dropper_hanger=hanger, stitch_x=tuple(sx), stitch_height=tuple(sy), stitch_sag=ssag)

    lengths = top_height - yc[mesh.dropper_nodes]
    if np.any(lengths <= 0.0):
        j = int(np.argmin(lengths))
        sp_ = int(mesh.dropper_span[j])
        enc = (f"encumbrance {design.encumbrance} m" if design.support_encumbrance is None else
               f"the system height {heights[sp_]:g} / {heights[sp_ + 1]:g} m at its supports")
        raise ValueError(f"dropper {j + 1} (span {sp_ + 1}) has non-positive length "
                         f"{lengths[j]:.3g} m: "
                         f"{enc} is too small for the messenger sag")
    sag = np.zeros(design.n_spans)
    for i in range(design.n_spans):
        a, b = mesh.support_nodes[i], mesh.support_nodes[i + 1]
        # below the chord between the two supports (the same as below the encumbrance when it
        # is one value: ya + 0·t is ya exactly)
        chord = heights[i] + (heights[i + 1] - heights[i]) * (x[a:b + 1] - x[a]) / (x[b] - x[a])
        sag[i] = float(np.max(chord - ym[a:b + 1]))
    total = float(reac_m.sum() + steady_arm_force.sum() + contact_anchor_force.sum())
    return StaticState(mesh=mesh, messenger_height=ym, contact_height=yc,
                       dropper_x=x[mesh.dropper_nodes], dropper_force=R0,
                       dropper_length=lengths, steady_arm_force=steady_arm_force,
                       messenger_support_force=reac_m, contact_anchor_force=contact_anchor_force,
                       messenger_sag=sag, total_weight=total, contact_deviation=deviation, **extra)


def total_weight(design: CatenaryDesign) -> float:
    """Weight of everything in the section, computed from the design alone (for checks)."""
    L = design.length
    n_d = sum(len(p) for p in design.dropper_positions)
    dr = design.droppers
    arms = (design.n_spans - 1) * design.steady_arm.mass if design.steady_arms is None \
        else sum(a.mass for a in design.steady_arms)
    w = design.gravity * (
        (design.messenger.linear_mass + design.contact_wire.linear_mass) * L
        + n_d * (dr.mass + dr.clamp_mass_messenger + dr.clamp_mass_contact)
        + arms)
    sw = design.stitch_wire
    if sw is not None:
        w += design.gravity * (design.n_spans - 1) * (sw.linear_mass * sw.length + 2 * sw.clamp_mass)
    return w


def dropper_schedule(state: StaticState) -> str:
    """The dropper schedule a catenary designer uses: position, length, static force (and,
    with stitch wires, which wire each dropper hangs from, and each stitch wire's sag)."""
    stitched = state.dropper_hanger is not None
    deviated = state.contact_deviation is not None      # lengths as built, and the deviation there
    lines = [f"{'#':>3} {'span':>4} {'x [m]':>9} {'length [m]':>11} {'R0 [N]':>9}"
             + (f" {'dz [mm]':>8}" if deviated else "") + (f" {'hangs from':>12}" if stitched else "")]
    for j, (xj, lj, rj) in enumerate(zip(state.dropper_x, state.dropper_length, state.dropper_force)):
        row = f"{j + 1:>3} {int(state.mesh.dropper_span[j]) + 1:>4} {xj:9.3f} {lj:11.4f} {rj:9.2f}"
        if deviated:
            row += f" {1e3 * state.contact_deviation[state.mesh.dropper_nodes[j]]:8.2f}"
        if stitched:
            h = int(state.dropper_hanger[j])
            row += f" {'stitch ' + str(h + 2) if h >= 0 else 'messenger':>12}"
        lines.append(row)
    if stitched:
        lines.append("stitch wires (support: clamps x [m], lowest point below the messenger clamps [m], "
                     "height above the contact wire at the support [m]):")
        for k, (sx, sy) in enumerate(zip(state.stitch_x, state.stitch_height)):
            s_node = int(state.mesh.support_nodes[k + 1] - state.mesh.clamp_nodes[k, 0])
            lines.append(f"  support {k + 2}: {sx[0]:.3f} .. {sx[-1]:.3f}, sag {state.stitch_sag[k]:.4f}, "
                         f"{sy[s_node] - state.contact_height[state.mesh.support_nodes[k + 1]]:.4f}")
    return "\n".join(lines)
