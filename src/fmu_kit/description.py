"""A core's description: its equations at given parameters and step h as a small block graph.

A :class:`Description` is the contract between the Python cores, the closed-loop analysis and a
generic native runtime: discrete matrices and a few nonlinear elements, wired by named scalar
signals. The core's input and output ports are signals by their port names. No FMI code here.

Blocks (``docs/native.md``, "The description format"):

* :class:`Lti`: x+ = A x + B u, y = C x + D u at the step h (nx = 0: a static gain);
* :class:`Clamp`: y = min(max(u, lo), hi) elementwise;
* :class:`Table`: a source, linear interpolation of a record, 0 outside it;
* :class:`Sequence`: a source, one row of pre-drawn values per communication step;
* :class:`DelayLine`: y_k = u_(k-n);
* :class:`Trip`: |u| > threshold at a step asks the host to stop;
* :class:`Sampled`: an inner graph (Lti and Clamp blocks) run at its own sample instants
  (:mod:`fmu_kit.sampling`), outputs held in between.

Evaluation at communication point t_k (index k from the description's start), inputs u_k:

1. *outputs*: the blocks in a topological order of their direct feedthrough (an Lti with D = 0,
   a Table, a Sequence and a DelayLine need no input; a Clamp, an Lti with D != 0 and a Sampled
   block do): every signal at t_k. The core's outputs are read here, as often as the host asks.
2. *advance* over [t_k, t_k + h), with every signal at its t_k value held: first every Trip
   (one beyond its threshold raises :class:`TripError`, nothing is updated), then every Lti
   state x+ = A x + B u, every DelayLine shifts in its input, and every Sampled block processes
   each of its instants in [t_k, t_k + h): inner outputs, then inner state update, the held
   output set to the inner outputs.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .sampling import TOL, SampleClock
from .terminate import Terminate


class NotDescribable(Exception):
    """A core uses an element the description format cannot express (never approximated)."""

    def __init__(self, model: str, element: str) -> None:
        super().__init__(f"{model}: cannot be described: {element}")
        self.model, self.element = model, element


class TripError(Terminate):
    """A :class:`Trip` fired: the host is asked to stop (a request to terminate, as the core's)."""


@dataclass(eq=False)
class Lti:
    """Discrete state space at the description's step: x+ = A x + B u, y = C x + D u.

    Parameters
    ----------
    name : str
    inputs, outputs : list of str
        Signal names of u and y.
    A, B, C, D : arrays
        (nx, nx), (nx, nu), (ny, nx), (ny, nu); nx may be 0 (a static gain y = D u).
    x0 : array
        (nx,) initial state.
    """

    name: str
    inputs: list[str]
    outputs: list[str]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray

    def __post_init__(self) -> None:
        nu, ny = len(self.inputs), len(self.outputs)
        self.x0 = np.array(self.x0, dtype=np.float64).reshape(-1)
        nx = self.x0.size
        self.A = np.array(self.A, dtype=np.float64).reshape(nx, nx)
        self.B = np.array(self.B, dtype=np.float64).reshape(nx, nu)
        self.C = np.array(self.C, dtype=np.float64).reshape(ny, nx)
        self.D = np.array(self.D, dtype=np.float64).reshape(ny, nu)

    @classmethod
    def gain(cls, name: str, inputs: list[str], outputs: list[str], D: np.ndarray) -> Lti:
        """A static gain y = D u (nx = 0)."""
        return cls(name, inputs, outputs, np.zeros((0, 0)), np.zeros((0, len(inputs))),
                   np.zeros((len(outputs), 0)), D, np.zeros(0))

    @property
    def feedthrough(self) -> bool:
        return bool(np.any(self.D != 0))


@dataclass(eq=False)
class Clamp:
    """y = min(max(u, lo), hi) elementwise; +-inf: no limit."""

    name: str
    inputs: list[str]
    outputs: list[str]
    lo: np.ndarray
    hi: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.inputs)
        self.lo = np.broadcast_to(np.asarray(self.lo, dtype=np.float64), (n,)).copy()
        self.hi = np.broadcast_to(np.asarray(self.hi, dtype=np.float64), (n,)).copy()

    feedthrough = True


@dataclass(eq=False)
class Table:
    """y(t) = linear interpolation of (time_scale t_i, scale v_i) at t; 0 outside
    [time_scale t_0, time_scale t_N]; at a breakpoint exactly its value.

    ``t`` is the host's time (not relative to the start), as GroundMotion's record. The runtime
    multiplies the breakpoints and values by the two scales once, at initialization.
    """

    name: str
    output: str
    times: np.ndarray
    values: np.ndarray
    scale: float = 1.0
    time_scale: float = 1.0

    def __post_init__(self) -> None:
        self.times = np.array(self.times, dtype=np.float64).reshape(-1)
        self.values = np.array(self.values, dtype=np.float64).reshape(-1)
        if self.times.size < 2 or self.times.size != self.values.size:
            raise ValueError(f"Table {self.name}: needs >= 2 (t, v) pairs of equal count")

    @property
    def outputs(self) -> list[str]:
        return [self.output]

    inputs: list[str] = field(default_factory=list, init=False)
    feedthrough = False


@dataclass(eq=False)
class Sequence:
    """y_k = scale * values[k] at communication step k (k = 0 at the description's start).

    Evaluating step k >= len(values) is an error: the sequence covers ``len(values) - 1``
    steps (outputs at t_0 .. t_N).
    """

    name: str
    outputs: list[str]
    values: np.ndarray
    scale: np.ndarray

    def __post_init__(self) -> None:
        self.values = np.array(self.values, dtype=np.float64).reshape(-1, len(self.outputs))
        self.scale = np.broadcast_to(np.asarray(self.scale, dtype=np.float64),
                                     (len(self.outputs),)).copy()

    inputs: list[str] = field(default_factory=list, init=False)
    feedthrough = False


@dataclass(eq=False)
class DelayLine:
    """y_k = u_(k-n), n >= 1; before that the initial contents ``init`` (oldest first)."""

    name: str
    input: str
    output: str
    n: int
    init: np.ndarray

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError(f"DelayLine {self.name}: n must be >= 1, got {self.n}")
        self.init = np.broadcast_to(np.asarray(self.init, dtype=np.float64), (self.n,)).copy()

    @property
    def inputs(self) -> list[str]:
        return [self.input]

    @property
    def outputs(self) -> list[str]:
        return [self.output]

    feedthrough = False


@dataclass(eq=False)
class Trip:
    """|u| > threshold when a step starts: the host is asked to stop (the step fails)."""

    name: str
    input: str
    threshold: float
    message: str = "limit exceeded"

    @property
    def inputs(self) -> list[str]:
        return [self.input]

    outputs: list[str] = field(default_factory=list, init=False)
    feedthrough = False


@dataclass(eq=False)
class Sampled:
    """A clocked subsystem: ``blocks`` (Lti, Clamp; an Lti steps once per sample) evaluated at
    start + j period (:mod:`fmu_kit.sampling`), outputs held in between (``y0`` before the
    first sample). period 0: at every communication point.
    """

    name: str
    inputs: list[str]
    outputs: list[str]
    blocks: list[Lti | Clamp]
    period: float
    start: float
    y0: np.ndarray

    def __post_init__(self) -> None:
        self.y0 = np.broadcast_to(np.asarray(self.y0, dtype=np.float64),
                                  (len(self.outputs),)).copy()
        for b in self.blocks:
            if not isinstance(b, Lti | Clamp):
                raise ValueError(f"Sampled {self.name}: only Lti and Clamp blocks inside, got "
                                 f"{type(b).__name__} {b.name}")

    feedthrough = True


Block = Lti | Clamp | Table | Sequence | DelayLine | Trip | Sampled


@dataclass(eq=False)
class Description:
    """A core at its parameters and step ``h``: a block graph between its ports.

    Attributes
    ----------
    model : str
        The core's MODEL.
    h : float
        Communication step the matrices are computed for.
    start : float
        Time of step k = 0 (the core's time when described).
    inputs, outputs : list of str
        The core's input and output ports, in port order.
    blocks : list of Block
    tunable : dict
        Parameter -> the block field(s) it sets directly (tunable in a runtime); every other
        parameter is baked into the matrices at describe time.
    nonlinear : str
        Empty for a core whose equations these are; else what the blocks stand for instead
        (e.g. a nonlinear core's small-signal linearization at its initial stiffness).
    """

    model: str
    h: float
    start: float
    inputs: list[str]
    outputs: list[str]
    blocks: list[Block]
    tunable: dict[str, str] = field(default_factory=dict)
    nonlinear: str = ""

    def __post_init__(self) -> None:
        _order(self.blocks, self.inputs, self.model)
        produced = set(self.inputs) | {s for b in self.blocks for s in b.outputs}
        missing = [o for o in self.outputs if o not in produced]
        if missing:
            raise ValueError(f"{self.model}: outputs {missing} are produced by no block")

    def block(self, name: str) -> Block:
        """The block called ``name``."""
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(f"{self.model}: no block {name!r}")

    @property
    def small_signal(self) -> bool:
        """True if a Trip or a Clamp with a finite bound exists or the core is nonlinear (a
        linearization then holds for small signals only)."""
        def limits(b: Any) -> bool:
            if isinstance(b, Clamp):
                return bool(np.isfinite(b.lo).any() or np.isfinite(b.hi).any())
            return isinstance(b, Trip) or (isinstance(b, Sampled) and any(map(limits, b.blocks)))

        return bool(self.nonlinear) or any(limits(b) for b in self.blocks)


def _order(blocks: list, inputs: list[str], where: str) -> list:
    """Blocks in an order in which every feedthrough block follows the producers of its
    inputs; raises on a signal produced twice, an unknown signal or an algebraic loop."""
    producer: dict[str, Any] = {s: None for s in inputs}
    for b in blocks:
        for s in b.outputs:
            if s in producer:
                raise ValueError(f"{where}: signal {s!r} is produced twice")
            producer[s] = b
    for b in blocks:
        for s in b.inputs:
            if s not in producer:
                raise ValueError(f"{where}: block {b.name} reads {s!r}, which nothing produces")
    done: list = []
    seen: set[int] = set()
    active: set[int] = set()

    def visit(b: Any) -> None:
        if id(b) in seen:
            return
        if id(b) in active:
            raise ValueError(f"{where}: algebraic loop through block {b.name}")
        active.add(id(b))
        if b.feedthrough:
            for s in b.inputs:
                if producer[s] is not None:
                    visit(producer[s])
        active.discard(id(b))
        seen.add(id(b))
        done.append(b)

    for b in blocks:
        visit(b)
    return done


class _Graph:
    """State and evaluation of one block list (the top level, or a Sampled block's inside)."""

    def __init__(self, blocks: list, inputs: list[str], where: str, t: float) -> None:
        self.where = where
        self.order = _order(blocks, inputs, where)
        self.x: dict[str, np.ndarray] = {}
        self.cd: dict[str, np.ndarray] = {}
        self.ab: dict[str, np.ndarray] = {}
        self.buf: dict[str, deque[float]] = {}
        self.tables: dict[str, tuple[list[float], list[float]]] = {}
        self.sub: dict[str, _Graph] = {}
        self.clock: dict[str, SampleClock] = {}
        self.held: dict[str, np.ndarray] = {}
        for b in self.order:
            if isinstance(b, Lti):
                self.x[b.name] = b.x0.copy()
                self.cd[b.name] = np.hstack([b.C, b.D])
                self.ab[b.name] = np.hstack([b.A, b.B])
            elif isinstance(b, DelayLine):
                self.buf[b.name] = deque(float(v) for v in b.init)
            elif isinstance(b, Table):
                tl = (b.times * float(b.time_scale)).tolist()
                self.tables[b.name] = (tl, (b.values * float(b.scale)).tolist())
            elif isinstance(b, Sampled):
                self.sub[b.name] = _Graph(b.blocks, b.inputs, f"{where}/{b.name}", t)
                self.clock[b.name] = SampleClock(b.start, b.period, t)
                self.held[b.name] = b.y0.copy()

    # -- one evaluation --------------------------------------------------------------------
    def signals(self, sig: dict[str, float], t: float, k: int, linear: bool = False,
                ext: dict[str, float] | None = None,
                due: dict[str, bool] | None = None) -> dict[str, float]:
        """Every signal at (t, k), given the input signals in ``sig`` (updated in place).

        ``linear``: clamps pass through, sources read ``ext``, Sampled blocks sample when
        ``due[name]`` (the linearization's phase)."""
        for b in self.order:
            if isinstance(b, Lti):
                xu = np.concatenate((self.x[b.name], [sig[s] for s in b.inputs]))
                y = self.cd[b.name] @ xu
            elif isinstance(b, Clamp):
                v = np.array([sig[s] for s in b.inputs])
                y = v if linear else np.minimum(np.maximum(v, b.lo), b.hi)
            elif isinstance(b, Table):
                y = [ext[b.output] if linear else _interp(*self.tables[b.name], t)]
            elif isinstance(b, Sequence):
                if linear:
                    y = [ext[s] for s in b.outputs]
                else:
                    if k >= b.values.shape[0]:
                        raise IndexError(
                            f"{self.where}: Sequence {b.name} holds {b.values.shape[0]} "
                            f"communication points (steps 0..{b.values.shape[0] - 1}); step {k} "
                            f"at t = {t:.9g} s is past its end: describe with a stop time beyond it")
                    y = b.scale * b.values[k]
            elif isinstance(b, DelayLine):
                y = [self.buf[b.name][0]]
            elif isinstance(b, Sampled):
                now = due[b.name] if linear else self.clock[b.name].due(t)
                if now:
                    inner = self.sub[b.name]
                    s = inner.signals({n: sig[n] for n in b.inputs}, t, k, linear, ext)
                    y = [s[n] for n in b.outputs]
                else:
                    y = self.held[b.name]
            else:  # Trip
                continue
            for s, v in zip(b.outputs, y, strict=True):
                sig[s] = float(v)
        return sig

    def update(self, sig: dict[str, float], t: float, h: float, linear: bool = False,
               ext: dict[str, float] | None = None, due: dict[str, bool] | None = None) -> None:
        """Advance every state over [t, t + h) with the signals ``sig`` (at t) held."""
        if not linear:
            for b in self.order:
                if isinstance(b, Trip) and abs(sig[b.input]) > b.threshold:
                    raise TripError(f"{self.where}: {b.name}: |{b.input}| = "
                                    f"{abs(sig[b.input]):.6g} > {b.threshold:g} at "
                                    f"t = {t:.6g} s: {b.message}")
        for b in self.order:
            if isinstance(b, Lti):
                if b.x0.size:
                    xu = np.concatenate((self.x[b.name], [sig[s] for s in b.inputs]))
                    self.x[b.name] = self.ab[b.name] @ xu
            elif isinstance(b, DelayLine):
                self.buf[b.name].append(sig[b.input])
                self.buf[b.name].popleft()
            elif isinstance(b, Sampled):
                n = (1 if due[b.name] else 0) if linear else self.clock[b.name].take(t, h)
                inner = self.sub[b.name]
                held = {s: sig[s] for s in b.inputs}
                for _ in range(n):
                    s = inner.signals(dict(held), t, 0, linear, ext)
                    inner.update(s, t, h, linear, ext)
                    self.held[b.name] = np.array([s[o] for o in b.outputs])

    # -- the state as one vector (linearization) -------------------------------------------
    def state_names(self, hold: dict[str, bool]) -> list[str]:
        """Names of the entries of :meth:`get_state`; ``hold[name]``: include that Sampled
        block's held outputs (periodic sampling)."""
        out: list[str] = []
        for b in self.order:
            if isinstance(b, Lti):
                out += [f"{b.name}.x[{i + 1}]" for i in range(b.x0.size)]
            elif isinstance(b, DelayLine):
                out += [f"{b.name}.u[k-{b.n - i}]" for i in range(b.n)]
            elif isinstance(b, Sampled):
                out += [f"{b.name}/{n}" for n in self.sub[b.name].state_names({})]
                if hold.get(b.name):
                    out += [f"{b.name}.held[{o}]" for o in b.outputs]
        return out

    def get_state(self, hold: dict[str, bool]) -> np.ndarray:
        parts: list[Any] = []
        for b in self.order:
            if isinstance(b, Lti):
                parts.append(self.x[b.name])
            elif isinstance(b, DelayLine):
                parts.append(list(self.buf[b.name]))
            elif isinstance(b, Sampled):
                parts.append(self.sub[b.name].get_state({}))
                if hold.get(b.name):
                    parts.append(self.held[b.name])
        return np.concatenate([np.asarray(p, dtype=float) for p in parts]) if parts else \
            np.zeros(0)

    def set_state(self, v: np.ndarray, hold: dict[str, bool]) -> None:
        i = 0
        for b in self.order:
            if isinstance(b, Lti):
                n = b.x0.size
                self.x[b.name] = np.array(v[i:i + n])
                i += n
            elif isinstance(b, DelayLine):
                self.buf[b.name] = deque(float(a) for a in v[i:i + b.n])
                i += b.n
            elif isinstance(b, Sampled):
                sub = self.sub[b.name]
                n = len(sub.state_names({}))
                sub.set_state(v[i:i + n], {})
                i += n
                if hold.get(b.name):
                    m = len(b.outputs)
                    self.held[b.name] = np.array(v[i:i + m])
                    i += m


def _interp(tl: list[float], vl: list[float], t: float) -> float:
    """GroundMotion's interpolation: linear between breakpoints, exact at one, 0 outside."""
    if not tl[0] <= t <= tl[-1]:
        return 0.0
    i = max(bisect.bisect_left(tl, t) - 1, 0)
    if t == tl[i + 1]:
        return vl[i + 1]
    w = (t - tl[i]) / (tl[i + 1] - tl[i])
    return vl[i] + w * (vl[i + 1] - vl[i])


class Runner:
    """Executes a :class:`Description` with a core's protocol (outputs(u), advance(t, h, u)),
    exactly as the native runtime does (the order of the module docstring).

    Parameters
    ----------
    desc : Description
    start_time : float, optional
        Time of step 0 (default ``desc.start``).
    """

    def __init__(self, desc: Description, start_time: float | None = None) -> None:
        self.desc = desc
        self.t = float(desc.start if start_time is None else start_time)
        self.t0 = self.t
        self.k = 0
        self.graph = _Graph(desc.blocks, desc.inputs, desc.model, self.t)
        self.input_names, self.output_names = list(desc.inputs), list(desc.outputs)

    def _signals(self, t: float, u: np.ndarray) -> dict[str, float]:
        sig = {n: float(v) for n, v in zip(self.desc.inputs, np.asarray(u, dtype=float),
                                           strict=True)}
        return self.graph.signals(sig, t, self.k)

    def outputs(self, u: np.ndarray) -> np.ndarray:
        """Outputs at the current time for inputs ``u`` (step 1 of the evaluation order)."""
        sig = self._signals(self.t, u)
        return np.array([sig[n] for n in self.desc.outputs])

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance from ``t`` over ``h`` (the description's step) with ``u`` held."""
        if abs(h - self.desc.h) > TOL * self.desc.h:
            raise ValueError(f"{self.desc.model}: described for the step {self.desc.h} s, "
                             f"stepped with {h} s")
        self.graph.update(self._signals(t, u), t, h)

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """:meth:`advance`, then the time is t + h and the step index k + 1."""
        self.advance(t, h, u)
        self.t = t + h
        self.k += 1

    def simulate(self, u: np.ndarray, h: float | None = None) -> np.ndarray:
        """As :meth:`fmu_kit.ports.Core.simulate`: ``u[k]`` held on step k; row k is y(t_k)."""
        h = self.desc.h if h is None else h
        u = np.atleast_2d(np.asarray(u, dtype=float))
        n = u.shape[0]
        y = np.empty((n + 1, len(self.desc.outputs)))
        t0 = self.t
        for k in range(n):
            y[k] = self.outputs(u[k])
            self.step(t0 + k * h, h, u[k])
        y[n] = self.outputs(u[n - 1])
        return y


def simulate_description(desc: Description, u: np.ndarray, h: float | None = None,
                         start_time: float | None = None) -> np.ndarray:
    """Run a description alone, as :meth:`fmu_kit.ports.Core.simulate` runs its core.

    Parameters
    ----------
    desc : Description
    u : (n, nu) array
        Input held over step k.
    h : float, optional
        Must be ``desc.h`` (default).
    start_time : float, optional
        Default ``desc.start``.

    Returns
    -------
    (n + 1, ny) array
        Row k: the outputs at t_k (the last row with the last input again).
    """
    return Runner(desc, start_time).simulate(u, h)


@dataclass(eq=False)
class StateSpace:
    """One discrete LTI x+ = A x + B w, y = C x + D w at step h, w = [inputs, exogenous].

    Attributes
    ----------
    states, inputs, exogenous, outputs : list of str
        ``inputs``: the core's input ports then the sources (Table, Sequence outputs) named in
        ``exogenous``.
    small_signal : bool
        Clamps were taken as inactive and trips ignored.
    phase : int
        Index of this piece in a period of ``period_steps`` steps (0: the step of a sample).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    h: float
    states: list[str]
    inputs: list[str]
    exogenous: list[str]
    outputs: list[str]
    small_signal: bool
    phase: int = 0
    period_steps: int = 1


def _period_steps(desc: Description) -> dict[str, int]:
    out: dict[str, int] = {}
    for b in desc.blocks:
        if isinstance(b, Sampled):
            if b.period == 0:
                out[b.name] = 1
                continue
            m = round(b.period / desc.h)
            off = (b.start - desc.start) / desc.h
            if m < 1 or abs(m * desc.h - b.period) > TOL * b.period:
                raise NotDescribable(desc.model, f"as one periodic LTI: sample period {b.period} "
                                     f"s of {b.name} is not a multiple of the step {desc.h} s")
            if abs(off - round(off)) > TOL * max(1.0, abs(off)) or round(off) % m:
                raise NotDescribable(desc.model, f"as one periodic LTI: the samples of {b.name} "
                                     "do not fall on the step grid at the start")
            out[b.name] = m
    return out


def linearize_periodic(desc: Description) -> list[StateSpace]:
    """The description as a periodic discrete LTI: one :class:`StateSpace` per step of a period.

    Clamps are taken as inactive and trips ignored (``small_signal``); Table and Sequence
    outputs become exogenous inputs. A Sampled block with T = 0 or T = h is expanded exactly
    into the step (no held state). With T = m h, m > 1, the system is m-periodic: piece i
    maps (x_k, w_k) to (x_(k+1), y_k) at steps k = i mod m after the start; the held outputs
    are states; piece 0 is the step that samples (inner update, held output set); the others
    hold. The period is the least common multiple of all m (one piece when every m is 1).
    An analysis composes the pieces of all components step by step and lifts the product over
    the period (:func:`lift`). A T that is not a multiple of h raises :class:`NotDescribable`.
    """
    steps = _period_steps(desc)
    period = math.lcm(*steps.values()) if steps else 1
    hold = {name: m > 1 for name, m in steps.items()}
    exo = [s for b in desc.blocks if isinstance(b, Table | Sequence) for s in b.outputs]
    g = _Graph(desc.blocks, desc.inputs, desc.model, desc.start)
    names = g.state_names(hold)
    nx, nu, ny = len(names), len(desc.inputs), len(desc.outputs)
    pieces = []
    for phase in range(period):
        due = {name: phase % m == 0 for name, m in steps.items()}
        a, b = np.zeros((nx, nx)), np.zeros((nx, nu + len(exo)))
        c, d = np.zeros((ny, nx)), np.zeros((ny, nu + len(exo)))
        for j in range(nx + nu + len(exo)):
            v = np.zeros(nx + nu + len(exo))
            v[j] = 1.0
            g.set_state(v[:nx], hold)
            sig = dict(zip(desc.inputs, v[nx:nx + nu], strict=True))
            ext = dict(zip(exo, v[nx + nu:], strict=True))
            sig = g.signals(sig, desc.start, 0, True, ext, due)
            y = [sig[o] for o in desc.outputs]
            g.update(sig, desc.start, desc.h, True, ext, due)
            xn = g.get_state(hold)
            if j < nx:
                a[:, j], c[:, j] = xn, y
            else:
                b[:, j - nx], d[:, j - nx] = xn, y
        pieces.append(StateSpace(a, b, c, d, desc.h, names, list(desc.inputs) + exo, exo,
                                 list(desc.outputs), desc.small_signal, phase, period))
    return pieces


def linearize(desc: Description) -> StateSpace:
    """The description as one discrete LTI at step h (see :func:`linearize_periodic`).

    Raises
    ------
    NotDescribable
        When a sample period is a multiple m > 1 of h (the system is periodic: use
        :func:`linearize_periodic` and :func:`lift`) or not a multiple at all.
    """
    pieces = linearize_periodic(desc)
    if len(pieces) > 1:
        raise NotDescribable(desc.model, f"as one time-invariant LTI: it is {len(pieces)}-periodic "
                             "(a sample period of several steps); use linearize_periodic()")
    return pieces[0]


def lift(pieces: list[StateSpace]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The lifted map over one period of m pieces: x_(k+m) = A x_k + B W, Y = C x_k + D W with
    W = [w_k; ..; w_(k+m-1)] and Y = [y_k; ..; y_(k+m-1)] stacked (k a multiple of m)."""
    m = len(pieces)
    nx = pieces[0].A.shape[0]
    nw, ny = pieces[0].B.shape[1], pieces[0].C.shape[0]
    a = np.eye(nx)
    b = np.zeros((nx, m * nw))
    c = np.zeros((m * ny, nx))
    d = np.zeros((m * ny, m * nw))
    for i, p in enumerate(pieces):
        c[i * ny:(i + 1) * ny] = p.C @ a
        d[i * ny:(i + 1) * ny] = p.C @ b
        d[i * ny:(i + 1) * ny, i * nw:(i + 1) * nw] += p.D
        b = p.A @ b
        b[:, i * nw:(i + 1) * nw] += p.B
        a = p.A @ a
    return a, b, c, d


@dataclass(eq=False)
class Continuous:
    """A core's continuous linear system before its ZOH: x' = A x + B u, y = C x + D u.

    What a Model Exchange export executes (``docs/native.md``, "Model Exchange"): the host's
    solver integrates it. ``states`` names the states, ``x0`` is their value when described,
    ``nominal`` their typical magnitude (the solver's absolute tolerance scales with it).
    """

    model: str
    inputs: list[str]
    outputs: list[str]
    states: list[str]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    nominal: np.ndarray
    units: dict[str, str] = field(default_factory=dict)  # state -> unit

    def __post_init__(self) -> None:
        nx, nu, ny = len(self.states), len(self.inputs), len(self.outputs)
        for name, m, shape in (("A", self.A, (nx, nx)), ("B", self.B, (nx, nu)),
                               ("C", self.C, (ny, nx)), ("D", self.D, (ny, nu))):
            if np.shape(m) != shape:
                raise ValueError(f"{self.model}: {name} is {np.shape(m)}, expected {shape}")

    def zoh(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd) of the step h with the inputs held (the exact discretization)."""
        from .lti import zoh

        return zoh(self.A, self.B, h)
