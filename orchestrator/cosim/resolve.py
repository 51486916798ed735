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
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from orchestrator import paths
from orchestrator.cosim.scenario_data import Scenario, file_parameter
from orchestrator.errors import MdofError
from orchestrator.export import fmi2, fmi3
from orchestrator.export.models import all_cores
from orchestrator.host.archive import md_attribute, model_description

FMI3_PREFIX = "fmi3:"
NATIVE_PREFIX = "native:"
NATIVE3_PREFIX = "native3:"
FILE_PARAMETER = "description_file"  # a native FMU's description (export.native)
BUILDS = ("pythonfmu", "native")
ME_PREFIX, ME3_PREFIX = "me:", "me3:"
#: the build files checked against the source already, by path: the FMU folder can change in a
#: process (MDOF_FMU_DIR), and a file checked in one folder says nothing of another
_FRESH: set[Path] = set()
_NOT_NATIVE_SAID: set[str] = set()  # models as_native kept on pythonfmu, said so once
log = logging.getLogger("mdof")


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
    if built.absolute() not in _FRESH or not built.is_file():
        tag, _ = contents(core)
        if not built.is_file() or md_attribute(built, attr) != tag:
            build(core, dest)
        _FRESH.add(built.absolute())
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
    if built.absolute() not in _FRESH or not built.is_file():
        k = native_me.continuous_of(core)
        attr = "instantiationToken" if fmi3_build else "guid"
        want = native_me.me_token(core, k, 3 if fmi3_build else 2)
        if not built.is_file() or md_attribute(built, attr) != want:
            native_me.build_me(core, None, dest)
        _FRESH.add(built.absolute())
    return built


@dataclass(frozen=True)
class Variables:
    """A component's variables as the master names them (FMI 3 array elements ``x[2]``)."""

    names: frozenset[str]
    #: the FMI 3 array variables: name -> shape (an FMI 2 FMU has none)
    arrays: dict[str, tuple[int, ...]] = field(default_factory=dict)


_VARIABLES: dict[tuple, Variables] = {}  # (file, mtime, size) -> its variables


def variables_of(ref: str, base: Path | None = None) -> Variables | None:
    """The variables of a scenario's ``fmu`` entry, for vector connections, without building
    or loading it where the model is a core of this tree (its ports; FMI 3 builds group them
    into arrays by :func:`fmu_kit.fmi3_vars.fmi3_variables`, as the builders do); else the
    modelDescription of the FMU file :func:`resolve_fmu` gives. None when there is no such
    file (the run says why)."""
    from fmu_kit.fmi3_vars import fmi3_variables

    model = model_of(ref)
    if model is not None and not ref.startswith((ME_PREFIX, ME3_PREFIX)):
        ports = {c.MODEL: c for c in all_cores()}[model].ports()
        three = ref.startswith((FMI3_PREFIX, NATIVE3_PREFIX))
        return Variables(frozenset(p.name for p in ports),
                         {v.name: v.shape for v in fmi3_variables(ports) if v.shape}
                         if three else {})
    try:
        path = resolve_fmu(ref, base)
        st = path.stat()
    except (MdofError, OSError):
        return None
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _VARIABLES:
        from fmu_kit.fmi3_vars import element_names
        from orchestrator.host.fmi3 import variable_shapes

        md = model_description(path)
        if md.fmiVersion.startswith("3"):
            shapes = variable_shapes(md, path)
            out = Variables(frozenset(n for v, sh in shapes.items() for n in element_names(v, sh)),
                            {v: sh for v, sh in shapes.items() if sh})
        else:
            out = Variables(frozenset(v.name for v in md.modelVariables))
        _VARIABLES[key] = out
    return _VARIABLES[key]


class Undescribed(MdofError):
    """An FMU of this source tree whose description cannot be trusted: a native FMU made by
    another version of the source (stale), or edited or damaged since it was built."""


FOREIGN = ("it is not built from this project's cores (a foreign FMU), so its equations are "
           "unknown")


@dataclass(frozen=True)
class Origin:
    """What a scenario component's FMU is made from (:func:`origin_of`).

    Attributes
    ----------
    core : type
        Its core class.
    values : dict
        The parameter values it runs where the scenario sets none; empty: the core's defaults
        (a pythonfmu or ME build, ``native:MODEL``).
    fixed : frozenset
        The parameters it accepts at those values only (a native FMU's description).
    h : float or None
        The step a native FMU's description is discretized for (None: any step).
    reexport : str
        What rebuilds it (native).
    me : bool
        A Model Exchange build: no parameters (fixed at export).
    """

    core: type
    values: dict[str, Any] = field(default_factory=dict)
    fixed: frozenset[str] = frozenset()
    h: float | None = None
    reexport: str = ""
    me: bool = False

    @property
    def native(self) -> bool:
        return self.h is not None


def origin_of(ref: str, base: Path | None = None, parameters: dict | None = None) -> Origin:
    """The core a scenario's ``fmu`` entry is made from, and the parameter values it runs.

    A model name names its core (``Frame``, ``fmi3:Frame``, ``me:Frame``: the core's defaults;
    ``me`` set for a Model Exchange build, whose parameters are fixed at export;
    ``native:Frame``: the defaults at the core's default step). An FMU file is ours and
    described when its modelDescription names a model of this source tree and either carries
    the GUID (FMI 2) or instantiation token (FMI 3) the current source gives that model's
    pythonfmu or ME build, or it is a native FMU of it (:func:`orchestrator.export.native.
    carried`: its description intact, its content hash its token, the code that made it the
    current source's) whatever build made it (``mdof build --native``, a scenario's or design
    point's, FMI 2 or 3); then its values are its description's, or those of the file its
    parameter ``description_file`` (in ``parameters``) names.

    Raises
    ------
    MdofError
        A foreign FMU (``Undescribed``: a stale or damaged native FMU of ours), in a clause
        that names why.
    """
    from orchestrator.export import native

    cores = {c.MODEL: c for c in all_cores()}
    parameters = parameters or {}
    if Path(ref).suffix.lower() != ".fmu" and "/" not in ref:
        core = cores.get(model_of(ref) or "")
        if core is None:
            raise MdofError(FOREIGN)
        if not ref.startswith((NATIVE_PREFIX, NATIVE3_PREFIX)):
            return Origin(core, me=ref.startswith((ME_PREFIX, ME3_PREFIX)))
        if FILE_PARAMETER not in parameters:
            return Origin(core, h=float(core.DEFAULT_EXPERIMENT[2]), reexport=native.REEXPORT)
    path = resolve_fmu(ref, base)
    core = cores.get(md_attribute(path, "modelName") or "")
    if core is None:
        raise MdofError(FOREIGN)
    for attr, contents in (("guid", fmi2.fmu_contents), ("instantiationToken", fmi3.fmu3_contents)):
        tag = md_attribute(path, attr)
        if tag is not None:
            try:
                me = tag == _me_tag(core, attr)
                if me or tag == contents(core)[0]:
                    return Origin(core, me=me)
            except MdofError:
                raise MdofError(FOREIGN) from None
    try:
        own = native.carried(path, core.MODEL)
    except MdofError as exc:
        raise Undescribed(f"it is {exc}") from None
    if own is None:
        raise MdofError(f"{FOREIGN} (it carries neither the GUID this source gives {core.MODEL} "
                        "nor a native description: another tool's, a stale or an edited build)")
    if FILE_PARAMETER in parameters:
        try:
            own = native.point_stated(path, str(parameters[FILE_PARAMETER]), own)
        except MdofError as exc:  # the user's file, not our FMU: the run refuses it itself
            raise MdofError(str(exc)) from None
    return Origin(core, dict(own.values), own.fixed, own.h, own.reexport)


def _origin(ref: str, base: Path | None = None) -> Origin | None:
    """:func:`origin_of`, or None for an FMU that is not ours and described (a foreign FMU, a
    stale or damaged native one)."""
    try:
        return origin_of(ref, base)
    except MdofError:
        return None


def core_of(ref: str, base: Path | None = None):
    """The core class a scenario's ``fmu`` entry is built from, or None for an FMU that is not
    ours and described (:func:`_origin`)."""
    origin = _origin(ref, base)
    return None if origin is None else origin.core


def parameters_of(ref: str, base: Path | None = None) -> list | None:
    """The parameter ports the FMU of a scenario's ``fmu`` entry has, when it is built from
    this tree's cores (None: a foreign FMU). A Model Exchange build (``me:Frame``, or its
    file) has none: the core's defaults are fixed in it at export (``native_me``), so a
    parameter set on it is refused by every command alike, as the FMU itself refuses it."""
    origin = _origin(ref, base)
    return None if origin is None else _parameters(origin.core, origin.me)


def _parameters(core: Any, me: bool) -> list:
    return [] if me else [p for p in core.ports() if p.causality == "parameter"]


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
    :func:`orchestrator.export.native.point_file`, milliseconds). FMUs given by path are kept,
    and so is the pythonfmu FMU of a core that has no native form (``NOT_NATIVE``:
    NonlinearFrame runs OpenSees), with one warning per model and process."""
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
        core = cores[model]
        if core.NOT_NATIVE:
            if model not in _NOT_NATIVE_SAID:
                _NOT_NATIVE_SAID.add(model)
                log.warning("native build: %s (%s) runs on its pythonfmu FMU: it has no native "
                            "form (%s)", cname, model, core.NOT_NATIVE)
            continue
        comp = out.components[cname] = copy.copy(comp)
        comp.parameters = dict(comp.parameters)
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
    component built from this tree's cores that its FMU does not have (:func:`parameters_of`;
    the model is named ``Frame (Model Exchange ...)`` for an ME build)."""
    out = []
    for name, comp in s.components.items():
        origin = _origin(comp.fmu, s.base_dir)
        if origin is None:
            continue
        core = origin.core
        model = core.MODEL + (", a Model Exchange build: its parameters are fixed at export"
                              if origin.me else "")
        have = [p.name for p in _parameters(core, origin.me)]
        if origin.native:  # a native FMU's own parameter: the description it runs
            have.append(FILE_PARAMETER)
        out += [(name, model, k, have) for k in comp.parameters if k not in have]
    return out


def check_parameter_names(s: Scenario) -> None:
    """MdofError, in one line with the nearest name, for the first parameter set on a
    component (by the scenario, a parameter set or ``--set``) that its FMU does not have, or
    an ``interface`` it does not offer (this tree's ME builds offer only model exchange, the
    others only co-simulation); then for the first value outside its port's physical range
    (:func:`out_of_range`)."""
    from orchestrator.cosim.schema import nearest

    for comp, model, param, have in unknown_parameters(s)[:1]:
        near = nearest(param, have)
        raise MdofError(f"{s.name}: {comp}.{param}: {comp} ({model}) has no parameter "
                        f"{param!r}" + (f"; did you mean {comp}.{near}?" if near else ""))
    for name, comp in s.components.items():  # the interface, as the master checks it
        o = _origin(comp.fmu, s.base_dir)
        if o is not None and comp.interface not in (None, "me" if o.me else "cs"):
            offers = "model exchange" if o.me else "co-simulation"
            raise MdofError(f"{s.name}: components.{name}.interface = {comp.interface!r}: "
                            f"{comp.fmu} ({o.core.MODEL}) offers only the {offers} interface")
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
                  for k, v in _resolved(s, cls, comp.parameters).items() if k != FILE_PARAMETER}
        try:
            cls(params, start_time=s.start)
        except (KeyError, TypeError, ValueError) as exc:
            raise MdofError(f"{s.name}: components.{name}: {exc}") from None
