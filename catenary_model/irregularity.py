"""Geometry deviations of the contact wire (issue 22, item 5; docs/physics.md section 14).

A vertical deviation dz(x) [m, upward positive] of the contact wire's built height from its
design height, x measured from the section's first mast, in one of two forms:

* **measured**: a profile of (x, dz) points (a CSV of a recording car), linearly interpolated,
  zero outside its range;
* **spectral**: a random profile of the one-sided power spectral density in the wavenumber
  k = 2π/λ [rad/m]

      S(k) = level · (k / k0)^(−slope),   k0 = 1 rad/m,   k in [2π/λ_max, 2π/λ_min],

  (units of ``level``: m²/(rad/m)), the power law in wavenumber with which railway practice
  describes track and contact-wire geometry over a band of wavelengths (the track spectra of
  the FRA and of the German "low/high disturbance" sets fall as k⁻² to k⁻⁴ over their band;
  fits to recorded contact-wire heights are of the same form).  Given ``rms`` instead of
  ``level``, level = rms² / ∫ (k/k0)^(−slope) dk over the band, so that ∫ S dk = rms².

  The recipe (fixed; same seed, same profile, bit for bit): ``n_waves`` cosines at the
  midpoints k_i = k_1 + (i − ½) Δk of equal bins Δk = (k_2 − k_1)/n_waves, amplitudes
  a_i = √(2 S(k_i) Δk), phases φ_i = 2π u_i with u = ``numpy.random.Generator(PCG64(seed))
  .random(n_waves)``; dz(x) = Σ_i a_i cos(k_i x + φ_i), summed by numpy's pairwise sum along
  i.  Its ensemble mean square is Σ S(k_i) Δk (the midpoint rule of ∫ S dk), and it repeats
  after 2π/Δk (the gate asks that this is longer than the section).

The form-finding (``statics.form_find``) puts the wire at design height + dz at every point
that holds it (dropper clamps, held supports) — the droppers are cut to that — and the wire's
own statics carry it between them; the contact law sees the resulting height change under the
head (``StaticState.contact_deviation``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

K0 = 1.0                    # rad/m: reference wavenumber of the PSD's level
MAX_PROFILE_BYTES = 64 * 2 ** 20
MAX_PROFILE_POINTS = 1_000_000
MAX_DEVIATION = 1.0         # m: |dz| beyond that is no deviation of a contact wire
_CHUNK = 2 ** 20            # cosines evaluated at once (memory bound of ``heights``)


@dataclass(frozen=True)
class ContactWireIrregularity:
    """``kind`` "profile": ``x``, ``dz`` the measured points (``source`` where they came from);
    ``kind`` "psd": the band ``wavelength_min``..``wavelength_max`` [m], ``slope``, either
    ``level`` [m²/(rad/m)] or ``rms`` [m] (the other None), ``seed``, ``n_waves``."""
    kind: str
    x: tuple = ()
    dz: tuple = ()
    source: str = ""
    wavelength_min: float = 0.0
    wavelength_max: float = 0.0
    slope: float = 0.0
    level: float | None = None
    rms: float | None = None
    seed: int = 0
    n_waves: int = 0
    # [m] the abscissa of this design's first mast on the profile's axis: a piece of a line
    # (LineDesign.spans_design) sees the line's profile from where it starts
    offset: float = 0.0

    def __repr__(self):          # (in cache keys: the measured points by a digest, not in full)
        at = f", from {self.offset!r} m" if self.offset else ""
        if self.kind == "profile":
            import hashlib
            h = hashlib.sha256(np.asarray(self.x, float).tobytes() + np.asarray(self.dz, float).tobytes())
            return f"ContactWireIrregularity(profile, {len(self.x)} points, sha256 {h.hexdigest()[:16]}{at})"
        return (f"ContactWireIrregularity(psd, {self.wavelength_min!r}..{self.wavelength_max!r} m, "
                f"slope {self.slope!r}, level {self.level!r}, rms {self.rms!r}, seed {self.seed!r}, "
                f"n_waves {self.n_waves!r}{at})")

    @property
    def band(self) -> tuple[float, float]:
        """(k_1, k_2) [rad/m]."""
        return 2.0 * math.pi / self.wavelength_max, 2.0 * math.pi / self.wavelength_min

    def psd_level(self) -> float:
        """``level``, or the one that gives ``rms`` over the band."""
        if self.level is not None:
            return float(self.level)
        k1, k2 = self.band
        s = self.slope
        shape = (K0 * math.log(k2 / k1) if s == 1.0
                 else K0 ** s * (k2 ** (1.0 - s) - k1 ** (1.0 - s)) / (1.0 - s))
        return float(self.rms) ** 2 / shape

    def psd(self, k) -> np.ndarray:
        """S(k) [m²/(rad/m)] (0 outside the band)."""
        k = np.asarray(k, float)
        k1, k2 = self.band
        inside = (k >= k1) & (k <= k2)
        return np.where(inside, self.psd_level() * (np.where(inside, k, 1.0) / K0) ** (-self.slope), 0.0)

    def waves(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(k_i, a_i, φ_i) of the spectral recipe."""
        k1, k2 = self.band
        dk = (k2 - k1) / self.n_waves
        k = k1 + (np.arange(self.n_waves) + 0.5) * dk
        a = np.sqrt(2.0 * self.psd(k) * dk)
        phi = 2.0 * math.pi * np.random.Generator(np.random.PCG64(self.seed)).random(self.n_waves)
        return k, a, phi

    @property
    def period(self) -> float:
        """[m] after which the spectral profile repeats (inf for a measured one)."""
        if self.kind != "psd":
            return math.inf
        k1, k2 = self.band
        return 2.0 * math.pi * self.n_waves / (k2 - k1)

    def is_zero(self) -> bool:
        """No deviation anywhere (the run is then today's, bit for bit: the design drops it)."""
        if self.kind == "profile":
            return not np.any(np.asarray(self.dz, float))
        return (self.rms if self.level is None else self.level) == 0.0

    def heights(self, x) -> np.ndarray:
        """dz [m] at abscissae x [m] (from the design's first mast; on a line, from the line's)."""
        x = np.asarray(x, float)
        if self.offset:
            x = x + self.offset
        if self.kind == "profile":
            xs, zs = np.asarray(self.x, float), np.asarray(self.dz, float)
            return np.interp(x, xs, zs, left=0.0, right=0.0)
        k, a, phi = self.waves()
        out = np.empty(x.shape)
        flat, res = x.ravel(), out.ravel()
        step = max(1, _CHUNK // len(k))
        for i in range(0, len(flat), step):
            xi = flat[i:i + step]
            res[i:i + step] = (a * np.cos(xi[:, None] * k + phi)).sum(axis=1)
        return out


class ProfileError(ValueError):
    """A measured profile that cannot be used: (where, what is wrong) — one line."""

    def __init__(self, where: str, what: str):
        super().__init__(f"{where}: {what}")
        self.where, self.what = where, what


def read_profile(path) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The (x, dz) points of a measured profile CSV: two columns x [m], dz [m], separated by a
    comma (or a semicolon, tab or spaces); one header line allowed, '#' comments and blank lines
    skipped.  Bounded (``MAX_PROFILE_BYTES``, ``MAX_PROFILE_POINTS``) and checked: every value
    finite, x strictly ascending, |dz| <= 1 m, at least two points.  ProfileError names the
    line."""
    import os
    import re
    import stat
    p = str(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as e:
        raise ProfileError(p, f"cannot be read ({e.strerror or e})") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ProfileError(p, "is not a regular file")
        with os.fdopen(os.dup(fd), "rb") as f:
            data = f.read(MAX_PROFILE_BYTES + 1)
    except OSError as e:
        raise ProfileError(p, f"cannot be read ({e.strerror or e})") from None
    finally:
        os.close(fd)
    if len(data) > MAX_PROFILE_BYTES:
        raise ProfileError(p, f"is larger than {MAX_PROFILE_BYTES // 2 ** 20} MiB")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ProfileError(p, f"is not UTF-8 text (byte {e.start})") from None
    sep = re.compile(r"\s*[,;\t]\s*|\s+")
    xs, zs = [], []
    header_seen = False
    for no, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        parts = sep.split(s)
        if len(parts) != 2:
            raise ProfileError(f"{p}, line {no}", f"{len(parts)} columns: two are wanted (x [m], dz [m])")
        try:
            x, z = float(parts[0]), float(parts[1])
        except ValueError:
            if not xs and not header_seen:
                header_seen = True              # a header line: x, dz
                continue
            raise ProfileError(f"{p}, line {no}", f"{s[:60]!r} is not two numbers (x [m], dz [m])") from None
        if not (math.isfinite(x) and math.isfinite(z)):
            raise ProfileError(f"{p}, line {no}", f"x = {x!r}, dz = {z!r}: finite numbers are wanted")
        if abs(z) > MAX_DEVIATION:
            raise ProfileError(f"{p}, line {no}", f"dz = {z!r} m: a deviation of at most {MAX_DEVIATION:g} m "
                                                  "(metres, not millimetres)")
        if xs and not x > xs[-1]:
            raise ProfileError(f"{p}, line {no}", f"x = {x!r} m after {xs[-1]!r} m: x must be strictly ascending")
        if len(xs) >= MAX_PROFILE_POINTS:
            raise ProfileError(p, f"more than {MAX_PROFILE_POINTS} points")
        xs.append(x); zs.append(z)
    if len(xs) < 2:
        raise ProfileError(p, f"{len(xs)} point(s): at least two (x [m], dz [m]) rows are wanted")
    return tuple(xs), tuple(zs)


def node_deviation(irregularity: ContactWireIrregularity | None, x) -> np.ndarray | None:
    """dz at the nodes x, or None without a deviation."""
    if irregularity is None:
        return None
    return irregularity.heights(x)
