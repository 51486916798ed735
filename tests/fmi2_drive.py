"""Driving a built FMU by hand through fmpy (the Python host), as tests/c_host/fmi2_host.c does."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

#: input amplitude by unit (SI), so that every input is exercised at a plausible size
AMPLITUDE = {"m": 5e-3, "m/s": 5e-2, "m/s2": 1.0, "N": 100.0}
SCALES = {"a": 1.0, "b": -0.5}  # instance name -> input scale, as in fmi2_host.c


@dataclass
class Spec:
    """An extracted FMU and the real inputs/outputs a host drives."""

    name: str
    dir: Path
    guid: str
    identifier: str
    params: dict[int, float]
    inputs: list[int]
    amps: list[float]
    outputs: list[int]
    output_names: list[str]
    vr: dict[str, int]

    @property
    def binary(self) -> Path:
        return self.dir / "binaries" / "linux64" / f"{self.identifier}.so"

    @property
    def resource_uri(self) -> str:
        return (self.dir / "resources").as_uri()

    def host_args(self) -> list[str]:
        """The eight fmi2_host arguments of this FMU."""
        def join(xs):
            return ",".join(map(str, xs)) or "-"

        params = join(f"{vr}={v:.17g}" for vr, v in self.params.items())
        return [self.name, str(self.binary), self.resource_uri, self.guid, params, join(self.inputs),
                join(f"{a:.17g}" for a in self.amps), join(self.outputs)]


def spec(fmu: Path, unzipdir: Path, params: dict[str, float] | None = None) -> Spec:
    """Extract ``fmu`` into ``unzipdir``; its real ``params``, inputs (with amplitudes), outputs."""
    md = read_model_description(str(fmu))
    extract(str(fmu), unzipdir=str(unzipdir))
    ins = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return Spec(md.modelName, unzipdir, md.guid, md.coSimulation.modelIdentifier,
                {vr[n]: float(x) for n, x in (params or {}).items()},
                [v.valueReference for v in ins], [AMPLITUDE.get(v.unit or "", 1.0) for v in ins],
                [v.valueReference for v in outs], [v.name for v in outs], vr)


def input_value(scale: float, amp: float, k: int, i: int) -> float:
    """Input i at step k, the same double as fmi2_host.c computes."""
    return scale * amp * math.sin(0.05 * float(k + 1) * float(i + 1))


def instantiate(s: Spec, name: str, params: dict[str, object] | None = None) -> FMU2Slave:
    """An initialized fmpy instance of ``s`` (its real ``params``, then ``params`` by name and
    Python type), start time 0."""
    f = FMU2Slave(guid=s.guid, unzipDirectory=str(s.dir), modelIdentifier=s.identifier,
                  instanceName=name)
    f.instantiate()
    if s.params:
        f.setReal(list(s.params), list(s.params.values()))
    for n, v in (params or {}).items():
        setter = {bool: f.setBoolean, int: f.setInteger, float: f.setReal, str: f.setString}[type(v)]
        setter([s.vr[n]], [v])
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    return f


def python_host_run(s: Spec, steps: int, h: float) -> dict[str, list[float]]:
    """Final outputs of instances a and b driven like fmi2_host.c does: set, step, get."""
    out = {}
    for name, scale in SCALES.items():
        f = instantiate(s, name)
        for k in range(steps):
            if s.inputs:
                f.setReal(s.inputs, [input_value(scale, a, k, i) for i, a in enumerate(s.amps)])
            f.doStep(k * h, h)
        out[name] = f.getReal(s.outputs) if s.outputs else []
        f.terminate()
        f.freeInstance()
    return out
