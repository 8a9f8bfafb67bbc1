"""The system of a line with overlaps (catenary_model.overlap): one block per section."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import banded
from .discretise import CatenarySystem, discretise
from .overlap import OverlapLine


@dataclass(frozen=True)
class MultiWireSystem(CatenarySystem):
    """The sections of an ``OverlapLine`` in one system, block diagonal (no DOF shared).
    Every per-node and per-DOF array is the sections' concatenated, abscissae on the line
    (``wire_x`` runs section after section, not monotonically); the contact-wire methods take
    the ``wire`` (a section index) and a line abscissa."""
    parts: tuple = ()              # each section's own CatenarySystem (its DOFs and abscissae)
    dof_offsets: tuple = ()        # first DOF of each section in this system
    x_offsets: tuple = ()          # [m] the line abscissa of each section's first mast
    x_ends: tuple = ()             # [m] and of its last

    @property
    def x_range(self) -> tuple[float, float]:
        return float(self.x_offsets[0]), float(self.x_ends[-1])

    def wires_at(self, x: float) -> tuple[int, ...]:
        """The sections whose contact wire runs over x (two in an overlap, else one)."""
        return tuple(k for k, (a, b) in enumerate(zip(self.x_offsets, self.x_ends)) if a <= x <= b)

    def wire_interpolation(self, x: float, wire: int = 0):
        (d0, d1), w = self.parts[wire].wire_interpolation(x - self.x_offsets[wire])
        o = self.dof_offsets[wire]
        return (d0 + o if d0 >= 0 else -1, d1 + o if d1 >= 0 else -1), w

    def wire_vector(self, x: float, wire: int = 0) -> np.ndarray:
        v = np.zeros(self.n_dof)
        for d, w in zip(*self.wire_interpolation(x, wire)):
            if d >= 0:
                v[d] += w
        return v

    def local_compliance(self, x: float, wire: int = 0) -> float:
        return self.parts[wire].local_compliance(x - self.x_offsets[wire])

    def height_at(self, x: float, wire: int = 0) -> float:
        return self.parts[wire].height_at(x - self.x_offsets[wire])

    def kernel_weight(self, x: float, wire: int = 0) -> float:
        raise ValueError("the moving-load local deflection is for a single section, not a line with overlaps")


def overlap_line_system(line: OverlapLine):
    """The line with overlaps as one system: each section discretised as built (its wire's rise
    in its overlaps: ``section_design``), the blocks side by side in one banded matrix, one
    messenger EA term per section."""
    parts = []
    for k in range(len(line.sections)):
        try:
            parts.append(discretise(line.section_design(k)))
        except ValueError as e:
            raise ValueError(f"section {k + 1} with its wire's rise in the overlap "
                             f"(rise {line.geometry.rise:g} m): {e}") from None
    b = max(p.bandwidth for p in parts)
    offs = np.cumsum([0] + [p.n_dof for p in parts])[:-1]
    x0 = [line.section_x0(k) for k in range(len(parts))]
    N = int(sum(p.n_dof for p in parts))

    def blocks(name):
        return np.hstack([banded.pad(getattr(p, name), b) for p in parts])

    def shifted(arrs):        # a DOF map of each part, in this system's numbering (-1 kept)
        return np.concatenate([np.where(a >= 0, a + o, -1) for a, o in zip(arrs, offs)])

    G = np.zeros((N, len(parts)))
    for k, (p, o) in enumerate(zip(parts, offs)):
        G[o:o + p.n_dof, k] = p.ea_vector
    # supports in the order of the line (an overlap's masts twice: one steady arm per wire)
    sx = np.concatenate([p.support_x + a for p, a in zip(parts, x0)])
    order = np.argsort(sx, kind="stable")
    stitched = any(p.stitch_dof is not None for p in parts)
    first = parts[0]
    return MultiWireSystem(
        design=first.design, statics=first.statics, M=blocks("M"), C=blocks("C"), K=blocks("K"),
        ea_coefficient=np.array([float(p.ea_coefficient) for p in parts]), ea_vector=G,
        dropper_dof_m=shifted([p.dropper_dof_m for p in parts]),
        dropper_dof_c=shifted([p.dropper_dof_c for p in parts]),
        dropper_k=np.concatenate([p.dropper_k for p in parts]),
        dropper_R0=np.concatenate([p.dropper_R0 for p in parts]),
        dropper_x=np.concatenate([p.dropper_x + a for p, a in zip(parts, x0)]),
        wire_x=np.concatenate([p.wire_x + a for p, a in zip(parts, x0)]),
        wire_dof=shifted([p.wire_dof for p in parts]),
        support_x=sx[order],
        support_dof_c=shifted([p.support_dof_c for p in parts])[order],
        support_dof_m=shifted([p.support_dof_m for p in parts])[order],
        messenger_dof=shifted([p.messenger_dof for p in parts]),
        contact_tension=first.contact_tension,
        stitch_dof=shifted([p.stitch_dof if p.stitch_dof is not None else np.full(len(p.wire_x), -1)
                            for p in parts]) if stitched else None,
        wire_height=np.concatenate([p.wire_height for p in parts]),
        parts=tuple(parts), dof_offsets=tuple(int(o) for o in offs), x_offsets=tuple(x0),
        x_ends=tuple(a + p.design.length for p, a in zip(parts, x0)))
