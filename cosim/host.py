"""The one FMU host wrapper: an FMU instance (FMI 2.0 or 3.0) over fmpy, addressed by
variable name, with its log, used by the master, the tests, the studies and the scripts.

It hides the differences between fmpy's FMU2Slave and FMU3Slave (setReal vs setFloat64,
setupExperiment vs enterInitializationMode arguments, FMU-state call names) and offers

* a convenient API (``initialize``, ``set``/``get`` by name, ``do_step``, FMU states,
  serialisation) that raises fmpy's ``FMICallException`` for any status above Warning, as
  fmpy does;
* the master's per-step fast path (``real_port``, ``fast_step``, one reusable FMU-state slot),
  raw FMI calls on preallocated buffers whose failures become ``CosimError`` with the FMU's
  log and the simulation time (``checked`` does the same for any call).

FMI 2 logging: fmpy's native logger proxy (it formats the printf-style message) keeps one
callback pointer per process — the last one registered.  So there is one FMI 2 logger for the
whole process, never freed, that routes each message to its instance by the instanceName the
message carries; instance names are made unique while alive.  ``restore_fmi2_logger`` points
the proxy back at it after another importer in the same process (fmpy.simulate_fmu with a
logger of its own, raw fmpy calls) registered one that it frees.
"""
from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping
from ctypes import byref, c_bool, c_double, c_int, c_int32, c_size_t, c_uint32, c_void_p, cast
from pathlib import Path
from time import perf_counter
from typing import Any

from fmpy import extract, read_model_description

__all__ = ["FmuInstance", "RealPort", "CosimError", "LogRecord", "process_fmi2_callbacks",
           "restore_fmi2_logger"]

LogRecord = tuple[int, str, str]   # (status, category, message)
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal")


class CosimError(RuntimeError):
    """An FMU call failed during a co-simulation (the message carries the FMU's log)."""


_BY_NAME: dict[str, "FmuInstance"] = {}
_FMI2_LOGGER: list = []           # the one ctypes logger of the process, never freed
_FMI2_CALLBACKS: list = []        # every callback structure handed to an FMU (they must outlive it)


def _dispatch2(env, instance, status, category, message):
    name = instance.decode(errors="replace") if instance else ""
    target = _BY_NAME.get(name)
    if target is not None:         # messages of instances we do not know are dropped
        target._record(status, category, message)


def process_fmi2_callbacks():
    """An FMI 2 callback structure whose logger is the process-lifetime dispatcher (messages
    routed by instance name), registered with fmpy's logger proxy; allocateMemory and
    freeMemory are libc's calloc and free themselves (fmpy's, cast to the callback types: a
    ctypes callback made from them would take every allocation through Python — ≈ 0.6 µs
    each, and the pantograph allocates in every setFMUstate).

    The proxy formats the printf-style message and then calls the one logger it was last
    given, for every FMI 2 instance in the process — including those of other importers
    (fmpy.simulate_fmu, raw fmpy calls) that may have registered a logger they free later.
    Registering a fresh structure here points the proxy back at a logger that lives as long
    as the process, so any FMU logging afterwards calls live code."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy
    if not _FMI2_LOGGER:
        _FMI2_LOGGER.append((fmi2CallbackLoggerTYPE(_dispatch2), cast(calloc, fmi2CallbackAllocateMemoryTYPE),
                             cast(free, fmi2CallbackFreeMemoryTYPE)))
    logger, allocate, release = _FMI2_LOGGER[0]
    cb = fmi2CallbackFunctions()
    cb.logger, cb.allocateMemory, cb.freeMemory = logger, allocate, release
    addLoggerProxy(byref(cb))      # replaces cb.logger by the proxy, which calls ours
    _FMI2_CALLBACKS.append(cb)
    return cb


restore_fmi2_logger = process_fmi2_callbacks


class FmuInstance:
    """One instance of an FMU.  Not thread-safe; ``free()`` it (or use it as a context manager)."""

    def __init__(self, fmu: str | Path, instance_name: str = "instance", unzip_dir: str | Path | None = None,
                 logging_on: bool = True, log: Callable[[int, str, str], None] | None = None):
        base, k = instance_name, 1
        while instance_name in _BY_NAME:          # unique while alive: the FMI 2 log is routed by name
            k += 1
            instance_name = f"{base}#{k}"
        self.name = instance_name
        self.path = Path(fmu)
        self.md = read_model_description(str(fmu))
        self.version = int(self.md.fmiVersion[0])
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.vr = {name: v.valueReference for name, v in self.variables.items()}
        self._own_dir = unzip_dir is None
        self.unzip_dir = Path(tempfile.mkdtemp(prefix="fmu_") if unzip_dir is None else unzip_dir)
        if self._own_dir or not (self.unzip_dir / "modelDescription.xml").exists():
            extract(str(fmu), str(self.unzip_dir))
        self.messages: list[LogRecord] = []
        self._log = log
        self.step_time = 0.0          # wall time inside doStep and FMU-state save/restore
        self._state = c_void_p()      # the fast path's reusable FMU-state slot (overwritten in place)
        self._flags = (c_bool(), c_bool(), c_bool(), c_double())   # FMI 3 doStep out-arguments
        self._component = None        # c_void_p of the instance (``component``)
        self._do_step = None          # ``fast_step``'s step_call for rollback_possible False, True
        self._freed = True
        identifier = self.md.coSimulation.modelIdentifier
        common = dict(unzipDirectory=str(self.unzip_dir), modelIdentifier=identifier, instanceName=instance_name)
        if self.version == 2:
            from fmpy.fmi2 import FMU2Slave
            self._fmu = FMU2Slave(guid=self.md.guid, **common)
        else:
            from fmpy.fmi3 import FMU3Slave
            self._fmu = FMU3Slave(guid=self.md.instantiationToken, **common)   # fmpy: the token is passed as guid
        _BY_NAME[instance_name] = self
        try:
            if self.version == 2:
                self._fmu.instantiate(callbacks=process_fmi2_callbacks(), loggingOn=logging_on)
            else:
                self._fmu.instantiate(loggingOn=logging_on, logMessage=self._fmi3_logger)
        except Exception:
            _BY_NAME.pop(instance_name, None)
            self._fmu.freeLibrary()
            if self._own_dir:
                shutil.rmtree(self.unzip_dir, ignore_errors=True)
            raise
        self._freed = False

    # ------------------------------------------------------------------ logging

    def _record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        record = (int(status), (category or b"").decode("utf-8", "replace"),
                  (message or b"").decode("utf-8", "replace"))
        self.messages.append(record)
        if self._log is not None:
            self._log(*record)

    def _fmi3_logger(self, environment: c_void_p, status: int, category: bytes, message: bytes) -> None:
        self._record(status, category, message)

    def log_tail(self, n: int = 8) -> str:
        return "\n    ".join(f"[{STATUS_NAMES[min(s, 4)]}] {c}: {m}" for s, c, m in self.messages[-n:]) \
            or "(no log message)"

    def checked(self, what: str, fn, t: float | None = None):
        """fn() with any failure turned into a CosimError carrying the FMU's log."""
        try:
            return fn()
        except Exception as e:
            when = f" at t = {t:.6g} s" if t is not None else ""
            raise CosimError(f"FMU '{self.name}' ({self.path.name}) failed in {what}{when}: {e}\n"
                             f"  FMU log:\n    {self.log_tail()}") from None

    # ------------------------------------------------------------------ life cycle

    @property
    def fmu(self) -> Any:
        """The underlying fmpy FMU2Slave / FMU3Slave."""
        return self._fmu

    def enter_initialization(self, start_time: float = 0.0) -> None:
        if self.version == 2:
            self._fmu.setupExperiment(startTime=start_time)
            self._fmu.enterInitializationMode()
        else:
            self._fmu.enterInitializationMode(startTime=start_time)

    def initialize(self, parameters: Mapping[str, Any] | None = None, inputs: Mapping[str, Any] | None = None,
                   start_time: float = 0.0, exit: bool = True) -> None:
        """Set parameters (before initialization), enter initialization mode, set inputs and
        (unless exit=False) exit initialization mode."""
        if parameters:
            self.set(parameters)
        self.enter_initialization(start_time)
        if inputs:
            self.set(inputs)
        if exit:
            self._fmu.exitInitializationMode()

    def exit_initialization(self) -> None:
        self._fmu.exitInitializationMode()

    def do_step(self, t: float, h: float) -> None:
        self._fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def reset(self) -> None:
        self._fmu.reset()

    def terminate(self) -> None:
        self._fmu.terminate()

    def free(self) -> None:
        """Free the instance (and the fast path's saved state), whatever state it is in."""
        if not self._freed:
            self._freed = True
            try:
                self.release_state()
            except Exception:
                pass
            try:
                self._fmu.freeInstance()
            finally:
                _BY_NAME.pop(self.name, None)
                if self._own_dir:
                    shutil.rmtree(self.unzip_dir, ignore_errors=True)

    close = free

    def __enter__(self) -> "FmuInstance":
        return self

    def __exit__(self, *exc) -> None:
        self.free()

    # ------------------------------------------------------------------ variables by name

    def value_references(self, names: Iterable[str]) -> list[int]:
        try:
            return [self.vr[n] for n in names]
        except KeyError as e:
            raise CosimError(f"FMU '{self.name}' has no variable {e.args[0]!r}") from None

    def _split(self, names: Iterable[str]) -> dict[str, list[str]]:
        by_type: dict[str, list[str]] = {}
        for name in names:
            if name not in self.variables:
                raise CosimError(f"FMU '{self.name}' has no variable {name!r}")
            by_type.setdefault(self.variables[name].type, []).append(name)
        return by_type

    def set(self, values: Mapping[str, Any]) -> None:
        f = self._fmu
        for type_, names in self._split(values).items():
            vrs = [self.vr[n] for n in names]
            vals = [values[n] for n in names]
            if type_ in ("Real", "Float64"):
                (f.setReal if self.version == 2 else f.setFloat64)(vrs, [float(v) for v in vals])
            elif type_ in ("Integer", "Int32"):
                (f.setInteger if self.version == 2 else f.setInt32)(vrs, [int(v) for v in vals])
            elif type_ == "Enumeration":
                (f.setInteger if self.version == 2 else f.setInt64)(vrs, [int(v) for v in vals])
            elif type_ == "Boolean":
                f.setBoolean(vrs, [bool(v) for v in vals])
            else:
                f.setString(vrs, [str(v) for v in vals])

    def get(self, *names: str) -> list[Any]:
        f = self._fmu
        out: dict[str, Any] = {}
        for type_, group in self._split(names).items():
            vrs = [self.vr[n] for n in group]
            if type_ in ("Real", "Float64"):
                values = (f.getReal if self.version == 2 else f.getFloat64)(vrs)
            elif type_ in ("Integer", "Int32", "Enumeration"):
                values = (f.getInteger if self.version == 2 else f.getInt32)(vrs)
            elif type_ == "Boolean":
                values = f.getBoolean(vrs)
            else:
                values = f.getString(vrs)
            out.update(zip(group, values))
        return [out[n] for n in names]

    # ------------------------------------------------------------------ FMU states

    def get_state(self):
        return self._fmu.getFMUstate() if self.version == 2 else self._fmu.getFMUState()

    def set_state(self, state) -> None:
        (self._fmu.setFMUstate if self.version == 2 else self._fmu.setFMUState)(state)

    def free_state(self, state) -> None:
        (self._fmu.freeFMUstate if self.version == 2 else self._fmu.freeFMUState)(state)

    def serialize(self, state) -> bytes:
        data = (self._fmu.serializeFMUstate if self.version == 2 else self._fmu.serializeFMUState)(state)
        return bytes(data)

    def deserialize(self, data: bytes):
        return (self._fmu.deSerializeFMUstate if self.version == 2 else self._fmu.deserializeFMUState)(data)

    # ------------------------------------------------------------------ the master's fast path

    def _raise_status(self, status: int, what: str, t):
        def fail():
            raise RuntimeError(f"{what} returned status {status} ({STATUS_NAMES[min(status, 4)]})")
        self.checked(what, fail, t)

    def _raw(self, name2: str, name3: str):
        """The FMI function ``name2`` (FMI 2) or ``name3`` (FMI 3) for the fast path, bare:
        without fmpy's ``argtypes``, so ctypes converts nothing and the caller passes ctypes
        objects of the exact C types (``self.component``, ``c_size_t``, ``c_double``, ...).  A
        call then costs ≈ 0.8 µs instead of ≈ 3 (benchmarks/README.md, "Start-up"); this path
        makes ≈ 18 calls per communication step."""
        f = self._fmu.dll[name2 if self.version == 2 else name3]     # a new function object
        f.restype = c_int
        return f

    @property
    def component(self) -> c_void_p:
        """The instance pointer as a ctypes object, for the bare calls of ``_raw``."""
        if self._component is None or self._component.value != self._fmu.component:
            self._component = c_void_p(self._fmu.component)
        return self._component

    def real_port(self, names, integer: bool = False) -> "RealPort":
        return RealPort(self, self.value_references(names), integer)

    def step_call(self, rollback_possible: bool):
        """(do_step, t, H, args): the bare doStep and its arguments, made once — set
        ``t.value``, ``H.value`` (c_double) and call ``do_step(*args)``; saves creating the
        ctypes arguments on every call of the fast path."""
        do_step = self._raw("fmi2DoStep", "fmi3DoStep")
        t, H = c_double(), c_double()
        if self.version == 2:     # noSetFMUStatePriorToCurrentPoint
            args = (self.component, t, H, c_int(0 if rollback_possible else 1))
        else:
            args = (self.component, t, H, c_bool(not rollback_possible)) + tuple(byref(x) for x in self._flags)
        return do_step, t, H, args

    def fast_step(self, t: float, H: float, rollback_possible: bool) -> None:
        """doStep without fmpy's per-call wrapping (its cost is the master's, not the FMU's)."""
        if self._do_step is None:
            self._do_step = (self.step_call(False), self.step_call(True))
        do_step, t_c, H_c, args = self._do_step[bool(rollback_possible)]
        t_c.value = t
        H_c.value = H
        t_in = perf_counter()
        st = do_step(*args)
        self.step_time += perf_counter() - t_in
        if st > 1:
            self._raise_status(st, "doStep", t)

    def save_state(self, t) -> None:
        """Save the FMU state into this instance's one reusable state slot."""
        fn = self._raw("fmi2GetFMUstate", "fmi3GetFMUState")
        t_in = perf_counter()
        st = fn(self.component, byref(self._state))
        self.step_time += perf_counter() - t_in
        if st > 1:
            self._raise_status(st, "getFMUstate", t)

    def restore_state(self, t) -> None:
        fn = self._raw("fmi2SetFMUstate", "fmi3SetFMUState")
        t_in = perf_counter()
        st = fn(self.component, self._state)
        self.step_time += perf_counter() - t_in
        if st > 1:
            self._raise_status(st, "setFMUstate", t)

    def release_state(self) -> None:
        if self._state.value is not None and not self._freed:
            fn = self._raw("fmi2FreeFMUstate", "fmi3FreeFMUState")
            fn(self.component, byref(self._state))
            self._state = c_void_p()


class RealPort:
    """A fixed list of Real/Float64 (or Integer/Int32) variables read or written in one raw
    FMI call on preallocated buffers (the per-step exchange costs a few µs, not fmpy's wrapping)."""

    def __init__(self, inst: FmuInstance, vrs, integer: bool = False):
        self.inst = inst
        self.n = len(vrs)
        self.vr = (c_uint32 * self.n)(*vrs)
        self.buf = ((c_int32 if integer else c_double) * self.n)()
        k2, k3 = ("Integer", "Int32") if integer else ("Real", "Float64")
        self._get = inst._raw(f"fmi2Get{k2}", f"fmi3Get{k3}")
        self._set = inst._raw(f"fmi2Set{k2}", f"fmi3Set{k3}")
        n = c_size_t(self.n)
        self._args = (inst.component, self.vr, n, self.buf) + ((n,) if inst.version == 3 else ())

    def get(self, t=None):
        st = self._get(*self._args)
        if st > 1:
            self.inst._raise_status(st, "get outputs", t)
        return self.buf

    def set(self, values, t=None):
        self.buf[:] = values
        st = self._set(*self._args)
        if st > 1:
            self.inst._raise_status(st, "set inputs", t)
