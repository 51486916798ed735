"""FMU resolution: a scenario's ``fmu`` entry to an FMU file, built from source when needed.

The only module of the co-simulation layer that reaches :mod:`orchestrator.export`:

* ``Frame``: the FMI 2.0 build in the fmus folder (``mdof build``), rebuilt when missing or
  stale (its GUID differs from what the current source gives);
* ``fmi3:Frame``: the FMI 3.0 build in fmus/fmi3 (``mdof build3``), the same way;
* ``native:Frame`` / ``native3:Frame``: the native FMI 2.0 / 3.0 build at the default
  parameters and step in fmus/native (``mdof build --native``, :mod:`orchestrator.export.native`);
  :func:`as_native` specializes every component of a scenario instead;
* anything else: a path to a ``.fmu`` file, relative to the scenario's folder.
"""

from __future__ import annotations

import copy
from pathlib import Path

from orchestrator import paths
from orchestrator.cosim.scenario import Scenario
from orchestrator.errors import MdofError
from orchestrator.export import fmi2, fmi3
from orchestrator.export.models import all_cores
from orchestrator.host.archive import md_attribute

FMI3_PREFIX = "fmi3:"
NATIVE_PREFIX = "native:"
NATIVE3_PREFIX = "native3:"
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


def _native_default(model: str, fmi3_build: bool) -> Path:
    from orchestrator.export import native

    core = {c.MODEL: c for c in all_cores()}.get(model)
    if core is None:
        raise MdofError(f"unknown native model {model!r}; known: "
                        f"{', '.join(c.MODEL for c in all_cores())}")
    dest = native.native_dir()
    out = native.ensure_native(core, None, None, None, None, dest / f"{model}.fmu",
                               dest / "fmi3" / f"{model}.fmu",
                               "mdof build --native --scenario SCENARIO (or mdof run --native)")
    return out[1] if fmi3_build else out[0]


def resolve_fmu(ref: str, base: Path | None = None) -> Path:
    """The FMU file of a scenario's ``fmu`` entry (see the module docstring)."""
    for prefix, three in ((NATIVE_PREFIX, False), (NATIVE3_PREFIX, True)):
        if ref.startswith(prefix):
            return _native_default(ref[len(prefix):], three)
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
    if p.is_dir():
        raise MdofError(f"FMU {ref}: is a folder, not an .fmu file")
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

    A model name (``Frame``, ``fmi3:Frame``, ``native:Frame``) names its core; a path to a ``.fmu`` counts as
    ours only when its modelDescription names a model of this source tree and carries the GUID
    (FMI 2) or instantiation token (FMI 3) the current source gives that model: anything else
    (another tool's FMU, a stale or edited build) has no description to compose.
    """
    cores = {c.MODEL: c for c in all_cores()}
    if Path(ref).suffix.lower() != ".fmu" and "/" not in ref:
        return cores.get(model_of(ref) or "")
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


def model_of(ref: str) -> str | None:
    models = {c.MODEL for c in all_cores()}
    for prefix in (FMI3_PREFIX, NATIVE_PREFIX, NATIVE3_PREFIX, ""):
        if ref.startswith(prefix) and ref[len(prefix):] in models:
            return ref[len(prefix):]
    return None


def native_fmu(s: Scenario, name: str, model: str, params: dict, multiple: int = 1,
               fmi3_build: bool = False, dest: Path | None = None) -> Path:
    """The native FMU of ``model`` specialized to ``params`` (file parameters resolved against
    the scenario's folder) at the step ``multiple`` x h of scenario ``s``; built into
    ``dest`` (default: a folder per export key under fmus/native/specialized) unless there."""
    from orchestrator.cosim.scenario import file_parameter
    from orchestrator.export import native

    core = {c.MODEL: c for c in all_cores()}[model]
    types = {p.name: p.type for p in core.ports()}
    full = {}
    for k, v in params.items():
        if types.get(k) == "String":
            f = file_parameter(v, s.base_dir)
            v = str(f) if f is not None else v
        full[k] = v
    h = s.step * multiple
    reexport = f"mdof build --native --scenario {s.name} (with your --set overrides)"
    if dest is None:
        allp = {p.name: p.start for p in core.ports() if p.causality == "parameter"}
        allp.update(full)
        key = native.export_key(core, allp, h, s.start, s.stop)
        dest = native.native_dir() / "specialized" / key
    out2, out3 = native.ensure_native(core, full, h, s.start, s.stop, dest / f"{name}.fmu",
                                      dest / "fmi3" / f"{name}.fmu", reexport)
    return out3 if fmi3_build else out2


def as_native(s: Scenario, fmi3_build: bool = False, dest: Path | None = None) -> Scenario:
    """A copy of scenario ``s`` whose components built from this source tree are native FMUs
    specialized to their resolved parameters and communication step (``mdof run --native``).
    FMUs given by path are kept."""
    out = copy.deepcopy(s)
    for name, comp in out.components.items():
        model = model_of(comp.fmu)
        if model is None:
            continue
        comp.fmu = str(native_fmu(s, name, model, comp.parameters, comp.step_multiple,
                                  fmi3_build, dest))
    return out


def check_core_parameters(s: Scenario) -> None:
    """Each component built from this tree's cores, made with its parameters: a value its core
    refuses (the frame's rules of M, C, K, a record that does not read) is an MdofError naming
    the component, for commands that do not run the FMUs (``mdof export-ssp``) as for those
    that do."""
    from orchestrator.cosim.scenario import file_parameter

    for name, comp in s.components.items():
        cls = core_of(comp.fmu, s.base_dir)
        if cls is None:
            continue
        types = {p.name: p.type for p in cls.ports()}
        params = {}
        for k, v in comp.parameters.items():
            if types.get(k) == "Real" and isinstance(v, int | float) and not isinstance(v, bool):
                v = float(v)
            elif types.get(k) == "String":
                f = file_parameter(v, s.base_dir)
                v = str(f) if f is not None else v
            params[k] = v
        try:
            cls(params, start_time=s.start)
        except (KeyError, TypeError, ValueError) as exc:
            raise MdofError(f"{s.name}: components.{name}: {exc}") from None
