"""FMU resolution: a scenario's ``fmu`` entry to an FMU file, built from source when needed.

The only module of the co-simulation layer that reaches :mod:`orchestrator.build`:

* ``Frame``: the FMI 2.0 build in the fmus folder (``mdof build``), rebuilt when missing or
  stale (its GUID differs from what the current source gives);
* ``fmi3:Frame``: the FMI 3.0 build in fmus/fmi3 (``mdof build3``), the same way;
* anything else: a path to a ``.fmu`` file, relative to the scenario's folder.
"""

from __future__ import annotations

import copy
from pathlib import Path

from orchestrator import paths
from orchestrator.build import fmi2, fmi3
from orchestrator.build.models import all_cores
from orchestrator.cosim.scenario import Scenario
from orchestrator.errors import MdofError
from orchestrator.host.archive import md_attribute

FMI3_PREFIX = "fmi3:"
_FRESH: set[tuple[str, str]] = set()  # (standard, model) checked against the source already


def _built(model: str, fmi3_build: bool) -> Path | None:
    """The fresh build of a model of this source tree, or None if no such model."""
    core = {c.MODEL: c for c in all_cores()}.get(model)
    if core is None:
        return None
    if fmi3_build:
        dest, attr, contents, build = fmi3.fmi3_dir(), "instantiationToken", fmi3.fmu3_contents, \
            fmi3.build_fmu3
    else:
        dest, attr, contents, build = paths.fmu_dir(), "guid", fmi2.fmu_contents, fmi2.build_fmu
    built = dest / f"{model}.fmu"
    key = ("fmi3" if fmi3_build else "fmi2", model)
    if key not in _FRESH:
        tag, _ = contents(core)
        if not built.is_file() or md_attribute(built, attr) != tag:
            build(core, dest)
        _FRESH.add(key)
    return built


def resolve_fmu(ref: str, base: Path | None = None) -> Path:
    """The FMU file of a scenario's ``fmu`` entry (see the module docstring)."""
    if ref.startswith(FMI3_PREFIX):
        model = ref[len(FMI3_PREFIX):]
        built = _built(model, True)
        if built is None:
            raise MdofError(f"unknown FMI 3 model {model!r}; known: "
                            f"{', '.join(c.MODEL for c in all_cores())}")
        return built
    p = Path(ref)
    if p.suffix.lower() != ".fmu" and "/" not in ref:
        built = _built(ref, False)
        if built is not None:
            return built
        built = paths.fmu_dir() / f"{ref}.fmu"
        if built.is_file():
            return built
        raise MdofError(f"unknown FMU {ref!r}: not built in {paths.fmu_dir()} and not a "
                        "known model (run 'mdof build' or give a path to a .fmu)")
    if not p.is_absolute() and base is not None and not p.is_file():
        p = base / p
    if not p.is_file():
        raise MdofError(f"FMU file not found: {ref}")
    return p


def as_fmi3(s: Scenario) -> Scenario:
    """A copy of scenario ``s`` whose components built from this source tree use FMI 3.0.

    ``fmu = "Frame"`` becomes ``fmu = "fmi3:Frame"``; FMUs given by path are kept.
    """
    out = copy.deepcopy(s)
    models = {c.MODEL for c in all_cores()}
    for comp in out.components.values():
        if comp.fmu in models:
            comp.fmu = f"{FMI3_PREFIX}{comp.fmu}"
    return out


def core_of(ref: str, base: Path | None = None):
    """The core class a scenario's ``fmu`` entry is built from, or None for a foreign FMU.

    A model name (``Frame``, ``fmi3:Frame``) names its core; a path to a ``.fmu`` counts as
    ours only when its modelDescription names a model of this source tree and carries the GUID
    (FMI 2) or instantiation token (FMI 3) the current source gives that model: anything else
    (another tool's FMU, a stale or edited build) has no description to compose.
    """
    cores = {c.MODEL: c for c in all_cores()}
    model = ref[len(FMI3_PREFIX):] if ref.startswith(FMI3_PREFIX) else ref
    if Path(ref).suffix.lower() != ".fmu" and "/" not in ref:
        return cores.get(model)
    path = resolve_fmu(ref, base)
    core = cores.get(md_attribute(path, "modelName") or "")
    if core is None:
        return None
    for attr, contents in (("guid", fmi2.fmu_contents), ("instantiationToken", fmi3.fmu3_contents)):
        tag = md_attribute(path, attr)
        if tag is not None:
            try:
                return core if contents(core)[0] == tag else None
            except MdofError:
                return None
    return None
