"""From a design and its static state to the discretised dynamic system.

Finite string/cable elements were chosen over Ritz functions: the dropper clamps, masts and
the moving contact point are concentrated forces, which linear elements with nodes at the
clamps represent exactly, while a global Ritz basis would need many terms to resolve the
dropper kinks and would give dense matrices.  With interleaved DOFs all matrices are banded
(half-bandwidth 2; 4 with contact-wire bending), so a step costs O(N).

Displacements are measured from the static state (``statics.form_find``), upward positive.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from numerics import defaults as D
from . import banded
from .design import CatenaryDesign
from .design import rayleigh as _rayleigh
from .statics import StaticState, form_find, messenger_tensions, stitch_node_map
from .wires import bending_matrix, string_matrices


@dataclass(frozen=True)
class CatenarySystem:
    design: CatenaryDesign
    statics: StaticState
    M: np.ndarray               # lower band storage
    C: np.ndarray
    K: np.ndarray               # wires + droppers at tensile k + steady arms + support springs
    ea_coefficient: float       # EA / L_e of the whole (sliding) messenger
    ea_vector: np.ndarray       # g_i = ∫ y' φ_i' dx over the messenger
    dropper_dof_m: np.ndarray
    dropper_dof_c: np.ndarray
    dropper_k: np.ndarray
    dropper_R0: np.ndarray
    dropper_x: np.ndarray
    wire_x: np.ndarray          # contact-wire node abscissae
    wire_dof: np.ndarray        # their DOF, -1 where anchored
    support_x: np.ndarray       # interior masts
    support_dof_c: np.ndarray   # steady-arm (contact-wire) DOF
    support_dof_m: np.ndarray   # messenger DOF, -1 where the support is rigid
    messenger_dof: np.ndarray   # per node, -1 where fixed
    contact_tension: float      # for the local deflection under a point load (0: none)
    # local_deflection = "moving-load": per pantograph the taps g_k [m/N] of the local deflection
    # z_n = Σ_k g_k F_{n−k} (catenary_model.moving_contact.with_contact_kernel), for steps of
    # contact_kernel_step; None otherwise
    contact_kernel: np.ndarray | None = None
    contact_kernel_step: float = 0.0
    # per node the stitch-wire DOF (-1 where none: outside the stitch wires and at their
    # clamps, which are messenger nodes); None without stitch wires
    stitch_dof: np.ndarray | None = None
    # per contact-wire node the built height change from a contact-wire irregularity (statics
    # .StaticState.contact_deviation), which the contact law adds to the wire under the head
    # (docs/physics.md section 14); None without one
    wire_height: np.ndarray | None = None

    @property
    def n_dof(self) -> int:
        return self.M.shape[1]

    @property
    def bandwidth(self) -> int:
        return self.M.shape[0] - 1

    @property
    def x_range(self) -> tuple[float, float]:
        """[m] where the contact wire runs (the section's first and last mast)."""
        return float(self.wire_x[0]), float(self.wire_x[-1])

    def wires_at(self, x: float) -> tuple[int, ...]:
        """The contact wires over x: the one of this section (a line with overlaps has two in
        an overlap: ``overlap_system.MultiWireSystem``).  Every contact-wire method takes the
        wire's index (here 0)."""
        return (0,)

    def _element(self, x: float) -> int:
        """The contact-wire element holding x (the last one at the section's end)."""
        return min(int(np.searchsorted(self.wire_x, x, side="right")) - 1, len(self.wire_x) - 2)

    def wire_interpolation(self, x: float, wire: int = 0):
        """(dofs, weights) of the contact-wire displacement at abscissa x (linear element)."""
        xs = self.wire_x
        if not (xs[0] <= x <= xs[-1]):
            raise ValueError(f"position {x!r} m is outside the section [{xs[0]}, {xs[-1]}] m")
        e = self._element(x)
        t = (x - xs[e]) / (xs[e + 1] - xs[e])
        return (int(self.wire_dof[e]), int(self.wire_dof[e + 1])), (1.0 - t, t)

    def local_compliance(self, x: float, wire: int = 0) -> float:
        """Deflection per unit force under a point load at x, beyond the nodal interpolation.

        A linear string element loaded at an inner point deflects there by F·a·b/(T·l)
        (a, b: distances to its nodes), which the nodal solution misses; adding it makes
        the static wire displacement under the pantograph exact for any mesh, so the
        contact stiffness seen by the pantograph no longer varies as it crosses elements.
        """
        if self.contact_tension <= 0.0:
            return 0.0
        xs = self.wire_x
        e = self._element(x)
        a, b = x - xs[e], xs[e + 1] - x
        return a * b / (self.contact_tension * (a + b))

    def kernel_weight(self, x: float, wire: int = 0) -> float:
        """The share of the moving-load local deflection (``contact_kernel``) at x: 1, except on an
        element next to an anchored node, where it falls linearly to 0 at the anchor — the
        kernel is the missing compliance of a free wire, and the anchor holds the wire (fmu_src/
        catenary/contact_kernel.c: the same rule)."""
        xs = self.wire_x
        e = self._element(x)
        t = (x - xs[e]) / (xs[e + 1] - xs[e])
        if self.wire_dof[e] < 0:
            return float(t)
        if self.wire_dof[e + 1] < 0:
            return float(1.0 - t)
        return 1.0

    def height_at(self, x: float, wire: int = 0) -> float:
        """The built height change under a contact point at x (``wire_height`` interpolated as
        the displacement is; 0.0 without an irregularity).  fmu_src/catenary/integrator.c
        (cat_wire_height) computes the same."""
        if self.wire_height is None:
            return 0.0
        xs = self.wire_x
        e = self._element(x)
        t = (x - xs[e]) / (xs[e + 1] - xs[e])
        return float((1.0 - t) * self.wire_height[e] + t * self.wire_height[e + 1])

    def wire_vector(self, x: float, wire: int = 0) -> np.ndarray:
        """N(x): nodal load vector of a unit upward force at x on the contact wire."""
        v = np.zeros(self.n_dof)
        for d, w in zip(*self.wire_interpolation(x)):
            if d >= 0:
                v[d] += w
        return v


def discretise(design: CatenaryDesign, statics: StaticState | None = None) -> CatenarySystem:
    if not (isinstance(design.local_deflection, bool) or design.local_deflection == D.MOVING_LOAD):
        raise ValueError(f"local_deflection = {design.local_deflection!r}: must be true, false or 'moving-load'")
    st = statics or form_find(design)
    mesh = st.mesh
    n = mesh.n_nodes
    x = mesh.x
    interior = mesh.support_nodes[1:-1]
    rigid = design.messenger_support.stiffness is None

    # DOF numbering: per node messenger, stitch wire (where one runs) then contact wire,
    # skipping fixed ones: the interleaving keeps the band narrow (half-bandwidth 3 in the
    # stitched stretches, 2 elsewhere, for strings).
    stitched = np.zeros(n, bool)
    for nodes in stitch_node_map(mesh):
        stitched[nodes[1:-1]] = True
    m_fixed = np.zeros(n, bool)
    m_fixed[mesh.support_nodes[[0, -1]]] = True
    if rigid:
        m_fixed[interior] = True
    c_fixed = np.zeros(n, bool)
    c_fixed[mesh.support_nodes[[0, -1]]] = True
    dof_m = -np.ones(n, int)
    dof_c = -np.ones(n, int)
    dof_s = -np.ones(n, int)
    k = 0
    for i in range(n):
        if not m_fixed[i]:
            dof_m[i] = k; k += 1
        if stitched[i]:
            dof_s[i] = k; k += 1
        if not c_fixed[i]:
            dof_c[i] = k; k += 1
    N = k

    rows, cols, kvals, mvals, cvals = [], [], [], [], []

    def add(dmap, r, c, kv=None, mv=None, cv=None):
        dr, dc = dmap[r], dmap[c]
        ok = (dr >= 0) & (dc >= 0)
        rows.append(dr[ok]); cols.append(dc[ok])
        z = np.zeros(int(ok.sum()))
        kvals.append(kv[ok] if kv is not None else z)
        mvals.append(mv[ok] if mv is not None else z)
        cvals.append(cv[ok] if cv is not None else z)

    dmp = design.damping
    # messenger: string at its tension (common to all spans: it slides on the supports)
    mw = design.messenger
    # (less the stitch-wire tension between a stitch wire's clamps: statics.messenger_tensions)
    r, c, kv, mv = string_matrices(x, mw.linear_mass, messenger_tensions(design, mesh),
                                   design.consistent_mass_fraction)
    al, be = _rayleigh(dmp.messenger_ratio, dmp.band_hz)
    add(dof_m, r, c, kv, mv, al * mv + be * kv)
    # stitch wires: strings between their two clamps on the messenger (the end nodes are the
    # messenger's DOFs), damped as the messenger
    sw = design.stitch_wire
    for nodes in stitch_node_map(mesh):
        smap = np.concatenate([dof_m[nodes[:1]], dof_s[nodes[1:-1]], dof_m[nodes[-1:]]])
        r, c, kv, mv = string_matrices(x[nodes], sw.linear_mass, sw.tension, design.consistent_mass_fraction)
        add(smap, r, c, kv, mv, al * mv + be * kv)
        add(dof_m, nodes[[0, -1]], nodes[[0, -1]], None, np.full(2, sw.clamp_mass), al * np.full(2, sw.clamp_mass))
    # contact wire: string (+ bending)
    cw = design.contact_wire
    r, c, kv, mv = string_matrices(x, cw.linear_mass, cw.tension, design.consistent_mass_fraction)
    al_c, be_c = _rayleigh(dmp.contact_ratio, dmp.band_hz)
    add(dof_c, r, c, kv, mv, al_c * mv + be_c * kv)
    rb, cb, kb = bending_matrix(x, cw.bending_stiffness)
    if kb.size:
        add(dof_c, rb, cb, kb, None, be_c * kb)

    # lumped masses (damped with the wire they sit on) and point springs
    dr_ = design.droppers
    dn = mesh.dropper_nodes
    # the upper DOF of every dropper: the messenger's, or the stitch wire's it hangs from
    top = dof_m if design.stitch_wire is None else np.where(dof_s >= 0, dof_s, dof_m)
    add(top, dn, dn, None, np.full(len(dn), dr_.clamp_mass_messenger + dr_.mass / 2),
        al * np.full(len(dn), dr_.clamp_mass_messenger + dr_.mass / 2))
    add(dof_c, dn, dn, None, np.full(len(dn), dr_.clamp_mass_contact + dr_.mass / 2),
        al_c * np.full(len(dn), dr_.clamp_mass_contact + dr_.mass / 2))
    arms = design.interior_steady_arms()
    arm_k = np.asarray([a.stiffness for a in arms], dtype=float)
    arm_m = np.asarray([a.mass for a in arms], dtype=float)
    add(dof_c, interior, interior, arm_k, arm_m, al_c * arm_m)
    if not rigid:
        add(dof_m, interior, interior, np.full(len(interior), design.messenger_support.stiffness))

    # droppers: k (e_m − e_c)(e_m − e_c)ᵀ
    ddm, ddc = top[dn], dof_c[dn]
    kd = np.full(len(dn), dr_.stiffness)
    rows += [ddm, ddc, ddm, ddc]; cols += [ddm, ddc, ddc, ddm]
    kvals += [kd, kd, -kd, -kd]
    z = np.zeros(len(dn))
    mvals += [z] * 4; cvals += [z] * 4

    R = np.concatenate(rows); Cc = np.concatenate(cols)
    def band(vals):
        return banded.from_sparse(sp.coo_matrix((np.concatenate(vals), (R, Cc)), shape=(N, N)))
    Kb, Mb, Cb = band(kvals), band(mvals), band(cvals)
    b = max(Kb.shape[0], Mb.shape[0], Cb.shape[0]) - 1
    Kb, Mb, Cb = banded.pad(Kb, b), banded.pad(Mb, b), banded.pad(Cb, b)

    # messenger EA coupling (Irvine's linear cable theory): h = EA/L_e ∫ y' w' dx
    ym = st.messenger_height
    slope = np.diff(ym) / np.diff(x)
    g_node = np.zeros(n)
    g_node[:-1] -= slope
    g_node[1:] += slope
    g = np.zeros(N)
    free = dof_m >= 0
    g[dof_m[free]] = g_node[free]
    Le = float(np.sum(np.diff(x) * (1 + slope ** 2) ** 1.5))
    c_ea = mw.axial_stiffness / Le if (design.messenger_ea_coupling and mw.axial_stiffness > 0) else 0.0

    return CatenarySystem(
        design=design, statics=st, M=Mb, C=Cb, K=Kb, ea_coefficient=c_ea, ea_vector=g,
        dropper_dof_m=ddm, dropper_dof_c=ddc, dropper_k=kd, dropper_R0=st.dropper_force.copy(),
        dropper_x=st.dropper_x.copy(), wire_x=x.copy(), wire_dof=dof_c.copy(),
        support_x=x[interior].copy(), support_dof_c=dof_c[interior].copy(),
        support_dof_m=dof_m[interior].copy(), messenger_dof=dof_m.copy(),
        contact_tension=cw.tension if design.local_deflection is True else 0.0,
        stitch_dof=dof_s if design.stitch_wire is not None else None,
        wire_height=None if st.contact_deviation is None else st.contact_deviation.copy())


def with_droppers(system: CatenarySystem, kappa: float | None = None, law: str | None = None) -> CatenarySystem:
    """The same discretised system with another slack-dropper κ or law: neither enters the
    matrices (they hold the tensile k), so nothing is re-assembled."""
    dr = system.design.droppers
    dr = replace(dr, **{k: v for k, v in (("kappa", kappa), ("law", law)) if v is not None})
    return replace(system, design=replace(system.design, droppers=dr))
