"""What a run will need, estimated before anything is allocated, and the limits it must stay in.

The estimate (``estimate``) is the sum of what a run holds at its peak, each term measured
(benchmarks/bench_memory.py: peak resident set of whole ``scenarios run --out`` processes
against it; benchmarks/README.md, "Memory"):

* the interpreter with numpy, scipy, fmpy and matplotlib imported and a figure drawn
  (``BASE_BYTES``);
* the systems: per DOF of the largest system the run holds (the section or the line) the
  matrices, the factorisations and their cache, the dropper-space columns and the state
  (``BYTES_PER_DOF`` per mode: the C kernel in the catenary FMU with its compiled code and
  resources, or the Python solver with numpy/scipy), and per DOF of every further window
  integrator a moving window holds (``WINDOW_INTEGRATORS_HELD`` at once, the largest of the
  keys it meets, ``window_systems``; ``BYTES_PER_WINDOW_DOF``: they share the code and the
  buffers), and in the catenary FMU of a line the parsed window systems it keeps beyond
  them (``LINE_CACHE_BYTES`` at most, ``PARSED_BYTES_PER_DOF``);
* the recording and the outputs: per output step and recorded value the buffers, the
  result's arrays, the filter (plain Python floats), timeseries.csv and the plots
  (``BYTES_PER_VALUE``).  A long run (``numerics.run_result.streaming``) keeps one chunk
  of steps in memory and the rest on disk: its recording term is a chunk, not the run, and
  its plots are an envelope of ``PLOT_BINS`` bins (``BYTES_PER_PLOT_POINT``);
* a line's per-span arrays (``BYTES_PER_SPAN``);
* co-simulation: the first run of a design also builds its FMUs — the systems in Python and
  the C compiler (``COMPILE_BYTES``) —; the estimate is the larger of the build and the run.

Every product is taken in floats and checked finite, so no field value, however large,
overflows here: a run that does not fit is one ScenarioError line.
"""
from __future__ import annotations

import math
import os
import re

from .case import Scenario, end_time

# Calibrated on whole processes (benchmarks/bench_memory.py, results in
# benchmarks/results/memory.json): every case's peak within the estimate, none below 1/3 of it.
BASE_BYTES = {"cosim": 80 << 20, "monolithic": 95 << 20}        # interpreter, imports, figures
BYTES_PER_DOF = {"cosim": 3000, "monolithic": 6000}             # the first (or only) system: matrices,
                                                                #   factorisations and their cache,
                                                                #   dropper-space columns, state
BYTES_PER_WINDOW_DOF = {"cosim": 1200, "monolithic": 600}       # each further window integrator
# window integrators a moving window holds at once: the catenary FMU's CAT_WINDOW_INTEGRATORS
# (fmu_src/catenary/window.h); MovingWindow's WINDOW_SYSTEMS_HELD (catenary_model/window.py)
# plus the one it builds before it drops the least recently used (tests/test_memory_budget.py
# checks both against these)
WINDOW_INTEGRATORS_HELD = {"cosim": 3, "monolithic": 3 + 1}
# the catenary FMU of a line keeps parsed window systems beyond its integrators' up to
# CAT_LINE_CACHE_BYTES (fmu_src/catenary/window.h; tests/test_memory_budget.py checks it),
# PARSED_BYTES_PER_DOF each (its banded M, C, K and vectors: 474 484 B for 4 591 DOFs)
LINE_CACHE_BYTES = 10 << 20
PARSED_BYTES_PER_DOF = 104
BYTES_PER_VALUE = {"cosim": 96, "monolithic": 96}               # per output step and recorded value:
                                                                #   buffers, arrays, filter, csv, plots
COMPILE_BYTES = 75 << 20         # cc on the catenary FMU's C sources (measured: 70 MB)
BYTES_PER_PLOT_POINT = 40        # a streamed run's plots: per point of an envelope line (matplotlib)
BYTES_PER_SPAN = 8 * 16          # per span of a line: masts, uplift maxima, placements, window keys
MAX_LINE_SPANS = 10 ** 6         # 60 000 km of 60 m spans: beyond, not even the masts are held
MAX_SUBSTEPS_PER_COMMUNICATION_STEP = 10 ** 6
MAX_OUTPUT_STEPS = 10 ** 7       # 10 000 s of simulated time at 1 ms: split longer studies into runs
BUDGET_FRACTION = 0.5            # default: half of the machine's memory


def machine_memory() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):      # not POSIX: assume a small machine
        return 4 << 30


def default_budget() -> int:
    return int(BUDGET_FRACTION * machine_memory())


_SIZE = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*([kKmMgGtT]?)(i?[bB])?\s*$")


def parse_size(text: str) -> int:
    """'8G', '500M', '1.5GiB', '123456' (bytes) → bytes; ValueError with what is allowed."""
    m = _SIZE.match(str(text))
    if not m:
        raise ValueError(f"{text!r} is not a size: allowed a number of bytes or with a unit K, M, G, T (e.g. 8G)")
    value = float(m.group(1)) * 1024 ** " KMGT".index((m.group(2) or " ").upper())
    if value <= 0:
        raise ValueError(f"{text!r}: a size must be > 0")
    return int(value)


def _human(n: float) -> str:
    if not math.isfinite(n):
        return "more than can be counted"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g}"


class _Huge(ArithmeticError):
    """A quantity of the estimate is not a finite number (a field far outside any run)."""

    def __init__(self, what: str):
        super().__init__(what)
        self.what = what


def _finite(x: float, what: str) -> float:
    if not math.isfinite(x):
        raise _Huge(what)
    return x


def _span_nodes(c, L: float, droppers: int, fine: bool = True) -> float:
    """Mesh nodes of one span (without its first mast): fine: elements ≤ element_length plus
    the dropper clamps; coarse (a moving window's outer spans): the clamps only."""
    return _finite(math.ceil(_finite(L / c.element_length, "catenary.span_length / element_length"))
                   + droppers if fine else droppers + 1.0, "the mesh")


def window_systems(sc: Scenario) -> list[tuple[float, int]]:
    """(DOFs, droppers) of every window a moving-window line meets (one integrator each, held
    to the end: catenary_model.window.MovingWindow, the catenary FMU's window keys)."""
    c = sc.catenary
    win = _line_window(sc)
    line = win.line
    N, S = line.n_spans, line.spans_per_section
    keys = {}
    # away from the line's ends the placements repeat section by section: a few sections at
    # each end meet every key (a line of 10⁶ spans costs no more to count than one of 100)
    reach = win.width + 2 * win.settings.layer_spans + 4 * S
    spans = range(N) if N <= 2 * reach else [*range(reach), *range(N - reach, N)]
    for span in spans:
        e0, e1, f0, f1 = win.placement(float(line.support_positions_array[span]))
        k = win.key((e0, e1, f0, f1))
        if k not in keys:
            nodes, drop = 1.0, 0
            for i in range(e0, e1):
                j = i % S
                d = len(c.dropper_positions[j])
                nodes += _span_nodes(c, c.span_lengths[j], d, fine=f0 <= i < f1)
                drop += d
            keys[k] = (2.0 * nodes, drop)
    return list(keys.values())


def _line_window(sc: Scenario):
    from .case import line_window
    return line_window(sc)


def estimate(sc: Scenario, mode: str | None = None) -> dict:
    """n_dof, output steps, internal steps per output step and bytes of one run (upper
    bounds), with the bytes per term ("terms"); mode None: the larger of the two modes.
    Raises ``_Huge`` (turned into a ScenarioError by ``check``) for quantities beyond floats."""
    if mode is None:
        a, b = estimate(sc, "cosim"), estimate(sc, "monolithic")
        return a if a["bytes"] >= b["bytes"] else b
    from numerics.run_result import chunk_steps, streaming
    from .summary import PLOT_BINS
    c = sc.catenary
    sections = getattr(sc, "line_sections", 1)
    section_nodes = 1.0 + sum(_span_nodes(c, L, len(p)) for L, p in zip(c.span_lengths, c.dropper_positions))
    section_droppers = sum(len(p) for p in c.dropper_positions)
    n_spans = sections * c.n_spans
    if n_spans > MAX_LINE_SPANS:         # the line's per-mast arrays alone would not fit anywhere
        raise _Huge("the line's spans")
    designs = getattr(sc, "line_designs", None)
    if designs:                          # sections of their own designs (joined by overlaps): each its own
        section_nodes = sum(1.0 + sum(_span_nodes(d, L, len(p)) for L, p in zip(d.span_lengths, d.dropper_positions))
                            for d in designs) / len(designs)
        section_droppers = sum(sum(len(p) for p in d.dropper_positions) for d in designs) / len(designs)
    if getattr(sc, "moving_window", None) is None or n_spans <= 3:
        systems = [(_finite(2.0 * section_nodes * sections, "the mesh"), section_droppers * sections)]
    else:
        systems = window_systems(sc)
        if len(systems) == 1 and _line_window(sc).covers_line:
            systems = [(_finite(2.0 * section_nodes * sections, "the mesh"), section_droppers * sections)]
    n_dof = max(n for n, _ in systems)
    t_end = _finite(float(end_time(sc)), "the run's end time")
    h = sc.run.time_step
    H = {"cosim": sc.cosim.communication_step, "monolithic": h}[mode]
    n_out = _finite(t_end / H + 1.0, "output steps")
    P = len(sc.pantographs)
    masts = c.n_spans * sections - 1
    # uplift series: every interior mast of a section or a full line; a moving window keeps
    # them on a line of at most 50 masts only (catenary_model.window, cosim.master)
    S = masts if masts <= 50 or getattr(sc, "moving_window", None) is None else 0
    values = 6 * P + S + 4                       # recorded per output step (cosim: + its buffers)
    streamed = n_out < 2.0 ** 62 and streaming(int(n_out))
    held_steps = min(n_out, chunk_steps()) if streamed else n_out
    held = sorted((n for n, _ in systems), reverse=True)[:WINDOW_INTEGRATORS_HELD[mode]]
    terms = {"base": float(BASE_BYTES[mode]),
             "systems": _finite(held[0] * BYTES_PER_DOF[mode] + sum(held[1:]) * BYTES_PER_WINDOW_DOF[mode],
                                "the systems"),
             "recording": _finite(held_steps * values * BYTES_PER_VALUE[mode], "the recording"),
             "line": float(n_spans * BYTES_PER_SPAN),
             # the catenary FMU's cache of parsed window systems (a bound: flat in the line's length)
             "window_cache": min(float(LINE_CACHE_BYTES), _finite(sum(sorted(n for n, _ in systems)[
                 :max(0, len(systems) - len(held))]) * PARSED_BYTES_PER_DOF, "the window cache"))
             if mode == "cosim" and len(systems) > 1 else 0.0,
             # the envelope of a streamed run (simulation.summary.plot_view): per bin the first
             # sample and each series' extremes, drawn as 3 lines per pantograph and one per support
             "plots": float(PLOT_BINS * (1 + 6 * P + 2 * S) * (3 * P + S) * BYTES_PER_PLOT_POINT) if streamed
             else 0.0}
    total = _finite(sum(terms.values()), "the estimate")
    out = {"n_dof": n_dof, "output_steps": n_out, "substeps_per_step": H / h, "bytes": total,
           "terms": terms, "streamed": streamed, "systems_held": len(held),
           "window_systems": len(systems)}
    if mode == "cosim":
        # the first run of a design builds its FMUs: the systems in Python (as the monolithic
        # mode holds them) and the C compiler, a child whose peak counts with the run's; the
        # estimate is the larger of that and the run with the FMUs cached
        build = _finite(BASE_BYTES["monolithic"] + n_dof * BYTES_PER_DOF["monolithic"]
                        + (sum(n for n, _ in systems) - n_dof) * BYTES_PER_WINDOW_DOF["monolithic"]
                        + COMPILE_BYTES, "the build")
        out.update(bytes=max(total, build), build_bytes=build)
    return out


def check(sc: Scenario, source, mode: str | None = None, max_memory: int | None = None,
          memory_origin: str = "the default budget (half of the machine's memory; --max-memory)") -> dict:
    """Raise ScenarioError (from .schema) if the run would exceed the budget; returns the estimate."""
    from .schema import ScenarioError
    limit = default_budget() if max_memory is None else max_memory
    try:
        e = estimate(sc, mode)
    except (_Huge, OverflowError, ValueError, ZeroDivisionError) as exc:
        what = exc.what if isinstance(exc, _Huge) else "the run's size"
        raise ScenarioError(source, "(resources)", f"{what} is too large to count",
                            f"a run within at most {_human(limit)}, {memory_origin}: fewer or shorter "
                            f"spans, a coarser catenary.element_length, or a larger time step") from None
    if e["bytes"] > limit:
        raise ScenarioError(source, "(resources)", f"≈ {_human(e['bytes'])} for {e['n_dof']:.3g} DOFs and "
                            f"{e['output_steps']:.3g} output steps",
                            f"at most {_human(limit)}, {memory_origin}: fewer or shorter spans, a coarser "
                            f"catenary.element_length, or a larger time step")
    if e["output_steps"] > MAX_OUTPUT_STEPS:
        step = "cosim.communication_step" if mode == "cosim" else "run.time_step"
        raise ScenarioError(source, step, sc.cosim.communication_step if mode == "cosim" else sc.run.time_step,
                            f"a step that gives at most {MAX_OUTPUT_STEPS:.0e} steps over the run "
                            f"({end_time(sc):.4g} s): this one gives {e['output_steps']:.3g}")
    if mode != "monolithic" and sc.moving_window is not None and sc.catenary.contact_irregularity is not None:
        n = distinct_windows(sc, MAX_DISTINCT_WINDOWS)
        if n > MAX_DISTINCT_WINDOWS:
            raise ScenarioError(source, "catenary.irregularity", "(table)",
                                f"at most {MAX_DISTINCT_WINDOWS} distinct windows through the FMUs: a deviation "
                                f"profile along a line gives every placement of the moving window its own window "
                                f"system (more than {MAX_DISTINCT_WINDOWS} here), all formed into the catenary "
                                f"FMU's resource (≈ 0.7 MB and 1 s each): a shorter line, or --mode monolithic "
                                f"(the Python window forms them as it goes)")
    if mode == "cosim" and e["substeps_per_step"] > MAX_SUBSTEPS_PER_COMMUNICATION_STEP:
        raise ScenarioError(source, "cosim.communication_step", sc.cosim.communication_step,
                            f"at most {MAX_SUBSTEPS_PER_COMMUNICATION_STEP:.0e} internal steps of run.time_step = "
                            f"{sc.run.time_step:g} s per communication step")
    return e

# A moving window over a line that does not repeat (a deviation profile along it) meets a window
# system of its own at every placement; the catenary FMU's resource holds them all (≈ 0.7 MB of
# text and ≈ 1 s of forming each for 20-span sections): at most this many.
MAX_DISTINCT_WINDOWS = 400


def distinct_windows(sc: Scenario, stop: int) -> int:
    """Distinct placements of the scenario's moving window along its line (counting stops
    above ``stop``)."""
    win = _line_window(sc)
    sup = win.line.support_positions_array
    seen = set()
    for span in range(win.line.n_spans):
        seen.add(win.placement(float(sup[span])))
        if len(seen) > stop:
            break
    return len(seen)

# ============================================================================ work limits
# Bounds on how much work one command may be asked to do, checked before any of it starts
# (each refusal is one line, exit 2).  They are separate from the memory budget above: they
# bound counts a user writes down (cases, samples, workers, profile points), whose cost is
# known only roughly per unit, so each limit is set well above any sensible study and well
# below what would tie up a machine for hours before the first result.

# Cases of one sweep (grid × cases × sample, computed from the block sizes BEFORE any case is
# generated).  Every case is generated and put through the scenario checks on the client before
# the run (≈ 2.7 ms and ≈ 5 KB each, measured on en50318_300 with 10 000 grid cases: 27.5 s,
# 76 MB peak), and is run at ≈ 100 cases / min per worker: 100 000 cases are ≈ 5 min of
# checks and ≈ 0.5 GB on the client and ≈ 16 min on 64 workers — a large study, not a typo.
# A grid of three fields × 100 values (10⁶ cases) is refused at once.
MAX_SWEEP_CASES = 100_000

# Bytes of a sweep file or of its base scenario read before parsing: a TOML file of 100 000
# [[cases]] of two fields is ≈ 6 MB; a scenario with a 100 000-point speed profile ≈ 3 MB.
# /dev/zero or a large binary is refused instead of being read until memory runs out.
MAX_SWEEP_FILE_BYTES = 16 << 20

# Points of run.speed_profile_kmh: a profile recorded at 10 Hz for 2.7 h (a 600 km line at
# 220 km/h) has ≈ 100 000 points; the profile is checked and interpolated point by point.
MAX_SPEED_PROFILE_POINTS = 100_000

# Worker processes of a sweep's embedded LocalCluster: at most one per core unless the user
# says so with --oversubscribe (more single-threaded workers than cores only share the cores,
# each taking ≈ 160 MB: 40 workers on 2 cores took 2.7 GB for no gain).  Even then, at most
# OVERSUBSCRIBE_FACTOR per core and within the memory budget at WORKER_MEMORY_BYTES each.
OVERSUBSCRIBE_FACTOR = 8
WORKER_MEMORY_BYTES = 250 << 20  # measured 150-165 MB per worker on the test sweeps, with margin


def machine_cores() -> int:
    """Cores this process may run on (the affinity mask where the OS has one)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return max(os.cpu_count() or 1, 1)


def check_sweep_cases(n_cases: int) -> str | None:
    """None if a sweep of ``n_cases`` cases is within the limit, else what is allowed."""
    if n_cases <= MAX_SWEEP_CASES:
        return None
    return (f"at most {MAX_SWEEP_CASES} cases in one sweep (simulation.budget.MAX_SWEEP_CASES): "
            f"split the study into several sweeps or use fewer values")


def check_workers(n: int, oversubscribe: bool = False) -> str | None:
    """None if ``n`` local worker processes are allowed, else what is allowed (for the one line)."""
    cores = machine_cores()
    if n <= cores:
        return None
    if not oversubscribe:
        return (f"at most {cores} (the cores of this machine; more workers only share them: "
                f"pass --oversubscribe to start more anyway)")
    most = min(OVERSUBSCRIBE_FACTOR * cores, max(default_budget() // WORKER_MEMORY_BYTES, 1))
    if n <= most:
        return None
    return (f"at most {most} with --oversubscribe ({OVERSUBSCRIBE_FACTOR} per core, and "
            f"≈ {_human(WORKER_MEMORY_BYTES)} each within {_human(default_budget())}, half of the machine's memory)")
