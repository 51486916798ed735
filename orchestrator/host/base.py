"""The one small interface the master steps every FMU through, FMI 2 and FMI 3 alike.

An :class:`Instance` exposes scalar variables by name (FMI 3 array elements as ``x[2]``,
``K[1,3]``) and a few calls:

* lifecycle: :meth:`~Instance.set_parameter`, :meth:`~Instance.enter_initialization`,
  :meth:`~Instance.exit_initialization`, :meth:`~Instance.reset`, :meth:`~Instance.free`;
* the hot path, bound C-level callables with one signature for both standards:
  ``get_real(c, vrs, n, buf)``, ``set_real(c, vrs, n, buf)`` and ``do_step(c, t, h)``, each
  returning an FMI status (0 ok .. 4 fatal). :attr:`~Instance.CALLS` names the FMI functions
  behind them, for messages.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from orchestrator.errors import MdofError
from orchestrator.host.archive import Archive

STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


@dataclass
class Var:
    """One scalar variable of one instance."""

    comp: str
    name: str
    vr: int
    type: str  # the master's type name: Real, Integer, Boolean or String
    causality: str
    start: Any
    depends: list[str] | None  # inputs an output depends on; None: undeclared (all)


INT32 = (-(2**31), 2**31 - 1)  # what an FMI Integer (fmi2Integer, C int) holds


def coerce(value: Any, typ: str) -> Any:
    """A scenario value as the Python value of FMI type ``typ``.

    TypeError if it is not one; ValueError (with the rule) if the type cannot hold it: a
    non-finite or out-of-range Real, an Integer outside 32 bits, a String holding NUL.
    """
    if typ == "Real":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError
        try:
            v = float(value)
        except OverflowError:
            raise ValueError("too large for a 64-bit float") from None
        if not math.isfinite(v):
            raise ValueError("a parameter must be a finite number")
        return v
    if typ == "Integer":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise TypeError
        if not INT32[0] <= value <= INT32[1]:
            raise ValueError(f"an FMI Integer is 32 bits: {INT32[0]} .. {INT32[1]}")
        return value
    if typ == "Boolean":
        if not isinstance(value, bool):
            raise TypeError
        return value
    if isinstance(value, Path):
        value = str(value)
    if not isinstance(value, str):
        raise TypeError
    if "\0" in value:
        raise ValueError("a String cannot hold a NUL character")
    return value


class Instance:
    """What FMI 2 and FMI 3 instances share; subclasses instantiate and bind the calls."""

    #: the FMI functions behind get_real, set_real and do_step (for messages)
    CALLS: ClassVar[dict[str, str]] = {}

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
        self.messages: list[str] = []
        self.failed = False

    def _log(self, status: int, message: Any) -> None:
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        self.messages.append(f"[{STATUS[status] if 0 <= status < 6 else status}] {text}")

    def call(self, what: str, fn: Callable[[], Any]) -> Any:
        """Run an fmpy call; failures become MdofError naming the component and the FMU log."""
        try:
            return fn()
        except Exception as exc:
            self.failed = True
            raise MdofError(f"{self.name} ({self.path.name}): {what} failed: "
                            f"{self.last_message() or exc}") from None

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
        if v.causality not in ("parameter", "input"):
            raise MdofError(f"{where}: {self.name}.{name} is a {v.causality}, not a parameter")
        try:
            return v, coerce(value, v.type)
        except TypeError:
            raise MdofError(f"{where}: {self.name}.{name} is {v.type}, got {value!r}") from None
        except ValueError as exc:
            raise MdofError(f"{where}: {self.name}.{name} = {value!r}: {exc}") from None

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
        """Terminate and free the instance (nothing after a fatal error)."""
        raise NotImplementedError


def fmt(v: object, typ: str) -> str:
    """A value as modelDescription/SSP attribute text of FMI 2 type ``typ``."""
    if typ == "Real":
        return f"{float(v):.17g}"
    if typ == "Boolean":
        return "true" if v else "false"
    return str(int(v)) if typ == "Integer" else str(v)
