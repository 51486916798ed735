"""``mdof export-ssp``: a scenario as an SSP 1.0 archive (System Structure and Parameterization).

The archive holds

* ``SystemStructure.ssd``: one system named after the scenario, one component per scenario
  component (``resources/<FMU>.fmu``), a connector for every output, every connected input and
  every bound parameter (with its unit, ``ssd:Units`` from :data:`fmu_kit.units.UNITS`),
  the connections, and a DefaultExperiment with the scenario's start and stop time and, as an
  OSP annotation that libcosim reads, its fixed step ``h``;
* ``resources/<component>.ssv``: the component's parameter values that differ from the FMU's
  start values (parameter sets, the component's own parameters and ``--set`` overrides, as the
  master applies them), bound to the component by a ``ParameterBinding``; every one is a
  parameter set named :data:`PARAMETER_SET`, so an importer that applies one named set
  (ecos) gets all of them.

A connection with a transport delay is **realised**, not refused: it becomes a ``Delay``
component (:class:`structure_fmu.delay.DelayCore`, built like every FMU) between source and
destination, with ``delay`` = the connection's delay and ``y0`` = the destination input's
start value, which is exactly the master's delayed connection (docs/ssp.md). A component's
``step_multiple`` becomes an OSP ``StepSizeHint`` (libcosim honours it, fmpy steps everything
at h). Semantics in hosts that step Jacobi-wise (fmpy, libcosim, ecos): see docs/ssp.md.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, SubElement, indent, register_namespace, tostring

from fmu_kit.units import UNITS
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.resolve import check_core_parameters, model_of, native_fmu, resolve_fmu
from orchestrator.errors import MdofError
from orchestrator.host.archive import model_description, write_archive
from orchestrator.host.base import fmt
from orchestrator.version import __version__

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "https://opensimulationplatform.com/xsd/OspModelDescription",
}
for _p, _u in NS.items():
    register_namespace(_p, _u)

FMU_MIME = "application/x-fmu-sharedlibrary"
DELAY_MODEL = "Delay"
#: the name of every component's ``ssv:ParameterSet``: one set for the whole system, because
#: importers that select sets by name apply exactly one (ecos: ``init(parameter_set=...)``,
#: none by default); ``initialValues`` is the name ecos's own examples use
PARAMETER_SET = "initialValues"


def _q(tag: str) -> str:
    prefix, local = tag.split(":")
    return f"{{{NS[prefix]}}}{local}"


@dataclass
class SspComponent:
    """One component of the exported system."""

    name: str
    fmu: Path
    source: str  # archive member, resources/<file>.fmu
    md: Any
    parameters: dict[str, Any] = field(default_factory=dict)
    step_multiple: int = 1
    #: the SSD's ``implementation``: "ModelExchange" for a component the master integrates
    #: (the FMU offers only that, or the scenario says interface = "me"), else None
    implementation: str | None = None


@dataclass
class SspExport:
    """What :func:`export_ssp` wrote."""

    path: Path
    components: list[SspComponent]
    connections: list[tuple[str, str, str, str]]  # (src, src_var, dst, dst_var)
    delays: list[str]  # the Delay components inserted for delayed connections
    feedthrough: list[str]  # connections whose source output has direct feedthrough
    warnings: list[str]


def _items(v: Any) -> tuple[tuple[str, int], ...]:
    """An Enumeration variable's (item name, value) pairs, from its declared type."""
    dt = getattr(v, "declaredType", None)
    return tuple((it.name, int(it.value)) for it in getattr(dt, "items", None) or ())


def _typed(value: Any, typ: str, items: tuple[tuple[str, int], ...] = ()) -> Any:
    if value is None:
        return None
    if typ == "Real":
        return float(value)
    if typ == "Integer":
        return int(value)
    if typ == "Enumeration":  # by item name (SSV writes the name)
        for name, x in items:  # a name, or a value (also as text: a start attribute)
            if value == name or str(value).strip() == str(x):
                return name
        raise ValueError(f"{value!r} is not an item of the enumeration")
    if typ == "Boolean":
        return value if isinstance(value, bool) else str(value).lower() in ("true", "1")
    return str(value)


def _element_name(conn: sc.Connection) -> str:
    return "delay_" + re.sub(r"[^A-Za-z0-9_]+", "_", f"{conn.dst}_{conn.dst_var}").strip("_")


def _variables(comp: SspComponent) -> dict[str, Any]:
    return {v.name: v for v in comp.md.modelVariables}


def plan_export(s: sc.Scenario, native: bool = False
                ) -> tuple[list[SspComponent], list[tuple[str, str, str, str]], list[str],
                           list[str], list[str]]:
    """Components, connections, inserted delays, feedthrough connections and warnings.

    ``native``: every component built from this source tree (and every inserted Delay) is its
    native FMU specialized to the scenario (docs/native.md): the FMUs' start values are the
    scenario's values, so no parameter bindings are written and no file path is kept."""
    comps: list[SspComponent] = []
    sources: dict[str, Path] = {}
    warnings: list[str] = []

    def add(name: str, ref: str, params: dict[str, Any], multiple: int,
            explicit: bool = False) -> SspComponent:
        model = model_of(ref) if native else None
        if model is not None:
            path = native_fmu(s, name, model, params, multiple)
            params = {}
        else:
            path = resolve_fmu(ref, s.base_dir)
        md = model_description(path)
        comp_def = s.components.get(name)
        me = md.modelExchange is not None and (
            md.coSimulation is None or (comp_def is not None and comp_def.interface == "me"))
        if md.fmiVersion != "2.0" or (md.coSimulation is None and not me):
            raise MdofError(f"{s.name}: components.{name}: {path.name} is FMI {md.fmiVersion}; "
                            "the SSP export takes FMI 2.0 co-simulation or model exchange FMUs "
                            "(fmpy's SSP runner and libcosim run FMI 2.0)")
        member = f"resources/{path.name}"
        if member in sources and sources[member].resolve() != path.resolve():
            member = f"resources/{name}_{path.name}"
        sources[member] = path
        comp = SspComponent(name, path, member, md, {}, multiple,
                            "ModelExchange" if me else None)
        variables = _variables(comp)
        for pname, value in params.items():
            v = variables.get(pname)
            where = f"{s.name}: components.{name}.parameters.{pname}"
            if v is None:
                raise MdofError(f"{where}: {path.name} has no variable {pname!r}")
            if v.causality not in ("parameter", "input"):
                raise MdofError(f"{where}: {pname} is a {v.causality}, not a parameter")
            f = sc.file_parameter(value, s.base_dir) if v.type == "String" else None
            if f is not None and not Path(value).is_absolute():
                value = str(f)
                warnings.append(f"{name}.{pname}: file {value} is referenced by its absolute "
                                    "path (the archive is not portable to another machine)")
            try:
                typed = _typed(value, v.type, _items(v))
            except (TypeError, ValueError):
                raise MdofError(f"{where}: {pname} is {v.type}, got {value!r}") from None
            if explicit or typed != _typed(v.start, v.type, _items(v)):
                comp.parameters[pname] = typed
        comps.append(comp)
        return comp

    for name, c in s.components.items():
        add(name, c.fmu, c.parameters, c.step_multiple)
    by_name = {c.name: c for c in comps}
    conns: list[tuple[str, str, str, str]] = []
    delays: list[str] = []
    feedthrough: list[str] = []
    for c in s.connections:
        where = f"{s.name}: connection {c.label}"
        src = _variables(by_name[c.src]).get(c.src_var)
        dst = _variables(by_name[c.dst]).get(c.dst_var)
        if src is None or src.causality != "output":
            raise MdofError(f"{where}: {c.src}.{c.src_var} is not an output of "
                            f"{by_name[c.src].fmu.name}")
        if dst is None or dst.causality != "input":
            raise MdofError(f"{where}: {c.dst}.{c.dst_var} is not an input of "
                            f"{by_name[c.dst].fmu.name}")
        deps = {u.variable.name: u.dependencies for u in by_name[c.src].md.outputs}
        if deps.get(c.src_var) is None or deps[c.src_var]:
            feedthrough.append(c.label)
        if c.delay > 0:
            if src.type != "Real":
                raise MdofError(f"{where}: only Real connections can carry a delay")
            dname = _element_name(c)
            if dname in by_name:
                raise MdofError(f"{where}: the delay component name {dname!r} is taken")
            # the prehistory, as in the master: the scenario's value for the input, else its
            # start value
            y0 = _typed(s.components[c.dst].parameters.get(c.dst_var, dst.start), "Real") or 0.0
            by_name[dname] = add(dname, DELAY_MODEL, {"delay": c.delay, "y0": y0}, 1, True)
            delays.append(dname)
            conns += [(c.src, c.src_var, dname, "u"), (dname, "y", c.dst, c.dst_var)]
        else:
            conns.append((c.src, c.src_var, c.dst, c.dst_var))
    if feedthrough:
        warnings.append("in a Jacobi host (fmpy, libcosim, ecos) each of these connections lags "
                        "one step more than in mdof's master, because its source output has "
                        "direct feedthrough: " + "; ".join(feedthrough))
    if any(c.step_multiple != 1 for c in comps):
        warnings.append("step multiples are written as OSP StepSizeHint annotations: libcosim "
                        "honours them, fmpy's simulate_ssp steps every component at h")
    return comps, conns, delays, feedthrough, warnings


def _ssd(s: sc.Scenario, comps: list[SspComponent],
         conns: list[tuple[str, str, str, str]], libcosim: bool = False) -> bytes:
    root = Element(_q("ssd:SystemStructureDescription"), {
        "version": "1.0", "name": s.name,
        "generationTool": f"mdof-active-control {__version__} (mdof export-ssp)"})
    system = SubElement(root, _q("ssd:System"), {"name": s.name,
                                                 **({"description": s.description}
                                                    if s.description else {})})
    elements = SubElement(system, _q("ssd:Elements"))
    connected_in = {(d, dv) for _, _, d, dv in conns}
    connected_out = {(a, av) for a, av, _, _ in conns}
    used_units: set[str] = set()
    enums: dict[str, tuple[tuple[str, int], ...]] = {}  # SSD enumeration name -> items
    for comp in comps:
        el = SubElement(elements, _q("ssd:Component"), {
            "name": comp.name, "type": FMU_MIME, "source": comp.source,
            **({"implementation": comp.implementation} if comp.implementation else {})})
        connectors = SubElement(el, _q("ssd:Connectors"))
        for v in comp.md.modelVariables:
            kind = v.causality
            # String outputs only when connected: fmpy's simulate_ssp reads every output
            # connector after each step and cannot read a String
            out = kind == "output" and (v.type != "String"
                                        or (comp.name, v.name) in connected_out)
            if libcosim and v.type == "Enumeration":  # libcosim ignores them (plan checked)
                continue
            if out or (kind == "input" and (comp.name, v.name) in connected_in) \
                    or (kind == "parameter" and v.name in comp.parameters):
                cn = SubElement(connectors, _q("ssd:Connector"), {"name": v.name, "kind": kind})
                attrs = {}
                if v.type == "Real" and v.unit and v.unit in UNITS:
                    attrs["unit"] = v.unit
                    used_units.add(v.unit)
                if v.type == "Enumeration":  # names an enumeration of the SSD's Enumerations
                    attrs["name"] = _enumeration(enums, v.declaredType.name, _items(v))
                SubElement(cn, _q(f"ssc:{v.type}"), attrs)
        if comp.parameters:
            pb = SubElement(el, _q("ssd:ParameterBindings"))
            SubElement(pb, _q("ssd:ParameterBinding"), {"source": _ssv_member(comp)})
        if comp.step_multiple != 1:
            ann = SubElement(SubElement(el, _q("ssd:Annotations")), _q("ssc:Annotation"),
                             {"type": "com.opensimulationplatform"})
            SubElement(ann, _q("osp:StepSizeHint"), {"value": repr(comp.step_multiple * s.step)})
    cs = SubElement(system, _q("ssd:Connections"))
    for a, av, b, bv in conns:
        SubElement(cs, _q("ssd:Connection"), {"startElement": a, "startConnector": av,
                                              "endElement": b, "endConnector": bv})
    if enums:
        defs = SubElement(root, _q("ssd:Enumerations"))
        for name, items in enums.items():
            en = SubElement(defs, _q("ssc:Enumeration"), {"name": name})
            for item, value in items:
                SubElement(en, _q("ssc:Item"), {"name": item, "value": str(value)})
    if used_units:
        units = SubElement(root, _q("ssd:Units"))
        for name in sorted(used_units):
            SubElement(SubElement(units, _q("ssc:Unit"), {"name": name}), _q("ssc:BaseUnit"),
                       {k: str(e) for k, e in UNITS[name].items()})
    de = SubElement(root, _q("ssd:DefaultExperiment"), {"startTime": repr(s.start),
                                                        "stopTime": repr(s.stop)})
    ann = SubElement(SubElement(de, _q("ssd:Annotations")), _q("ssc:Annotation"),
                     {"type": "com.opensimulationplatform"})
    SubElement(SubElement(ann, _q("osp:Algorithm")), _q("osp:FixedStepAlgorithm"),
               {"baseStepSize": repr(s.step)})
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8") + b"\n"


def _enumeration(enums: dict[str, tuple[tuple[str, int], ...]], name: str,
                 items: tuple[tuple[str, int], ...]) -> str:
    """The SSD name of an FMU's enumeration type: its own name, or with a suffix when two
    FMUs define a type of that name with other items."""
    key, i = name, 1
    while key in enums and enums[key] != items:
        i += 1
        key = f"{name}_{i}"
    enums[key] = items
    return key


def _ssv_member(comp: SspComponent) -> str:
    return f"resources/{comp.name}.ssv"


def _ssv(comp: SspComponent) -> bytes:
    types = {v.name: v.type for v in comp.md.modelVariables}
    root = Element(_q("ssv:ParameterSet"), {"version": "1.0", "name": PARAMETER_SET})
    params = SubElement(root, _q("ssv:Parameters"))
    for name, value in comp.parameters.items():
        p = SubElement(params, _q("ssv:Parameter"), {"name": name})
        typ = types[name]  # an Enumeration by item name (SSP 1.0)
        SubElement(p, _q(f"ssv:{typ}"),
                   {"value": value if typ == "Enumeration" else fmt(value, typ)})
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8") + b"\n"


def export_ssp(scenario: str | Path | sc.Scenario, out: str | Path,
               overrides: list[str] | None = None, native: bool = False,
               libcosim: bool = False) -> SspExport:
    """Write scenario ``scenario`` as the SSP 1.0 archive ``out``.

    Parameters
    ----------
    scenario : str, Path or Scenario
        A shipped scenario name, a TOML path or a resolved scenario.
    out : str or Path
        The .ssp file to write (its folder is created).
    overrides : list of str
        ``KEY=VALUE`` assignments as for ``mdof run --set``.
    native : bool
        Native FMUs specialized to the scenario (:func:`plan_export`).
    libcosim : bool
        For libcosim 0.x, which ignores FMI 2 Enumeration variables and whose SSP parser
        aborts the process on an ``ssc:Enumeration``: Enumeration variables get no connector,
        and a bound Enumeration parameter or an Enumeration connection is refused (MdofError).

    Returns
    -------
    SspExport
        The components, connections, inserted delay components and warnings.
    """
    if isinstance(scenario, sc.Scenario) and sc.check_overrides(overrides):
        raise MdofError(f"{scenario.name}: a resolved Scenario takes no overrides: give the "
                        "scenario's name, path or data with them")
    s = scenario if isinstance(scenario, sc.Scenario) else sc.load(scenario, overrides)
    check_core_parameters(s)  # what the FMUs would refuse at instantiation, refused now
    comps, conns, delays, feedthrough, warnings = plan_export(s, native)
    if libcosim:
        _check_libcosim(s, comps, conns)
    files: dict[str, bytes] = {"SystemStructure.ssd": _ssd(s, comps, conns, libcosim)}
    for comp in comps:
        files.setdefault(comp.source, comp.fmu.read_bytes())
        if comp.parameters:
            files[_ssv_member(comp)] = _ssv(comp)
    out = write_archive(files, Path(out), stored=(".fmu",))
    return SspExport(out, comps, conns, delays, feedthrough, warnings)


def _check_libcosim(s: sc.Scenario, comps: list[SspComponent],
                    conns: list[tuple[str, str, str, str]]) -> None:
    """Refuse what libcosim cannot run: Enumeration parameters and connections."""
    types = {(c.name, v.name): v.type for c in comps for v in c.md.modelVariables}
    why = "libcosim ignores FMI 2 Enumeration variables"
    for c in comps:
        for name in c.parameters:
            if types[(c.name, name)] == "Enumeration":
                raise MdofError(f"{s.name}: components.{c.name}.parameters.{name}: {why}; "
                                "export without --libcosim for other hosts")
    for a, av, b, bv in conns:
        if types[(a, av)] == "Enumeration":
            raise MdofError(f"{s.name}: connection {a}.{av} -> {b}.{bv}: {why}; export "
                            "without --libcosim for other hosts")


def fmpy_parameter_set(ssp: str | Path):
    """The archive's component parameter bindings as one fmpy ``ParameterSet``.

    fmpy's ``simulate_ssp`` reads the SSD's ParameterBindings but does not apply them; it
    applies a ``parameter_set`` argument whose names are ``component.variable``. This gathers
    every component binding of the archive into such a set (fmpy sets Real, Integer and
    Boolean values; it cannot set String parameters).
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    ssd = read_ssd(str(ssp))
    out = ParameterSet(name="bindings")
    for el in ssd.system.elements:
        for binding in el.parameterBindings:
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    if p.type == "String":
                        raise MdofError(f"{ssp}: {el.name}.{p.name} is a String parameter, which "
                                        "fmpy's simulate_ssp cannot set")
                    typ = p.type
                    value = p.value == "true" if typ == "Boolean" else p.value
                    if typ == "Enumeration":  # by item name: fmpy sets the item's value
                        typ, value = "Integer", enum_items(ssp, el.name, p.name)[p.value]
                    out.parameters.append(Parameter(name=f"{el.name}.{p.name}", type=typ,
                                                    value=value))
    return out


def enum_items(ssp: str | Path, element: str, connector: str) -> dict[str, int]:
    """Item name -> value of the enumeration of connector ``element.connector`` of an
    exported archive (its ``ssc:Enumeration name`` in the SSD's Enumerations)."""
    import zipfile
    from xml.etree.ElementTree import fromstring

    root = fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))
    name = None
    for comp in root.iter(_q("ssd:Component")):
        if comp.get("name") == element:
            for cn in comp.iter(_q("ssd:Connector")):
                en = cn.find(_q("ssc:Enumeration"))
                if cn.get("name") == connector and en is not None:
                    name = en.get("name")
    for en in root.iter(_q("ssc:Enumeration")):
        if en.get("name") == name and en.find(_q("ssc:Item")) is not None:
            return {it.get("name"): int(it.get("value")) for it in en.iter(_q("ssc:Item"))}
    raise MdofError(f"{ssp}: {element}.{connector} has no enumeration in the SSD")
