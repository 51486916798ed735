"""FMI 3.0 co-simulation FMUs in the master: scalar element names over FMI 3 arrays.

The master (:mod:`orchestrator.cosim.master`) plans and steps scalar variables by name
(``frame.x[1]``). An FMI 3 FMU declares arrays (``x`` of shape (3,), ``K`` of (3, 3)), so
:class:`Instance3` exposes every array element under a scalar name
(:func:`fmu_kit.fmi3_vars.element_names`: ``x[2]``, ``K[1,3]``, row-major) behind the
interface of :mod:`orchestrator.host.base`, which :class:`~orchestrator.host.fmi2.Instance2`
implements too:

* ``get_real`` reads the whole arrays that hold the requested elements with one
  ``fmi3GetFloat64`` and picks the elements;
* ``set_real`` updates the requested elements in a shadow copy of the inputs (initially their
  start values) and sends the whole arrays with one ``fmi3SetFloat64`` (FMI 3 sets an array as
  a whole);
* parameters are set the same way, through the shadow.

An FMI 3 output's dependencies name whole input arrays, so element ``a[1]`` depends on every
element of ``F``: conservative, never missing a feedthrough.
"""

from __future__ import annotations

import ctypes
from typing import Any, NamedTuple

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

from fmu_kit.fmi3_vars import element_names
from orchestrator.errors import MdofError
from orchestrator.host.archive import Archive, scrub_sys_path
from orchestrator.host.base import (
    DTYPE,
    FMI3,
    STORE,
    CCall,
    CStep,
    Instance,
    Var,
    address,
    dependencies,
    unit_bases,
)

#: FMI 3 types the master exchanges (Clock is not supported)
TYPES = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
         "UInt64", "Boolean", "String", "Binary", "Enumeration")


def _parse_start(text: Any, typ: str, n: int) -> list[Any]:
    if text is None:
        return [None] * n
    if typ in ("String", "Binary"):
        vals = [str(text)]
    else:
        conv = (float if typ.startswith("Float") else
                (lambda s: s in ("true", "1")) if typ == "Boolean" else int)
        vals = [conv(p) for p in str(text).split()]
    if typ == "Binary":
        vals = [bytes.fromhex(v) for v in vals]
    return vals * n if len(vals) == 1 and n > 1 else vals


#: fmpy's method suffix of an FMI 3 type (an Enumeration is an Int64)
_FMPY_TYPE = {"Enumeration": "Int64"}
#: the C type of an FMI 3 type's values, as the engine names it (fmi3Boolean: one byte)
_VTYPE = {"Float64": "float64", "Float32": "float32", "Int8": "int8", "UInt8": "uint8",
          "Int16": "int16", "UInt16": "uint16", "Int32": "int32", "UInt32": "uint32",
          "Int64": "int64", "UInt64": "uint64", "Enumeration": "int64", "Boolean": "bool8"}
_CTYPE = {"float64": ctypes.c_double, "float32": ctypes.c_float, "int8": ctypes.c_int8,
          "uint8": ctypes.c_uint8, "int16": ctypes.c_int16, "uint16": ctypes.c_uint16,
          "int32": ctypes.c_int32, "uint32": ctypes.c_uint32, "int64": ctypes.c_int64,
          "uint64": ctypes.c_uint64, "bool8": ctypes.c_bool}


def variable_shapes(md: Any, path: Any) -> dict[str, tuple[int, ...]]:
    """Each variable's shape (() for a scalar) in an FMI 3 modelDescription ``md``.

    The master names an array's elements ``x[1]``, ``K[1,3]``
    (:func:`fmu_kit.fmi3_vars.element_names`), so a scalar variable *named* ``x[1]`` next to
    an array ``x`` would be confused with its element: MdofError, naming both.
    """
    sizes = {v.valueReference: v.start for v in md.modelVariables
             if v.causality == "structuralParameter"}
    shapes: dict[str, tuple[int, ...]] = {}
    owner: dict[str, str] = {}  # element or scalar name -> the variable it names
    for v in md.modelVariables:
        if v.causality == "independent":
            continue
        shape = []
        for d in v.dimensions:
            size = d.start if d.start is not None else sizes.get(d.valueReference)
            if size is None:
                raise MdofError(f"{path}: variable {v.name}: a dimension with no size")
            shape.append(int(size))
        shapes[v.name] = tuple(shape)
        for n in element_names(v.name, shapes[v.name]):
            if n in owner and owner[n] != v.name:
                a, b = sorted((owner[n], v.name), key=lambda x: x != n)
                raise MdofError(f"{path}: variable {a!r} has the name of an element of array "
                                f"{b!r} ({n}): the master could not tell them apart; rename one")
            owner[n] = v.name
    return shapes


class _Io(NamedTuple):
    """One batched get or set of the master, precomputed on its first call."""

    vrs: Any  # the master's element indices (kept alive: the plan is keyed by its id)
    fvrs: Any  # FMI 3 value references of the arrays that hold them
    n_fvrs: int
    values: Any  # ctypes buffer of the whole arrays
    n_values: int
    view: np.ndarray  # numpy view of ``values``
    out: np.ndarray  # numpy view of the master's buffer
    pick: np.ndarray  # position of each requested element in ``values``
    elements: np.ndarray  # the requested elements (shadow indices)
    whole: np.ndarray  # every element of the arrays (shadow indices), in ``values`` order


class Instance3(Instance):
    """One FMI 3.0 FMU instance."""

    CALLS = {"get": "fmi3GetFloat64", "set": "fmi3SetFloat64", "step": "fmi3DoStep"}
    FMPY: type = FMU3Slave  # fmpy's class for the interface

    def __init__(self, name: str, archive: Archive) -> None:
        super().__init__(name, archive)
        path, md = self.path, self.md
        elems: list[tuple[Any, int, int]] = []  # element -> (variable, fmi3 vr, offset)
        self.vars: dict[str, Var] = {}
        self._var_elems: dict[int, list[int]] = {}  # fmi3 vr -> its element indices
        self._var_type: dict[int, str] = {}
        deps, init = dependencies(md.outputs), dependencies(md.initialUnknowns)
        bases = unit_bases(md)
        shapes = variable_shapes(md, path)
        for v in md.modelVariables:
            if v.causality == "independent":
                continue
            if v.type not in TYPES:
                raise MdofError(f"{path}: variable {v.name}: FMI 3 type {v.type} is not supported")
            names = element_names(v.name, shapes[v.name])
            if v.valueReference in self._var_elems:  # an <Alias>: fmpy gives it the same vr
                for n, k in zip(names, self._var_elems[v.valueReference], strict=True):
                    orig = next(x for x in self.vars.values() if x.vr == k)
                    self.vars[n] = Var(name, n, k, orig.type, v.causality, orig.start,
                                       deps.get(v.name, orig.depends), orig.unit, orig.items,
                                       init.get(v.name, orig.init_depends), orig.unit_base)
                continue
            typ = v.type
            starts = _parse_start(v.start, typ, len(names))
            self._var_type[v.valueReference] = typ
            self._var_elems[v.valueReference] = []
            unit = v.unit or getattr(v.declaredType, "unit", None)
            items = tuple((it.name, int(it.value))
                          for it in getattr(v.declaredType, "items", None) or ())
            for j, n in enumerate(names):
                self._var_elems[v.valueReference].append(len(elems))
                dep = deps.get(v.name)
                self.vars[n] = Var(name, n, len(elems), typ, v.causality, starts[j], dep, unit,
                                   items, init.get(v.name, []),
                                   bases.get(unit) if unit else None)
                elems.append((v, v.valueReference, j))
        # an output's dependencies name input arrays: expand them to element names
        for var in self.vars.values():
            if var.depends is not None:
                var.depends = [n for d in var.depends for n in
                               element_names(d, shapes.get(d, ()))]
            if var.init_depends:
                var.init_depends = [n for d in var.init_depends for n in
                                    element_names(d, shapes.get(d, ()))]
        self._elem_vr = [e[1] for e in elems]
        self._starts = [None] * len(elems)
        for var in self.vars.values():
            self._starts[var.vr] = var.start
        self._shadow_py: list[Any] = list(self._starts)
        self._shadow = np.array([float(s) if isinstance(s, float) else 0.0
                                 for s in self._starts])
        self._plans: dict[int, _Io] = {}
        self._pythonfmu3 = "pythonfmu3" in (md.generationTool or "").lower()
        raw = self.FMPY(guid=md.guid, unzipDirectory=self.dir,
                        modelIdentifier=getattr(md, self.INTERFACE).modelIdentifier,
                        instanceName=name)
        self.fmu = raw
        try:
            self._instantiate(raw)
        except BaseException:
            self._release()
            raise
        self.instantiated = True
        self._unpath()
        self.c = raw.component
        self._bind(raw._functions)

    def _instantiate(self, raw: Any) -> None:
        """Co-simulation without event mode and without early return (docs/fmi3.md)."""
        self.call("fmi3InstantiateCoSimulation", lambda: raw.instantiate(
            loggingOn=True, eventModeUsed=False, earlyReturnAllowed=False,
            logMessage=lambda env, st, cat, msg: self._log(st, msg)))

    def _bind(self, f: dict[str, Any]) -> None:
        """The hot-path calls from fmpy's table of the library's functions."""
        self._get, self._set, self._step = f["fmi3GetFloat64"], f["fmi3SetFloat64"], f["fmi3DoStep"]
        self._flag_buf = (fmi3Boolean * 3)()  # contiguous: the engine writes them too
        self._flags = [fmi3Boolean.from_buffer(self._flag_buf, i * ctypes.sizeof(fmi3Boolean))
                       for i in range(3)]
        self._last = fmi3Float64(0.0)
        self._step_refs = (*[ctypes.byref(b) for b in self._flags], ctypes.byref(self._last))

    def _unpath(self) -> None:
        """pythonfmu3 prepends the resources folder to sys.path per instance: remove it."""
        scrub_sys_path()

    # -- the master's call signatures -----------------------------------------------------
    def _variables_of(self, elements: list[int]) -> list[int]:
        out: list[int] = []
        for k in elements:
            if self._elem_vr[k] not in out:
                out.append(self._elem_vr[k])
        return out

    def _plan_for(self, vrs: Any, n: int, buf: Any) -> _Io:
        elements = [int(vrs[i]) for i in range(n)]
        fvrs = self._variables_of(elements)
        whole = [k for vr in fvrs for k in self._var_elems[vr]]
        values = (ctypes.c_double * len(whole))()
        io = _Io(vrs, (ctypes.c_uint32 * len(fvrs))(*fvrs), len(fvrs), values, len(whole),
                 np.ctypeslib.as_array(values),
                 np.ctypeslib.as_array(buf, (n,)) if n else np.zeros(0),
                 np.array([whole.index(k) for k in elements], dtype=int),
                 np.array(elements, dtype=int), np.array(whole, dtype=int))
        self._plans[id(vrs)] = io
        return io

    def get_real(self, c: Any, vrs: Any, n: int, buf: Any) -> int:
        """fmi3GetFloat64 of the arrays holding elements ``vrs`` (element indices) into ``buf``."""
        io = self._plans.get(id(vrs)) or self._plan_for(vrs, n, buf)
        st = self._get(c, io.fvrs, io.n_fvrs, io.values, io.n_values)
        io.out[:] = io.view[io.pick]
        return st

    def set_real(self, c: Any, vrs: Any, n: int, buf: Any) -> int:
        """fmi3SetFloat64 of elements ``vrs`` from ``buf``: whole arrays, from the shadow."""
        io = self._plans.get(id(vrs)) or self._plan_for(vrs, n, buf)
        self._shadow[io.elements] = io.out
        io.view[:] = self._shadow[io.whole]
        return self._set(c, io.fvrs, io.n_fvrs, io.values, io.n_values)

    def do_step(self, c: Any, t: float, h: float) -> int:
        """fmi3DoStep from ``t`` by ``h`` (noSetFMUStatePriorToCurrentPoint = true).

        ``terminateSimulation`` with status ok or warning is returned as discard, so that the
        master asks :meth:`terminated_at`; ``earlyReturn`` (which we do not allow) as error.
        """
        st = self._step(c, t, h, True, *self._step_refs)
        return self.step_outcome(st, st <= 1 and bool(self._flags[1].value
                                                      or self._flags[2].value))

    def step_outcome(self, status: int, flagged: bool) -> int:
        """A step's status with its flags: terminateSimulation as discard, earlyReturn as
        error (see :meth:`do_step`)."""
        if not flagged:
            return status
        if self._flags[1].value:
            return 2
        self._log(3, f"fmi3DoStep returned early at {self._last.value:.17g} although the "
                     "instance was created with earlyReturnAllowed = false")
        return 3

    # -- the compiled engine's view of the hot path -----------------------------------------
    def c_io(self, kind: str, names: list[str], store: str, py: tuple,
             shared: dict) -> CCall | None:
        """fmi3Get/Set of the whole arrays holding ``names``, elements picked (get) or updated
        in a shadow of the inputs and sent whole (set): Float64 through the Python path's own
        plan and shadow, the other types through buffers and a per-run shadow of their own
        (from the Python shadow's current values). None for String and Binary."""
        typ = self.vars[names[0]].type
        if typ not in _VTYPE:
            return None
        fn = address(self.fmu._functions[f"fmi3{kind.title()}{_FMPY_TYPE.get(typ, typ)}"])
        if typ == "Float64":
            _, c, vrs, n, buf, _ = py
            io = self._plans.get(id(vrs)) or self._plan_for(vrs, n, buf)
            if kind == "get":
                return CCall(FMI3, fn, c, io.fvrs, io.n_fvrs, io.values, "float64",
                             io.n_values, pick=io.pick, keep=(py, io))
            return CCall(FMI3, fn, c, io.fvrs, io.n_fvrs, io.values, "float64", io.n_values,
                         pick=io.elements, shadow=self._shadow, whole=io.whole, keep=(py, io))
        elements = [self.vars[n].vr for n in names]
        fvrs = self._variables_of(elements)
        whole = [k for vr in fvrs for k in self._var_elems[vr]]
        vt = _VTYPE[typ]
        values = (_CTYPE[vt] * len(whole))()
        cvrs = (ctypes.c_uint32 * len(fvrs))(*fvrs)
        if kind == "get":
            return CCall(FMI3, fn, self.c, cvrs, len(fvrs), values, vt, len(whole),
                         pick=np.array([whole.index(k) for k in elements]), keep=(py,))
        if store not in shared:
            shared[store] = np.array(
                [x if x is not None and STORE.get(self._var_type[self._elem_vr[k]]) == store
                 else 0 for k, x in enumerate(self._shadow_py)], dtype=DTYPE[store])
        return CCall(FMI3, fn, self.c, cvrs, len(fvrs), values, vt, len(whole),
                     pick=np.array(elements), shadow=shared[store], whole=np.array(whole),
                     keep=(py,))

    def c_step(self, shared: dict) -> CStep:
        """fmi3DoStep itself, writing this instance's flags and lastSuccessfulTime."""
        return CStep(FMI3, address(self._step), self.c, flags=self._flags, last=self._last)

    def terminated_at(self, t: float) -> float | None:
        """``terminateSimulation`` of the last fmi3DoStep: its ``lastSuccessfulTime``."""
        return float(self._last.value) if self._flags[1].value else None

    # -- parameters and lifecycle ---------------------------------------------------------
    def set_parameter(self, name: str, value: Any, where: str) -> None:
        v, value = self._settable(name, value, where)
        k = v.vr
        self._shadow_py[k] = value
        if v.type == "Float64":
            self._shadow[k] = value
        fvr = self._elem_vr[k]
        values = [self._shadow_py[j] for j in self._var_elems[fvr]]
        setter = getattr(self.fmu, f"set{_FMPY_TYPE.get(v.type, v.type)}")
        self.call(f"fmi3Set{_FMPY_TYPE.get(v.type, v.type)} of {name}",
                  lambda: setter([fvr], values))

    def typed_io(self, kind: str, names: list[str], store: str
                 ) -> tuple[Any, Any, Any, int, Any, np.ndarray]:
        """Variables of one FMI 3 type other than Float64: whole arrays through fmpy's typed
        calls, elements picked (get) or updated in the Python shadow (set)."""
        elements = [self.vars[n].vr for n in names]
        typ = _FMPY_TYPE.get(self.vars[names[0]].type, self.vars[names[0]].type)
        fvrs = self._variables_of(elements)
        whole = [k for vr in fvrs for k in self._var_elems[vr]]
        pick = [whole.index(k) for k in elements]
        view = np.empty(len(elements), dtype=DTYPE[store])
        if kind == "get":
            getter = getattr(self.fmu, f"get{typ}")

            def call(c, _vrs, _n, _buf):
                try:
                    vals = getter(fvrs, len(whole))
                except FMICallException as exc:
                    return exc.status
                view[:] = [vals[i] for i in pick]
                return 0
        else:
            setter = getattr(self.fmu, f"set{typ}")
            shadow = self._shadow_py

            def call(c, _vrs, _n, _buf):
                for k, x in zip(elements, view.tolist(), strict=True):
                    shadow[k] = x
                try:
                    setter(fvrs, [shadow[k] for k in whole])
                except FMICallException as exc:
                    return exc.status
                return 0
        call.fmi_name = f"fmi3{kind.title()}{typ}"
        return call, self.c, elements, len(elements), None, view

    def enter_initialization(self, start: float) -> None:
        if start != 0.0 and self._pythonfmu3:
            # pythonfmu3 0.3 drops fmi3EnterInitializationMode's startTime: a time-dependent
            # core would give its t = 0 outputs at the start instant (docs/fmi3.md)
            raise MdofError(f"experiment.start must be 0 with FMUs built by pythonfmu3 (it does "
                            f"not pass the start time to the model), got {start}")
        self.call("fmi3EnterInitializationMode",
                  lambda: self.fmu.enterInitializationMode(startTime=start))

    def exit_initialization(self) -> None:
        self.call("fmi3ExitInitializationMode", self.fmu.exitInitializationMode)

    def _terminate(self) -> None:
        self.fmu.terminate()

    def _free_instance(self) -> None:
        self.fmu.freeInstance()

    def reset(self) -> None:
        """fmi3Reset; the shadow values go back to the start values."""
        self.messages.clear()
        self.call("fmi3Reset", self.fmu.reset)
        self.state = "ok"
        self._shadow_py = list(self._starts)
        self._shadow[:] = [float(s) if isinstance(s, float) else 0.0 for s in self._starts]
        self._unpath()
