"""An FMI 2.0 co-simulation instance, called through fmpy's ctypes function pointers."""

from __future__ import annotations

import ctypes
from typing import Any

from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from orchestrator.errors import MdofError
from orchestrator.host.archive import Archive, scrub_sys_path
from orchestrator.host.base import Instance, Var

_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


def _calloc(n, size):
    return _libc.calloc(n, size)


def _free(p):
    _libc.free(p)


class Instance2(Instance):
    """One FMI 2.0 FMU instance."""

    CALLS = {"get": "fmi2GetReal", "set": "fmi2SetReal", "step": "fmi2DoStep"}

    def __init__(self, name: str, archive: Archive) -> None:
        super().__init__(name, archive)
        md = self.md
        deps: dict[str, list[str] | None] = {}
        for u in md.outputs:
            deps[u.variable.name] = (None if u.dependencies is None
                                     else [d.name for d in u.dependencies])
        self.vars = {v.name: Var(name, v.name, v.valueReference, v.type, v.causality,
                                 v.start, deps.get(v.name)) for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(
            lambda env, inst, status, cat, msg: self._log(status, msg))
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_free)
        # No fmpy logger proxy: it keeps one global target, so with several instances the
        # messages of one would reach another's log. pythonfmu passes plain messages.
        self.call("fmi2Instantiate",
                  lambda: self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True))
        scrub_sys_path()  # pythonfmu prepends the resources folder per instance
        f = getattr(self.fmu, "_functions", None)
        if f is None:
            import fmpy

            raise MdofError(f"fmpy {fmpy.__version__} is too old for this master (its FMU2Slave "
                            "has no _functions table): pip install 'fmpy>=0.3.26'")
        self.c = self.fmu.component
        self.get_real, self.set_real = f["fmi2GetReal"], f["fmi2SetReal"]
        step = f["fmi2DoStep"]
        self.do_step = lambda c, t, h, _s=step: _s(c, t, h, 1)

    def set_parameter(self, name: str, value: Any, where: str) -> None:
        v, value = self._settable(name, value, where)
        setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                  "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}[v.type]
        self.call(f"setting {name}", lambda: setter([v.vr], [value]))

    def enter_initialization(self, start: float) -> None:
        self.call("fmi2SetupExperiment", lambda: self.fmu.setupExperiment(startTime=start))
        self.call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)

    def exit_initialization(self) -> None:
        self.call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)

    def reset(self) -> None:
        self.messages.clear()
        self.call("fmi2Reset", self.fmu.reset)
        scrub_sys_path()

    def free(self) -> None:
        if not self.failed:  # after a fatal error pythonfmu's instance is gone: leave it
            try:
                self.fmu.terminate()
            except Exception:
                pass
            try:
                self.fmu.freeInstance()
            except Exception:
                pass
