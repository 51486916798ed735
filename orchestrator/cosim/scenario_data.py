"""A resolved scenario as data: its components, connections and experiment.

:func:`orchestrator.cosim.scenario.load` makes a :class:`Scenario`; it lives here, below
FMU resolution (:mod:`orchestrator.cosim.resolve`), so that loading can list the FMUs'
variables (vector connections, docs/scenarios.md) without an import cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from orchestrator.errors import MdofError

#: a component's keys that choose and tune the Model Exchange integration
SOLVER_KEYS = ("interface", "rtol", "atol", "max_step")


@dataclass
class Component:
    """One FMU instance of a scenario."""

    name: str
    fmu: str
    parameters: dict[str, Any] = field(default_factory=dict)
    step_multiple: int = 1
    #: "cs", "me" or None (co-simulation if the FMU offers it); docs/master.md
    interface: str | None = None
    #: Model Exchange solver settings (None: the defaults of orchestrator.host.me)
    rtol: float | None = None
    atol: float | None = None
    max_step: float | None = None

    def solver(self) -> dict[str, Any]:
        """The keys of a Model Exchange component that are set (for run.json)."""
        return {k: getattr(self, k) for k in SOLVER_KEYS if getattr(self, k) is not None}


@dataclass
class Connection:
    """``src.out -> dst.in`` with a transport delay in seconds."""

    src: str
    src_var: str
    dst: str
    dst_var: str
    delay: float = 0.0

    @property
    def label(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


@dataclass
class Scenario:
    """A fully resolved scenario."""

    name: str
    description: str
    components: dict[str, Component]
    connections: list[Connection]
    start: float = 0.0
    stop: float = 10.0
    step: float = 0.001
    output_interval: float | None = None
    record: list[str] | None = None
    bound: float = 1e9
    bounds: dict[str, float] = field(default_factory=dict)
    base_dir: Path | None = None
    source: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as plain data (for run.json)."""
        return {
            "name": self.name, "description": self.description,
            "experiment": {"start": self.start, "stop": self.stop, "step": self.step,
                           "output_interval": self.output_interval or self.step},
            "components": {c.name: {"fmu": c.fmu, "step_multiple": c.step_multiple,
                                    **c.solver(), "parameters": c.parameters}
                           for c in self.components.values()},
            "connections": [{"from": f"{c.src}.{c.src_var}", "to": f"{c.dst}.{c.dst_var}",
                             "delay": c.delay} for c in self.connections],
            "record": self.record, "guard": {"bound": self.bound, "bounds": self.bounds},
        }


def file_parameter(value: Any, base: Path | None) -> Path | None:
    """The existing file a parameter value names (relative to the scenario folder ``base``,
    else to the working folder, where the FMU would open it), resolved; None when the value is
    not such a file name. Every consumer (the master, the sweep's files and keys, the native
    design points, the SSP export) so sees the same absolute file, whose content is what a
    cache key holds. A value naming a pipe or a device (``/dev/zero``) is a one-line
    MdofError: no file parameter reads one."""
    if not isinstance(value, str) or not value or "\n" in value:
        return None
    own = Path(value)
    try:
        for p in dict.fromkeys((base / own if base is not None else own, own)):
            if p.is_file():  # beside the scenario, else from the working folder (as the FMU)
                return p.resolve()
            if p.exists() and not p.is_dir():
                raise MdofError(f"{value}: not a regular file (a pipe or a device is not "
                                "read)")
    except OSError:
        return None
    return None
