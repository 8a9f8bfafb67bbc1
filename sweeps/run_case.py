"""The ONE adapter between the sweep machinery and the simulator's own modules.

Every call into the simulator's packages (``scenarios``, ``simulation``, ``catenary_model``,
``evaluation``, ``fmu_builder``) made by ``sweeps`` goes through this module (the rest of the package only sees plain dicts), so a refactor of those APIs is
followed by re-pointing the functions here and nothing else.

Per worker process, the FMUs are built (or found in the on-disk cache) once per catenary
design and kept in ``_FMUS``; the discretised system is kept in ``_SYSTEMS``.  The FMUs'
resource file carries the dropper κ / law and the solver settings only as *defaults*; the
co-simulation master sets all of them as parameters before initialisation
(``simulation.parameters.catenary_parameters``), so one build serves every κ, law, algorithm and step
of one design — a κ sweep builds nothing after its first case.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"

_FMUS: dict = {}       # (fmi version, design key) -> (catenary.fmu, pantograph.fmu), per process
_SYSTEMS: dict = {}    # design key -> discretised system, per process
_MAX_CACHED = 32       # designs kept per worker (an LHS over geometry makes one per case)


def scenario_error_class():
    from simulation.schema import ScenarioError
    return ScenarioError


def scenario_tables() -> dict[str, set[str]]:
    """{table path: its field names} of the scenario schema (``pantographs`` is the array of
    tables), for checking sweep field paths before any value is applied."""
    from simulation.schema import SCHEMA
    return {k: {f[0] for f in v} for k, v in SCHEMA.items()}


def work_limits():
    """``simulation.budget``: the limits on a sweep's work (cases, file sizes, workers)."""
    from simulation import budget
    return budget


def read_toml(path: Path, what: str, limit: int) -> dict:
    """The TOML data of a file, read as scenario files are (``simulation.input_files``:
    bounded, regular files only); raises ``ScenarioError``."""
    from simulation.input_files import parse_toml, read_input
    return parse_toml(path, read_input(path, what, limit))


def couplings() -> tuple[str, ...]:
    """The values of the scenario's ``cosim.coupling`` (the schema's own list)."""
    from simulation.schema import SCHEMA
    return tuple(next(f[2] for f in SCHEMA["cosim"] if f[0] == "coupling"))


def bundled_scenario(name: str) -> Path | None:
    """A bundled scenario file by name (``en50318_300``), or None."""
    p = SCENARIO_DIR / f"{name}.toml"
    return p if p.is_file() else None


def bundled_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def check_case(data: dict, source: str, mode: str = "cosim"):
    """The scenario of one case, through exactly the checks of a scenario file (the one gate,
    its resource budget included); raises ``ScenarioError`` (field, value, what is allowed)
    naming ``source``."""
    from simulation.schema import scenario_from_data
    return scenario_from_data(data, source, mode=mode)


def speed_class(sc) -> int | None:
    """The EN 50318 range set that applies to this scenario (its ``speed_class_kmh``)."""
    return sc.evaluation.speed_class_kmh


def quantities() -> list[tuple[str, str]]:
    """(key, label) of the EN 50318 quantities, in table order."""
    from evaluation.en50318 import QUANTITIES
    return list(QUANTITIES)


def en50318_ranges() -> dict:
    from evaluation.en50318 import EN50318_RANGES
    return EN50318_RANGES


def validation(summary: dict, speed_class_kmh: int | None) -> dict | None:
    """{quantity key: (value, lo, hi, ok)} of pantograph 1 against the EN 50318 range set
    (``evaluation.en50318.validation_rows``), or None when no range set applies."""
    from evaluation.en50318 import SPEED_CLASSES, validation_rows
    if speed_class_kmh is None or speed_class_kmh not in SPEED_CLASSES:
        return None
    rows = validation_rows(summary, speed_class_kmh)
    return {key: (v, lo, hi, bool(ok)) for (key, _), (_, v, lo, hi, _, ok, _) in zip(quantities(), rows)}


def _design_key(sc) -> str:
    """The catenary design without what the FMU takes as parameters (dropper κ and law)."""
    from dataclasses import replace
    d = sc.catenary
    return repr(replace(d, droppers=replace(d.droppers, kappa=0.0, law="continuous")))


def _remember(cache: dict, key, value):
    if len(cache) >= _MAX_CACHED:
        cache.pop(next(iter(cache)))
    cache[key] = value
    return value


def _system(sc):
    from catenary_model.discretise import discretise
    key = _design_key(sc)
    return _SYSTEMS.get(key) or _remember(_SYSTEMS, key, discretise(sc.catenary))


def fmus_for(sc, system=None):
    """This worker's FMUs for the scenario's catenary design (built or loaded on first use)."""
    from fmu_builder.cache import cached_fmus
    from simulation.case import kernel_speeds, solver_options, with_kernel
    options = solver_options(sc)
    speeds = kernel_speeds(sc)        # a moving-load kernel: the FMU is also the speed's and the step's
    key = (sc.cosim.fmi_version, _design_key(sc)) + (() if speeds is None else (tuple(speeds), options.h))
    hit = _FMUS.get(key)
    if hit and all(Path(p).exists() for p in hit):
        return hit
    system = with_kernel(sc, system or _system(sc), options)
    return _remember(_FMUS, key, cached_fmus(system, options, sc.cosim.fmi_version))


def cache_info() -> dict:
    return {"pid": os.getpid(), "fmu_designs": len(_FMUS), "systems": len(_SYSTEMS)}


def run_case(data: dict, source: str, mode: str, coupling: str | None = None,
             keep_timeseries: bool = False) -> dict:
    """Run one case in this process.  Returns {"summary": summary.json dict, "columns":
    {name: list} or None, "wall_time_s": float}; raises on any failure (the caller records it)."""
    t0 = time.perf_counter()
    from catenary_model.discretise import with_droppers
    from simulation.run import run_cosim, run_monolithic
    sc = check_case(data, source, mode)
    from simulation.case import is_line
    if mode not in ("monolithic", "cosim"):
        raise ValueError(f"mode must be cosim or monolithic, got {mode!r}")
    if is_line(sc):
        # a line of sections or a moving window: the line's own paths (its windows, the line's
        # FMUs from the on-disk cache), never the section's system, whose wire the pantograph leaves
        r = run_monolithic(sc) if mode == "monolithic" else run_cosim(sc, coupling=coupling)
        return _finish(sc, r, keep_timeseries, t0)
    dr = sc.catenary.droppers
    system = with_droppers(_system(sc), dr.kappa, dr.law)     # the cached system of the design, this κ
    if mode == "monolithic":
        r = run_monolithic(sc, system=system)
    elif mode == "cosim":
        r = run_cosim(sc, coupling=coupling, system=system, fmus=fmus_for(sc, system))
    return _finish(sc, r, keep_timeseries, t0)


def _finish(sc, r, keep_timeseries: bool, t0: float) -> dict:
    from simulation.summary import summarize, timeseries_columns
    summary = summarize(sc, r)
    cols = timeseries_columns(sc, r) if keep_timeseries else None
    if cols is not None:
        import numpy as np
        cols = {k: np.asarray(v, float) for k, v in cols.items()}
    return {"summary": summary, "columns": cols, "wall_time_s": time.perf_counter() - t0,
            "speed_class_kmh": speed_class(sc)}


def write_timeseries(path: Path, columns: dict):
    """timeseries.csv in the format of ``catenary-cosim run --out``."""
    from simulation.summary import write_csv
    write_csv(path, columns)


def prebuild_fmus(data: dict, source: str) -> tuple[Path, Path]:
    """Put the FMUs that ``catenary-cosim run`` of this case would build into the on-disk cache
    (keyed by the design *and* its solver defaults, unlike this module's per-worker cache)."""
    from fmu_builder.cache import cached_fmus
    from simulation.case import is_line, section_system, solver_options
    sc = check_case(data, source)
    if is_line(sc):
        from simulation.ssp_export import line_fmus
        return line_fmus(sc, sc.cosim.fmi_version)
    return cached_fmus(section_system(sc), solver_options(sc), sc.cosim.fmi_version)
