"""A thin, version-independent driver for our co-simulation FMUs (FMI 2.0 and 3.0) over fmpy.

It hides the differences between fmpy's FMU2Slave and FMU3Slave (setReal vs setFloat64,
setupExperiment vs enterInitializationMode arguments, FMU state call names), addresses
variables by name, and collects the FMU's log messages.  Used by the tests; handy for
scripts.  fmpy raises fmpy.fmi1.FMICallException for any status above Warning.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping
from ctypes import byref, c_void_p
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description

__all__ = ["FmuInstance", "LogRecord"]

LogRecord = tuple[int, str, str]   # (status, category, message)


class FmuInstance:
    """One instance of an FMU.  Not thread-safe; free() it (or use it as a context manager)."""

    def __init__(self, fmu: str | Path, instance_name: str = "instance", unzip_dir: str | Path | None = None,
                 logging_on: bool = False, log: Callable[[int, str, str], None] | None = None):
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
        identifier = self.md.coSimulation.modelIdentifier
        if self.version == 2:
            from fmpy.fmi2 import FMU2Slave
            self._fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(self.unzip_dir),
                                  modelIdentifier=identifier, instanceName=instance_name)
        else:
            from fmpy.fmi3 import FMU3Slave
            self._fmu = FMU3Slave(guid=self.md.instantiationToken, unzipDirectory=str(self.unzip_dir),
                                  modelIdentifier=identifier, instanceName=instance_name)
        try:
            if self.version == 2:
                self._fmu.instantiate(callbacks=self._fmi2_callbacks(), loggingOn=logging_on)
            else:
                self._fmu.instantiate(loggingOn=logging_on, logMessage=self._fmi3_logger)
        except Exception:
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

    def _fmi2_callbacks(self):
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        def logger(environment, instance_name, status, category, message):
            self._record(status, category, message)

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # fmpy's native proxy formats the printf-style FMI 2 message before Python sees it.
        addLoggerProxy(byref(callbacks))
        self._callbacks = callbacks   # keep the ctypes objects alive
        self._logger = logger
        return callbacks

    def _fmi3_logger(self, environment: c_void_p, status: int, category: bytes, message: bytes) -> None:
        self._record(status, category, message)

    # ------------------------------------------------------------------ life cycle

    @property
    def fmu(self) -> Any:
        """The underlying fmpy FMU2Slave / FMU3Slave."""
        return self._fmu

    def initialize(self, parameters: Mapping[str, Any] | None = None, inputs: Mapping[str, Any] | None = None,
                   start_time: float = 0.0, exit: bool = True) -> None:
        """Set parameters (before initialization), enter initialization mode, set inputs and
        (unless exit=False) exit initialization mode."""
        if parameters:
            self.set(parameters)
        if self.version == 2:
            self._fmu.setupExperiment(startTime=start_time)
            self._fmu.enterInitializationMode()
        else:
            self._fmu.enterInitializationMode(startTime=start_time)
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
        if not self._freed:
            self._freed = True
            self._fmu.freeInstance()
            if self._own_dir:
                shutil.rmtree(self.unzip_dir, ignore_errors=True)

    def __enter__(self) -> "FmuInstance":
        return self

    def __exit__(self, *exc) -> None:
        self.free()

    # ------------------------------------------------------------------ variables

    def _split(self, names: Iterable[str]) -> dict[str, list[str]]:
        by_type: dict[str, list[str]] = {}
        for name in names:
            by_type.setdefault(self.variables[name].type, []).append(name)
        return by_type

    def set(self, values: Mapping[str, Any]) -> None:
        for type_, names in self._split(values).items():
            vrs = [self.vr[n] for n in names]
            vals = [values[n] for n in names]
            if type_ in ("Real", "Float64"):
                (self._fmu.setReal if self.version == 2 else self._fmu.setFloat64)(vrs, [float(v) for v in vals])
            elif type_ in ("Integer", "Int32"):
                (self._fmu.setInteger if self.version == 2 else self._fmu.setInt32)(vrs, [int(v) for v in vals])
            elif type_ == "Boolean":
                self._fmu.setBoolean(vrs, [bool(v) for v in vals])
            else:
                self._fmu.setString(vrs, [str(v) for v in vals])

    def get(self, *names: str) -> list[Any]:
        out: dict[str, Any] = {}
        for type_, group in self._split(names).items():
            vrs = [self.vr[n] for n in group]
            if type_ in ("Real", "Float64"):
                values = (self._fmu.getReal if self.version == 2 else self._fmu.getFloat64)(vrs)
            elif type_ in ("Integer", "Int32"):
                values = (self._fmu.getInteger if self.version == 2 else self._fmu.getInt32)(vrs)
            elif type_ == "Boolean":
                values = self._fmu.getBoolean(vrs)
            else:
                values = self._fmu.getString(vrs)
            out.update(zip(group, values))
        return [out[n] for n in names]

    # ------------------------------------------------------------------ FMU state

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
