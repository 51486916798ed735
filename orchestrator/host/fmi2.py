"""An FMI 2.0 co-simulation instance, called through fmpy's ctypes function pointers."""

from __future__ import annotations

import ctypes
import itertools
import weakref
from typing import Any

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2LastSuccessfulTime,
    fmi2Real,
    fmi2Terminated,
)
from fmpy.logging import addLoggerProxy

from orchestrator.errors import MdofError
from orchestrator.host.archive import Archive, scrub_sys_path
from orchestrator.host.base import (
    DTYPE,
    FMI2,
    CCall,
    CStep,
    Instance,
    Var,
    address,
    dependencies,
    unit_bases,
)

_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


def _calloc(n, size):
    return _libc.calloc(n, size)


def _free(p):
    _libc.free(p)


#: componentEnvironment -> instance, for the one process-wide logger below
_BY_ENV: dict[int, weakref.ref] = {}
_next_env = itertools.count(1)


def _dispatch(env, _instance_name, status, _category, message) -> None:
    inst = _BY_ENV.get(env or 0)
    target = inst() if inst is not None else None
    if target is not None:
        target._log(status, message)


#: fmpy's FMI 2 logger proxy (which formats the printf-style messages of C FMUs) keeps ONE
#: process-wide pointer to the Python logger of the last callbacks it was given. Every instance
#: therefore gives it this one callback, which lives as long as the process and routes each
#: message by its componentEnvironment; an instance re-points the proxy at it when it is
#: created and when it enters initialization (fmpy's own simulate_fmu re-points it elsewhere).
_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)


def _repoint() -> None:
    """Point fmpy's logger proxy at :data:`_LOGGER` (through a throwaway struct)."""
    tmp = fmi2CallbackFunctions()
    tmp.logger = _LOGGER
    addLoggerProxy(ctypes.byref(tmp))


#: the C type of an FMI 2 type's values, as the engine names it
_VTYPE = {"Real": "float64", "Integer": "int32", "Boolean": "bool32"}


def _items(v: Any) -> tuple[tuple[str, int], ...]:
    dt = getattr(v, "declaredType", None)
    return tuple((it.name, int(it.value)) for it in getattr(dt, "items", None) or ())


def _start(v: Any) -> Any:
    """The start value of a model variable in its Python type (fmpy keeps text)."""
    if v.start is None:
        return None
    if v.type == "Real":
        return float(v.start)
    if v.type in ("Integer", "Enumeration"):
        return int(v.start)
    if v.type == "Boolean":
        return v.start in (True, "true", "1")
    return v.start


class Instance2(Instance):
    """One FMI 2.0 FMU instance."""

    CALLS = {"get": "fmi2GetReal", "set": "fmi2SetReal", "step": "fmi2DoStep"}
    FMPY: type = FMU2Slave  # fmpy's class for the interface

    def __init__(self, name: str, archive: Archive) -> None:
        super().__init__(name, archive)
        md = self.md
        deps, init = dependencies(md.outputs), dependencies(md.initialUnknowns)
        bases = unit_bases(md)
        self.vars = {}
        for v in md.modelVariables:
            unit = v.unit or getattr(v.declaredType, "unit", None)
            self.vars[v.name] = Var(name, v.name, v.valueReference, v.type, v.causality,
                                    _start(v), deps.get(v.name), unit, _items(v),
                                    init.get(v.name, []), bases.get(unit) if unit else None)
        self.fmu = self.FMPY(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=getattr(md, self.INTERFACE).modelIdentifier,
                             instanceName=name)
        self._env = next(_next_env)
        _BY_ENV[self._env] = weakref.ref(self)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _LOGGER
        self._callbacks.componentEnvironment = self._env
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_free)
        addLoggerProxy(ctypes.byref(self._callbacks))
        try:
            self.call("fmi2Instantiate",
                      lambda: self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True))
        except BaseException:
            self._release()
            raise
        self.instantiated = True
        scrub_sys_path()  # pythonfmu prepends the resources folder per instance
        f = getattr(self.fmu, "_functions", None)
        if f is None:
            import fmpy

            raise MdofError(f"fmpy {fmpy.__version__} is too old for this master (its FMU2Slave "
                            "has no _functions table): pip install 'fmpy>=0.3.32'")
        self.c = self.fmu.component
        self._bind(f)

    def _bind(self, f: dict[str, Any]) -> None:
        """The hot-path calls from fmpy's table of the library's functions."""
        self.get_real, self.set_real = f["fmi2GetReal"], f["fmi2SetReal"]
        step = f["fmi2DoStep"]
        self.do_step = lambda c, t, h, _s=step: _s(c, t, h, 1)

    def set_parameter(self, name: str, value: Any, where: str) -> None:
        v, value = self._settable(name, value, where)
        setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                  "Enumeration": self.fmu.setInteger, "Boolean": self.fmu.setBoolean,
                  "String": self.fmu.setString}[v.type]
        self.call(f"setting {name}", lambda: setter([v.vr], [value]))

    def typed_io(self, kind: str, names: list[str], store: str
                 ) -> tuple[Any, Any, Any, int, Any, np.ndarray]:
        """Integer, Enumeration, Boolean and String variables through fmpy's FMI functions on
        buffers of the FMU's types (``vrs`` and ``buf`` are those ctypes arrays)."""
        vs = [self.vars[n].vr for n in names]
        typ = {"Enumeration": "Integer"}.get(self.vars[names[0]].type, self.vars[names[0]].type)
        n = len(vs)
        vrs = (ctypes.c_uint * n)(*vs)
        buf = ({"Integer": ctypes.c_int, "Boolean": ctypes.c_int,
                "String": ctypes.c_char_p}[typ] * n)()
        vals = np.ctypeslib.as_array(buf) if typ != "String" else None
        view = np.empty(n, dtype=DTYPE[store])
        fn = getattr(self.fmu, f"fmi2{kind.title()}{typ}")  # raises above warning
        if kind == "get":
            def call(c, _vrs, _n, _buf):
                try:
                    st = fn(c, vrs, n, buf)
                except FMICallException as exc:
                    return exc.status
                view[:] = vals if vals is not None else [x.decode() for x in buf]
                return st
        else:
            def call(c, _vrs, _n, _buf):
                if vals is not None:
                    vals[:] = view
                else:
                    for i, x in enumerate(view.tolist()):
                        buf[i] = x.encode()
                try:
                    return fn(c, vrs, n, buf)
                except FMICallException as exc:
                    return exc.status
        call.fmi_name = f"fmi2{kind.title()}{typ}"
        return call, self.c, vrs, n, buf, view

    def c_io(self, kind: str, names: list[str], store: str, py: tuple,
             shared: dict) -> CCall | None:
        """The FMU's own fmi2Get/Set{Real, Integer, Boolean} on the Python path's buffers
        (None for a String)."""
        typ = {"Enumeration": "Integer"}.get(self.vars[names[0]].type, self.vars[names[0]].type)
        if typ not in _VTYPE:
            return None
        _, c, vrs, n, buf, _ = py
        fn = self.fmu._functions[f"fmi2{kind.title()}{typ}"]
        return CCall(FMI2, address(fn), c, vrs, n, buf, _VTYPE[typ], n, keep=(py,))

    def c_step(self, shared: dict) -> CStep:
        """fmi2DoStep itself (noSetFMUStatePriorToCurrentPoint = true, as :attr:`do_step`)."""
        return CStep(FMI2, address(self.fmu._functions["fmi2DoStep"]), self.c)

    def enter_initialization(self, start: float) -> None:
        _repoint()
        self.call("fmi2SetupExperiment", lambda: self.fmu.setupExperiment(startTime=start))
        self.call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)

    def exit_initialization(self) -> None:
        self.call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)

    def reset(self) -> None:
        self.messages.clear()
        self.call("fmi2Reset", self.fmu.reset)
        self.state = "ok"
        scrub_sys_path()

    def terminated_at(self, t: float) -> float | None:
        """``fmi2GetBooleanStatus(fmi2Terminated)``; if true, ``fmi2LastSuccessfulTime``."""
        f = self.fmu._functions
        flag, reached = fmi2Boolean(0), fmi2Real(t)
        try:
            if f["fmi2GetBooleanStatus"](self.c, fmi2Terminated, ctypes.byref(flag)) != 0 \
                    or not flag.value:
                return None
            if f["fmi2GetRealStatus"](self.c, fmi2LastSuccessfulTime, ctypes.byref(reached)) != 0:
                return t
        except (KeyError, OSError):  # the function is missing or crashed in ctypes
            return None
        return float(reached.value)

    def _terminate(self) -> None:
        self.fmu.terminate()

    def _free_instance(self) -> None:
        self.fmu.freeInstance()
