"""EN 50318 evaluation of a simulation: filtered contact-force statistics and uplift.

Filter (the standard asks for a 20 Hz low-pass; its type is not given in the data we have):
the raw contact force sampled at the time step is filtered over the whole passage with a
4th-order Butterworth low-pass at 20 Hz applied forward and backward (``sosfiltfilt``) —
zero phase, so peaks stay where the pantograph is, with an effective 8th-order roll-off and
−6 dB at 20 Hz.  ``FILTERS`` lists the alternatives used in the sensitivity study
(docs/validation.md).  Statistics are taken over the evaluation window, the samples where
the pantograph is inside [x_start, x_end] (default: the two central spans).

* mean Fm, standard deviation σ (population, ddof = 0), Fm ± 3σ, max and min of the
  filtered force;
* loss of contact: share of window samples where the *raw* force is 0 [%];
* uplift at the supports: the largest contact-wire displacement over the whole run at the
  steady arms that lie in the window (edges included).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from numerics.defaults import CUTOFF_HZ, FILTER, FILTERS

__all__ = ["FILTERS", "lowpass", "filtered_force", "ContactStatistics", "contact_statistics",
           "max_uplift_at_supports", "central_window"]


def lowpass(force: np.ndarray, dt: float, cutoff_hz: float = CUTOFF_HZ, kind: str = FILTER) -> np.ndarray:
    fs = 1.0 / dt
    if kind == "none":
        return force.copy()
    if kind == "fft-brickwall":
        spec = np.fft.rfft(force - force.mean())
        f = np.fft.rfftfreq(len(force), dt)
        spec[f > cutoff_hz] = 0.0
        return np.fft.irfft(spec, len(force)) + force.mean()
    # scipy.signal's design, applied without importing it on a warm run (evaluation.filters)
    from .filters import butterworth, causal, zero_phase
    order = {"butter4-zero-phase": 4, "butter2-zero-phase": 2, "butter4-causal": 4}[kind]
    sos, zi = butterworth(order, cutoff_hz, fs)
    if kind.endswith("causal"):
        return causal(sos, zi, force)
    return zero_phase(sos, zi, force)


@dataclass
class ContactStatistics:
    name: str
    mean_force_N: float
    std_force_N: float
    stat_max_N: float
    stat_min_N: float
    max_force_N: float
    min_force_N: float
    loss_of_contact_percent: float
    n_samples: int

    def as_dict(self) -> dict:
        return asdict(self)


def filtered_force(t: np.ndarray, force: np.ndarray, cutoff_hz: float = CUTOFF_HZ,
                   filter_kind: str = FILTER) -> np.ndarray:
    """The contact force low-passed while the pantograph is on the line (the samples where
    the force is finite, first to last), NaN elsewhere: off the line there is no signal."""
    on = np.isfinite(force)
    filt = np.full_like(force, np.nan)
    if on.any():
        idx = np.flatnonzero(on)
        seg = slice(idx[0], idx[-1] + 1)
        filt[seg] = lowpass(np.nan_to_num(force[seg]), float(t[1] - t[0]), cutoff_hz, filter_kind)
    return filt


def contact_statistics(name: str, t: np.ndarray, x: np.ndarray, force: np.ndarray,
                       window: tuple[float, float], cutoff_hz: float = CUTOFF_HZ,
                       filter_kind: str = FILTER) -> ContactStatistics:
    """Statistics of one pantograph's contact force in the window [x_start, x_end]."""
    on = np.isfinite(force)
    if not on.any():
        raise ValueError(f"pantograph {name!r} never ran on the section")
    filt = filtered_force(t, force, cutoff_hz, filter_kind)
    w = on & (x >= window[0]) & (x <= window[1])
    if w.sum() < 10:
        raise ValueError(f"evaluation window {window} m holds fewer than 10 samples for {name!r}")
    f = filt[w]
    m, s = float(f.mean()), float(f.std())
    return ContactStatistics(name=name, mean_force_N=m, std_force_N=s, stat_max_N=m + 3 * s,
                             stat_min_N=m - 3 * s, max_force_N=float(f.max()),
                             min_force_N=float(f.min()),
                             loss_of_contact_percent=float(100.0 * np.mean(force[w] <= 0.0)),
                             n_samples=int(w.sum()))


def max_uplift_at_supports(support_x: np.ndarray, uplift: np.ndarray,
                           window: tuple[float, float]) -> float:
    """Largest steady-arm uplift [m] over the run, among the supports inside the window."""
    sel = (support_x >= window[0] - 1e-9) & (support_x <= window[1] + 1e-9)
    if not sel.any():
        raise ValueError(f"no support inside the evaluation window {window}")
    return float(np.max(uplift[sel]))


def central_window(support_positions: list[float], n_central: int = 2) -> tuple[float, float]:
    """The n central spans of the section (EN 50318: the two central spans)."""
    n_spans = len(support_positions) - 1
    first = (n_spans - n_central) // 2
    return support_positions[first], support_positions[first + n_central]
