"""Run an SSP package in importers this project did not write, as their users would: libcosim
(libcosimpy, its fixed-step algorithm), Ecos (ecospy, ``EcosSimulation(ssp_path, step_size)``)
and an FMU container of the package (fmu-manipulation-toolbox) in fmpy's ``simulate_fmu``.
Each steps at the package's communication step and gives, per observed ``(component,
variable)``, the values after steps 1 … n (the container: at t = 0, H, …, n H), and the
wall time.  Used by tests/test_interop.py, tests/test_plain_importer.py and
benchmarks/bench_plain_importers.py."""
from __future__ import annotations

import ctypes
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["libcosim_run", "ecos_simulation", "ecos_run", "container_run"]

Observed = dict[str, list[str]]          # component -> variables


def libcosim_run(ssp: str | Path, t_end: float, observe: Observed, before_step=None, H: float = 2e-3):
    """libcosim's fixed-step algorithm at the step H [s], step by step; ``before_step(k,
    manipulator, index, refs)`` may override inputs before step k.  Returns ({(component,
    variable): values after steps 1..n}, wall time)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    t0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=round(H * 1e9))   # libcosim steps in nanoseconds
    index = {c: ex.slave_index_from_instance_name(c) for c in observe}
    refs = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in index.items()}
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    manipulator = CosimManipulator.create_override()
    ex.add_manipulator(manipulator)
    n = int(round(t_end / H))
    out = {(c, v): np.empty(n) for c, vs in observe.items() for v in vs}
    for k in range(n):
        if before_step is not None:
            before_step(k, manipulator, index, refs)
        if not ex.step(1):
            raise RuntimeError(f"libcosim step {k + 1} failed")
        for c, vs in observe.items():
            values = observer.last_real_values(index[c], [refs[c][v] for v in vs])
            for v, x in zip(vs, values):
                out[(c, v)][k] = x
    del ex
    return out, time.perf_counter() - t0


def ecos_simulation(ssp: str | Path, H: float = 2e-3):
    """ecospy's EcosSimulation of the package (FMI 2.0, fixed step H).  The wheel's
    libecosc.so needs libtbb.so.12, which the ``interop`` extra installs from PyPI (``tbb``)
    into the environment's lib/ — not on the loader's path, so it is loaded first."""
    tbb = Path(sys.prefix) / "lib" / "libtbb.so.12"
    if sys.platform.startswith("linux") and tbb.is_file():
        ctypes.CDLL(str(tbb), mode=os.RTLD_GLOBAL)
    try:
        from ecospy import EcosSimulation
    except (ImportError, OSError) as e:
        raise RuntimeError(f"Ecos is not usable ({e}): pip install -e '.[interop]' (ecospy, tbb)") from e
    return EcosSimulation(ssp_path=str(ssp), step_size=H)


def ecos_run(ssp: str | Path, t_end: float, observe: Observed, H: float = 2e-3, parameter_set: str | None = None):
    """Ecos as it comes (``init()``; or the named parameter set), step by step.  Returns
    ({(component, variable): values after steps 1..n}, wall time)."""
    t0 = time.perf_counter()
    sim = ecos_simulation(ssp, H)
    names = [(c, v) for c, vs in observe.items() for v in vs]
    try:
        sim.init(parameter_set=parameter_set)
        n = int(round(t_end / H))
        out = {key: np.empty(n) for key in names}
        for k in range(n):
            sim.step()
            for c, v in names:
                out[(c, v)][k] = sim.get_real(f"{c}::{v}")
        sim.terminate()
    finally:
        sim.free()
    return out, time.perf_counter() - t0


def container_run(ssp: str | Path, t_end: float, observe: Observed, H: float = 2e-3, fmi_version: int = 2,
                  logger=None):
    """An FMU container of the package (cosim.container) run by fmpy's ``simulate_fmu`` at
    output interval H.  Returns ({(component, variable): values at t = 0, H, ..., n H},
    wall time, build time)."""
    from fmpy import simulate_fmu

    from .container import build_container_fmu
    from .host import restore_fmi2_logger
    names = {(c, v): f"{c}_{v}" for c, vs in observe.items() for v in vs}
    with tempfile.TemporaryDirectory(prefix="container_run_") as tmp:
        t0 = time.perf_counter()
        fmu = build_container_fmu(ssp, Path(tmp) / "container.fmu",
                                  [(c, v, name) for (c, v), name in names.items()], fmi_version=fmi_version)
        build = time.perf_counter() - t0
        t0 = time.perf_counter()
        quiet = logger or (lambda *args: None)
        try:
            res = simulate_fmu(str(fmu), stop_time=t_end, output_interval=H, output=list(names.values()),
                               logger=quiet if fmi_version == 2 else None)
        finally:
            restore_fmi2_logger()
        wall = time.perf_counter() - t0
    return {key: np.asarray(res[name], float) for key, name in names.items()}, wall, build
