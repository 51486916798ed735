"""Model Exchange FMUs as co-simulation components: integrated with CVode over each step.

:class:`Me2` and :class:`Me3` are the FMI 2 and FMI 3 instances of :mod:`orchestrator.host`
with the same interface (``get_real``, ``set_real``, ``do_step``, lifecycle): to the master an
ME component looks like a CS one. ``do_step(c, t, h)`` integrates the FMU's continuous states
from ``t`` to ``t + h`` with :class:`~orchestrator.host.cvode.Cvode`, the inputs held at the
values the master set at ``t``, and handles every FMI event on the way (``docs/master.md``,
"Model Exchange components"):

* **time events**: CVode stops exactly at ``nextEventTime``;
* **state events**: CVode's root finding on the event indicators locates the sign change;
* **step events**: ``fmi2CompletedIntegratorStep`` / ``fmi3CompletedIntegratorStep`` after
  each integration segment, when the FMU needs it;
* **input events**: a discrete input set by the master (Event Mode is entered before the set),
  or an event indicator changing sign when the held inputs jump at a communication point;
* in Event Mode the event iteration (``fmi2NewDiscreteStates`` /
  ``fmi3UpdateDiscreteStates``) runs until no new discrete states are needed; then CVode
  restarts from the states the FMU reports; ``terminateSimulation`` ends the run cleanly
  (``do_step`` returns discard and :meth:`terminated_at` gives the time);
* an event at a communication point is handled before ``do_step`` returns, so the outputs the
  master reads there are those after the event iteration.

The guard: a derivative that is not finite stops the step; :attr:`divergence` says which,
and the master reports the run as diverged. :meth:`solver_summary` gives the solver's counters
and the events per kind, for ``summary.json``.
"""

from __future__ import annotations

import ctypes
import math
from ctypes import POINTER, byref, c_bool, c_double, c_int, c_size_t, c_void_p
from typing import Any

import numpy as np
from fmpy.fmi2 import FMU2Model, fmi2EventInfo
from fmpy.fmi3 import FMU3Model

from orchestrator.errors import MdofError
from orchestrator.host.archive import Archive
from orchestrator.host.base import Instance
from orchestrator.host.cvode import CV_ROOT_RETURN, Cvode, bind
from orchestrator.host.fmi2 import Instance2
from orchestrator.host.fmi3 import Instance3

#: the relative tolerance when the scenario gives none (docs/master.md)
DEFAULT_RTOL = 1e-6
#: event iterations at one instant before the master gives up
MAX_ITERATIONS = 1000
KINDS = ("time", "state", "step", "input")


def interface(md: Any, requested: str | None, where: str) -> str:
    """``"cs"`` or ``"me"``: how a component runs. ``requested`` (the scenario's
    ``interface``) wins; else co-simulation if the FMU offers it, else model exchange."""
    has = {"cs": md.coSimulation is not None, "me": md.modelExchange is not None}
    if requested is None:
        return "cs" if has["cs"] else "me"
    if requested not in has:
        raise MdofError(f"{where}.interface: expected \"cs\" or \"me\", got {requested!r}")
    if not has[requested]:
        name = {"cs": "co-simulation", "me": "model exchange"}[requested]
        raise MdofError(f"{where}.interface = {requested!r}: the FMU offers no {name} "
                        "interface")
    return requested


def new_me_instance(name: str, archive: Archive) -> Instance:
    """An ME instance of the FMU: :class:`Me3` for FMI 3.0, :class:`Me2` for FMI 2.0."""
    return (Me3 if archive.md.fmiVersion == "3.0" else Me2)(name, archive)


class _Stop(Exception):
    """Leave the step with an FMI status (2 terminate, 3 error)."""

    def __init__(self, status: int) -> None:
        self.status = status


#: the ME calls FMI 2 and FMI 3 share, by their name after ``fmi2`` / ``fmi3``
_SHARED = {"get_x": "GetContinuousStates", "set_x": "SetContinuousStates",
           "nominals": "GetNominalsOfContinuousStates", "get_z": "GetEventIndicators",
           "enter_event": "EnterEventMode", "enter_ct": "EnterContinuousTimeMode",
           "set_time": "SetTime", "completed": "CompletedIntegratorStep"}


class MeStepper:
    """The ME stepping shared by FMI 2 and FMI 3; the subclasses bind the calls
    (``_set_time``, ``_set_x``, ``_get_x``, ``_get_dx``, ``_get_z``, ``_nominals``: raw C
    functions taking addresses; ``_enter_event``, ``_enter_ct``, ``_update``,
    ``_completed``)."""

    INTERFACE = "modelExchange"
    V: int  # the FMI version
    name: str
    md: Any
    c: Any
    vars: dict

    # In the compiled engine an ME component is stepped through thunks into its Python
    # methods (host.base.Instance), never through the FMU's raw CS functions, which it lacks.
    def c_io(self, kind: str, names: list[str], store: str, py: tuple, shared: dict) -> Any:
        return Instance.c_io(self, kind, names, store, py, shared)  # type: ignore[arg-type]

    def c_step(self, shared: dict) -> Any:
        return Instance.c_step(self, shared)  # type: ignore[arg-type]

    def step_outcome(self, status: int, flagged: bool) -> int:
        return status  # do_step already maps FMI 3's terminate request

    # the FMI version's own steps (Instance2 / Instance3, next in the MRO), then the ME part
    def typed_io(self, kind: str, names: list[str], store: str):
        return _discrete_set(self, kind, super().typed_io(kind, names, store))  # type: ignore[misc]

    def enter_initialization(self, start: float) -> None:
        self._enter_init_time(start)
        super().enter_initialization(start)  # type: ignore[misc]

    def exit_initialization(self) -> None:
        super().exit_initialization()  # type: ignore[misc]
        self._after_exit_init()

    def reset(self) -> None:
        super().reset()  # type: ignore[misc]
        self._set_plans.clear()
        self._zero_stats()

    def _me_setup(self) -> None:
        md = self.md
        self.nx, self.nz = int(md.numberOfContinuousStates), int(md.numberOfEventIndicators)
        self.der_names = [u.variable.name for u in md.derivatives]
        self.needs_completed = bool(getattr(md.modelExchange, "needsCompletedIntegratorStep",
                                            False))
        self.rtol, self.atol, self.max_step = DEFAULT_RTOL, None, math.inf
        n = max(self.nx, 1)
        self._x = (c_double * n)()
        self._xv = np.ctypeslib.as_array(self._x)
        self._views: dict[int, Any] = {}  # CVode's derivative arrays by address
        self._nom = (c_double * n)()
        self._z = (c_double * max(self.nz, 1))()
        self._zv = np.ctypeslib.as_array(self._z)
        self._z_prev = np.zeros(max(self.nz, 1))
        self._xa = ctypes.addressof(self._x)
        self._za = ctypes.addressof(self._z)
        discrete = {v.name for v in md.modelVariables
                    if v.causality == "input" and v.variability == "discrete"}
        self._discrete_in = {var.vr for n, var in self.vars.items()  # FMI 3: array elements
                             if n in discrete or n.split("[")[0] in discrete}
        self._set_plans: dict[int, tuple[np.ndarray, np.ndarray, bool]] = {}
        self.solver: Cvode | None = None
        self._zero_stats()

    def _zero_stats(self) -> None:
        self.mode = "instantiated"
        self.events = dict.fromkeys(KINDS, 0)
        self.iterations = 0
        self.divergence: str | None = None
        self._terminated: float | None = None
        self._pending_event = False
        self._inputs_changed = False
        self._next_time = math.inf
        self._t = 0.0

    def configure(self, rtol: float | None, atol: float | None, max_step: float | None) -> None:
        """Per-component solver settings (None: the default)."""
        self.rtol = DEFAULT_RTOL if rtol is None else float(rtol)
        self.atol = None if atol is None else float(atol)
        self.max_step = math.inf if max_step is None else float(max_step)

    # -- raw calls with a status ------------------------------------------------------------
    def _ok(self, st: int, what: str) -> None:
        if st:
            self.note(st, what)
            if st > 1:
                self._log(3, f"{what} returned status {st}")
                raise _Stop(3)

    def _rhs(self, t: float, xa: int, da: int) -> int:
        if self._set_time(self.c, t) > 1 or self._set_x(self.c, xa, self.nx) > 1 \
                or self._get_dx(self.c, da, self.nx) > 1:
            return -1
        dx = self._views.get(da)
        if dx is None:
            dx = self._views[da] = (c_double * self.nx).from_address(da)
        if not math.isfinite(sum(dx)):  # a NaN, an inf (or an overflowing sum: as bad)
            bad = next(i for i, d in enumerate(dx) if not math.isfinite(d))
            what = "a NaN" if math.isnan(dx[bad]) else "an infinite value"
            self.divergence = (f"{what} in component {self.name}'s derivative "
                               f"{self.der_names[bad]} at t = {t:.6g} s")
            return -1
        return 0

    def _roots(self, t: float, xa: int, za: int) -> int:
        if self._set_time(self.c, t) > 1 or self._set_x(self.c, xa, self.nx) > 1 \
                or self._get_z(self.c, za, self.nz) > 1:
            return -1
        return 0

    def _read_x(self) -> np.ndarray:
        if self.nx:
            self._ok(self._get_x(self.c, self._xa, self.nx), self.FN["get_x"])
        return self._xv

    def _atol(self) -> np.ndarray:
        if self.atol is not None:
            return np.full(max(self.nx, 1), self.atol)
        nom = np.ones(max(self.nx, 1))
        if self.nx:
            self._ok(self._nominals(self.c, ctypes.addressof(self._nom), self.nx),
                     self.FN["nominals"])
            nom[:] = np.abs(np.ctypeslib.as_array(self._nom)[:self.nx])
        return self.rtol * nom

    def _indicators(self) -> np.ndarray:
        if self.nz:
            self._ok(self._get_z(self.c, self._za, self.nz), self.FN["get_z"])
        return self._zv

    # -- events -----------------------------------------------------------------------------
    def _iterate(self, t: float) -> tuple[bool, bool]:
        """The event iteration in Event Mode: (states changed, nominals changed); a
        terminate request raises _Stop(2)."""
        changed = nominals = False
        for _ in range(MAX_ITERATIONS):
            st, more, term, nom, val, defined, t_next = self._update()
            self._ok(st, self.FN["update"])
            self.iterations += 1
            changed, nominals = changed or val, nominals or nom
            self._next_time = t_next if defined else math.inf
            if term:
                self._terminated = t
                raise _Stop(2)
            if not more:
                return changed, nominals
        self._log(3, f"the event iteration at t = {t:.17g} did not settle in {MAX_ITERATIONS} "
                     "iterations")
        raise _Stop(3)

    def _event(self, t: float, kinds: tuple[str, ...], entered: bool = False) -> None:
        """An event at ``t``: Event Mode, the iteration, Continuous-Time Mode, CVode restarted
        from the states the FMU reports."""
        for k in kinds:
            self.events[k] += 1
        if not entered:
            self._ok(self._enter_event(self.c), self.FN["enter_event"])
        self.mode = "event"
        _, nominals = self._iterate(t)
        self._ok(self._enter_ct(self.c), self.FN["enter_ct"])
        self.mode = "ct"
        if nominals and self.atol is None:
            self.solver.set_tolerances(self.rtol, self._atol())
        self.solver.reinit(t, self._read_x())
        self._z_prev[:] = self._indicators()

    # -- the master's interface -------------------------------------------------------------
    def _enter_init_time(self, start: float) -> None:
        self._zero_stats()
        self._t = start
        self.mode = "init"

    def _after_exit_init(self) -> None:
        """After ExitInitializationMode (Event Mode): the initial event iteration, then
        Continuous-Time Mode and a new solver."""
        self.mode = "event"
        try:
            self._iterate(self._t)
            self._ok(self._enter_ct(self.c), self.FN["enter_ct"])
        except _Stop as stop:
            why = ("asked to terminate the simulation in its initial event iteration"
                   if stop.status == 2 else f"failed in its initial event iteration: "
                   f"{self.last_message()}")
            raise MdofError(f"{self.name} ({self.path.name}): the FMU {why}") from None
        self.mode = "ct"
        self.iterations = 0
        self.new_solver()

    def new_solver(self) -> None:
        """A new CVode at the current time and states (after initialization)."""
        if self.solver is not None:
            self.solver.free()
        self._views.clear()
        self.solver = Cvode(self.nx, self.nz, self._rhs, self._roots, self._t,
                            self._read_x().copy(), self.rtol, self._atol(), self.max_step)
        self._z_prev[:] = self._indicators()

    def _held(self, vrs: Any, n: int, buf: Any) -> tuple[np.ndarray, np.ndarray, bool]:
        plan = self._set_plans.get(id(vrs))
        if plan is None:
            view = np.ctypeslib.as_array(buf, (n,)) if n else np.zeros(0)
            discrete = any(int(vrs[i]) in self._discrete_in for i in range(n))
            plan = self._set_plans[id(vrs)] = (view, np.full(n, np.nan), discrete)
        return plan

    def set_real(self, c: Any, vrs: Any, n: int, buf: Any) -> int:
        """Set real inputs (the FMI version's own set, ``_set_real``), a changed discrete one
        after entering Event Mode (:meth:`_before_set`)."""
        view, last, discrete = self._held(vrs, n, buf)
        st = self._before_set(not np.array_equal(view, last), discrete)
        if st > 1:
            return st
        last[:] = view
        return self._set_real(c, vrs, n, buf)

    def _bind_me(self, flag: type) -> None:
        """Bind the ME calls both versions share (:data:`_SHARED`, and the derivatives), by
        their names in ``FN``; ``flag``: the C type of the version's Boolean."""
        dll, C, P, fn = self.fmu.dll, c_void_p, c_void_p, self.FN  # type: ignore[attr-defined]
        self._set_time = bind(dll, fn["set_time"], [C, c_double])
        self._set_x = bind(dll, fn["set_x"], [C, P, c_size_t])
        self._get_x = bind(dll, fn["get_x"], [C, P, c_size_t])
        self._get_dx = bind(dll, fn["get_dx"], [C, P, c_size_t])
        self._get_z = bind(dll, fn["get_z"], [C, P, c_size_t])
        self._nominals = bind(dll, fn["nominals"], [C, P, c_size_t])
        self._enter_event = bind(dll, fn["enter_event"], [C])
        self._enter_ct = bind(dll, fn["enter_ct"], [C])
        self._completed_fn = bind(dll, fn["completed"], [C, flag, P, P])
        self._flags = (flag(), flag())

    def _completed(self) -> tuple[int, bool, bool]:
        a, b = self._flags
        st = self._completed_fn(self.c, 1, byref(a), byref(b))
        return st, bool(a.value), bool(b.value)

    def _before_set(self, changed: bool, discrete: bool) -> int:
        """A set of inputs between steps: Event Mode first for a discrete input."""
        if self.mode != "ct" or not changed:
            return 0
        if discrete:
            st = self._enter_event(self.c)
            if st > 1:
                return st
            self.mode = "event"
            self._pending_event = True
        self._inputs_changed = True
        return 0

    def me_step(self, c: Any, t: float, h: float) -> int:
        """Integrate from ``t`` to ``t + h`` handling every event (module docstring)."""
        try:
            self._step(t, t + h, 1e-9 * h)
            return 0
        except _Stop as stop:
            return stop.status

    def _step(self, t: float, t_end: float, eps: float) -> None:
        solver = self.solver
        if self._pending_event:  # a discrete input was set: Event Mode was entered
            self._pending_event = self._inputs_changed = False
            self._event(t, ("input",), entered=True)
        elif self._inputs_changed:  # the held inputs jumped: restart, maybe an event
            self._inputs_changed = False
            if self.nz and np.any(np.signbit(self._indicators()[:self.nz])
                                  != np.signbit(self._z_prev[:self.nz])):
                self._event(t, ("input",))
            else:
                solver.reinit(t, self._read_x())
        while True:
            time_event = self._next_time <= t_end + eps
            t_stop = self._next_time if time_event and self._next_time < t_end - eps else t_end
            flag, tr = solver.advance(t_stop)
            if flag < 0:
                if self.divergence is None:
                    self._log(3, f"{solver.failure(flag)} at t = {tr:.17g}")
                raise _Stop(3)
            self._ok(self._set_time(self.c, tr), self.FN["set_time"])
            if self.nx:
                self._ok(self._set_x(self.c, solver.x_addr, self.nx), self.FN["set_x"])
            kinds = []
            if flag == CV_ROOT_RETURN:
                kinds.append("state")
            elif time_event:
                kinds.append("time")
            if self.needs_completed:
                st, enter, term = self._completed()
                self._ok(st, self.FN["completed"])
                if term:
                    self._terminated = tr
                    raise _Stop(2)
                if enter:
                    kinds.append("step")
            if kinds:
                self._event(tr, tuple(kinds))
            if (flag != CV_ROOT_RETURN and t_stop == t_end) or tr >= t_end - eps:
                break  # at the communication point (a root within eps of it included)
        self._t = t_end
        if self.nz:
            self._z_prev[:] = self._indicators()

    def terminated_at(self, t: float) -> float | None:
        """The time the FMU asked to terminate at (terminateSimulation), else None."""
        return self._terminated

    def solver_summary(self) -> dict[str, Any]:
        """The solver's settings and counters and the events per kind (summary.json)."""
        counters = self.solver.counters() if self.solver is not None else {}
        return {"interface": "ModelExchange", "solver": "CVode (BDF, dense Newton)",
                "rtol": self.rtol,
                "atol": self.atol if self.atol is not None else "rtol x state nominal",
                "max_step": self.max_step if math.isfinite(self.max_step) else None,
                "states": self.nx, "event_indicators": self.nz,
                "steps": counters.get("Steps", 0), "rhs_evaluations": counters.get("RhsEvals", 0),
                "root_evaluations": counters.get("GEvals", 0),
                "error_test_failures": counters.get("ErrTestFails", 0),
                "events": dict(self.events), "event_iterations": self.iterations}


class Me2(MeStepper, Instance2):
    """An FMI 2.0 Model Exchange instance."""

    V = 2
    FMPY = FMU2Model
    CALLS = {"get": "fmi2GetReal", "set": "fmi2SetReal",
             "step": "the model exchange step (CVode)"}
    FN = {**{k: f"fmi2{v}" for k, v in _SHARED.items()}, "update": "fmi2NewDiscreteStates",
          "get_dx": "fmi2GetDerivatives"}

    def __init__(self, name: str, archive: Archive) -> None:
        Instance2.__init__(self, name, archive)
        self._me_setup()

    def _bind(self, f: dict[str, Any]) -> None:
        self.get_real = f["fmi2GetReal"]
        self._raw_set = f["fmi2SetReal"]
        self._bind_me(c_int)
        self._new_discrete = bind(self.fmu.dll, self.FN["update"],
                                  [c_void_p, POINTER(fmi2EventInfo)])
        self._info = fmi2EventInfo()
        self.do_step = self.me_step

    def _set_real(self, c: Any, vrs: Any, n: int, buf: Any) -> int:
        return self._raw_set(c, vrs, n, buf)

    def _update(self) -> tuple:
        i = self._info
        st = self._new_discrete(self.c, byref(i))
        return (st, i.newDiscreteStatesNeeded, i.terminateSimulation,
                i.nominalsOfContinuousStatesChanged, i.valuesOfContinuousStatesChanged,
                i.nextEventTimeDefined, i.nextEventTime)


class Me3(MeStepper, Instance3):
    """An FMI 3.0 Model Exchange instance."""

    V = 3
    FMPY = FMU3Model
    CALLS = {"get": "fmi3GetFloat64", "set": "fmi3SetFloat64",
             "step": "the model exchange step (CVode)"}
    FN = {**{k: f"fmi3{v}" for k, v in _SHARED.items()}, "update": "fmi3UpdateDiscreteStates",
          "get_dx": "fmi3GetContinuousStateDerivatives"}

    def __init__(self, name: str, archive: Archive) -> None:
        Instance3.__init__(self, name, archive)
        self._me_setup()

    def _instantiate(self, raw: Any) -> None:
        self.call("fmi3InstantiateModelExchange", lambda: raw.instantiate(
            loggingOn=True, logMessage=lambda env, st, cat, msg: self._log(st, msg)))

    def _bind(self, f: dict[str, Any]) -> None:
        self._get, self._set = f["fmi3GetFloat64"], f["fmi3SetFloat64"]
        self._bind_me(c_bool)
        self._update_fn = bind(self.fmu.dll, self.FN["update"], [c_void_p] * 7)
        self._b = [c_bool() for _ in range(5)]
        self._tn = c_double()
        self._ev_refs = (*[byref(b) for b in self._b], byref(self._tn))

    def _set_real(self, c: Any, vrs: Any, n: int, buf: Any) -> int:
        return Instance3.set_real(self, c, vrs, n, buf)

    def do_step(self, c: Any, t: float, h: float) -> int:
        return self.me_step(c, t, h)

    def _update(self) -> tuple:
        st = self._update_fn(self.c, *self._ev_refs)
        b = self._b
        return (st, b[0].value, b[1].value, b[2].value, b[3].value, b[4].value, self._tn.value)




def _discrete_set(inst: MeStepper, kind: str, io: tuple) -> tuple:
    """A typed (Integer, Boolean, String, ...) set: always discrete, so Event Mode first."""
    if kind != "set":
        return io
    call, c, vrs, n, buf, view = io
    last: list[Any] = [None]

    def wrapped(c_, vrs_, n_, buf_):
        now = view.tolist()
        st = inst._before_set(now != last[0], True)
        if st > 1:
            return st
        last[0] = now
        return call(c_, vrs_, n_, buf_)

    wrapped.fmi_name = call.fmi_name
    return wrapped, c, vrs, n, buf, view
