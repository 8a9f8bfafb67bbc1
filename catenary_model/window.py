"""A moving window over a long line: only the spans near the pantographs are simulated on
the scenario's mesh (docs/physics.md, section 12; docs/architecture.md, "Moving window").

```
 cut | layer | coarse spans ... | spans_behind | the pantographs' spans | spans_ahead | ... coarse spans | layer | cut
     |<-------- the tensioning sections that the active spans and the layers touch, whole ---------------------->|
                                |<----------------- active spans (fine mesh) -------------->|
```

* **Active spans** (``spans_behind`` behind the trailing pantograph to ``spans_ahead`` ahead of
  the leading one) are on the scenario's mesh.  The window is widened to the **whole
  tensioning sections** they touch (and their absorbing layers touch); those other spans are
  on a coarse mesh: one element between two clamps (nodes at the masts and droppers only —
  about 20 DOFs a span instead of 480).  Why: the messenger's EA term couples every span
  of a section at once, without delay (docs/physics.md, section 2) — a window cut inside a
  section changes the contact force by several N (measured), one with the section whole on a
  coarse mesh by a fraction of a newton.
* It is re-based whenever the trailing pantograph enters a new span: q, v and a move to
  the new window node by node on the line's abscissa (nodes both windows share are copied
  exactly, a coarse span that becomes fine is interpolated linearly between its clamps,
  spans that enter are at their static state — zero displacement from the design state —,
  spans that leave are dropped).
* A cut (always at a section join) is anchored, and an **absorbing layer** of
  ``layer_spans`` spans before it adds mass-proportional damping ``alpha(ξ) m`` growing as
  ``alpha_max ξ²`` from 0 at the layer's inner edge to ``alpha_max`` at the cut, so the waves
  that run into it are damped away before they come back.  A window end on a line end is
  the real anchor and has no layer.
* The window's matrices depend only on the designs of its spans, where its active spans
  and the joins fall and which ends are cuts; over a line of identical sections that is a
  handful of systems, built on demand with their factorisations, the few most recently
  used kept (``WINDOW_SYSTEMS_HELD``): nothing grows with the number of spans of the line.
* Messenger EA: one term per section in the window (``c = EA/L_e`` of the section); two or
  more sections give a rank-k term (``banded.BandedFactor``, Woodbury).
* A window whose active spans cover the whole line is no window: the run is today's full
  model, bit-identical.
"""
from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from numerics import defaults as D
from numerics.kinematics import end_time, on_line
from numerics.newmark import NewmarkCoefficients, coefficients, static_coefficients
from numerics.run_result import RunResult

from .design import rayleigh as _rayleigh
from .line import LineDesign
from .mesh import Mesh, build_mesh
from .options import SolverOptions

# The placement, the settings and the keys of the windows need none of the solver: a run
# through the FMUs from the cache imports only them.  What forms, discretises and steps the
# window systems (scipy.sparse, ~33 MB resident) is imported where it is used.
if TYPE_CHECKING:
    from .discretise import CatenarySystem
    from .solver import CatenaryIntegrator
    from .statics import StaticState

# Defaults (docs/physics.md, section 12, "Window extents": derived there from the wave speeds
# and the damping, and checked by benchmarks/bench_moving_window.py against the full model).
LAYER_SPANS = 2             # absorbing spans before every cut
REFLECTION = 1e-3           # target round-trip amplitude of a wave through a layer (layer_damping)
# window systems a line's run holds at once (MovingWindow.held): the keys recur once per
# section in order, so a cache shorter than a section's spans rebuilds one system per
# re-basing whatever its size; 3 as the catenary FMU (CAT_WINDOW_INTEGRATORS, window.h):
# the current window, the one it re-based from, one spare (benchmarks/README.md "Memory")
WINDOW_SYSTEMS_HELD = 3
REACH = 0.4                 # the window reaches as far as a wave that comes back from its edge
                            #   is damped to REACH of its amplitude (default_spans; calibrated:
                            #   benchmarks/README.md, "Moving window")


@dataclass(frozen=True)
class WindowSettings:
    """The window's extents in spans (None: the default of ``resolve_settings``)."""
    spans_ahead: int | None = None
    spans_behind: int | None = None
    layer_spans: int | None = None
    layer_damping: float | None = None      # alpha_max [1/s] at the cut


def wave_speeds(design) -> tuple[float, float]:
    """Transverse wave speeds sqrt(T/m) of the messenger and the contact wire [m/s]."""
    return (math.sqrt(design.messenger.tension / design.messenger.linear_mass),
            math.sqrt(design.contact_wire.tension / design.contact_wire.linear_mass))


def layer_damping(design, layer_length: float) -> float:
    """alpha_max of a layer: a wave crossing the layer and back (at the slower wave speed c)
    is damped by exp(-∫alpha/2 dt) = exp(-alpha_max L / (3 c)) with the ξ² profile; choose
    that to be ``REFLECTION``."""
    c = min(wave_speeds(design))
    return 3.0 * c * math.log(1.0 / REFLECTION) / layer_length


def default_spans(design, speed: float) -> int:
    """Active spans ahead of the leading and behind the trailing pantograph.

    What the contact feels from a distance d is a wave that runs there and back: ahead at
    c − v out and c + v back, behind at c + v out and c − v back — the same round trip
    T(d) = 2 c d / (c² − v²) either way.  Over T the contact wire's Rayleigh damping takes
    the wave down by exp(−ζ(f) ω T) = exp(−(α/2 + β ω²/2) T); at the span-passing frequency
    v/L (the strongest excitation; at least 1 Hz, the lower end of the damping band) we ask
    for the factor ``REACH`` = 0.4 — each span of the line reflects only a small part of a
    wave, so what comes back from beyond the window is a small part of a wave already halved
    — and round up, with at least 3 spans.  Calibrated and checked against the full model:
    docs/physics.md, section 12."""
    c = min(wave_speeds(design))
    v = min(abs(speed), 0.95 * c)
    L = max(design.span_lengths)
    al, be = _rayleigh(design.damping.contact_ratio, design.damping.band_hz)
    w = 2 * math.pi * max(v / L, 1.0)
    rate = 0.5 * (al + be * w * w)
    T = math.log(1.0 / REACH) / rate
    d = T * (c * c - v * v) / (2 * c)
    return max(3, int(math.ceil(d / L)))


def resolve_settings(settings: WindowSettings | None, design, speed: float) -> WindowSettings:
    s = settings or WindowSettings()
    n = default_spans(design, speed)
    layer = s.layer_spans if s.layer_spans is not None else LAYER_SPANS
    alpha = s.layer_damping if s.layer_damping is not None else \
        layer_damping(design, layer * max(design.span_lengths)) if layer > 0 else 0.0
    return WindowSettings(spans_ahead=s.spans_ahead if s.spans_ahead is not None else n,
                          spans_behind=s.spans_behind if s.spans_behind is not None else n,
                          layer_spans=layer, layer_damping=alpha)


# ---------------------------------------------------------------------------------------
# the window's system
def window_mesh(design, fine: tuple[int, int], coarse_element: float | None = None) -> Mesh:
    """The shared node set of a window: nodes at every mast and dropper clamp as always; the
    intervals of spans ``fine[0] .. fine[1]-1`` divided into elements ≤ ``element_length``,
    those of the other spans into elements ≤ ``coarse_element`` (default: none — one
    element between two clamps)."""
    coarse = coarse_element or max(design.span_lengths)
    sup = design.support_positions()

    def element_length_at(x_left, x_right):
        span = min(int(np.searchsorted(sup, 0.5 * (x_left + x_right))) - 1, len(sup) - 2)
        return design.element_length if fine[0] <= span < fine[1] else coarse
    return build_mesh(design, element_length_at)


def _slice_statics(line: LineDesign, s0: int, W: int, design, mesh, fine) -> StaticState:
    """The line's static state over spans s0 .. s0+W-1: form-found on the window plus one
    (coarse) span beyond each cut, so the droppers and the messenger next to a cut carry what
    they carry in the line (the statics of a span only reach to the next held points; the
    nodal values of the string statics are exact on any mesh with nodes at the clamps)."""
    from .statics import StaticState, form_find
    N = line.n_spans
    e0 = s0 - 1 if s0 > 0 else s0
    e1 = s0 + W + 1 if s0 + W < N else s0 + W
    if (e0, e1) == (s0, s0 + W):
        return form_find(design, mesh)
    ext_design = line.spans_design(e0, e1)
    ext = form_find(ext_design, window_mesh(ext_design, (fine[0] + s0 - e0, fine[1] + s0 - e0)))
    em = ext.mesh
    a, b = int(em.support_nodes[s0 - e0]), int(em.support_nodes[s0 - e0 + W])
    x0 = em.x[a]
    nodes = np.arange(a, b + 1)
    if len(mesh.x) != b - a + 1 and design.stitch_wire is not None:
        # the extended piece has the clamps of the stitch wires at the window's end masts
        # (interior masts of the line, ends of the window, which carries none there): the
        # window's nodes are the others
        um = np.round(mesh.x * 1e6).astype(np.int64)
        nodes = nodes[np.isin(np.round((em.x[a:b + 1] - x0) * 1e6).astype(np.int64), um)]
    if len(mesh.x) != len(nodes) or not np.allclose(mesh.x, em.x[nodes] - x0, atol=1e-9):
        raise AssertionError("window mesh differs from the line's mesh over the same spans")
    dsel = (em.dropper_span >= s0 - e0) & (em.dropper_span < s0 - e0 + W)
    k0 = s0 - e0                 # ext interior support k0 + k is the window's interior support k
    return StaticState(mesh=mesh, messenger_height=ext.messenger_height[nodes],
                       contact_height=ext.contact_height[nodes],
                       dropper_x=ext.dropper_x[dsel] - x0, dropper_force=ext.dropper_force[dsel],
                       dropper_length=ext.dropper_length[dsel],
                       steady_arm_force=ext.steady_arm_force[k0:k0 + W - 1],
                       messenger_support_force=ext.messenger_support_force[s0 - e0:s0 - e0 + W + 1],
                       contact_anchor_force=np.zeros(2),
                       messenger_sag=ext.messenger_sag[s0 - e0:s0 - e0 + W],
                       total_weight=float("nan"),
                       contact_deviation=None if ext.contact_deviation is None else ext.contact_deviation[nodes])


def section_ea(section) -> float:
    """c = EA/L_e of a whole tensioning section (0: no EA term)."""
    from .discretise import discretise
    return float(discretise(section).ea_coefficient)


def window_system(line: LineDesign, s0: int, W: int, layer_spans: int = 0,
                  alpha_max: float = 0.0, c_section: float | None = None,
                  fine: tuple[int, int] | None = None) -> CatenarySystem:
    """The discretised spans s0 .. s0+W-1 of the line, anchored at both ends, with an
    absorbing layer of ``layer_spans`` spans before every end that is a cut (not a line end)
    and one EA term per tensioning section it overlaps (``c_section`` = EA/L_e of a whole
    section, ``g`` restricted to the window).  ``fine`` = (first, stop) window-local spans on
    the scenario's mesh; the others get one element between two clamps (default: all fine).
    """
    from .discretise import discretise
    N = line.n_spans
    design = line.spans_design(s0, s0 + W)
    fine = (0, W) if fine is None else fine
    mesh = window_mesh(design, fine)
    st = _slice_statics(line, s0, W, design, mesh, fine)
    sys = discretise(design, st)
    if c_section is None:
        c_section = section_ea(line.section)
    # one EA term per section
    x = mesh.x
    n = len(x)
    slope = np.diff(st.messenger_height) / np.diff(x)
    sup = np.asarray(design.support_positions())
    elem_span = np.clip(np.searchsorted(sup, 0.5 * (x[:-1] + x[1:])) - 1, 0, W - 1)
    elem_sec = np.array([line.section_of_span(s0 + int(i)) for i in range(W)])[elem_span]
    dm = sys.messenger_dof
    free = dm >= 0
    cols = []
    for sec in np.unique(elem_sec):
        e = np.flatnonzero(elem_sec == sec)
        gn = np.zeros(n)
        np.add.at(gn, e, -slope[e])
        np.add.at(gn, e + 1, slope[e])
        g = np.zeros(sys.n_dof)
        g[dm[free]] = gn[free]
        cols.append(g)
    if len(cols) == 1:
        ea_c, ea_g = float(c_section), cols[0]
    else:
        ea_c, ea_g = np.full(len(cols), float(c_section)), np.column_stack(cols)
    C = sys.C
    if layer_spans > 0 and alpha_max > 0.0 and (s0 > 0 or s0 + W < N):
        xd = dof_abscissae(sys)
        Lw = design.length
        rear = float(sup[layer_spans])
        front = float(sup[W - layer_spans])
        alpha = np.zeros(sys.n_dof)
        if s0 > 0:
            alpha += alpha_max * np.clip((rear - xd) / rear, 0.0, 1.0) ** 2
        if s0 + W < N:
            alpha += alpha_max * np.clip((xd - front) / (Lw - front), 0.0, 1.0) ** 2
        lump = sys.M[0].copy()
        for d in range(1, sys.M.shape[0]):
            lump[d:] += sys.M[d, : sys.n_dof - d]
            lump[: sys.n_dof - d] += sys.M[d, : sys.n_dof - d]
        C = C.copy()
        C[0] += alpha * lump
    return replace(sys, C=C, ea_coefficient=ea_c, ea_vector=ea_g)


def uplift_maxima(r: RunResult) -> np.ndarray | None:
    """The largest uplift per support over the run, at least 0 (the full model of a line):
    from the series, chunk by chunk when it is on disk (the same values: max has no order)."""
    if not r.uplift.size:
        return None
    if r.store is not None:
        return np.maximum(r.store.row_max("uplift"), 0.0)
    return np.maximum(np.max(r.uplift, axis=1), 0.0)


def full_line_system(line: LineDesign) -> CatenarySystem:
    """The whole line as one system (the full model): a single section is today's
    ``discretise(section)``; several have one EA term each."""
    from .discretise import discretise
    if line.sections == 1:
        return discretise(line.section)
    return window_system(line, 0, line.n_spans)


def dof_abscissae(sys: CatenarySystem) -> np.ndarray:
    xd = np.zeros(sys.n_dof)
    for dmap in (sys.messenger_dof, sys.wire_dof) + (() if sys.stitch_dof is None else (sys.stitch_dof,)):
        ok = dmap >= 0
        xd[dmap[ok]] = sys.wire_x[ok]
    return xd


class MovingWindow:
    """Which spans are simulated for given pantograph positions, and the window systems.

    A placement is ``(e0, e1, f0, f1)``: the window holds spans e0 .. e1-1 of the line, of
    which f0 .. f1-1 (the active spans: ``spans_behind`` behind the trailing pantograph to
    ``spans_ahead`` ahead of the leading one) are on the scenario's mesh.  The window is
    widened to whole tensioning sections (those that the active spans and the absorbing
    layers touch) with the spans outside the active ones on a coarse mesh (one element
    between two clamps): every messenger of a section in the window is then whole, so its EA
    term — which couples all the spans of a section at once, without delay — is the
    section's own.  Cuts fall on section joins; an absorbing layer of ``layer_spans`` coarse
    spans lies before each cut that is not a line end."""

    def __init__(self, line: LineDesign, settings: WindowSettings, separation: float,
                 held: int | None = None):
        """``held``: window systems (with their integrators) kept at once, the least recently
        used dropped and built again on demand (None: every one kept, as the FMU build,
        which visits each key once, wants)."""
        if held is not None and held < 2:
            raise ValueError(f"held = {held}: at least 2 (the current window and the one it re-bases from)")
        self.line = line
        self.settings = settings
        Lmin = min(line.section.span_lengths)
        sep_spans = int(math.ceil(max(separation, 0.0) / Lmin - 1e-9))
        s = settings
        self.width = s.spans_behind + s.spans_ahead + 1 + sep_spans      # active spans
        self.covers_line = self.width >= line.n_spans
        self.held = held
        self._systems: OrderedDict = OrderedDict()     # key -> system, least recently used first
        self._ints: dict = {}
        self.systems_built = 0         # distinct keys built (a key built again is not counted)
        self._keys_built: set = set()
        self._c_section = None
        self.build_time = 0.0          # [s] spent building window systems (once per key)
        # the moving-load kernel every window system carries (local_deflection = "moving-load":
        # set_kernel), sampled at kernel_step for the pantographs' kernel_speeds; None: none
        self.kernel = None
        self.kernel_step = 0.0
        self.kernel_speeds = None

    def set_kernel(self, speeds, h: float, cache_root=None) -> None:
        """The moving-load local deflection (catenary_model.moving_contact) on every window
        system: its kernel depends on the contact wire, the element length, the speed and h
        only, so it is one for the whole line (and the pantographs' history of forces, which it
        convolves, goes on through every re-basing)."""
        from .moving_contact import kernel_taps
        if self._systems:
            raise RuntimeError("set_kernel before the first window system is made")
        self.kernel = kernel_taps(self.line.section, speeds, h, cache_root)
        self.kernel_step = float(h)
        self.kernel_speeds = tuple(float(v) for v in speeds)

    def placement(self, x_trail: float) -> tuple[int, int, int, int]:
        ln = self.line
        N, S, lay = ln.n_spans, ln.spans_per_section, self.settings.layer_spans
        f0 = int(min(max(ln.span_of(x_trail) - self.settings.spans_behind, 0), N - self.width))
        f1 = f0 + self.width
        m0, m1 = max(f0 - lay, 0), min(f1 + lay, N)
        e0 = (m0 // S) * S
        e1 = min(((m1 - 1) // S + 1) * S, N)
        return e0, e1, f0, f1

    def key(self, pl):
        e0, e1, f0, f1 = pl
        ln = self.line
        key = (tuple(ln.span_type(i) for i in range(max(e0 - 1, 0), min(e1 + 1, ln.n_spans))),
               e1 - e0, f0 - e0, f1 - e0, e0 > 0, e1 < ln.n_spans)
        # a deviation profile makes every place of the line its own window
        return key if ln.repeats else key + (e0,)

    def system(self, pl) -> CatenarySystem:
        k = self.key(pl)
        if k in self._systems:
            self._systems.move_to_end(k)
        else:
            t0 = time.perf_counter()
            if self._c_section is None:
                self._c_section = section_ea(self.line.section)
            e0, e1, f0, f1 = pl
            sys = window_system(self.line, e0, e1 - e0, self.settings.layer_spans,
                                self.settings.layer_damping, self._c_section, fine=(f0 - e0, f1 - e0))
            if self.kernel is not None:
                sys = replace(sys, contact_kernel=self.kernel, contact_kernel_step=self.kernel_step)
            self._systems[k] = sys
            self.build_time += time.perf_counter() - t0
            if k not in self._keys_built:
                self._keys_built.add(k)
                self.systems_built += 1
            # the entry just made and the one before it (the window a re-basing copies from)
            # are the two most recent: never dropped
            while self.held is not None and len(self._systems) > self.held:
                old, _ = self._systems.popitem(last=False)
                self._ints.pop(old, None)
        return self._systems[k]

    def integrator(self, pl, options: SolverOptions) -> CatenaryIntegrator:
        from .solver import CatenaryIntegrator
        k = self.key(pl)
        system = self.system(pl)         # made or marked most recently used first
        if k not in self._ints:
            self._ints[k] = CatenaryIntegrator(system, options)
        return self._ints[k]

    def offset(self, pl) -> float:
        return float(self.line.support_positions_array[pl[0]])

    def transfer(self, p_from, p_to, vectors):
        """The state vectors of window p_from as vectors of window p_to, wire by wire on the
        line's abscissa: nodes the two windows share keep their values exactly, a node of a
        coarse span that becomes fine (ahead) is interpolated linearly between the clamps,
        points that enter the window are at their static state (0), those that leave it are
        dropped."""
        a, b = self.system(p_from), self.system(p_to)
        xa, xb = a.wire_x + self.offset(p_from), b.wire_x + self.offset(p_to)
        out = [np.zeros(b.n_dof) for _ in vectors]
        ka, kb = np.round(xa * 1e6).astype(np.int64), np.round(xb * 1e6).astype(np.int64)
        pos = np.clip(np.searchsorted(ka, kb), 0, len(ka) - 1)
        same = ka[pos] == kb                      # a node of both windows: copied exactly
        # (map of a, what a node without it takes: the stitch wires' clamps and ends are
        # messenger points, so their stitch-wire value is the messenger's there)
        maps = [(a.messenger_dof, None, b.messenger_dof), (a.wire_dof, None, b.wire_dof)]
        if b.stitch_dof is not None:
            sa = a.stitch_dof if a.stitch_dof is not None else np.full(len(xa), -1)
            maps.append((sa, a.messenger_dof, b.stitch_dof))
        for dmap_a, fallback_a, dmap_b in maps:
            ok_b = dmap_b >= 0
            for v, w in zip(vectors, out):
                node_vals = np.where(dmap_a >= 0, v[np.maximum(dmap_a, 0)], 0.0)
                if fallback_a is not None:
                    node_vals = np.where((dmap_a < 0) & (fallback_a >= 0), v[np.maximum(fallback_a, 0)], node_vals)
                vals = np.interp(xb, xa, node_vals, left=0.0, right=0.0)
                vals[same] = node_vals[pos[same]]
                w[dmap_b[ok_b]] = vals[ok_b]
        return out


# ---------------------------------------------------------------------------------------
def simulate_line(line: LineDesign, pantographs, options: SolverOptions = SolverOptions(),
                  settings: WindowSettings | None = None, t_end: float | None = None,
                  extra_time: float = 0.0, progress=None, uplift_series_masts: int = 50,
                  full: bool = False) -> RunResult:
    """Run the pantographs over the whole line in a moving window (``full``: the full model).

    The result is in line coordinates: ``support_x`` are all interior masts of the line and
    ``uplift_max`` their largest uplift over the run; ``uplift`` holds their time series on a line
    of at most ``uplift_series_masts`` interior masts (else none: 0 rows, so that nothing
    grows with the line but two numbers per mast).  A window that covers
    the line runs the full model (today's ``simulate``, bit-identical)."""
    from .monolithic import _LocalDeflection, _Pantographs, contact_step, series_recording, series_result, simulate
    from .solver import SolverError, solve_step
    runs = tuple(pantographs)
    P = len(runs)
    motions = [r.motion for r in runs]
    x_end = line.length
    if t_end is None:
        t_end = end_time(motions, x_end, extra_time)
    vmax = max(max(r.speed, *(v for _, v in (r.speed_profile or ((0.0, r.speed),)))) for r in runs)
    ws = resolve_settings(settings, line.section, vmax)
    sep = max(r.x0 for r in runs) - min(r.x0 for r in runs)
    win = MovingWindow(line, ws, sep, held=WINDOW_SYSTEMS_HELD)
    if line.section.local_deflection == D.MOVING_LOAD:
        if any(r.speed_profile is not None for r in runs):
            raise ValueError("local_deflection = 'moving-load' needs each pantograph's constant speed (the kernel "
                             "is made for one speed): not with a speed profile")
        win.set_kernel([r.speed for r in runs], options.h)
    if full or win.covers_line:
        system = full_line_system(line)
        if win.kernel is not None:
            system = replace(system, contact_kernel=win.kernel, contact_kernel_step=win.kernel_step)
        r = simulate(system, runs, options, t_end=t_end, progress=progress)
        r.uplift_max = uplift_maxima(r)
        r.details["window"] = None
        return r

    h = options.h
    nt = int(round(t_end / h)) + 1
    pan = _Pantographs(runs)
    sup_x = line.support_positions_array[1:-1].copy()
    S = len(sup_x)
    series = S <= uplift_series_masts
    rec = series_recording(nt, P, S if series else 0, h, extra={"first_span": (1, np.int32, 0)})
    b = rec.buf
    uplift_max = np.zeros(S)
    cur = {"s0": None, "cat": None, "sys": None, "off": 0.0}
    # the moving-load kernel's history is the pantographs' (their past forces): it goes on
    # through every re-basing
    local = _LocalDeflection(win.system(win.placement(0.0)), P, h) if win.kernel is not None else None

    def place(t: float):
        xs = np.array([m.position(t) for m in motions])
        s0 = win.placement(float(np.clip(xs.min(), 0.0, x_end)))
        if s0 != cur["s0"]:
            cat = win.integrator(s0, options)
            if cur["s0"] is not None:
                old = cur["cat"]
                q, v, a = win.transfer(cur["s0"], s0, (old.q, old.v, old.a))
                cat.q, cat.v, cat.a = q, v, a
                cat.t = old.t
            cur.update(s0=s0, cat=cat, sys=cat.system, off=win.offset(s0))
        return xs

    def coupled(c: NewmarkCoefficients, t: float, xs, rhs_fn, opts: SolverOptions, static: bool = False):
        system, cat, off = cur["sys"], cur["cat"], cur["off"]
        rhs = rhs_fn(cat)
        pan.speeds = [m.speed_at(t) for m in motions]
        on = [int(j) for j in np.flatnonzero(on_line(xs, 0.0, x_end))]
        for J in range(P):
            if J not in on:
                pan.reset(J)
        if not on:
            q, info = solve_step(cat.factors(c), opts, rhs)
            return q, info, on, {}
        x_on = [xs[J] - off for J in on]
        extra = {} if local is None else local.step_terms(system, on, x_on, static)
        q, info, parts = contact_step(system, cat, pan, runs, on, x_on, c, rhs, opts, **extra)
        return q, info, on, parts

    def record(n, xs, on, forces, iterations=0):
        system, cat, off, s0 = cur["sys"], cur["cat"], cur["off"], cur["s0"]
        k = rec.col(n)
        b["x"][:, k] = xs
        for i, J in enumerate(on):
            xl = xs[J] - off
            b["force"][J, k] = forces[i]
            b["z_head"][J, k] = pan.z[J][0]
            b["z_wire"][J, k] = float(system.wire_vector(xl) @ cat.q) + (
                local.after(J, forces[i], system.kernel_weight(xl)) if local is not None
                else system.local_compliance(xl) * forces[i])
            if system.wire_height is not None:       # the built height under the head (as monolithic.record)
                b["z_wire"][J, k] += system.height_at(xl)
        u = cat.support_uplift()
        seg = slice(s0[0], s0[1] - 1)
        np.maximum(uplift_max[seg], u, out=uplift_max[seg])
        if series:
            b["uplift"][seg, k] = u
        b["slack_count"][0, k] = int(cat.slack.sum())
        b["first_span"][0, k] = s0[2]
        b["iterations"][0, k] = iterations

    wall0 = time.perf_counter()
    sc = static_coefficients()
    xs = place(0.0)
    q, info, on, parts = coupled(sc, 0.0, xs, lambda cat: np.zeros(cat.system.n_dof),
                                 replace(options, algorithm="MK"), static=True)
    cat = cur["cat"]
    cat.q = q; cat.v = np.zeros_like(q); cat.a = np.zeros_like(q); cat.slack = info.slack
    pan.advance(sc, on, parts, static=True)
    if local is not None:
        local.fill(on, info.forces)
    record(0, xs, on, info.forces)

    c = coefficients(h, options.beta, options.gamma)
    n_shifts = 0
    for n in range(1, nt):
        t = n * h
        s_before = cur["s0"]
        xs = place(t)
        n_shifts += cur["s0"] != s_before
        try:
            q, info, on, parts = coupled(c, t, xs, lambda cat: cat.history(c), options)
        except SolverError as e:
            raise SolverError(f"t = {t:.4f} s: {e}") from None
        cat = cur["cat"]
        cat.advance(c, q)
        cat.slack = info.slack
        pan.advance(c, on, parts)
        if local is not None:
            local.push(on, info.forces)
        record(n, xs, on, info.forces, info.iterations)
        if progress is not None and n % 100 == 0:
            progress(t, t_end, time.perf_counter() - wall0)
    wall = time.perf_counter() - wall0
    first_spans = rec.buf["first_span"]
    r = series_result(rec, nt, wall, support_x=sup_x,
                      details={"options": options, "system": cur["sys"], "pantographs": runs,
                           "window": {"spans": win.width, "settings": ws, "shifts": n_shifts,
                                      "systems": win.systems_built, "first_span": None,
                                      "build_time_s": win.build_time,
                                      "dofs": cur["sys"].n_dof,
                                      "window_spans_total": cur["s0"][1] - cur["s0"][0]}})
    r.details["window"]["first_span"] = (r.store.array("first_span") if r.store is not None else first_spans)[0]
    r.uplift_max = uplift_max
    return r
