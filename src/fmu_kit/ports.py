"""Port declarations and the core protocol shared by every component.

A component declares its ports once, as a list of :class:`Port`. The same list drives the
pure-numpy core (parameter defaults, input/output vectors), the FMU adapter
(:mod:`fmu_kit.fmi2_slave`) and the modelDescription writer (:mod:`orchestrator.export.fmi2`).
Nothing here imports FMI code.

Co-simulation semantics of a core (the same as an FMI 2 co-simulation slave):

* ``outputs(u)`` gives the outputs at the current time for the current state and the inputs
  ``u`` (only outputs listed in a port's ``depends`` use ``u``: direct feedthrough);
* ``advance(t, h, u)`` integrates the state from ``t`` to ``t + h`` with ``u`` held constant
  (zero-order hold).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

if TYPE_CHECKING:
    from .description import Description

CAUSALITIES = ("parameter", "calculatedParameter", "input", "output")




@dataclass(frozen=True)
class Port:
    """One scalar FMU variable.

    Parameters
    ----------
    name : str
        FMI name, e.g. ``"K[1,2]"`` or ``"x[3]"``.
    causality : str
        One of ``parameter``, ``calculatedParameter``, ``input``, ``output``.
    unit : str
        SI unit name (a key of :data:`fmu_kit.units.UNITS`), ``""`` if dimensionless.
    description : str
        Human-readable description (every variable has one).
    start : float | int | str | bool
        Default (parameters, inputs) or nominal initial value (outputs).
    type : str
        ``Real``, ``Integer``, ``Boolean`` or ``String``.
    depends : tuple[str, ...]
        For outputs: the inputs it depends on directly (direct feedthrough).
    min, max : float or None
        The physical range of a Real or Integer value, both ends included (None: unbounded
        on that side): FMI ``min`` / ``max`` in every modelDescription, and a value outside
        it is refused where it is set (:meth:`range_error`; docs/models.md, "Ranges").
    """

    name: str
    causality: str
    unit: str
    description: str
    start: Any = 0.0
    type: str = "Real"
    depends: tuple[str, ...] = field(default_factory=tuple)
    min: float | None = None
    max: float | None = None

    def __post_init__(self) -> None:
        if self.causality not in CAUSALITIES:
            raise ValueError(f"port {self.name}: unknown causality {self.causality!r}")
        if self.bounded and self.type not in ("Real", "Integer"):
            raise ValueError(f"port {self.name}: a {self.type} has no range")
        if self.min is not None and self.max is not None and not self.min < self.max:
            raise ValueError(f"port {self.name}: min {self.min!r} is not below max {self.max!r}")
        if self.causality in ("parameter", "input") and self.range_error(self.start):
            raise ValueError(f"port {self.name}: its start {self.range_error(self.start)}")

    @property
    def bounded(self) -> bool:
        """True if the port declares a min or a max."""
        return self.min is not None or self.max is not None

    def range_text(self) -> str:
        """``[1e-06, 0.1] m2``, ``[0, inf)``: the range as the refusals write it."""
        def shown(v: float) -> str:
            return str(int(v)) if self.type == "Integer" else f"{v:g}"

        lo = "(-inf" if self.min is None else f"[{shown(self.min)}"
        hi = "inf)" if self.max is None else f"{shown(self.max)}]"
        return f"{lo}, {hi}" + (f" {self.unit}" if self.unit and self.unit != "1" else "")

    def range_error(self, value: Any) -> str | None:
        """The one-line refusal of ``value`` if it is a number outside the range (NaN
        included), else None (a value of another type is the core's to judge)."""
        if not self.bounded or isinstance(value, bool) or not isinstance(value, numbers.Real):
            return None
        lo = -math.inf if self.min is None else self.min
        hi = math.inf if self.max is None else self.max
        if lo <= value <= hi:
            return None
        return f"{self.name} = {_py(value)!r} is outside its range {self.range_text()}"


def vector_ports(
    base: str, n: int, causality: str, unit: str, description: str, start: Any = 0.0, **kw: Any
) -> list[Port]:
    """Ports ``base[1]`` .. ``base[n]``; ``{i}`` in ``description`` is the 1-based index."""
    start_list = list(np.broadcast_to(np.asarray(start, dtype=object), (n,)))
    return [
        Port(f"{base}[{i}]", causality, unit, description.format(i=i), _py(start_list[i - 1]), **kw)
        for i in range(1, n + 1)
    ]


def matrix_ports(base: str, value: np.ndarray, unit: str, description: str,
                 diagonal: tuple[float | None, float | None] = (None, None),
                 off: tuple[float | None, float | None] = (None, None)) -> list[Port]:
    """Parameter ports ``base[i,j]`` (1-based) with defaults from ``value``; ``diagonal`` and
    ``off``: the (min, max) of the diagonal and of the other entries."""
    value = np.asarray(value, dtype=float)
    return [
        Port(f"{base}[{i + 1},{j + 1}]", "parameter", unit, f"{description}, entry ({i + 1},{j + 1})",
             float(value[i, j]), min=(diagonal if i == j else off)[0],
             max=(diagonal if i == j else off)[1])
        for i in range(value.shape[0])
        for j in range(value.shape[1])
    ]


def matrix_from(params: dict[str, Any], base: str, shape: tuple[int, int]) -> np.ndarray:
    """Assemble the matrix ``base[i,j]`` from a flat parameter dictionary."""
    out = np.empty(shape)
    for i in range(shape[0]):
        for j in range(shape[1]):
            out[i, j] = float(params[f"{base}[{i + 1},{j + 1}]"])
    return out


def vector_from(params: dict[str, Any], base: str, n: int) -> np.ndarray:
    """Assemble the vector ``base[1..n]`` from a flat parameter dictionary."""
    return np.array([float(params[f"{base}[{i}]"]) for i in range(1, n + 1)])


def check_ranges(ports: list[Port], values: dict[str, Any]) -> None:
    """ValueError, in one line, for the first of ``values`` (by port name) outside its port's
    range."""
    by_name = {p.name: p for p in ports}
    for name, value in values.items():
        p = by_name.get(name)
        msg = p.range_error(value) if p is not None else None
        if msg:
            raise ValueError(msg)


def _py(v: Any) -> Any:
    """numpy scalar -> plain Python scalar."""
    return v.item() if isinstance(v, np.generic) else v


class Core:
    """Base class of every component core.

    Subclasses set :attr:`MODEL` and :attr:`DESCRIPTION` and implement :meth:`ports`,
    :meth:`setup`, :meth:`outputs` and :meth:`advance`. Parameters arrive as a flat dictionary
    keyed by port name; unknown names are an error.
    """

    MODEL: ClassVar[str] = ""
    DESCRIPTION: ClassVar[str] = ""
    #: Default experiment (start, stop, step) written to the modelDescription.
    DEFAULT_EXPERIMENT: ClassVar[tuple[float, float, float]] = (0.0, 10.0, 0.001)
    #: The FMU state is the deep-copied core (canGetAndSetFMUstate); False for a core whose
    #: state lives outside it.
    FMU_STATE: ClassVar[bool] = True
    #: Distributions the core needs in the host's Python besides numpy and scipy.
    REQUIRES: ClassVar[tuple[str, ...]] = ()
    #: Why ``mdof build --native`` must refuse the core ("" if it can be exported).
    NOT_NATIVE: ClassVar[str] = ""

    @classmethod
    def missing_requirements(cls) -> list[str]:
        """The distributions of :attr:`REQUIRES` this Python cannot import."""
        from importlib.util import find_spec

        def found(name: str) -> bool:
            try:
                return find_spec(name.replace("-", "_")) is not None
            except (ImportError, ValueError):
                return False

        return [r for r in cls.REQUIRES if not found(r)]

    def __init_subclass__(cls, **kw: Any) -> None:
        """A subclass's :meth:`ports` is computed once per class (it is constant: a classmethod
        of no argument, frozen Ports), and each call returns a fresh list of them."""
        super().__init_subclass__(**kw)
        own = cls.__dict__.get("ports")
        if isinstance(own, classmethod):
            fn = own.__func__
            cache: dict[type, tuple[Port, ...]] = {}

            def ports(c: type) -> list[Port]:
                if c not in cache:
                    cache[c] = tuple(fn(c))
                return list(cache[c])

            ports.__doc__, ports.__name__, ports.__qualname__ = \
                fn.__doc__, fn.__name__, fn.__qualname__
            cls.ports = classmethod(ports)  # type: ignore[method-assign]

    def __init__(self, params: dict[str, Any] | None = None, start_time: float = 0.0) -> None:
        ports = self.ports()
        self.params: dict[str, Any] = {
            p.name: p.start for p in ports if p.causality == "parameter"
        }
        for name, value in (params or {}).items():
            if name not in self.params:
                raise KeyError(f"{self.MODEL}: unknown parameter {name!r}")
            self.params[name] = value
        check_ranges(ports, params or {})
        self.input_names = [p.name for p in ports if p.causality == "input"]
        self.output_names = [p.name for p in ports if p.causality == "output"]
        self.calculated_names = [p.name for p in ports if p.causality == "calculatedParameter"]
        self.t = float(start_time)
        self.setup()

    # -- to implement -------------------------------------------------------------------
    @classmethod
    def ports(cls) -> list[Port]:
        """All ports of the component (parameters, inputs, outputs, calculated parameters)."""
        raise NotImplementedError

    def setup(self) -> None:
        """Build the model from ``self.params`` and set the initial state."""
        raise NotImplementedError

    def outputs(self, u: np.ndarray) -> np.ndarray:
        """Outputs at ``self.t`` for the current state and inputs ``u``."""
        raise NotImplementedError

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance the state from ``t`` to ``t + h`` with inputs ``u`` held."""
        raise NotImplementedError

    def describe(self, h: float, stop: float | None = None) -> Description:
        """This core's equations at its current parameters and state for the step ``h``
        (:mod:`fmu_kit.description`); ``stop``: the last time a pre-drawn sequence must cover.

        Raises
        ------
        NotDescribable
            An element the format cannot express.
        """
        from .description import NotDescribable

        raise NotDescribable(self.MODEL, "no description implemented")

    # -- provided -----------------------------------------------------------------------
    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance from ``t`` to ``t + h`` with ``u`` held, and set the time to ``t + h``."""
        self.advance(t, h, u)
        self.t = t + h

    def calculated(self) -> dict[str, Any]:
        """Values of the calculated parameters (available after :meth:`setup`)."""
        return {}

    def log_lines(self) -> list[str]:
        """Messages for the FMU logger since the last call (an external solver's output)."""
        return []

    def close(self) -> None:
        """Release what the core holds outside this process (at the FMU's terminate)."""

    @classmethod
    def feedthrough(cls) -> bool:
        """True if any output depends directly on an input."""
        return any(p.depends for p in cls.ports() if p.causality == "output")

    def default_inputs(self) -> np.ndarray:
        """Input vector of the ports' start values."""
        return np.array([float(p.start) for p in self.ports() if p.causality == "input"])

    def simulate(self, u: np.ndarray, h: float) -> np.ndarray:
        """Run the core alone: ``u[k]`` held on step k; row k of the result is y(t0 + k h).

        The output at t_k uses ``u[k]`` (feedthrough at the sample instant); the last row uses
        the last input again. This is exactly what a master does with one component.
        """
        u = np.atleast_2d(np.asarray(u, dtype=float))
        n = u.shape[0]
        y = np.empty((n + 1, len(self.output_names)))
        t0 = self.t
        for k in range(n):
            y[k] = self.outputs(u[k])
            self.step(t0 + k * h, h, u[k])
        y[n] = self.outputs(u[n - 1])
        return y
