"""The one small interface the master steps every FMU through, FMI 2 and FMI 3 alike.

An :class:`Instance` exposes scalar variables by name (FMI 3 array elements as ``x[2]``,
``K[1,3]``) and a few calls:

* lifecycle: :meth:`~Instance.set_parameter`, :meth:`~Instance.enter_initialization`,
  :meth:`~Instance.exit_initialization`, :meth:`~Instance.reset`, :meth:`~Instance.free`;
* the hot path, bound C-level callables with one signature for both standards:
  ``get_real(c, vrs, n, buf)``, ``set_real(c, vrs, n, buf)`` and ``do_step(c, t, h)``, each
  returning an FMI status (0 ok .. 4 fatal). :attr:`~Instance.CALLS` names the FMI functions
  behind them, for messages;
* status: :meth:`~Instance.note` records what a call returned (warnings are counted, error and
  fatal decide which calls remain allowed), :meth:`~Instance.terminated_at` answers whether a
  discarded step was the FMU's request to end the simulation;
* the same hot path for the compiled engine (:mod:`orchestrator.cosim.engine`):
  :meth:`~Instance.c_io` and :meth:`~Instance.c_step` describe each call as C makes it. Here
  they wrap the Python callables in ctypes thunks with FMI 2 signatures, so that the engine runs
  any instance; FMI 2 and FMI 3 instances give the FMU's own function pointers instead
  (``docs/master.md``, "Instances the engine can run").

After ``error`` only the calls the standards allow follow (FMI 2: get, reset, free; FMI 3:
free, reset): :meth:`~Instance.free` then frees without terminating; after ``fatal`` no call
follows at all.
"""

from __future__ import annotations

import ctypes
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from orchestrator.errors import MdofError
from orchestrator.host.archive import Archive

log = logging.getLogger("mdof")

STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


@dataclass
class Var:
    """One scalar variable of one instance."""

    comp: str
    name: str
    vr: int
    type: str  # the FMI type: Real, Integer, Boolean, String, Enumeration (FMI 2); Float64 ..
    causality: str
    start: Any
    depends: list[str] | None  # inputs an output depends on; None: undeclared (all)
    unit: str | None = None
    items: tuple[tuple[str, int], ...] = ()  # an Enumeration's (name, value) items
    #: the knowns (inputs) its initial value depends on in initialization mode (InitialUnknowns
    #: dependencies); None: undeclared (all); empty: none (also a variable not listed there)
    init_depends: list[str] | None = field(default_factory=list)
    #: its unit's BaseUnit: (exponents of kg, m, s, A, K, mol, cd, rad; factor; offset), None
    #: when the unit is not in UnitDefinitions
    unit_base: tuple[tuple[int, ...], float, float] | None = None


BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def unit_bases(md: Any) -> dict[str, tuple[tuple[int, ...], float, float]]:
    """The UnitDefinitions of a model description: unit name -> its BaseUnit
    (exponents, factor, offset); a unit without BaseUnit is dimensionless with factor 1."""
    out = {}
    for u in getattr(md, "unitDefinitions", None) or ():
        b = u.baseUnit
        out[u.name] = ((tuple(int(getattr(b, k, 0) or 0) for k in BASE_UNITS),
                        float(b.factor), float(b.offset)) if b is not None
                       else ((0,) * len(BASE_UNITS), 1.0, 0.0))
    return out


def unit_conversion(src: Var, dst: Var) -> tuple[str | None, tuple[float, float] | None]:
    """(why a connection ``src -> dst`` is refused for its units, or None; the conversion
    ``dst = a src + b`` between different units of one base unit (possibly a = 1, b = 0),
    else None).

    Equal unit names, or a side without a declared unit, need nothing. Different units are
    joined only when both are in their FMU's UnitDefinitions with the same base unit
    (exponents); the value goes through the base unit: ``factor_s src + offset_s =
    factor_d dst + offset_d``.
    """
    if not src.unit or not dst.unit or src.unit == dst.unit:
        return None, None
    pair = f"{src.unit!r} to {dst.unit!r}"
    if src.unit_base is None or dst.unit_base is None:
        missing = src if src.unit_base is None else dst
        return (f"different units {pair} and {missing.comp}'s FMU does not define "
                f"{missing.unit!r} in UnitDefinitions"), None
    (es, fs, os_), (ed, fd, od) = src.unit_base, dst.unit_base
    if es != ed:
        def show(e: tuple[int, ...]) -> str:
            return "*".join(f"{k}^{x}" if x != 1 else k for k, x in zip(BASE_UNITS, e,
                                                                       strict=True) if x) or "1"
        return f"units {pair} have different base units ({show(es)} and {show(ed)})", None
    return None, (fs / fd, (os_ - od) / fd)


#: integer types: (minimum, maximum); FMI 2 Integer and Enumeration are 32-bit, FMI 3
#: Enumeration 64-bit
INT_RANGE = {
    "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1),
    "UInt16": (0, 2**16 - 1), "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
    "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1), "Integer": (-2**31, 2**31 - 1),
}
#: floating-point types: bits of mantissa (integers up to 2**bits are exact)
FLOAT_BITS = {"Real": 53, "Float64": 53, "Float32": 24}
FLOAT32_MAX = 3.4028234663852886e38
#: the master's value store of each type: float64, int64, uint64, bool or object
STORE = {**dict.fromkeys(FLOAT_BITS, "float"), **dict.fromkeys(INT_RANGE, "int"),
         "UInt64": "uint", "Enumeration": "int", "Boolean": "bool", "String": "object",
         "Binary": "object"}
DTYPE = {"float": "float64", "int": "int64", "uint": "uint64", "bool": "bool", "object": "object"}


#: the C types of value buffers, numbered as the engine numbers them (orchestrator/cosim/
#: engine.c): "bool8" is a one-byte boolean (fmi3Boolean, numpy bool), "bool32" fmi2Boolean
VTYPES = ("float64", "float32", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
          "uint64", "bool8", "bool32")
#: the buffer type of each value store
STORE_VTYPE = {"float": "float64", "int": "int64", "uint": "uint64", "bool": "bool8"}
#: calling conventions of the engine: FMI 2 (and the thunks) ``fn(c, vr, nvr, values)``, FMI 3
#: ``fn(c, vr, nvr, values, nvalues)``; steps: fmi2DoStep, fmi3DoStep, ``thunk(c, t, h)``
FMI2, FMI3, THUNK = range(3)
IO_THUNK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                            ctypes.c_void_p)
STEP_THUNK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double)


@dataclass
class CCall:
    """One batched get or set as the compiled engine makes it.

    ``fn(c, vrs, nvr, values[, nvalues])`` by the convention ``api``. A get moves element i of
    the call from ``values[pick[i]]`` (``pick`` None: ``values[i]``) into the master's store; a
    set writes element i into ``shadow[pick[i]]`` and sends ``values[j] = shadow[whole[j]]`` (the
    whole FMI 3 arrays), or without a shadow writes ``values[i]``. ``keep`` holds what must live
    as long as the run (a thunk)."""

    api: int
    fn: int
    c: int | None
    vrs: Any
    nvr: int
    values: Any  # a ctypes array or a numpy array of ``vtype``
    vtype: str
    nvalues: int
    pick: np.ndarray | None = None
    shadow: np.ndarray | None = None
    whole: np.ndarray | None = None
    keep: tuple = ()


@dataclass
class CStep:
    """One component's doStep as the compiled engine calls it (``api``: FMI2, FMI3, THUNK);
    FMI 3: the flags (eventHandlingNeeded, terminateSimulation, earlyReturn) and
    lastSuccessfulTime the call writes."""

    api: int
    fn: int
    c: int | None
    flags: Any = None
    last: Any = None
    keep: tuple = ()


def address(fn: Any) -> int:
    """The address of a ctypes function (an FMI function of a loaded library, or a thunk)."""
    return ctypes.cast(fn, ctypes.c_void_p).value or 0


def store_of(v: Var) -> str:
    """The value store of variable ``v`` (see :data:`STORE`); MdofError if unsupported."""
    try:
        return STORE[v.type]
    except KeyError:
        raise MdofError(f"{v.comp}.{v.name}: FMI type {v.type} is not supported") from None


def _range(v: Var) -> tuple[int, int]:
    if v.type == "Enumeration":
        vals = [x for _, x in v.items] or [0]
        return min(vals), max(vals)
    return INT_RANGE[v.type]


def conversion(src: Var, dst: Var) -> str | None:
    """Why a connection ``src -> dst`` is refused (None: same type, or a lossless conversion).

    Allowed: equal types (FMI 2 Real = FMI 3 Float64, Integer = Int32); an integer type into a
    wider integer type; an integer type into a floating-point type whose mantissa holds it
    exactly (up to 16 bits into Float32, 32 bits into Float64); Float32 into Float64; an
    Enumeration into an Enumeration with the same items, or into an integer type holding all
    its values. Everything else (narrowing, float to integer, Boolean, String and Binary to any
    other type) would lose information and is refused.
    """
    a, b = src.type, dst.type
    same = {"Real": "Float64", "Integer": "Int32"}
    if same.get(a, a) == same.get(b, b) and a != "Enumeration":
        return None
    if a == "Enumeration" and b == "Enumeration":
        return None if src.items == dst.items else "the enumerations have different items"
    if a in INT_RANGE or a == "Enumeration":
        lo, hi = _range(src)
        if b in INT_RANGE:
            blo, bhi = INT_RANGE[b]
            if blo <= lo and hi <= bhi:
                return None
            return f"{a} values do not all fit into {b}"
        if b in FLOAT_BITS:
            if max(abs(lo), abs(hi)) <= 2 ** FLOAT_BITS[b]:
                return None
            return f"{a} values beyond 2^{FLOAT_BITS[b]} are not exact in {b}"
    if a == "Float32" and b in ("Float64", "Real"):
        return None
    return f"{a} to {b} would lose information"


def coerce(value: Any, typ: str, items: tuple[tuple[str, int], ...] = ()) -> Any:
    """A scenario value as the Python value of FMI type ``typ``.

    TypeError if it is not one; ValueError (with the rule) if the type cannot hold it: a
    non-finite or out-of-range float, an integer outside its type's range (an FMI 2 Integer
    is 32 bits), an unknown enumeration item, a String holding NUL.
    """
    if typ in FLOAT_BITS:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError
        try:
            v = float(value)
        except OverflowError:
            raise ValueError("too large for a 64-bit float") from None
        if not math.isfinite(v):
            raise ValueError("a parameter must be a finite number")
        if typ == "Float32" and abs(v) > FLOAT32_MAX:
            raise ValueError(f"too large for a 32-bit float (|x| <= {FLOAT32_MAX:.8g})")
        return v
    if typ in INT_RANGE or typ == "Enumeration":
        names = ", ".join(n for n, _ in items)
        if typ == "Enumeration" and isinstance(value, str):
            for name, v in items:
                if name == value:
                    return v
            raise ValueError(f"not an item of the enumeration ({names})")
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise TypeError
        lo, hi = INT_RANGE.get(typ, (-2**63, 2**63 - 1))
        if not lo <= value <= hi:
            if typ == "Integer":
                raise ValueError(f"an FMI Integer is 32 bits: {lo} .. {hi}")
            raise ValueError(f"an FMI {typ} holds {lo} .. {hi}")
        if typ == "Enumeration" and items and value not in [v for _, v in items]:
            raise ValueError(f"not a value of the enumeration ({names})")
        return value
    if typ == "Boolean":
        if not isinstance(value, bool):
            raise TypeError
        return value
    if typ == "Binary":
        if isinstance(value, bytes):
            return value
        if not isinstance(value, str):
            raise TypeError
        try:
            return bytes.fromhex(value)
        except ValueError:
            raise ValueError("a Binary value is written as hex digits") from None
    if isinstance(value, Path):
        value = str(value)
    if not isinstance(value, str):
        raise TypeError
    if "\0" in value:
        raise ValueError("a String cannot hold a NUL character")
    return value


#: FMUs with canBeInstantiatedOnlyOncePerProcess that have a live instance: key -> component
_ONCE: dict[str, str] = {}


class Instance:
    """What FMI 2 and FMI 3 instances share; subclasses instantiate and bind the calls."""

    #: the FMI functions behind get_real, set_real and do_step (for messages)
    CALLS: ClassVar[dict[str, str]] = {}
    #: the interface the instance runs: the modelDescription element (fmpy's attribute name)
    INTERFACE: ClassVar[str] = "coSimulation"

    name: str
    path: Path
    md: Any
    sha256: str
    vars: dict[str, Var]
    c: Any  # the FMI instance handle passed to the hot-path calls
    get_real: Callable[..., int]
    set_real: Callable[..., int]
    do_step: Callable[..., int]

    def __init__(self, name: str, archive: Archive) -> None:
        self.name = name
        self.path = archive.path
        self.dir, self.md, self.sha256 = archive.dir, archive.md, archive.sha256
        self._once: str | None = None
        self._claim()
        self.messages: list[str] = []
        #: "ok", "error" (only free may follow) or "fatal" (nothing may follow)
        self.state = "ok"
        self.instantiated = False
        self.warnings = 0  # calls that returned warning
        self.logged_warnings = 0  # messages the FMU logged with status warning

    def _claim(self) -> None:
        """Refuse, before instantiating, a second live instance in this process of an FMU with
        ``canBeInstantiatedOnlyOncePerProcess``."""
        cs = getattr(self.md, self.INTERFACE, None)
        if cs is None or not getattr(cs, "canBeInstantiatedOnlyOncePerProcess", False):
            return
        key = f"{cs.modelIdentifier}:{self.md.guid}"
        holder = _ONCE.get(key)
        if holder is not None:
            raise MdofError(f"{self.name} ({self.path.name}): the FMU can be instantiated only "
                            f"once per process (canBeInstantiatedOnlyOncePerProcess) and "
                            f"{holder} holds its instance; run the second one in a separate "
                            "process (another mdof run)")
        _ONCE[key] = self.name
        self._once = key

    def _release(self) -> None:
        if self._once is not None:
            _ONCE.pop(self._once, None)
            self._once = None

    @property
    def failed(self) -> bool:
        """The instance returned error or fatal: it is not stepped any more."""
        return self.state != "ok"

    def _log(self, status: int, message: Any) -> None:
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        self.messages.append(f"[{STATUS[status] if 0 <= status < 6 else status}] {text}")
        if status == 1:
            self.logged_warnings += 1
            log.warning("%s (%s): %s", self.name, self.path.name, text)

    def note(self, status: int, what: str) -> None:
        """Record the status an FMI call returned (warning counted; error, fatal: the state)."""
        if status == 1:
            self.warnings += 1
            log.warning("%s (%s): %s returned warning%s", self.name, self.path.name, what,
                        f": {self.last_message()}" if self.messages else "")
        elif status == 3 and self.state == "ok":
            self.state = "error"
        elif status >= 4:
            self.state = "fatal"

    def call(self, what: str, fn: Callable[[], Any]) -> Any:
        """Run an fmpy call; failures become MdofError naming the component and the FMU log."""
        try:
            return fn()
        except Exception as exc:
            status = getattr(exc, "status", 3)
            self.note(status if isinstance(status, int) and status >= 3 else 3, what)
            raise MdofError(f"{self.name} ({self.path.name}): {what} failed: "
                            f"{self.last_message() or exc}") from None

    def terminated_at(self, t: float) -> float | None:
        """After a step from ``t`` returned discard: the time reached if the FMU asked to end
        the simulation (FMI 2 ``fmi2Terminated``, FMI 3 ``terminateSimulation``), else None."""
        return None

    def last_message(self) -> str:
        """The FMU's most telling log line: its last error, else its last message."""
        msgs = ([m for m in self.messages if m.startswith("[error]")]
                or [m for m in self.messages if not m.startswith("[ok]")] or self.messages)
        return msgs[-1].replace("\n", " ").strip() if msgs else ""

    def var(self, name: str, where: str) -> Var:
        try:
            return self.vars[name]
        except KeyError:
            import difflib

            near = difflib.get_close_matches(name, list(self.vars), n=1, cutoff=0.6)
            raise MdofError(f"{where}: {self.name} ({self.path.name}) has no variable "
                            f"{name!r}" + (f"; did you mean {near[0]!r}?" if near else "")) from None

    def _settable(self, name: str, value: Any, where: str) -> tuple[Var, Any]:
        """The variable and the coerced value of a parameter assignment; MdofError if refused."""
        v = self.var(name, where)
        if v.causality == "structuralParameter":
            raise MdofError(f"{where}: {self.name}.{name} is a structural parameter: setting "
                            "it (in FMI 3 Configuration Mode) is not supported; the master "
                            "sizes the arrays it dimensions from its start value "
                            f"{v.start!r}")
        if v.causality not in ("parameter", "input"):
            raise MdofError(f"{where}: {self.name}.{name} is a {v.causality}, not a parameter")
        try:
            return v, coerce(value, v.type, v.items)
        except TypeError:
            what = v.type + (f" ({', '.join(n for n, _ in v.items)})" if v.items else "")
            raise MdofError(f"{where}: {self.name}.{name} is {what}, got {value!r}") from None
        except ValueError as exc:
            raise MdofError(f"{where}: {self.name}.{name} = {value!r}: {exc}") from None

    def typed_io(self, kind: str, names: list[str], store: str
                 ) -> tuple[Callable[..., int], Any, Any, int, Any, np.ndarray]:
        """A get or set of non-float64 variables ``names`` for the stepping loop:
        (call, c, vrs, n, buf, view) like the Real path, ``view`` a numpy array of the store's
        dtype; ``call(c, vrs, n, buf)`` moves values between ``view`` and the FMU and returns
        its status; ``call.fmi_name`` names the FMI function (for messages)."""
        raise NotImplementedError

    # -- the compiled engine's view of the hot path -----------------------------------------
    def c_io(self, kind: str, names: list[str], store: str, py: tuple,
             shared: dict) -> CCall | None:
        """How C makes the get or set whose Python call is ``py = (call, c, vrs, n, buf, view)``
        (``view``: the buffer's numpy array, of ``store``'s dtype). Here: a thunk that calls
        ``call(c, vrs, n, buf)`` with those very objects, so that C moves values through
        ``view``. ``shared``: one dict per instance and run; an exception raised by the call
        goes to ``shared["failures"]`` and the thunk returns -1. None: C cannot make it."""
        call, c, vrs, n, buf, view = py
        if store not in STORE_VTYPE:
            return None
        thunk = IO_THUNK(_io_body(call, (c, vrs, n, buf), shared["failures"]))
        return CCall(THUNK, address(thunk), None, None, n, view, STORE_VTYPE[store], n,
                     keep=(thunk, py))

    def c_step(self, shared: dict) -> CStep:
        """How C makes this instance's doStep: here a thunk calling ``do_step(c, t, h)``."""
        thunk = STEP_THUNK(_step_body(self.do_step, self.c, shared["failures"]))
        return CStep(THUNK, address(thunk), None, keep=(thunk,))

    def step_outcome(self, status: int, flagged: bool) -> int:
        """The status of a step the engine made, for the master; ``flagged``: an FMI 3 step
        returned ok or warning with terminateSimulation or earlyReturn set, which
        :class:`~orchestrator.host.fmi3.Instance3` remaps as its :meth:`do_step` does."""
        return status

    # -- to implement -----------------------------------------------------------------------
    def set_parameter(self, name: str, value: Any, where: str) -> None:
        """Set a parameter (or an input's start) before initialization."""
        raise NotImplementedError

    def enter_initialization(self, start: float) -> None:
        """Set up the experiment at ``start`` and enter initialization mode."""
        raise NotImplementedError

    def exit_initialization(self) -> None:
        raise NotImplementedError

    def reset(self) -> None:
        """Back to the state after instantiation (parameters at their starts)."""
        raise NotImplementedError

    def free(self) -> None:
        """Terminate and free the instance: no terminate after error, nothing after fatal."""
        if not self.instantiated or self.state == "fatal":
            self._release()
            return
        self._release()
        self.instantiated = False
        if self.state == "ok":
            try:
                self._terminate()
            except Exception:
                pass
        try:
            self._free_instance()
        except Exception:
            pass

    def _terminate(self) -> None:
        raise NotImplementedError

    def _free_instance(self) -> None:
        raise NotImplementedError


def _io_body(call: Callable[..., Any], args: tuple, failures: list) -> Callable[..., int]:
    """A get/set thunk's body: ``call(*args)`` with the call's own objects (C's arguments point
    at the same buffers); an exception goes to ``failures`` and returns -1, which makes the
    engine return to the master (it re-raises it)."""

    def body(_c, _vr, _n, _values):
        try:
            return int(call(*args) or 0)
        except BaseException as exc:  # noqa: B036 (re-raised by the master)
            failures.append(exc)
            return -1

    return body


def _step_body(step: Callable[..., Any], c: Any, failures: list) -> Callable[..., int]:
    """A doStep thunk's body: ``step(c, t, h)``; exceptions as :func:`_io_body`."""

    def body(_c, t, h):
        try:
            return int(step(c, t, h) or 0)
        except BaseException as exc:  # noqa: B036
            failures.append(exc)
            return -1

    return body


def fmt(v: object, typ: str) -> str:
    """A value as modelDescription/SSP attribute text of FMI type ``typ``."""
    if typ in FLOAT_BITS:
        return f"{float(v):.17g}"
    if typ == "Boolean":
        return "true" if v else "false"
    if typ == "Binary":
        return v.hex() if isinstance(v, bytes) else str(v)
    return str(int(v)) if typ in INT_RANGE or typ == "Enumeration" else str(v)


def dependencies(unknowns: Any) -> dict[str, list[str] | None]:
    """Variable name -> the names it depends on, from fmpy's ModelStructure unknowns (None:
    undeclared, which the standard reads as "depends on everything")."""
    return {u.variable.name: None if u.dependencies is None else [d.name for d in u.dependencies]
            for u in unknowns}
