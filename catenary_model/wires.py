"""Finite-element matrices of a tensioned wire on the shared mesh.

Linear (two-node) string elements: stiffness T/l [[1,-1],[-1,1]], consistent mass
m l/6 [[2,1],[1,2]].  Bending stiffness, when given, is added with the rotation-free
three-node curvature stencil (discrete Kirchhoff): the curvature at node i is the divided
second difference of the nodal displacements and the energy is ½ Σ EI κ_i² (l_i + l_{i+1})/2.
It converges to the Euler–Bernoulli beam at O(l²), needs no rotational DOFs and so keeps the
interleaved DOF numbering banded.
"""
from __future__ import annotations

import numpy as np


def string_matrices(x: np.ndarray, linear_mass: float, tension: float, consistent_fraction: float = 0.5):
    """(rows, cols, K values, M values) in node indices for a string over nodes ``x``.

    The mass matrix is the mean of the consistent and the lumped one, m l/12 [[5,1],[1,5]]:
    their O((kl)²) dispersion errors have opposite signs and cancel, leaving O((kl)⁴).  This
    matters here because the waves ahead of a pantograph running at 0.7 of the wave speed are
    Doppler-shortened by (c − v)/c ≈ 0.3 (docs/verification.md: mesh convergence).

    ``consistent_fraction`` μ mixes them otherwise: μ·consistent + (1 − μ)·lumped,
    m l [[(3 − μ)/6, μ/6], [μ/6, (3 − μ)/6]] (μ = 1/2 is the mean above, computed as before so
    that it stays bit-identical; μ = 1 consistent, 0 lumped).  The discrete dispersion of a
    uniform mesh is ω²/(c k)² = 1 + (μ/6 − 1/12)(kl)² + O((kl)⁴); the trapezoidal rule adds
    −(ωh)²/6, so μ = 1/2 + (c h/l)² cancels the two at leading order (docs/verification.md §7).
    """
    le = np.diff(x)
    i = np.arange(len(le))
    rows = np.concatenate([i, i, i + 1, i + 1])
    cols = np.concatenate([i, i + 1, i, i + 1])
    k = tension / le
    kv = np.concatenate([k, -k, -k, k])
    if consistent_fraction == 0.5:
        m = linear_mass * le / 12.0
        mv = np.concatenate([5 * m, m, m, 5 * m])
    else:
        mu = float(consistent_fraction)
        d, o = linear_mass * le * (3.0 - mu) / 6.0, linear_mass * le * mu / 6.0
        mv = np.concatenate([d, o, o, d])
    return rows, cols, kv, mv


def bending_matrix(x: np.ndarray, bending_stiffness: float):
    """(rows, cols, values) of the curvature-stencil bending stiffness (pinned ends)."""
    if bending_stiffness == 0.0:
        e = np.zeros(0, dtype=int)
        return e, e, np.zeros(0)
    rows, cols, vals = [], [], []
    le = np.diff(x)
    for i in range(1, len(x) - 1):
        l1, l2 = le[i - 1], le[i]
        c = 2.0 / (l1 + l2) * np.array([1.0 / l1, -1.0 / l1 - 1.0 / l2, 1.0 / l2])
        w = bending_stiffness * 0.5 * (l1 + l2)
        idx = (i - 1, i, i + 1)
        for a in range(3):
            for b in range(3):
                rows.append(idx[a]); cols.append(idx[b]); vals.append(w * c[a] * c[b])
    return np.asarray(rows), np.asarray(cols), np.asarray(vals)


def gravity_loads(x: np.ndarray, linear_mass: float, gravity: float) -> np.ndarray:
    """Consistent nodal weights (downward positive) of the distributed wire mass."""
    le = np.diff(x)
    f = np.zeros(len(x))
    w = linear_mass * gravity * le / 2.0
    f[:-1] += w
    f[1:] += w
    return f
