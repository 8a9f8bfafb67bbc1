"""The Butterworth low-pass of the EN 50318 evaluation, without importing scipy.signal on a
warm run.

scipy designs the filter (``scipy.signal.butter`` → second-order sections, and
``sosfilt_zi`` → the steady-state initial conditions); the coefficients are kept in the user
cache (``numerics.defaults.cache_folder() / "filters"``, one small JSON file per order,
cut-off and sample rate, floats written with ``repr``: exact round trip, with its size and
SHA-256 beside it in ``<file>.sha256``: a design that does not match it — one changed
coefficient moves the mean contact force by tens of newtons — is reported on stderr and
designed again, never used).  Applying them is
a two-line recursion per section (direct form II transposed), done here in plain Python
floats in the same operation order as scipy's compiled loop, and the zero-phase variant
pads and runs forward and backward as ``scipy.signal.sosfiltfilt`` does (odd extension of
3·(2·sections + 1) samples).  ``tests/test_filters.py`` holds the result equal to
scipy.signal's **bit for bit**.

Why: importing scipy.signal pulls in scipy.stats and scipy.linalg — 0.2–0.6 s, more than
the whole 7.2 s simulation's master loop on some machines — for these few lines
(benchmarks/bench_startup.py).  Filtering 7 200 samples here takes ≈ 20 ms.
"""
from __future__ import annotations

import json

import numpy as np

from numerics.defaults import cache_folder
from numerics.files import read_cached, write_checked

_DESIGNS: dict = {}         # (order, cutoff, fs) → (sos, zi) in this process


def butterworth(order: int, cutoff_hz: float, fs: float):
    """(sos, zi): the low-pass's second-order sections (rows b0 b1 b2 1 a1 a2) and their
    steady-state initial conditions for a unit step, as tuples of floats."""
    key = (int(order), float(cutoff_hz), float(fs))
    if key in _DESIGNS:
        return _DESIGNS[key]
    path = cache_folder() / "filters" / f"butter{key[0]}_{key[1]!r}Hz_{key[2]!r}Hz.json"
    design = None
    raw = read_cached(path, "filter design")     # None: absent, without its checksum, or damaged
    try:
        if raw is not None:
            data = json.loads(raw)
            sos = tuple(tuple(float(v) for v in row) for row in data["sos"])
            zi = tuple(tuple(float(v) for v in row) for row in data["zi"])
            if ((data["order"], data["cutoff_hz"], data["fs_hz"]) == key and len(sos) == len(zi)
                    and all(len(r) == 6 and r[3] == 1.0 for r in sos) and all(len(r) == 2 for r in zi)):
                design = (sos, zi)
    except (ValueError, KeyError, TypeError):
        pass                                  # whole but not a design of this filter: design it again
    if design is None:
        from scipy import signal              # once per filter and machine
        s = signal.butter(key[0], key[1], btype="low", fs=key[2], output="sos")
        z = signal.sosfilt_zi(s)
        design = (tuple(tuple(float(v) for v in row) for row in s),
                  tuple(tuple(float(v) for v in row) for row in z))
        _store(path, {"order": key[0], "cutoff_hz": key[1], "fs_hz": key[2],
                      "sos": [list(r) for r in design[0]], "zi": [list(r) for r in design[1]]})
    _DESIGNS[key] = design
    return design


def _store(path, data) -> None:
    """Write the design file and its checksum, each whole (a temporary file renamed into place),
    or not at all: a read-only cache only costs the design again next time."""
    try:
        write_checked(path, json.dumps(data).encode())
    except OSError:
        pass


def _sections(sos, zi, x0: float, x: list) -> list:
    """Run the cascade over x (a list, changed in place and returned) from the state zi·x0."""
    for (b0, b1, b2, _, a1, a2), (z0, z1) in zip(sos, zi):
        s0, s1 = z0 * x0, z1 * x0
        for n, xn in enumerate(x):
            y = b0 * xn + s0
            s0 = b1 * xn - a1 * y + s1
            s1 = b2 * xn - a2 * y
            x[n] = y
    return x


def causal(sos, zi, x: np.ndarray) -> np.ndarray:
    """The filter run forward from its steady state for x[0] (scipy: sosfilt with
    zi = sosfilt_zi(sos) * x[0])."""
    xs = np.asarray(x, float).tolist()
    if not xs:
        return np.zeros(0)
    return np.array(_sections(sos, zi, xs[0], xs))


def zero_phase(sos, zi, x: np.ndarray) -> np.ndarray:
    """Forward and backward over the odd extension of x (scipy: sosfiltfilt, padtype odd)."""
    pad = 3 * (2 * len(sos) + 1 - min(sum(r[2] == 0.0 for r in sos), sum(r[5] == 0.0 for r in sos)))
    xs = np.asarray(x, float)
    if xs.ndim != 1 or len(xs) <= pad:
        raise ValueError(f"the signal must be one-dimensional and longer than {pad} samples "
                         f"(got shape {xs.shape})")
    ext = np.concatenate((2 * xs[0] - xs[pad:0:-1], xs, 2 * xs[-1] - xs[-2:-(pad + 2):-1])).tolist()
    y = _sections(sos, zi, ext[0], ext)
    y.reverse()
    y = _sections(sos, zi, y[0], y)
    y.reverse()
    return np.array(y[pad:len(y) - pad])
