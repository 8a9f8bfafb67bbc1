"""The contact wire alone ("only wire", Fig. 7 of the droppers paper): the catenary's contact
wire with the messenger and the droppers taken away, on the same mesh, with the same
mass, damping, tension and supports.

Built from a discretised catenary (``discretise.discretise``) so that nothing is re-derived:

* the dropper stiffness is removed from K with the MK correction itself
  (``DropperSet.corrected_band`` with κ = 0 and every dropper slack, i.e. K − Σ k b bᵀ);
* the contact-wire rows and columns of M, C and K are kept; the messenger's are dropped
  (without droppers the two wires are uncoupled, so this is exact);
* ``supports``:
  - ``"steady_arms"`` (default, "same supports"): the contact wire keeps what holds it at
    each interior mast in the catenary model — the steady arm, its mass and its vertical
    spring (for the paper's data a hinged arm: no vertical stiffness), so the uplift at the
    steady arm is still an output;
  - ``"held"``: the wire is held rigidly (displacement 0) at every mast; the interior masts
    then become fixed nodes like the anchors and the system has no steady-arm outputs
    (``support_x`` is empty, so ``SimulationResult.uplift`` has no rows).

Displacements are measured, as for the catenary, from the design state: the droppers'
static forces R0 are kept as the constant loads that hold the wire's weight there (only
their stiffness is removed); the system is linear, so constant loads do not change the
dynamic response.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from . import banded
from .discretise import CatenarySystem
from .droppers import DropperSet

SUPPORTS = ("steady_arms", "held")


def _sub_band(ab: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Lower band storage of A[keep][:, keep] (keep ascending) for A in lower band storage."""
    n = ab.shape[1]
    new = -np.ones(n, int)
    new[keep] = np.arange(len(keep))
    rows, cols, vals = [], [], []
    for d in range(ab.shape[0]):
        j = np.arange(n - d)
        ok = (new[j] >= 0) & (new[j + d] >= 0)
        rows.append(new[j + d][ok]); cols.append(new[j][ok]); vals.append(ab[d, : n - d][ok])
    m = len(keep)
    A = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(m, m))
    return banded.from_sparse(A)


def only_wire(system: CatenarySystem, supports: str = "steady_arms") -> CatenarySystem:
    """The contact wire of ``system`` alone, as a ``CatenarySystem`` usable by ``simulate``."""
    if supports not in SUPPORTS:
        raise ValueError(f"supports must be one of {SUPPORTS}, got {supports!r}")
    n_d = len(system.dropper_k)
    no_droppers = DropperSet(system.dropper_dof_m, system.dropper_dof_c, system.dropper_k,
                             system.dropper_R0, kappa=0.0, law="paper")
    K = no_droppers.corrected_band(system.K, np.ones(n_d, bool))

    wire_dof = system.wire_dof
    keep_mask = np.zeros(system.n_dof, bool)
    keep_mask[wire_dof[wire_dof >= 0]] = True
    if supports == "held":
        keep_mask[system.support_dof_c[system.support_dof_c >= 0]] = False
    keep = np.flatnonzero(keep_mask)
    new = -np.ones(system.n_dof, int)
    new[keep] = np.arange(len(keep))

    mats = [_sub_band(ab, keep) for ab in (system.M, system.C, K)]
    b = max(m.shape[0] for m in mats) - 1
    M, C, K = (banded.pad(m, b) for m in mats)

    new_wire_dof = np.where(wire_dof >= 0, new[np.maximum(wire_dof, 0)], -1)
    if supports == "held":
        support_x = np.zeros(0)
        support_dof_c = np.zeros(0, int)
        support_dof_m = np.zeros(0, int)
    else:
        support_x = system.support_x.copy()
        support_dof_c = new[system.support_dof_c]
        support_dof_m = -np.ones(len(support_x), int)
    empty_i, empty_f = np.zeros(0, int), np.zeros(0)
    return replace(system, M=M, C=C, K=K, ea_coefficient=0.0, ea_vector=np.zeros(len(keep)),
                   dropper_dof_m=empty_i, dropper_dof_c=empty_i, dropper_k=empty_f,
                   dropper_R0=empty_f, dropper_x=empty_f, wire_dof=new_wire_dof,
                   support_x=support_x, support_dof_c=support_dof_c, support_dof_m=support_dof_m,
                   messenger_dof=-np.ones(len(system.messenger_dof), int))
