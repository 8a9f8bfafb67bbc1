"""Every enumeration and every default value of the product, stated once.

The scenario loader (its schema), the solvers, the FMU variable tables and the command line
import these; nothing else spells them.  Order matters where an FMU parameter is an index
into a tuple (``dropper_law``, ``algorithm``).
"""
from __future__ import annotations

import os
from pathlib import Path

# --- enumerations -----------------------------------------------------------------------
DROPPER_LAWS = ("continuous", "paper")     # FMU parameter dropper_law = index
MOVING_LOAD = "moving-load"    # [catenary] local_deflection beside true / false (catenary_model.moving_contact)
ALGORITHMS = ("MK", "MI")                  # FMU parameter algorithm = index
FILTERS = ("butter4-zero-phase", "butter2-zero-phase", "butter4-causal", "fft-brickwall", "none")
COUPLINGS = ("jacobi", "gauss-seidel", "iterative", "compliance")
MODES = ("cosim", "monolithic")
FMI_VERSIONS = (2, 3)

# --- defaults ---------------------------------------------------------------------------
KAPPA = 0.01                   # residual compressive stiffness of a slack dropper / k [paper]
DROPPER_LAW = "continuous"
ALGORITHM = "MK"
TIME_STEP = 1e-3               # Newmark step h [s] (paper: 1 ms)
BETA = 0.25                    # average acceleration: unconditionally stable, no numerical damping
GAMMA = 0.5
TOLERANCE = 1e-9               # MI: largest displacement change between iterations [m]
MAX_ITERATIONS = 50            # dropper iterations per step before the step fails

COUPLING = "compliance"          # exact (the monolithic step at H = h) at about the cost of gauss-seidel
COMMUNICATION_STEP = 1e-3      # [s]
FMI_VERSION = 2
COUPLING_TOLERANCE = 1e-6      # iterative and compliance coupling: |F_out − F| [N]
MAX_COUPLING_ITERATIONS = 20

CUTOFF_HZ = 20.0               # EN 50318 low-pass
FILTER = "butter4-zero-phase"


# --- where the product keeps what it builds once (FMUs, statics checks, filter designs) ---
CACHE_ENV = "CATENARY_COSIM_CACHE"


def cache_folder(cache_root=None) -> Path:
    """The cache (``CATENARY_COSIM_CACHE``, default ``~/.cache/catenary-cosim``)."""
    return Path(cache_root or os.environ.get(CACHE_ENV, Path.home() / ".cache" / "catenary-cosim"))
