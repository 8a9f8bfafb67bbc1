"""Finite-element mesh along the section: one set of nodes shared by both wires.

Nodes sit at every mast and every dropper clamp (where concentrated forces act), and each
interval between them is split into equal elements no longer than ``element_length``.
Sharing the abscissae lets the messenger and contact-wire DOFs be interleaved, which keeps
the assembled matrices banded (half-bandwidth 2, or 4 with contact-wire bending).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .design import CatenaryDesign


@dataclass(frozen=True)
class Mesh:
    x: np.ndarray                 # node abscissae, ascending
    support_nodes: np.ndarray     # node index of every mast (section ends included)
    dropper_nodes: np.ndarray     # node index of every dropper, in order along the section
    dropper_span: np.ndarray      # span index of every dropper
    # node indices of the two messenger clamps of the stitch wire at every interior support
    # (n_spans − 1 rows; no rows without a stitch wire)
    clamp_nodes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))

    @property
    def n_nodes(self) -> int:
        return len(self.x)


def build_mesh(design: CatenaryDesign, element_length_at=None) -> Mesh:
    """The shared node set of both wires: a node at every mast and dropper clamp (and at the
    messenger clamps of the stitch wires, catenary_model.stitch_wire), the
    intervals between them cut into equal elements no longer than
    ``element_length_at(x_left, x_right)`` (default: the design's element length everywhere;
    the moving window passes a coarser one outside its fine spans)."""
    supports = design.support_positions()
    key_points = []          # (x, kind, index)
    for s, xs in enumerate(supports):
        key_points.append((xs, "support", s))
    d = 0
    dropper_span = []
    for i, positions in enumerate(design.dropper_positions):
        for p in positions:
            key_points.append((supports[i] + p, "dropper", d))
            dropper_span.append(i)
            d += 1
    clamps = []
    if design.stitch_wire is not None:
        from .stitch_wire import clamp_positions
        clamps = clamp_positions(design)
        for k, (xl, _xs, xr) in enumerate(clamps):
            key_points += [(xl, "clamp", 2 * k), (xr, "clamp", 2 * k + 1)]
    key_points.sort(key=lambda k: k[0])
    x = [key_points[0][0]]
    kinds = [key_points[0]]
    for xp, kind, idx in key_points[1:]:
        gap = xp - x[-1]
        if gap <= 1e-9:
            raise ValueError(f"two key points coincide at x = {xp:.6g} m (dropper on a support or on a "
                             f"stitch-wire clamp?)")
        el = design.element_length if element_length_at is None else element_length_at(x[-1], xp)
        n = max(1, math.ceil(gap / el - 1e-9))
        base = x[-1]
        for k in range(1, n):
            x.append(base + gap * k / n)
        x.append(xp)
        kinds.append((xp, kind, idx))
    xarr = np.asarray(x, dtype=float)
    support_nodes = np.zeros(len(supports), dtype=int)
    dropper_nodes = np.zeros(d, dtype=int)
    clamp_nodes = np.zeros(2 * len(clamps), dtype=int)
    for xp, kind, idx in kinds:
        node = int(np.argmin(np.abs(xarr - xp)))
        if kind == "support":
            support_nodes[idx] = node
        elif kind == "clamp":
            clamp_nodes[idx] = node
        else:
            dropper_nodes[idx] = node
    return Mesh(x=xarr, support_nodes=support_nodes, dropper_nodes=dropper_nodes,
                dropper_span=np.asarray(dropper_span, dtype=int), clamp_nodes=clamp_nodes.reshape(-1, 2))
