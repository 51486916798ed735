"""FMU resolution: a scenario's ``fmu`` entry to an FMU file, built from source when needed.

The only module of the co-simulation layer that reaches :mod:`orchestrator.export`:

* ``Frame``: the FMI 2.0 build in the fmus folder (``mdof build``), rebuilt when missing or
  stale (its GUID differs from what the current source gives);
* ``fmi3:Frame``: the FMI 3.0 build in fmus/fmi3 (``mdof build3``), the same way;
* ``native:Frame`` / ``native3:Frame``: the native FMI 2.0 / 3.0 build at the default
  parameters and step in fmus/native (``mdof build --native``, :mod:`orchestrator.export.native`);
  :func:`as_native` specializes every component of a scenario instead;
* ``me:Frame`` / ``me3:Frame``: the Model Exchange FMI 2.0 / 3.0 build of the continuous
  system at the default parameters in fmus/native/me (``mdof build --native --me``,
  :mod:`orchestrator.export.native_me`), rebuilt when stale; the master integrates it;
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
FILE_PARAMETER = "description_file"  # a native FMU's description (export.native)
BUILDS = ("pythonfmu", "native")
ME_PREFIX, ME3_PREFIX = "me:", "me3:"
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
    for prefix, three in ((ME_PREFIX, False), (ME3_PREFIX, True)):
        if ref.startswith(prefix):
            return _me_default(ref[len(prefix):], three)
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


def _me_default(model: str, fmi3_build: bool) -> Path:
    """The default ME build of ``model`` (fmus/native/me), rebuilt when its token differs."""
    from orchestrator.export import native_me

    core = {c.MODEL: c for c in all_cores()}.get(model)
    if core is None or not native_me.has_me(core):
        known = [c.MODEL for c in all_cores() if native_me.has_me(c)]
        raise MdofError(f"{ME3_PREFIX if fmi3_build else ME_PREFIX}{model}: no Model Exchange "
                        f"build of {model!r}; the models with one: {', '.join(known)}")
    dest = native_me.me_dir()
    built = dest / "fmi3" / f"{model}.fmu" if fmi3_build else dest / f"{model}.fmu"
    key = ("me3" if fmi3_build else "me", model)
    if key not in _FRESH:
        k = native_me.continuous_of(core)
        attr = "instantiationToken" if fmi3_build else "guid"
        want = native_me.me_token(core, k, 3 if fmi3_build else 2)
        if not built.is_file() or md_attribute(built, attr) != want:
            native_me.build_me(core, None, dest)
        _FRESH.add(key)
    return built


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
                return core if tag in (contents(core)[0], _me_tag(core, attr)) else None
            except MdofError:
                return None
    return None


def _me_tag(core, attr: str) -> str | None:
    """The GUID / token of the core's default ME build (None: the core has none)."""
    from orchestrator.export import native_me

    if not native_me.has_me(core):
        return None
    k = native_me.continuous_of(core)
    return native_me.me_token(core, k, 3 if attr == "instantiationToken" else 2)


def model_of(ref: str) -> str | None:
    models = {c.MODEL for c in all_cores()}
    for prefix in (FMI3_PREFIX, NATIVE_PREFIX, NATIVE3_PREFIX, ME_PREFIX, ME3_PREFIX, ""):
        if ref.startswith(prefix) and ref[len(prefix):] in models:
            return ref[len(prefix):]
    return None


def native_fmu(s: Scenario, name: str, model: str, params: dict, multiple: int = 1,
               fmi3_build: bool = False, dest: Path | None = None) -> Path:
    """The native FMU of ``model`` specialized to ``params`` (file parameters resolved against
    the scenario's folder) at the step ``multiple`` x h of scenario ``s``; built into
    ``dest`` (default: a folder per export key under fmus/native/specialized) unless there."""
    from orchestrator.export import native

    core = {c.MODEL: c for c in all_cores()}[model]
    full = _resolved(s, core, params)
    h = s.step * multiple
    reexport = _reexport(s)
    if dest is None:
        allp = {p.name: p.start for p in core.ports() if p.causality == "parameter"}
        allp.update(full)
        key = native.export_key(core, allp, h, s.start, s.stop)
        dest = native.native_dir() / "specialized" / key
    out2, out3 = native.ensure_native(core, full, h, s.start, s.stop, dest / f"{name}.fmu",
                                      dest / "fmi3" / f"{name}.fmu", reexport)
    return out3 if fmi3_build else out2


def _reexport(s: Scenario) -> str:
    """What an FMU's refusal tells the user to run for a native FMU of scenario ``s``."""
    return f"mdof build --native --scenario {s.name} (with your --set overrides)"


def _resolved(s: Scenario, core, params: dict) -> dict:
    """``params`` with every String file parameter as an absolute path."""
    from orchestrator.cosim.scenario import file_parameter

    types = {p.name: p.type for p in core.ports()}
    full = {}
    for k, v in params.items():
        if types.get(k) == "String":
            f = file_parameter(v, s.base_dir)
            v = str(f) if f is not None else v
        full[k] = v
    return full


def as_native(s: Scenario, fmi3_build: bool = False) -> Scenario:
    """A copy of scenario ``s`` whose components built from this source tree run on native
    FMUs, a design point as data (docs/native.md): each component's FMU is the one native FMU
    of its model at its communication step (:func:`orchestrator.export.native.step_fmus`,
    compiled never more than once per FMI version and platform), and its parameter
    ``description_file`` names the description file of its resolved parameters (written by
    :func:`orchestrator.export.native.point_file`, milliseconds). FMUs given by path are kept.
    """
    from orchestrator.export import native

    check_parameter_names(s)
    out = copy.copy(s)  # the components that change are copied; the rest is shared
    out.components = dict(s.components)
    cores = {c.MODEL: c for c in all_cores()}
    reexport = _reexport(s)
    for cname, comp in s.components.items():
        model = model_of(comp.fmu)
        if model is None or comp.fmu.startswith((ME_PREFIX, ME3_PREFIX)):
            continue
        comp = out.components[cname] = copy.copy(comp)
        comp.parameters = dict(comp.parameters)
        core = cores[model]
        params = _resolved(s, core, comp.parameters)
        h = s.step * comp.step_multiple
        f2, f3 = native.step_fmus(core, h, params=params)
        fmu = f3 if fmi3_build else f2
        comp.fmu = str(fmu)
        comp.parameters[FILE_PARAMETER] = str(
            native.point_file(fmu, core, params, h, s.start, s.stop, reexport))
    return out


def choose_build(requested: str | None) -> tuple[str, str | None]:
    """The FMU build a batch job runs (``--fmus``): ``requested``, else native when a C
    compiler is present, else pythonfmu. Returns (build, a line to print or None).

    Raises MdofError for native without a compiler, or an unknown build.
    """
    from orchestrator import ccompile

    if requested is not None and requested not in BUILDS:
        raise MdofError(f"--fmus {requested}: pythonfmu or native")
    cc = ccompile.c_compiler()
    if requested == "native" and cc is None:
        raise MdofError("--fmus native needs a C compiler (gcc, cc or $CC on PATH)")
    if requested:
        return requested, None
    if cc is None:
        return "pythonfmu", ("no C compiler (gcc, cc or $CC) found: running the pythonfmu FMUs "
                             "(install gcc for the native fast path)")
    return "native", None


def unknown_parameters(s: Scenario) -> list[tuple[str, str, str, list[str]]]:
    """(component, model, parameter, the model's parameters) of every parameter set on a
    component built from this tree's cores that its core does not have."""
    out = []
    for name, comp in s.components.items():
        cls = core_of(comp.fmu, s.base_dir)
        if cls is None:
            continue
        have = [p.name for p in cls.ports() if p.causality == "parameter"]
        out += [(name, cls.MODEL, k, have) for k in comp.parameters if k not in have]
    return out


def check_parameter_names(s: Scenario) -> None:
    """MdofError, in one line with the nearest name, for the first parameter set on a
    component (by the scenario, a parameter set or ``--set``) that its core does not have;
    then for the first value outside its port's physical range (:func:`out_of_range`)."""
    from orchestrator.cosim.schema import nearest

    for comp, model, param, have in unknown_parameters(s)[:1]:
        near = nearest(param, have)
        raise MdofError(f"{s.name}: {comp}.{param}: {comp} ({model}) has no parameter "
                        f"{param!r}" + (f"; did you mean {comp}.{near}?" if near else ""))
    for comp, model, msg in out_of_range(s)[:1]:
        raise MdofError(f"{s.name}: {comp}.{msg} ({model}; docs/models.md, \"Ranges\")")


def out_of_range(s: Scenario) -> list[tuple[str, str, str]]:
    """(component, model, refusal) of every parameter set on a component built from this
    tree's cores outside its port's range (the FMI min / max its FMUs declare and refuse)."""
    out = []
    for name, comp in s.components.items():
        cls = core_of(comp.fmu, s.base_dir)
        if cls is None:
            continue
        ports = {p.name: p for p in cls.ports()}
        for k, v in comp.parameters.items():
            msg = ports[k].range_error(v) if k in ports else None
            if msg:
                out.append((name, cls.MODEL, msg))
    return out


def check_core_parameters(s: Scenario) -> None:
    """Each component built from this tree's cores, made with its parameters: a value its core
    refuses (the frame's rules of M, C, K, a record that does not read) is an MdofError naming
    the component, for commands that do not run the FMUs (``mdof export-ssp``) as for those
    that do."""
    check_parameter_names(s)
    for name, comp in s.components.items():
        cls = core_of(comp.fmu, s.base_dir)
        if cls is None:
            continue
        types = {p.name: p.type for p in cls.ports()}
        params = {k: float(v) if types.get(k) == "Real" and isinstance(v, int | float)
                  and not isinstance(v, bool) else v
                  for k, v in _resolved(s, cls, comp.parameters).items()}
        try:
            cls(params, start_time=s.start)
        except (KeyError, TypeError, ValueError) as exc:
            raise MdofError(f"{s.name}: components.{name}: {exc}") from None
