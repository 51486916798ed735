"""What the FMI 2 and FMI 3 adapters share: a core's values by port position.

No FMI code here. An adapter (``fmi_slave.CoreSlave``, ``fmi3_slave.CoreSlave3``) mixes this
in next to its pythonfmu base class: parameters and inputs are stored in one list, the core is
made from the parameters on the first read in initialization mode (so a master reads the true
initial outputs and calculated parameters there; a parameter set afterwards makes it again) or
at the end of initialization, and outputs are recomputed lazily (after a step or a set input)
on the next read, so a master can evaluate a feedthrough chain at one time instant.

What a host could do wrong is refused at the call that does it (the adapter returns an error
with the message): a step from another time than the one reached, a step size <= 0, setting a
parameter after initialization, a value outside its port's range (its FMI min / max).
"""

from __future__ import annotations

import copy
import pickle
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from .ports import Core, Port
from .terminate import Terminate

#: Outcome of :meth:`CoreBinding._advance`
STEP_OK, STEP_TERMINATE, STEP_REFUSED = 0, 1, 2


def _span(idx: list[int]) -> slice | list[int]:
    """A slice when the indices are contiguous (the fast path), else the list."""
    if idx and idx == list(range(idx[0], idx[0] + len(idx))):
        return slice(idx[0], idx[0] + len(idx))
    return idx


class CoreBinding:
    """Port bookkeeping of one core instance (mixed into the FMU slave classes)."""

    CORE: ClassVar[type[Core]]
    #: attributes that make up the FMU state (besides the values and the core)
    STATE: ClassVar[tuple[str, ...]] = ()

    def _bind(self) -> list[Port]:
        """Set up the value list from the core's ports; returns the ports."""
        ports = self.CORE.ports()
        self._names = [p.name for p in ports]
        self._vals: list[Any] = [p.start for p in ports]
        self._params = [i for i, p in enumerate(ports) if p.causality == "parameter"]
        self._calc = [i for i, p in enumerate(ports) if p.causality == "calculatedParameter"]
        self._is_input = [p.causality == "input" for p in ports]
        self._ranged = {i: p for i, p in enumerate(ports) if p.bounded}
        self._set_refused = 0  # a value outside its range was set (read once by the C shims)
        self._in = _span([i for i, p in enumerate(ports) if p.causality == "input"])
        self._out = _span([i for i, p in enumerate(ports) if p.causality == "output"])
        self._core: Core | None = None
        self._dirty = False  # outputs are stale: recompute on the next get
        self._u: np.ndarray | None = None  # cached input vector
        self._verdict = STEP_OK  # outcome of the last refused step (see _advance)
        self._last_time = 0.0  # time the core reached (fmi2LastSuccessfulTime)
        self._initializing = False  # in initialization mode
        self._init_args: tuple[float, Callable[[str], None]] | None = None
        return ports

    def _enter_init(self, t0: float, log: Callable[[str], None]) -> None:
        """Initialization mode: the core is made on the first read (start time ``t0``)."""
        self._initializing = True
        self._init_args = (t0, log)
        self._dirty = True

    def _exit_init(self, t0: float, log: Callable[[str], None]) -> None:
        """End of initialization: the core, unless a read in initialization mode made it."""
        self._initializing = False
        if self._core is None:
            self._start(t0, log)

    def _start(self, t0: float, log: Callable[[str], None]) -> None:
        """Make the core from the parameters (end of initialization)."""
        params = {self._names[i]: self._vals[i] for i in self._params}
        try:
            self._core = self.CORE(params, start_time=t0)
        except Exception as exc:
            log(f"{self.CORE.MODEL}: {exc}")
            raise
        calc = self._core.calculated()
        for i in self._calc:
            self._vals[i] = calc[self._names[i]]
        self._refresh()

    def _advance(self, t: float, h: float, log: Callable[[str], None],
                 info: Callable[[str], None]) -> int:
        """Step the core: :data:`STEP_OK`, or the core's request to terminate
        (:class:`~fmu_kit.terminate.Terminate`, logged with ``info``; :data:`STEP_TERMINATE`), or
        its refusal (any other exception, logged with ``log``; :data:`STEP_REFUSED`). After a
        request or a refusal the state stays at ``t`` (:attr:`_last_time`).

        A step before initialization, from another time than the one the core reached, or of
        a size <= 0 is refused (the host's error, not the model's)."""
        try:
            core = self._core
            if core is None:
                raise RuntimeError("doStep before the end of initialization")
            if not h > 0:
                raise ValueError(f"communication step size must be > 0, got {h}")
            if t != core.t and abs(t - core.t) > 1e-9 * (abs(t) + h + 1.0):
                raise ValueError(f"doStep from t = {t!r} s, but the FMU is at t = {core.t!r} s "
                                 "(steps must continue from the last communication point)")
            try:
                core.advance(t, h, self._input_vector())
            finally:
                for line in core.log_lines():
                    info(f"{self.CORE.MODEL}: {line}")
            core.t = t + h
        except Terminate as exc:
            info(f"{self.CORE.MODEL}: terminating: {exc}")
            self._verdict, self._last_time = STEP_TERMINATE, t
            return STEP_TERMINATE
        except Exception as exc:
            log(f"{self.CORE.MODEL}: {exc}")
            self._verdict, self._last_time = STEP_REFUSED, t
            return STEP_REFUSED
        self._dirty = True
        self._last_time = t + h
        return STEP_OK

    def _check_settable(self, pos: int, name: str) -> None:
        """After initialization only inputs may be set; a parameter set in initialization mode
        after a read made the core makes it again (on the next read, or at the end)."""
        if self._core is not None and not self._is_input[pos]:
            if self._initializing:
                self._core = None
                return
            raise ValueError(f"{name} is not an input: it cannot be set after initialization")

    def _check_range(self, pos: int, value: Any, log: Callable[[str], None]) -> None:
        """A value outside its port's range is refused where it is set: one error line, and
        :attr:`_set_refused`, which the C shim in front of pythonfmu reads to return
        fmi2Error / fmi3Error from that set call (an exception here would be pythonfmu's
        fmi2Fatal, which leaves the instance unusable). The value is kept: a host that goes
        on anyway is refused at the end of initialization (the core checks it again)."""
        p = self._ranged.get(pos)
        msg = p.range_error(value) if p is not None else None
        if msg:
            log(f"{self.CORE.MODEL}: {msg}")
            self._set_refused = 1

    def _take_set_refused(self) -> int:
        """1 if a set was refused since the last call (the shims' hidden reference)."""
        out, self._set_refused = self._set_refused, 0
        return out

    def _changed(self) -> None:
        """Values were set: inputs and outputs are stale."""
        self._u = None
        self._dirty = True

    def _input_vector(self) -> np.ndarray:
        """The inputs as an array, rebuilt only after a set."""
        if self._u is None:
            vals = self._vals
            self._u = np.array(vals[self._in] if isinstance(self._in, slice)
                               else [vals[i] for i in self._in], dtype=float)
        return self._u

    def _refresh(self) -> None:
        if self._core is None:  # before initialization: start values; in it: make the core
            if self._initializing:
                t0, log = self._init_args
                self._start(t0, log)  # computes the outputs
            else:
                self._dirty = False
            return
        y = self._core.outputs(self._input_vector()).tolist()
        if isinstance(self._out, slice):
            self._vals[self._out] = y
        else:
            for i, v in zip(self._out, y, strict=True):
                self._vals[i] = v
        self._dirty = False

    def _close(self) -> None:
        """Terminate: the core releases what it holds outside this process."""
        if self._core is not None:
            self._core.close()

    # -- FMU state: the whole core, deep-copied ------------------------------------------
    def _get_fmu_state(self) -> Any:
        if not self.CORE.FMU_STATE:
            raise RuntimeError(f"{self.CORE.MODEL} has no FMU state (canGetAndSetFMUstate is "
                               "false)")
        return copy.deepcopy(tuple(getattr(self, a) for a in ("_vals", "_core", "_dirty",
                                                               *self.STATE)))

    def _set_fmu_state(self, state: Any) -> None:
        for a, v in zip(("_vals", "_core", "_dirty", *self.STATE), copy.deepcopy(state),
                        strict=True):
            setattr(self, a, v)
        self._u = None

    @staticmethod
    def _fmu_state_to_bytes(state: Any) -> bytes:
        return pickle.dumps(state)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> Any:
        return pickle.loads(state)
